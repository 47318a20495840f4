"""Reward terms of thesis Table 5.2 (and the balance term beside them) and their configured evaluation."""

from footsteps.rewards.compute import RewardTermSet
from footsteps.rewards.terms import (
    REWARD_TERMS,
    THESIS_WEIGHTS,
    action,
    balance,
    grf,
    height,
    orient,
    spd,
    step,
    torque,
    upper,
)

__all__ = [
    "REWARD_TERMS",
    "THESIS_WEIGHTS",
    "RewardTermSet",
    "action",
    "balance",
    "grf",
    "height",
    "orient",
    "spd",
    "step",
    "torque",
    "upper",
]
