"""Evaluating a configured set of reward terms on a batched state.

A reward config maps term names to ``{"weight": w, "params": {...}}``, for example::

    {"step": {"weight": 0.45, "params": {"target_radius": 0.2}}, "torque": {"weight": 0.0}}

``RewardTermSet`` validates such a config once (term names against ``REWARD_TERMS``, params
against each function's signature) and binds the params, so evaluating it every control step
is a plain sequence of tensor ops. It returns the unweighted terms; the weighting is done in
one place, the WeightedRewardSum transform (footsteps.envs.transforms).
"""

import functools
import inspect
from collections.abc import Callable, Mapping

import torch
from tensordict import TensorDict

from footsteps.rewards.terms import REWARD_TERMS

_ENTRY_KEYS = {"weight", "params"}


def _term_params(term: Callable) -> set[str]:
    """Names of the keyword-only tuning parameters of a reward term."""
    return {p.name for p in inspect.signature(term).parameters.values() if p.kind is inspect.Parameter.KEYWORD_ONLY}


def _check_entry(name: str, entry: object) -> None:
    """Raise ValueError unless ``entry`` is a valid config entry for the term ``name``."""
    if name not in REWARD_TERMS:
        raise ValueError(f"unknown reward term {name!r}; valid terms are {sorted(REWARD_TERMS)}")
    if not isinstance(entry, Mapping) or "weight" not in entry:
        raise ValueError(
            f"reward term {name!r}: expected a mapping with a 'weight' (and optional 'params'), got {entry!r}"
        )
    extra = sorted(set(entry) - _ENTRY_KEYS)
    if extra:
        raise ValueError(f"reward term {name!r}: unknown keys {extra}; valid keys are {sorted(_ENTRY_KEYS)}")
    valid = _term_params(REWARD_TERMS[name])
    unknown = sorted(set(entry.get("params") or {}) - valid)
    if unknown:
        raise ValueError(f"reward term {name!r}: unknown params {unknown}; valid params are {sorted(valid)}")


class RewardTermSet:
    """The reward terms of one config with non-zero weight, ready to evaluate per step.

    Zero-weight terms are dropped here, so they are never computed (nor need their state keys).
    """

    def __init__(self, terms_cfg: Mapping[str, Mapping]):
        # Every entry is checked, zero-weight ones included: a typo in a term that is switched
        # off today would otherwise surface only when someone switches it on.
        for name, entry in terms_cfg.items():
            _check_entry(name, entry)
        active = {name: entry for name, entry in terms_cfg.items() if float(entry["weight"]) != 0.0}
        if not active:
            raise ValueError("reward config has no term with a non-zero weight")
        self._terms = {
            name: functools.partial(REWARD_TERMS[name], **(entry.get("params") or {})) for name, entry in active.items()
        }

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(self._terms)

    def __call__(self, state: TensorDict) -> dict[str, torch.Tensor]:
        """Unweighted value [N] of every active term."""
        return {name: term(state) for name, term in self._terms.items()}
