"""Range checks of a composed config, run before anything heavy is built.

Hydra's structured schema already refuses unknown keys and wrong types; this refuses values of
the right type that cannot work (a zero minibatch, gamma 1.5, an unknown observation key), all
at once, each naming the key, the value and the valid range, so a typo costs seconds rather
than a run that crashes after its first update or trains doing nothing.
"""

from __future__ import annotations

import math
from typing import Any, Callable

__all__ = ["ConfigError", "check_config", "config_problems"]


class ConfigError(ValueError):
    """One or more config values are out of range."""


def _select(cfg: Any, key: str) -> Any:
    value = cfg
    for part in key.split("."):
        value = value.get(part) if isinstance(value, dict) else getattr(value, part)
    return value


def _number(low: float | None = None, high: float | None = None, low_open: bool = False,
            high_open: bool = False, integer: bool = False) -> tuple[Callable[[Any], bool], str]:
    def ok(v: Any) -> bool:
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            return False
        if integer and int(v) != v:
            return False
        if low is not None and (v <= low if low_open else v < low):
            return False
        return not (high is not None and (v >= high if high_open else v > high))

    kind = "an integer" if integer else "a number"
    lo = "" if low is None else f"{'>' if low_open else '>='} {low:g}"
    hi = "" if high is None else f"{'<' if high_open else '<='} {high:g}"
    return ok, f"{kind} {' and '.join(filter(None, [lo, hi]))}".strip()


_POSITIVE_INT = _number(1, integer=True)
_NON_NEGATIVE_INT = _number(0, integer=True)
_POSITIVE = _number(0, low_open=True)
_NON_NEGATIVE = _number(0)
_UNIT = _number(0, 1)

LR_SCHEDULES = ("fixed", "kl_adaptive")

# key: (predicate, description of the valid range)
_RANGES: dict[str, tuple[Callable[[Any], bool], str]] = {
    "algo.total_frames": _POSITIVE_INT,
    "algo.frames_per_batch": _POSITIVE_INT,
    "algo.minibatch_size": _POSITIVE_INT,
    "algo.epochs": _POSITIVE_INT,
    "algo.lr": _POSITIVE,
    "algo.gamma": _UNIT,
    "algo.gae_lambda": _UNIT,
    "algo.clip_epsilon": _POSITIVE,
    "algo.max_grad_norm": _POSITIVE,
    "algo.entropy_coef": _NON_NEGATIVE,
    "algo.critic_coef": _NON_NEGATIVE,
    "algo.mirror_coef": _NON_NEGATIVE,
    "algo.desired_kl": _POSITIVE,
    "arch.action_scale": _POSITIVE,
    "arch.init_std": _POSITIVE,
    "arch.action_bound": _POSITIVE,
    "env.num_envs": _POSITIVE_INT,
    "env.num_threads": _NON_NEGATIVE_INT,
    "env.termination.max_steps": _POSITIVE_INT,
    "env.termination.self_collision_after_frames": _NON_NEGATIVE_INT,
    "env.termination.self_collision_min_tree_distance": _POSITIVE_INT,
    "collector.num_workers": _POSITIVE_INT,
    "checkpoint_every": _POSITIVE_INT,
    "torch_threads": _NON_NEGATIVE_INT,
    "lock_lease_s": _POSITIVE,
}


def config_problems(cfg: Any) -> list[str]:
    """Every out-of-range value of `cfg` (a footsteps Config or a dict of one), as sentences."""
    problems = []

    def missing(key: str) -> bool:
        try:
            _select(cfg, key)
            return False
        except (AttributeError, KeyError):
            return True

    for key, (ok, valid) in _RANGES.items():
        if missing(key):
            continue
        value = _select(cfg, key)
        if not ok(value):
            problems.append(f"{key}={value!r} is out of range: it must be {valid}")

    target_kl = _select(cfg, "algo.target_kl")
    if target_kl is not None and not _POSITIVE[0](target_kl):
        problems.append(f"algo.target_kl={target_kl!r} is out of range: it must be > 0, or null to "
                        "train every epoch")

    sizes = list(_select(cfg, "algo.hidden_sizes"))
    if not sizes or not all(_POSITIVE_INT[0](s) for s in sizes):
        problems.append(f"algo.hidden_sizes={sizes!r} is out of range: it must be a non-empty list "
                        "of layer widths, each an integer >= 1")

    if _select(cfg, "algo.lr_schedule") not in LR_SCHEDULES:
        problems.append(f"algo.lr_schedule={_select(cfg, 'algo.lr_schedule')!r} is not one of "
                        f"{list(LR_SCHEDULES)}")

    from footsteps.envs.factory import ACTION_OFFSETS

    if not missing("arch.action_offset") and _select(cfg, "arch.action_offset") not in ACTION_OFFSETS:
        problems.append(f"arch.action_offset={_select(cfg, 'arch.action_offset')!r} is not one of "
                        f"{list(ACTION_OFFSETS)}")

    from footsteps.learners.ppo.models import ACTIVATIONS

    activation = _select(cfg, "algo.activation")
    if activation not in ACTIVATIONS:
        problems.append(f"algo.activation={activation!r} is not one of {sorted(ACTIVATIONS)}")

    from footsteps.sim.model import WALKER_OBSERVABLES

    valid_keys = [*WALKER_OBSERVABLES, "clock", "footsteps"]
    keys = list(_select(cfg, "env.observation_keys"))
    unknown = [k for k in keys if k not in valid_keys]
    if unknown or not keys or len(set(keys)) != len(keys):
        what = (f"has unknown keys {unknown}" if unknown else
                "is empty" if not keys else "repeats a key")
        problems.append(f"env.observation_keys={keys!r} {what}: choose from {valid_keys}")

    if (not missing("task.balance_assist.schedule") and not missing("collector.backend")
            and _select(cfg, "task.balance_assist.schedule") == "success"
            and _select(cfg, "collector.backend") != "direct"):
        problems.append("task.balance_assist.schedule=success needs collector=direct: the trainer "
                        "sets the assist's scale on its own env, which worker envs do not see; use "
                        "schedule=frames with worker collectors")

    fpb, mb = _select(cfg, "algo.frames_per_batch"), _select(cfg, "algo.minibatch_size")
    envs, total = _select(cfg, "env.num_envs"), _select(cfg, "algo.total_frames")
    if _POSITIVE_INT[0](fpb) and _POSITIVE_INT[0](envs) and fpb % envs:
        problems.append(f"algo.frames_per_batch={fpb} must be a multiple of env.num_envs={envs} so "
                        "every env contributes whole time steps")
    if _POSITIVE_INT[0](fpb) and _POSITIVE_INT[0](mb) and (mb > fpb or fpb % mb):
        problems.append(f"algo.minibatch_size={mb} must divide algo.frames_per_batch={fpb}")
    if _POSITIVE_INT[0](fpb) and _POSITIVE_INT[0](total) and total < fpb:
        problems.append(f"algo.total_frames={total} must be at least algo.frames_per_batch={fpb}")
    return problems


def check_config(cfg: Any) -> None:
    """Raise ConfigError listing every problem of `cfg`, or return."""
    problems = config_problems(cfg)
    if problems:  # one line: it is also the error a sweep's status.json and summary show
        raise ConfigError("invalid config: " + "; ".join(problems))
