"""When an episode ends, as small configured terms (like the reward terms of footsteps.rewards).

Each term is a pure function `term(state, **params) -> bool [N]` over the step's termination
state (arrays of the physics' namespace, numpy or torch: footsteps.array_namespace):

    root_height [N]     root above the lowest foot-ground contact seen so far, m
    root_quat [N, 4]    root orientation relative to the upright stand pose (w, x, y, z)
    self_collision [N]  walker geoms touch each other (already gated by its schedule)
    diverged [N]        MuJoCo warned of a bad state, or the state is not finite
    step_count [N]      control steps taken in the episode

A term ends the episode as `terminated` (a fall or a failure: no value after it) or as
`truncated` (the step limit: the episode was cut, the state still has a value). The env
publishes every cause each step under ("termination", name), False where its term is off, so
the training metrics count each cause (footsteps.training.episode_stats).

`TerminationTerms.from_config(TerminationConfig)` binds the configured params: height
(min_root_height), self_collision (self_collision), diverged (always), tilt (max_tilt, off when
null) and step_limit (max_steps).
"""

from __future__ import annotations

import math
from collections.abc import Callable

TERMINATED, TRUNCATED = "terminated", "truncated"


def height(state, *, min_root_height: float):
    """The root came closer than min_root_height (m) to the lowest foot-ground contact."""
    return state["root_height"] < min_root_height


def self_collision(state):
    """Walker geoms collide with each other."""
    return state["self_collision"]


def diverged(state):
    """The simulation diverged (MuJoCo bad-state warning or a non-finite state)."""
    return state["diverged"]


def tilt_cosine(root_quat):
    """cos of the angle between the root's up axis and the world's z, for the root's rotation
    relative to the upright pose (so the stand pose reads 1): 1 - 2 (x^2 + y^2)."""
    return 1.0 - 2.0 * (root_quat[..., 1] ** 2 + root_quat[..., 2] ** 2)


def tilt(state, *, max_tilt: float):
    """The root tilted more than max_tilt (rad) from upright, whatever its heading."""
    return tilt_cosine(state["root_quat"]) < math.cos(max_tilt)


def step_limit(state, *, max_steps: int):
    """The episode reached max_steps control steps (a truncation)."""
    return state["step_count"] >= max_steps


# name -> (term, how it ends an episode); the order is the published causes' order.
TERMINATION_TERMS: dict[str, tuple[Callable, str]] = {
    "height": (height, TERMINATED),
    "self_collision": (self_collision, TERMINATED),
    "diverged": (diverged, TERMINATED),
    "tilt": (tilt, TERMINATED),
    "step_limit": (step_limit, TRUNCATED),
}
TERMINATION_CAUSES = tuple(TERMINATION_TERMS)


class TerminationTerms:
    """The active terms with their params bound; call it on a termination state."""

    def __init__(self, params: dict[str, dict]):
        unknown = sorted(set(params) - set(TERMINATION_TERMS))
        if unknown:
            raise ValueError(f"unknown termination terms {unknown}; valid terms are {list(TERMINATION_TERMS)}")
        self.params = {name: dict(p) for name, p in params.items()}

    @classmethod
    def from_config(cls, cfg) -> TerminationTerms:
        """The terms of a TerminationConfig (footsteps.envs.config)."""
        params = {
            "height": {"min_root_height": float(cfg.min_root_height)},
            "diverged": {},
            "step_limit": {"max_steps": int(cfg.max_steps)},
        }
        if cfg.self_collision:
            params["self_collision"] = {}
        max_tilt = getattr(cfg, "max_tilt", None)
        if max_tilt is not None:
            if not 0 < max_tilt <= math.pi:
                raise ValueError(f"env.termination.max_tilt must be in (0, pi] rad or null (got {max_tilt})")
            params["tilt"] = {"max_tilt": float(max_tilt)}
        return cls(params)

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(n for n in TERMINATION_CAUSES if n in self.params)

    def __call__(self, state, zeros) -> tuple[dict, object, object]:
        """(causes, terminated, truncated): every cause of TERMINATION_CAUSES as a bool [N]
        (`zeros`, a bool [N] of the state's kind, for the inactive ones); terminated is any
        terminating cause, truncated any truncating one where no terminating cause holds."""
        causes, terminated, truncated = {}, zeros, zeros
        for name in TERMINATION_CAUSES:
            if name not in self.params:
                causes[name] = zeros
                continue
            term, kind = TERMINATION_TERMS[name]
            hit = term(state, **self.params[name])
            causes[name] = hit
            if kind == TERMINATED:
                terminated = terminated | hit
            else:
                truncated = truncated | hit
        truncated = truncated & ~terminated
        causes["step_limit"] = truncated if "step_limit" in self.params else zeros
        return causes, terminated, truncated
