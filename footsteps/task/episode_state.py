"""The task's per-env state over an episode, as [N] arrays (one row per simulation): numpy for
the MuJoCo backend (its arrays are on the host), torch tensors on the physics' device for MuJoCo
Warp; the task functions run on either (footsteps.array_namespace)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from footsteps.task.episode_start import EpisodeStart
from footsteps.task.planner import PLAN_MODES


@dataclass
class EpisodeState:
    """Per-env task state, [N] arrays unless noted.

    The env replaces fields rather than writing into them (a step computes new arrays,
    begin() writes into copies), so an array it has handed out keeps its values.
    """

    footsteps: object  # [N, S, 4] world plan
    index: object  # current target T1
    dwell: object
    phase: object
    standing: object  # bool
    mode: object  # index into PLAN_MODES
    step_count: object
    reached: object  # footsteps reached this episode
    ground_z: object  # last known lowest foot-ground contact
    prev_action: object  # [N, 56]
    prev_torque: object  # [N, 6]
    spawn_yaw: object  # the spawn heading, rad
    prev_action_mean: object  # [N, 56] the policy's mean joint targets at the previous step

    @classmethod
    def empty(cls, n: int, num_steps: int, nu: int, like=None) -> EpisodeState:
        """Zeros beside the array `like`: numpy (None, or a numpy array: float64), or torch
        tensors on like's device, floats in like's dtype (float32 for MuJoCo Warp)."""
        if like is None or isinstance(like, np.ndarray):
            i = lambda: np.zeros(n, dtype=np.int64)  # noqa: E731
            f = lambda *shape: np.zeros((n, *shape))  # noqa: E731
            standing = np.zeros(n, dtype=bool)
        else:
            import torch

            i = lambda: torch.zeros(n, dtype=torch.int64, device=like.device)  # noqa: E731
            f = lambda *shape: torch.zeros((n, *shape), dtype=like.dtype, device=like.device)  # noqa: E731
            standing = torch.zeros(n, dtype=torch.bool, device=like.device)
        return cls(
            footsteps=f(num_steps, 4),
            index=i(),
            dwell=i(),
            phase=i(),
            standing=standing,
            mode=i(),
            step_count=i(),
            reached=i(),
            ground_z=f(),
            prev_action=f(nu),
            prev_torque=f(6),
            spawn_yaw=f(),
            prev_action_mean=f(nu),
        )

    def set_rows(self, name: str, ids: np.ndarray, values) -> None:
        """Field `name` with rows `ids` replaced by `values`, as a new array."""
        old = getattr(self, name)
        if isinstance(old, np.ndarray):
            new = old.copy()
            new[ids] = values
        else:
            import torch

            rows = torch.as_tensor(ids, dtype=torch.long, device=old.device)
            new = old.index_put((rows,), torch.as_tensor(values, dtype=old.dtype, device=old.device))
        setattr(self, name, new)

    def begin(self, ids: np.ndarray, starts: list[EpisodeStart]) -> None:
        """Envs `ids` start the episodes `starts`, written as one batch per field (the action
        and torque history is set by the env, from the reset's physics state)."""
        if len(ids) == 0:
            return
        zeros = np.zeros(len(ids), dtype=np.int64)
        self.set_rows("footsteps", ids, np.stack([s.footsteps for s in starts]))
        for name in ("index", "dwell", "step_count", "reached"):
            self.set_rows(name, ids, zeros)
        self.set_rows("phase", ids, np.array([s.phase for s in starts], dtype=np.int64))
        self.set_rows("standing", ids, np.array([s.mode == "standing" for s in starts]))
        self.set_rows("mode", ids, np.array([PLAN_MODES.index(s.mode) for s in starts]))
        self.set_rows("ground_z", ids, np.array([s.start_height for s in starts], dtype=float))
        self.set_rows("spawn_yaw", ids, np.array([s.spawn_yaw for s in starts], dtype=float))
