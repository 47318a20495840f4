"""Which footsteps are the policy's targets T1 and T2, and when T1 counts as reached.

Batched over N environments. Each environment holds an index into its plan (T1 = footstep
index, T2 = the one after) and a dwell counter: the number of consecutive control steps a foot
has been within the target radius of T1. After dwell_steps such steps T1 is reached and the
index advances (T1 <- T2), as in Singh et al. 2022, where the dwell lasts one swing duration.
"""

from dataclasses import dataclass

import numpy as np


@dataclass
class TargetConfig:
    """radius: horizontal distance [m] within which a foot is on T1 (FACTS 4: 0.20 m).
    dwell_time: how long [s] a foot must stay there before the targets advance; convert it to
    control steps with seconds_to_steps(dwell_time, control_dt).
    """

    radius: float = 0.2
    dwell_time: float = 0.75

    def __post_init__(self):
        if not self.radius > 0:
            raise ValueError(f"TargetConfig.radius must be > 0 m (got {self.radius})")
        if not self.dwell_time > 0:
            raise ValueError(f"TargetConfig.dwell_time must be > 0 s (got {self.dwell_time}); "
                             "a zero dwell would advance targets without any foot on them")


def seconds_to_steps(seconds: float, control_dt: float) -> int:
    """Control steps lasting about `seconds`: round(seconds / control_dt), at least 1.

    Rounding (not flooring) keeps exact multiples exact despite float error, e.g. 0.75 s at
    0.03 s per step is 25 steps.
    """
    return max(1, round(seconds / control_dt))


def current_targets(footsteps_world: np.ndarray, index: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray]:
    """(T1, T2), each [N,4]: footsteps index and index + 1 of each plan [N,S,4].

    Both are clamped to the plan, so at its last footstep T1 = T2 = that footstep.
    """
    footsteps_world = np.asarray(footsteps_world)
    last = footsteps_world.shape[1] - 1
    index = np.clip(np.asarray(index), 0, last)
    envs = np.arange(len(footsteps_world))
    return (footsteps_world[envs, index],
            footsteps_world[envs, np.minimum(index + 1, last)])


def advance_targets(foot_pos: np.ndarray, target_xyz: np.ndarray, index: np.ndarray,
                    dwell: np.ndarray, num_steps: np.ndarray | int, radius: float,
                    dwell_steps: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One control step of target bookkeeping; returns (new_index, new_dwell, reached), [N] each.

    foot_pos [N,2,3]: (left, right) foot positions; target_xyz [N,3]: T1 in the world (only
    x, y are used: the radius is horizontal). While either foot is within `radius` of T1 the
    dwell counter grows, and leaving the radius resets it. When it reaches dwell_steps, reached
    is True, the dwell resets and the index advances, saturating at num_steps - 1: on the last
    footstep reached still fires every dwell_steps, but the index stays.
    """
    if dwell_steps < 1:
        raise ValueError(f"dwell_steps must be >= 1 (got {dwell_steps}); see seconds_to_steps")
    foot_pos, target_xyz = np.asarray(foot_pos), np.asarray(target_xyz)
    horizontal_dist = np.linalg.norm(foot_pos[..., :2] - target_xyz[:, None, :2], axis=-1)
    on_target = (horizontal_dist < radius).any(axis=-1)
    dwell = np.where(on_target, np.asarray(dwell) + 1, 0)
    reached = dwell >= dwell_steps
    index = np.asarray(index)
    new_index = np.where(reached, np.minimum(index + 1, np.asarray(num_steps) - 1), index)
    return new_index, np.where(reached, 0, dwell), reached
