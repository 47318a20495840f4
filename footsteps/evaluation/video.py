"""MP4 videos of evaluation episodes, rendered offscreen with mujoco.Renderer.

Frames come from the env's own MjData (simulation 0), so the footstep target markers (mocap
bodies) and stair boxes are drawn as the policy saw them. A free camera follows the root
(lookat = root position) at a fixed distance, elevation and azimuth (by default relative to the
walker's heading at spawn: a side view). Without a working OpenGL backend (MUJOCO_GL=egl,
osmesa) creating the renderer fails; that raises VideoUnavailable, and callers skip the video.
"""

from __future__ import annotations

import logging
import math
import os
from pathlib import Path

import numpy as np

log = logging.getLogger(__name__)


class VideoUnavailable(RuntimeError):
    """No video can be made here (no GL backend, or no imageio/ffmpeg)."""


def _even(n: int) -> int:
    return max(16, int(n) - int(n) % 2)


class FollowCamRecorder:
    """A FrameHook (footsteps.evaluation.rollout) that renders simulation 0 after each step."""

    def __init__(self, model, root_body: int, cfg, control_timestep: float):
        try:
            import imageio.v2  # noqa: F401
            import imageio_ffmpeg  # noqa: F401
        except ImportError as err:
            raise VideoUnavailable(
                f"video skipped: {err.name} is not installed (pip install imageio imageio-ffmpeg)"
            ) from err
        backend = os.environ.get("MUJOCO_GL", "")
        if backend.lower() in ("disable", "disabled", "off", "false", "0"):
            raise VideoUnavailable(
                "video skipped: rendering is disabled (MUJOCO_GL=disable: no EGL or OSMesa library "
                "was found); install one and set MUJOCO_GL=egl or osmesa, or pass video=false"
            )
        self.width, self.height = _even(cfg.width), _even(cfg.height)
        max_w, max_h = model.vis.global_.offwidth, model.vis.global_.offheight
        if self.width > max_w or self.height > max_h:
            raise ValueError(
                f"render size {self.width}x{self.height} exceeds the model's offscreen buffer "
                f"{max_w}x{max_h}; lower render.width / render.height"
            )
        import mujoco

        try:
            self.renderer = mujoco.Renderer(model, self.height, self.width)
        except Exception as err:  # the GL context cannot be made: no display, no EGL/OSMesa
            raise VideoUnavailable(
                f"video skipped: no working OpenGL backend (MUJOCO_GL={backend or 'unset'}): "
                f"{type(err).__name__}: {err}. Set MUJOCO_GL=egl or osmesa, or pass video=false"
            ) from err
        scene = self.renderer.scene
        scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = bool(cfg.shadows)
        scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = bool(cfg.reflections)
        self.camera = mujoco.MjvCamera()
        self.camera.type = mujoco.mjtCamera.mjCAMERA_FREE
        self.camera.distance = float(cfg.camera.distance)
        self.camera.elevation = float(cfg.camera.elevation)
        self.camera.azimuth = float(cfg.camera.azimuth)
        self.cam_cfg = cfg.camera
        self.root_body = root_body
        self.frame_skip = max(1, int(cfg.frame_skip))
        self.max_frames = cfg.max_frames
        self.fps = 1.0 / (control_timestep * self.frame_skip)
        self.frames: list[np.ndarray] = []

    def __call__(self, base, step: int) -> None:
        data = base.physics.datas[0]
        if step == 0:
            self.frames = []
            if self.cam_cfg.relative_azimuth:
                heading = float(base.episode.footsteps[0, 0, 3])
                self.camera.azimuth = math.degrees(heading) + float(self.cam_cfg.azimuth)
        if step % self.frame_skip or (self.max_frames is not None and len(self.frames) >= self.max_frames):
            return
        self.camera.lookat[:] = data.xpos[self.root_body]
        self.renderer.update_scene(data, camera=self.camera)
        self.frames.append(self.renderer.render().copy())

    def write(self, path: str | Path) -> Path | None:
        """Write the frames as an H.264 MP4; None when there are no frames."""
        import imageio.v2 as imageio

        if not self.frames:
            return None
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        imageio.mimwrite(path, self.frames, fps=self.fps, codec="libx264", macro_block_size=2,
                         quality=7, ffmpeg_log_level="error")
        return path

    def close(self) -> None:
        renderer, self.renderer = getattr(self, "renderer", None), None
        if renderer is not None:
            renderer.close()


class VideoHook:
    """Creates a FollowCamRecorder on the first frame (when the env's model exists).

    If no video can be made, `message` says why and the hook does nothing afterwards.
    """

    def __init__(self, cfg, control_timestep: float):
        self.cfg, self.control_timestep = cfg, control_timestep
        self.recorder: FollowCamRecorder | None = None
        self.message: str | None = None

    def __call__(self, base, step: int) -> None:
        if self.message is not None:
            return
        if self.recorder is None:
            try:
                self.recorder = FollowCamRecorder(base.hm.model, base.hm.root_body, self.cfg,
                                                  self.control_timestep)
            except VideoUnavailable as err:
                self.message = str(err)
                log.warning("%s", err)
                return
        self.recorder(base, step)

    def write(self, path) -> Path | None:
        return None if self.recorder is None else self.recorder.write(path)

    def close(self) -> None:
        if self.recorder is not None:
            self.recorder.close()
            self.recorder = None
