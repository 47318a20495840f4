"""Reward terms of thesis Table 5.2 and their configured evaluation."""

from footsteps.rewards.compute import RewardTermSet, compute_terms, weighted_sum
from footsteps.rewards.terms import (
    DEFAULT_ROOT_HEIGHT,
    REWARD_TERMS,
    THESIS_WEIGHTS,
    action,
    grf,
    height,
    orient,
    spd,
    step,
    torque,
    upper,
)

__all__ = [
    "DEFAULT_ROOT_HEIGHT",
    "REWARD_TERMS",
    "THESIS_WEIGHTS",
    "RewardTermSet",
    "action",
    "compute_terms",
    "grf",
    "height",
    "orient",
    "spd",
    "step",
    "torque",
    "upper",
    "weighted_sum",
]
