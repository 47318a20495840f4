"""The checks of each config section, on floor 1 of the layers (pyproject.toml): they import nothing of footsteps.

footsteps.config_checks runs them over a whole composed config (with every other check); the
section dataclasses' own `__post_init__`s (footsteps.envs.config, footsteps.task.*) run them on
a config built without Hydra, so both are held to the same rules with the same messages. What a
check needs from its section's module (the walking modes, the assist schedules, the env's
enumerations) its caller passes in, so no arrow points up from the task or env layers.
"""

from __future__ import annotations

import math
from typing import Any


class ConfigError(ValueError):
    """One or more config values are out of range."""


def raise_problems(problems: list[str]) -> None:
    """For a __post_init__: raise one ConfigError (a ValueError) listing `problems`, or return."""
    if problems:
        raise ConfigError("; ".join(problems))


_ABSENT = object()


def _get(obj: Any, name: str, default: Any = _ABSENT) -> Any:
    if isinstance(obj, dict):
        return obj.get(name, default) if default is not _ABSENT else obj[name]
    return getattr(obj, name, default) if default is not _ABSENT else getattr(obj, name)


def _finite(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _frames(v: Any) -> bool:
    """A frame threshold: a number >= 0, or +inf (never)."""
    return isinstance(v, (int, float)) and not isinstance(v, bool) and v >= 0 and not math.isnan(v)


def mode_probs_problems(mode_probs: Any, modes: tuple[str, ...], key: str = "task.planner.mode_probs") -> list[str]:
    """`modes`: the planner's walking modes (footsteps.task.planner.MODES)."""
    MODES = modes
    probs = dict(mode_probs or {})
    unknown = set(probs) - set(MODES)
    if unknown:
        return [f"{key} has unknown modes {sorted(unknown)}; use only {', '.join(MODES)}"]
    if not all(_finite(p) for p in probs.values()) or any(p < 0 for p in probs.values()):
        return [f"{key} must be non-negative numbers (got {probs}); use 0 to disable a mode"]
    if not sum(probs.values()) > 0:
        return [f"{key} sums to 0; give at least one mode a positive probability"]
    return []


def planner_problems(p: Any, modes: tuple[str, ...], key: str = "task.planner") -> list[str]:
    problems = mode_probs_problems(_get(p, "mode_probs"), modes, f"{key}.mode_probs")
    step = _get(p, "step_length")
    tread = _get(p, "stair_tread")
    tread = step if tread is None else tread
    for name in (
        "step_length",
        "backward_step_length",
        "lateral_step_length",
        "step_width",
        "curve_step_length",
        "stair_tread",
        "stair_width",
        "platform_length",
    ):
        value = tread if name == "stair_tread" else _get(p, name)
        if not (_finite(value) and value > 0):
            problems.append(f"{key}.{name} must be > 0 (got {value}); set a positive length in metres")
    turn = _get(p, "curve_max_turn")
    if not (_finite(turn) and turn >= 0):
        problems.append(f"{key}.curve_max_turn must be >= 0 (got {turn}); it is a bound on |turn| in radians")
    platform = _get(p, "platform_length")
    if _finite(platform) and _finite(tread) and platform < tread:
        problems.append(
            f"{key}.platform_length ({platform}) must be >= stair_tread ({tread}): the "
            "platform replaces the first tread"
        )
    steps = _get(p, "num_steps")
    if not (_finite(steps) and steps >= 2):
        problems.append(f"{key}.num_steps must be >= 2 (got {steps}) so that T2 differs from T1; use a longer plan")
    return problems


def phase_problems(p: Any, key: str = "task.phase") -> list[str]:
    problems = []
    for name in ("swing_duration", "stance_duration"):
        value = _get(p, name)
        if not (_finite(value) and value > 0):
            problems.append(f"{key}.{name} must be > 0 s (got {value})")
    shrink = _get(p, "shrink")
    if not (_finite(shrink) and 0 < shrink < 0.5):
        problems.append(
            f"{key}.shrink must be in (0, 0.5) (got {shrink}): the two ends of an interval "
            "must not meet or touch its neighbours"
        )
    return problems


def target_problems(t: Any, key: str = "task.targets") -> list[str]:
    problems = []
    radius, dwell = _get(t, "radius"), _get(t, "dwell_time")
    if not (_finite(radius) and radius > 0):
        problems.append(f"{key}.radius must be > 0 m (got {radius})")
    if not (_finite(dwell) and dwell > 0):
        problems.append(
            f"{key}.dwell_time must be > 0 s (got {dwell}); a zero dwell would advance targets without any foot on them"
        )
    return problems


def _ramp_frames_problems(start: Any, end: Any, key: str) -> list[str]:
    if _frames(start) and _frames(end) and start <= end:
        return []
    return [f"{key}.start_frames ({start}) must be <= end_frames ({end}), both >= 0; swap them"]


def stairs_problems(c: Any, key: str = "task.stairs_curriculum") -> list[str]:
    start, end, height = _get(c, "start_frames"), _get(c, "end_frames"), _get(c, "max_height")
    problems = _ramp_frames_problems(start, end, key)
    if not (_finite(height) and height >= 0):
        problems.append(f"{key}.max_height must be >= 0 m (got {height}); the sign is sampled per plan")
    return problems


def stride_problems(c: Any, key: str = "task.stride_curriculum") -> list[str]:
    start, end, scale = _get(c, "start_frames"), _get(c, "end_frames"), _get(c, "start_scale")
    problems = _ramp_frames_problems(start, end, key)
    if not (_finite(scale) and 0 < scale <= 1):
        problems.append(f"{key}.start_scale must be in (0, 1] (got {scale}); 1 turns the curriculum off")
    elif scale < 1 and _frames(end) and end <= 0:
        problems.append(f"{key}.start_scale {scale} needs end_frames > 0, when plans reach the full stride")
    return problems


def mode_curriculum_problems(c: Any, modes: tuple[str, ...], key: str = "task.mode_curriculum") -> list[str]:
    stages = list(_get(c, "stages") or [])
    frames = [_get(s, "frames", None) for s in stages]
    problems = []
    if not all(_frames(f) for f in frames) or frames != sorted(frames) or len(set(frames)) != len(frames):
        problems.append(f"{key}.stages must have increasing frames (got {frames})")
    for i, stage in enumerate(stages):
        problems += mode_probs_problems(_get(stage, "mode_probs", {}), modes, f"{key}.stages[{i}].mode_probs")
    return problems


def balance_assist_problems(b: Any, schedules: tuple[str, ...], key: str = "task.balance_assist") -> list[str]:
    """`schedules`: footsteps.task.balance_assist.SCHEDULES."""
    SCHEDULES = schedules
    problems = []
    schedule = _get(b, "schedule")
    if schedule not in SCHEDULES:
        problems.append(f"{key}.schedule must be one of {', '.join(SCHEDULES)} (got {schedule!r})")
    step, length, episodes = _get(b, "step"), _get(b, "success_length"), _get(b, "min_episodes")
    if not (_finite(step) and 0 < step <= 1 and _finite(length) and length > 0 and _finite(episodes) and episodes >= 1):
        problems.append(
            f"{key} needs 0 < step <= 1, success_length > 0 and min_episodes >= 1 (got {step}, {length}, {episodes})"
        )
    stiffness, damping = _get(b, "stiffness"), _get(b, "damping")
    if not (_finite(stiffness) and _finite(damping) and stiffness >= 0 and damping >= 0):
        problems.append(
            f"{key}.stiffness and damping must be >= 0 (got {stiffness}, {damping}); 0 turns the assist off"
        )
    hold, end = _get(b, "hold_frames"), _get(b, "end_frames")
    if not (_frames(hold) and _frames(end)) or hold > end:
        problems.append(
            f"{key}.hold_frames ({hold:g}) must be <= end_frames ({end:g}): full strength until "
            "hold_frames, zero from end_frames"
            if _frames(hold) and _frames(end)
            else f"{key}.hold_frames and end_frames must be numbers >= 0, or inf (got {hold}, {end})"
        )
    return problems


def _interval_problem(value: Any, key: str, low: float, high: float | None, what: str) -> list[str]:
    items = (
        list(value)
        if isinstance(value, (list, tuple)) or hasattr(value, "__iter__") and not isinstance(value, str)
        else None
    )
    if (
        items is None
        or len(items) != 2
        or not all(_finite(v) for v in items)
        or items[0] > items[1]
        or items[0] < low
        or (high is not None and items[1] > high)
    ):
        bound = f"in [{low:g}, {high:g}]" if high is not None else f">= {low:g}"
        return [f"{key}={value!r} must be [low, high] with low <= high, both {bound} ({what})"]
    return []


def env_problems(env: Any, choices: dict[str, tuple], key: str = "env") -> list[str]:
    """The env's own settings (EnvConfig.__post_init__ and config_problems); `choices`: the valid
    values of its enumerated settings by name (footsteps.envs.config.ENV_CHOICES)."""
    problems = []
    num_envs = _get(env, "num_envs")
    if not (_finite(num_envs) and num_envs >= 1):
        problems.append(f"{key}.num_envs must be >= 1 (got {num_envs})")
    for name, valid in choices.items():
        value = _get(env, name, _ABSENT)
        if valid is not None and value is not _ABSENT and value not in valid:
            problems.append(f"{key}.{name} must be one of {tuple(valid)} (got {value!r})")
    term = _get(env, "termination")
    if not (_finite(_get(term, "max_steps")) and _get(term, "max_steps") >= 1):
        problems.append(f"{key}.termination.max_steps must be >= 1")
    distance = _get(term, "self_collision_min_tree_distance")
    if not (_finite(distance) and distance >= 1):
        problems.append(f"{key}.termination.self_collision_min_tree_distance must be >= 1")
    after = _get(term, "self_collision_after_frames")
    if not (_finite(after) and after >= 0):
        problems.append(f"{key}.termination.self_collision_after_frames must be >= 0")
    tilt = _get(term, "max_tilt", None)
    if tilt is not None and not (_finite(tilt) and 0 < tilt <= math.pi):
        problems.append(f"{key}.termination.max_tilt={tilt!r} must be in (0, pi] rad, or null: never")
    rand = _get(env, "randomization")
    phases = _get(rand, "initial_phase")
    phases = (
        list(phases)
        if isinstance(phases, (list, tuple)) or hasattr(phases, "__iter__") and not isinstance(phases, str)
        else None
    )
    if not phases or not all(_finite(v) and 0 <= v <= 1 for v in phases):
        problems.append(
            f"{key}.randomization.initial_phase={_get(rand, 'initial_phase')!r} must be a non-empty "
            "list of gait-cycle fractions in [0, 1], one drawn per episode (e.g. [0.0, 0.5])"
        )
    for name in ("joint_offset", "joint_velocity", "push_force"):
        value = _get(rand, name, None)
        if value is not None and not (_finite(value) and value >= 0):
            problems.append(f"{key}.randomization.{name} must be >= 0 (got {value!r}); 0: off")
    duration = _get(rand, "push_duration", None)
    if duration is not None and not (_finite(duration) and duration > 0):
        problems.append(f"{key}.randomization.push_duration must be > 0 s (got {duration!r})")
    interval = _get(rand, "push_interval", None)
    if interval is not None:
        problems += _interval_problem(interval, f"{key}.randomization.push_interval", 0, None, "seconds")
    physics, control = _get(env, "physics_timestep", None), _get(env, "control_timestep", None)
    if _finite(physics) and _finite(control) and 0 < control < physics:
        problems.append(f"{key}.control_timestep ({control}) must be >= physics_timestep ({physics})")
    return problems
