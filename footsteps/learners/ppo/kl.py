"""The exact KL between the policy that collected a batch and the policy now.

The PPO policy is a diagonal Gaussian whose std does not depend on the state
(footsteps.learners.ppo.models.GaussianHead), so KL(old || new) has a closed form per state:
sum_d log(s_new / s_old) + (s_old^2 + (m_old - m_new)^2) / (2 s_new^2) - 1/2,
from the old mean and std the collector stored ("loc", "scale") and the new ones.
"""

from __future__ import annotations

import torch


def gaussian_kl(
    loc_old: torch.Tensor, scale_old: torch.Tensor, loc_new: torch.Tensor, scale_new: torch.Tensor
) -> torch.Tensor:
    """KL(N(loc_old, scale_old) || N(loc_new, scale_new)) of diagonal Gaussians, in nats,
    summed over the last (action) dimension: one value per state."""
    var_old, var_new = scale_old.square(), scale_new.square()
    per_dim = torch.log(scale_new / scale_old) + (var_old + (loc_old - loc_new).square()) / (2 * var_new) - 0.5
    return per_dim.sum(-1)
