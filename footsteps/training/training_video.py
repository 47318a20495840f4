"""An evaluation video of the policy being trained, every logger.video_every collected frames.

The video is one deterministic episode of logger.video_mode (the evaluation's forced mode,
footsteps.rollouts.modes) in a one-simulation env of its own, seeded by the run's seed, and
rendered by the evaluation's video path (footsteps.rollouts.video). The training env, its
random streams and the collector are not touched, so videos do not change what a run computes.
The env is always the CPU MuJoCo backend with a CPU copy of the policy: a single episode does not
need warp or a GPU. Without a GL backend, the first attempt says why and no more are made.
"""

from __future__ import annotations

import copy
import dataclasses
import logging
import time
from pathlib import Path

import numpy as np
import torch

from footsteps.run_folder import training_video_file

log = logging.getLogger("footsteps.train")


def crossed(frames_before: int, frames_after: int, every: int) -> bool:
    """Whether a batch that took the frame count from `frames_before` to `frames_after` passed a
    multiple of `every` (0: never)."""
    return every > 0 and frames_after // every > frames_before // every


def record_policy_video(cfg, actor, path: Path, mode: str) -> tuple[Path | None, str | None]:
    """Roll `actor` out for one episode of `mode` and write its MP4 to `path`.

    Returns (the file, None), or (None, why there is no video)."""
    from torchrl.envs.utils import ExplorationType, set_exploration_type

    from footsteps.rollouts.env import make_env
    from footsteps.rollouts.modes import mode_config
    from footsteps.rollouts.rollout import roll_out
    from footsteps.rollouts.video import EpisodeVideo, VideoConfig

    video_cfg, curriculum_frames = mode_config(cfg, mode, num_envs=1)
    video_cfg.env = dataclasses.replace(video_cfg.env, backend="mujoco")
    video_cfg.device = "cpu"
    env = make_env(video_cfg, seed=cfg.seed)
    try:
        env.base_env.set_progress(frames=curriculum_frames)
        video = EpisodeVideo(VideoConfig(), video_cfg.env.control_timestep)
        if not video.attach(env):
            return None, video.message
        env.set_seed(cfg.seed)  # the frame spec's probe reset drew a start: draw it again
        policy = copy.deepcopy(actor).to("cpu").eval()
        limit = int(video_cfg.env.termination.max_steps) + 10
        with set_exploration_type(ExplorationType.DETERMINISTIC), torch.no_grad():
            roll_out(env, policy, np.ones(1, dtype=np.int64), limit, video)
        return video.write(path), None
    finally:
        env.close()


class TrainingVideos:
    """Called after every update; returns the wandb media to log with its metrics."""

    def __init__(self, cfg, run_dir: Path):
        self.cfg, self.run_dir = cfg, Path(run_dir)
        logger = cfg.logger
        self.every = int(logger.video_every) if logger.backend != "none" else 0
        self.mode = logger.video_mode
        if self.every < 0:
            raise ValueError(f"logger.video_every must be >= 0 frames (0: no videos), got {self.every}")
        if self.every:
            from footsteps.rollouts.modes import check_modes

            check_modes([self.mode])  # a misspelled logger.video_mode fails at start

    def __call__(self, actor, frames_before: int, frames_after: int) -> dict[str, Path]:
        if not crossed(frames_before, frames_after, self.every):
            return {}
        start = time.perf_counter()
        path, message = record_policy_video(self.cfg, actor, training_video_file(self.run_dir, frames_after), self.mode)
        if message:
            log.warning("no training videos (logger.video_every=0 turns them off): %s", message)
            self.every = 0
            return {}
        if path is None:
            return {}
        log.info("training video at %d frames: %s (%.1f s)", frames_after, path, time.perf_counter() - start)
        return {f"eval/video/{self.mode}": path}
