"""train/ statistics of one PPO update: how well the critic fits the batch, and the policy's entropy."""

from __future__ import annotations

import math

import torch
from tensordict import TensorDictBase

# Entropy of a unit normal per dimension: 0.5 * log(2 pi e).
_UNIT_NORMAL_ENTROPY = 0.5 * math.log(2 * math.pi * math.e)


@torch.no_grad()
def value_stats(data: TensorDictBase) -> dict[str, float]:
    """Of a batch after GAE (its "state_value" and "value_target", in the normalized return
    scale the critic is trained on): the critic's explained variance 1 - Var(target - value) /
    Var(target) (1: perfect, 0: no better than the mean, negative: worse; NaN when the targets
    do not vary) and the values' and targets' mean and std."""
    value = data.get("state_value").flatten().double()
    target = data.get("value_target").flatten().double()
    target_var = float(target.var())
    explained = 1.0 - float((target - value).var()) / target_var if target_var > 0 else math.nan
    return {
        "train/explained_variance": explained,
        "train/value_mean": float(value.mean()),
        "train/value_std": float(value.std()),
        "train/value_target_mean": float(target.mean()),
        "train/value_target_std": float(target.std()),
    }


def gaussian_entropy(log_std: torch.Tensor) -> float:
    """Entropy (nats) of the policy's diagonal Gaussian, whose std does not depend on the state
    (footsteps.learners.ppo.models.GaussianHead): the sum over action dims of 0.5 log(2 pi e) + log std."""
    return float((_UNIT_NORMAL_ENTROPY + log_std.detach()).sum())
