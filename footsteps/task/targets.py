"""Which footsteps are the policy's targets T1 and T2, and when T1 counts as reached.

Batched over N environments, on numpy arrays or on torch tensors (footsteps.array_namespace:
the env runs it on its device every control step). Each environment holds an index into its plan (T1 = footstep
index, T2 = the one after) and a dwell counter: the number of consecutive control steps a foot
has been within the target radius of T1. After dwell_steps such steps T1 is reached and the
index advances (T1 <- T2), as in Singh et al. 2022, where the dwell lasts one swing duration.
"""

from dataclasses import dataclass

import numpy as np

from footsteps.array_namespace import asarray, namespace


@dataclass
class TargetConfig:
    """radius: horizontal distance [m] within which a foot is on T1 (FACTS 4: 0.20 m).
    dwell_time: how long [s] a foot must stay there before the targets advance; convert it to
    control steps with seconds_to_steps(dwell_time, control_dt).
    """

    radius: float = 0.2
    dwell_time: float = 0.75

    def __post_init__(self):  # the checks live in footsteps.section_checks, run by config_checks with every other
        from footsteps.section_checks import raise_problems, target_problems

        raise_problems(target_problems(self))


def seconds_to_steps(seconds: float, control_dt: float) -> int:
    """Control steps lasting about `seconds`: round(seconds / control_dt), at least 1.

    Rounding (not flooring) keeps exact multiples exact despite float error, e.g. 0.75 s at
    0.03 s per step is 25 steps.
    """
    return max(1, round(seconds / control_dt))


def current_targets(footsteps_world, index):
    """(T1, T2), each [N,4]: footsteps index and index + 1 of each plan [N,S,4].

    Both are clamped to the plan, so at its last footstep T1 = T2 = that footstep.
    """
    xp = namespace(footsteps_world, index)
    footsteps_world, index = asarray(footsteps_world, xp), asarray(index, xp)
    last = footsteps_world.shape[1] - 1
    index = index.clip(0, last)
    n = len(footsteps_world)
    envs = np.arange(n) if xp is np else xp.arange(n, device=index.device)
    return (footsteps_world[envs, index], footsteps_world[envs, (index + 1).clip(max=last)])


def advance_targets(foot_pos, target_xyz, index, dwell, num_steps, radius: float, dwell_steps: int):
    """One control step of target bookkeeping; returns (new_index, new_dwell, reached), [N] each.

    foot_pos [N,2,3]: (left, right) foot positions; target_xyz [N,3]: T1 in the world (only
    x, y are used: the radius is horizontal). While either foot is within `radius` of T1 the
    dwell counter grows, and leaving the radius resets it. When it reaches dwell_steps, reached
    is True, the dwell resets and the index advances, saturating at num_steps - 1: on the last
    footstep reached still fires every dwell_steps, but the index stays.
    """
    if dwell_steps < 1:
        raise ValueError(f"dwell_steps must be >= 1 (got {dwell_steps}); see seconds_to_steps")
    xp = namespace(foot_pos, target_xyz, index, dwell)
    foot_pos, target_xyz = asarray(foot_pos, xp), asarray(target_xyz, xp)
    index, dwell = asarray(index, xp), asarray(dwell, xp)
    offset = foot_pos[..., :2] - target_xyz[:, None, :2]
    horizontal_dist = xp.sqrt((offset * offset).sum(axis=-1))
    on_target = (horizontal_dist < radius).any(axis=-1)
    dwell = xp.where(on_target, dwell + 1, 0)
    reached = dwell >= dwell_steps
    last = num_steps - 1 if xp is not np else np.asarray(num_steps) - 1
    new_index = xp.where(reached, (index + 1).clip(max=last), index)
    return new_index, xp.where(reached, 0, dwell), reached
