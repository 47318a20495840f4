"""Assemble the env the policy sees: base env, reward sum, optional decoder, observation."""

from __future__ import annotations

import numpy as np
import torch
from torchrl.envs import Compose, TransformedEnv
from torchrl.envs.transforms import Transform

from footsteps.envs.config import EnvConfig, RewardConfig, TaskConfig
from footsteps.envs.footstep_env import FootstepEnv
from footsteps.envs.transforms import JointTargetAffine, ObservationAssembly, WeightedRewardSum

ACTION_OFFSETS = ("zero", "stand")


def make_env(
    env: EnvConfig | None = None,
    task: TaskConfig | None = None,
    reward: RewardConfig | None = None,
    decoder: Transform | None = None,
    seed: int | None = None,
    device: str = "cpu",
    action_offset: str = "zero",
    action_scale: float = 1.0,
) -> TransformedEnv:
    """FootstepEnv + WeightedRewardSum (+ LowLevelDecoder) + ObservationAssembly.

    The decoder is an action transform: the policy's action is its latent, and the decoder
    reads the raw observation entries, which the assembly keeps in the tensordict.
    `action_offset` / `action_scale` (arch=simple only): joint target = offset + scale * action,
    offset "zero" (mid-range targets) or "stand" (the stand pose's targets).
    """
    if action_offset not in ACTION_OFFSETS:
        raise ValueError(f"arch.action_offset must be one of {ACTION_OFFSETS} (got {action_offset!r})")
    affine = action_offset != "zero" or action_scale != 1.0
    if affine and decoder is not None:
        raise ValueError(
            "arch.action_offset / arch.action_scale apply to joint-target actions (arch=simple); "
            "a decoder arch outputs latents: leave them at zero / 1.0"
        )
    env, reward = env or EnvConfig(), reward or RewardConfig()
    base = FootstepEnv(env, task, reward, seed=seed, device=device)
    weights = {name: term.weight for name, term in reward.terms.items()}
    # The decoder goes first: it keeps its own copy of the proprioception it decodes from.
    transforms = [] if decoder is None else [decoder]
    if affine:
        offset = base.stand_targets() if action_offset == "stand" else np.zeros(base.action_spec.shape[-1])
        transforms.append(JointTargetAffine(torch.as_tensor(offset), action_scale))
    transforms += [WeightedRewardSum(weights), ObservationAssembly(env.observation_keys)]
    return TransformedEnv(base, Compose(*transforms))
