"""MP4 videos of evaluation episodes, recorded through TorchRL's own video path.

FootstepEnv.render() draws simulation 0 with its target markers and stair boxes (a camera
following the root, footsteps.envs.render); TorchRL's PixelRenderTransform, appended to the
env, puts that frame in every reset and step output as "pixels". The frames of env 0's first
episode (its reset, then every step) go to a TorchRL VideoRecorder, whose dump() is written as
an H.264 MP4 (VideoRecorder's own loggers need torchvision's writer; imageio-ffmpeg is enough).
The recorder is fed from the rollout rather than appended to the env: on a batched env every
partial reset of another simulation would record env 0's frame once more.

Each frame carries a small text overlay (VideoConfig.overlay): the plan's mode, the step and the
footsteps reached out of the plan's, read from the same output's published task state.

Without a working OpenGL backend (MUJOCO_GL=egl, osmesa) or without imageio, the video is
skipped and `EpisodeVideo.message` says why.
"""

from __future__ import annotations

import dataclasses
import logging
from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional

import numpy as np
import torch

from footsteps.envs.render import RenderOptions

log = logging.getLogger(__name__)


@dataclass
class CameraConfig:
    """A free camera that follows the root: lookat = root position, fixed angles. The defaults
    are FootstepEnv.render()'s (footsteps.envs.render.RenderOptions)."""

    distance: float = RenderOptions.distance  # m
    azimuth: float = RenderOptions.azimuth  # degrees, relative to the heading at spawn (90: side)
    elevation: float = RenderOptions.elevation  # degrees
    relative_azimuth: bool = RenderOptions.relative_azimuth  # False: azimuth in the world frame


@dataclass
class VideoConfig:
    width: int = RenderOptions.width
    height: int = RenderOptions.height  # at most the model's offscreen buffer (640 x 480)
    frame_skip: int = 1  # render every k-th env step (fps = 1 / (k * control_timestep))
    max_frames: Optional[int] = None  # None: the whole first episode of each mode
    shadows: bool = RenderOptions.shadows  # off: about 5x faster with software (llvmpipe) EGL
    reflections: bool = RenderOptions.reflections
    overlay: bool = True  # mode, step and footsteps reached written on every frame
    camera: CameraConfig = field(default_factory=CameraConfig)


class VideoUnavailable(RuntimeError):
    """No video can be made here (no GL backend, or no imageio/ffmpeg)."""


def render_options(cfg) -> dict:
    """FootstepEnv.render() options of an evaluation VideoConfig ."""
    return {
        "width": int(cfg.width),
        "height": int(cfg.height),
        **{f.name: getattr(cfg.camera, f.name) for f in dataclasses.fields(cfg.camera)},
        "shadows": bool(cfg.shadows),
        "reflections": bool(cfg.reflections),
    }


def overlay_text(output, step: int) -> str:
    """ "<plan mode>  step <t>  footsteps <reached>/<plan length>" of env 0 in a reset or step output."""
    from footsteps.task.planner import PLAN_MODES

    task = output.get("task")
    mode = PLAN_MODES[int(task.get("mode").reshape(-1)[0])]
    plan = int(task.get("plan").shape[-2])
    reached = int(output.get("footsteps_reached").reshape(-1)[0])
    return f"{mode}  step {step}  footsteps {reached}/{plan}"


def draw_overlay(frame: np.ndarray, text: str) -> np.ndarray:
    """`text` in white on a dark box at the frame's top left ([H, W, 3] uint8 in and out)."""
    from PIL import Image, ImageDraw, ImageFont

    image = Image.fromarray(np.ascontiguousarray(frame))
    draw = ImageDraw.Draw(image, "RGBA")
    font = ImageFont.load_default(size=max(10, image.height // 28))
    left, top, right, bottom = draw.textbbox((6, 4), text, font=font)
    draw.rectangle((left - 4, top - 3, right + 4, bottom + 3), fill=(0, 0, 0, 150))
    draw.text((6, 4), text, fill=(255, 255, 255, 255), font=font)
    return np.array(image)  # a writable copy (torch.as_tensor warns on a read-only array)


def filmstrip(frames: np.ndarray, count: int = 8, scale: float = 0.5) -> np.ndarray:
    """`count` evenly spaced frames of [T, H, W, 3] uint8 `frames` (the first and the last among
    them), each shrunk by `scale`, side by side: an episode at a glance where a video does not
    play (a README, a printed page)."""
    from PIL import Image

    picks = np.unique(np.linspace(0, len(frames) - 1, num=min(count, len(frames))).round().astype(int))
    height, width = frames.shape[1:3]
    size = (max(1, round(width * scale)), max(1, round(height * scale)))
    tiles = [np.asarray(Image.fromarray(np.ascontiguousarray(frames[i])).resize(size, Image.BILINEAR)) for i in picks]
    return np.concatenate(tiles, axis=1)


class Mp4Sink:
    """What VideoRecorder.dump() writes to (its `logger`): one H.264 MP4 file, and beside it
    `<name>-filmstrip.png` (filmstrip)."""

    def __init__(self, path: str | Path, fps: float):
        self.path, self.fps = Path(path), float(fps)
        self.written: Path | None = None
        self.filmstrip: Path | None = None

    def log_video(self, name: str, video, step=None, **kwargs) -> None:
        import imageio.v2 as imageio

        frames = np.asarray(video[0].permute(0, 2, 3, 1))  # [1, T, C, H, W] -> [T, H, W, C]
        self.path.parent.mkdir(parents=True, exist_ok=True)
        imageio.mimwrite(
            self.path,
            list(frames),
            fps=self.fps,
            codec="libx264",
            macro_block_size=2,
            quality=7,
            ffmpeg_log_level="error",
        )
        self.written = self.path
        from PIL import Image

        self.filmstrip = self.path.with_name(f"{self.path.stem}-filmstrip.png")
        Image.fromarray(filmstrip(frames)).save(self.filmstrip)


class EpisodeVideo:
    """Records env 0's first episode of a rollout (footsteps.rollouts.rollout.roll_out).

    `attach()` appends PixelRenderTransform to the env. That transform resets the env once to
    learn the frame's spec, which draws episode starts; the caller re-seeds the env afterwards,
    so that a video does not change the episodes.
    """

    def __init__(self, cfg, control_timestep: float):
        self.options = render_options(cfg)
        self.frame_skip = max(1, int(cfg.frame_skip))
        self.fps = 1.0 / (control_timestep * self.frame_skip)
        self.max_frames = cfg.max_frames
        self.overlay = bool(getattr(cfg, "overlay", True))
        self.pixels = self.recorder = None
        self.message: str | None = None  # why there is no video

    def attach(self, env) -> bool:
        """Add the pixels transform to `env`; False (and `message`) when no video can be made."""
        try:
            self._check(env)
        except VideoUnavailable as err:
            self.message = str(err)
            log.warning("%s", err)
            return False
        from torchrl.record import PixelRenderTransform, VideoRecorder

        self.pixels = PixelRenderTransform(**self.options)
        env.append_transform(self.pixels)
        _ = env.observation_spec  # the spec probe (a reset) happens now, not mid-rollout
        self.recorder = VideoRecorder(None, tag="video", skip=1, max_frames=self.max_frames, make_grid=False)
        return True

    def _check(self, env) -> None:
        try:
            import imageio.v2  # noqa: F401
            import imageio_ffmpeg  # noqa: F401
        except ImportError as err:
            raise VideoUnavailable(
                f"video skipped: {err.name} is not installed (pip install imageio imageio-ffmpeg)"
            ) from err
        from footsteps.envs.render import RenderUnavailable

        try:
            env.render(**self.options)  # fails here, before any transform is added, without GL
        except RenderUnavailable as err:
            raise VideoUnavailable(f"video skipped: {err}; or pass video=false") from err

    @property
    def recording(self) -> bool:
        return self.pixels is not None and self.pixels.enabled

    def add(self, output, step: int) -> None:
        """Record the "pixels" of a reset or step output (env 0 after `step` steps)."""
        if self.recording and step % self.frame_skip == 0:
            from tensordict import TensorDict

            frame = np.asarray(output.get_non_tensor("pixels"))
            if self.overlay:
                frame = draw_overlay(frame, overlay_text(output, step))
            self.recorder(TensorDict({"pixels": torch.as_tensor(frame)}, batch_size=[]))

    def stop(self) -> None:
        """No more frames: the env stops rendering."""
        if self.recording:
            self.pixels.switch(False)

    @property
    def frames(self) -> list:
        """The frames recorded so far, [3, H, W] uint8 tensors (VideoRecorder's buffer)."""
        return [] if self.recorder is None else list(self.recorder.obs)

    def write(self, path: str | Path) -> Path | None:
        """Write the recorded frames as an MP4 through VideoRecorder.dump(); None without frames."""
        if self.recorder is None or not self.recorder.obs:
            return None
        sink = Mp4Sink(path, self.fps)
        self.recorder.logger = sink
        self.recorder.dump()
        self.recorder.logger = None
        return sink.written
