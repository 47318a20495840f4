"""Force one walking mode on a run's config: every plan of the env is of that mode.

The planner draws a mode per episode from task.planner.mode_probs; setting that mode's
probability to 1 and every other to 0 forces it. Stairs are the forward mode once the stairs
curriculum is complete: the env's curriculum_frames is set past task.stairs_curriculum.end_frames,
so every forward plan climbs or descends treads of the full height.
"""

from __future__ import annotations

import copy
import dataclasses

from footsteps.task.balance_assist import BalanceAssist
from footsteps.task.curriculum import StrideCurriculum
from footsteps.task.planner import MODES

# The walking modes of thesis Fig 8.1, plus stairs (forward plans at full curriculum height).
EVAL_MODES = ("standing", "forward", "backward", "lateral", "curved", "stairs")


def check_modes(modes) -> list[str]:
    modes = list(modes)
    unknown = [m for m in modes if m not in EVAL_MODES]
    if unknown:
        raise ValueError(f"unknown mode(s) {unknown}; choose from {', '.join(EVAL_MODES)}")
    if not modes:
        raise ValueError(f"modes is empty; choose from {', '.join(EVAL_MODES)}")
    if len(set(modes)) != len(modes):
        raise ValueError(f"modes lists a mode twice: {modes}")
    return modes


def planner_mode(mode: str) -> str:
    """The planner mode that produces `mode` (stairs: forward)."""
    return "forward" if mode == "stairs" else mode


def mode_config(cfg, mode: str, num_envs: int, max_steps: int | None = None):
    """A copy of the run's Config whose env only plans `mode`, with num_envs simulations, and
    without the training aids: the balance assist (footsteps/task/balance_assist.py) and the
    stride curriculum (every plan at the planner's full stride).

    Returns (config, curriculum_frames): set env.base_env.curriculum_frames to the latter
    before the first reset.
    """
    check_modes([mode])
    cfg = copy.deepcopy(cfg)
    wanted = planner_mode(mode)
    probs = {m: 1.0 if m == wanted else 0.0 for m in MODES}  # every key: a merge keeps old ones
    cfg.task.planner = dataclasses.replace(cfg.task.planner, mode_probs=probs)
    termination = cfg.env.termination
    if max_steps is not None:
        termination = dataclasses.replace(termination, max_steps=int(max_steps))
    cfg.env = dataclasses.replace(cfg.env, num_envs=int(num_envs), termination=termination)
    cfg.task.balance_assist = BalanceAssist()
    cfg.task.stride_curriculum = StrideCurriculum()
    curriculum = cfg.task.stairs_curriculum
    frames = int(curriculum.end_frames) + 1 if mode == "stairs" else 0
    if mode == "stairs" and curriculum.max_height <= 0:
        raise ValueError("mode stairs needs task.stairs_curriculum.max_height > 0 in the run's config")
    return cfg, frames
