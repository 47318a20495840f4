"""Reward terms of thesis Table 5.2 (and our balance and clearance terms) and their configured evaluation."""

from footsteps.rewards.compute import RewardTermSet
from footsteps.rewards.terms import (
    REWARD_TERMS,
    THESIS_WEIGHTS,
    action,
    balance,
    clearance,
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
    "clearance",
    "grf",
    "height",
    "orient",
    "spd",
    "step",
    "torque",
    "upper",
]
