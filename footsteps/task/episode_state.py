"""The task's per-env state over an episode, as [N] arrays (one row per simulation)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from footsteps.task.episode_start import EpisodeStart
from footsteps.task.planner import PLAN_MODES


@dataclass
class EpisodeState:
    """Per-env task state, [N] arrays unless noted."""

    footsteps: np.ndarray  # [N, S, 4] world plan
    index: np.ndarray  # current target T1
    dwell: np.ndarray
    phase: np.ndarray
    standing: np.ndarray
    mode: np.ndarray  # index into PLAN_MODES
    step_count: np.ndarray
    reached: np.ndarray  # footsteps reached this episode
    ground_z: np.ndarray  # last known lowest foot-ground contact
    prev_action: np.ndarray  # [N, 56]
    prev_torque: np.ndarray  # [N, 6]

    @classmethod
    def empty(cls, n: int, num_steps: int, nu: int) -> "EpisodeState":
        i = lambda: np.zeros(n, dtype=np.int64)  # noqa: E731
        return cls(
            footsteps=np.zeros((n, num_steps, 4)), index=i(), dwell=i(), phase=i(),
            standing=np.zeros(n, dtype=bool), mode=i(), step_count=i(), reached=i(),
            ground_z=np.zeros(n), prev_action=np.zeros((n, nu)), prev_torque=np.zeros((n, 6)),
        )

    def begin(self, i: int, start: EpisodeStart) -> None:
        """Env i starts the episode `start` (its action and torque history is the reset's)."""
        self.footsteps[i] = start.footsteps
        self.index[i] = self.dwell[i] = self.step_count[i] = self.reached[i] = 0
        self.phase[i] = start.phase
        self.standing[i] = start.mode == "standing"
        self.mode[i] = PLAN_MODES.index(start.mode)
        self.ground_z[i] = start.start_height
