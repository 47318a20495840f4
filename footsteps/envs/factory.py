"""Assemble the env the policy sees: base env, reward sum, optional decoder, observation."""

from __future__ import annotations

import numpy as np
import torch
from torchrl.envs import Compose, TransformedEnv
from torchrl.envs.transforms import Transform

from footsteps.envs.config import EnvConfig, RewardConfig, TaskConfig
from footsteps.envs.footstep_env import FootstepEnv
from footsteps.envs.transforms import (
    ACTION_MAPS,
    JointTargetAffine,
    ObservationAssembly,
    WeightedRewardSum,
)

ACTION_OFFSETS = ("zero", "stand")


def uses_mean_action(reward: RewardConfig) -> bool:
    """Whether a weighted reward term is computed on the policy's mean action."""
    return any(
        float(t.weight) != 0.0 and bool((t.params or {}).get("mean_action", False)) for t in reward.terms.values()
    )


def make_env(
    env: EnvConfig | None = None,
    task: TaskConfig | None = None,
    reward: RewardConfig | None = None,
    decoder: Transform | None = None,
    seed: int | None = None,
    device: str = "cpu",
    action_offset: str = "zero",
    action_scale: float = 1.0,
    action_map: str = "affine",
) -> TransformedEnv:
    """FootstepEnv + WeightedRewardSum (+ LowLevelDecoder) + ObservationAssembly.

    The decoder is an action transform: the policy's action is its latent, and the decoder
    reads the raw observation entries, which the assembly keeps in the tensordict.
    `action_offset` / `action_scale` (arch=simple only): joint target = offset + scale * action,
    offset "zero" (mid-range targets) or "stand" (the stand pose's targets); `action_map`
    "affine" (that line, clipped) or "asymmetric" (each side of the offset scaled up to its own
    joint limit: footsteps.envs.transforms.JointTargetAffine).
    A reward term with params.mean_action (arch=simple only) reads the policy's mean action,
    mapped the same way; ramped term weights (reward.terms.<name>.ramp_frames) follow the base
    env's curriculum_frames.
    """
    if action_offset not in ACTION_OFFSETS:
        raise ValueError(f"arch.action_offset must be one of {ACTION_OFFSETS} (got {action_offset!r})")
    if action_map not in ACTION_MAPS:
        raise ValueError(f"arch.action_map must be one of {ACTION_MAPS} (got {action_map!r})")
    env, reward = env or EnvConfig(), reward or RewardConfig()
    mapped = action_offset != "zero" or action_scale != 1.0 or action_map != "affine"
    mean_action = uses_mean_action(reward)
    if mapped and decoder is not None:
        raise ValueError(
            "arch.action_offset / arch.action_scale / arch.action_map apply to joint-target "
            "actions (arch=simple); a decoder arch outputs latents: leave them at zero / 1.0 / affine"
        )
    if mean_action and decoder is not None:
        raise ValueError(
            "reward params.mean_action needs the policy's mean as joint targets (arch=simple); "
            "with a decoder arch the mean is a latent: set mean_action=false"
        )
    base = FootstepEnv(env, task, reward, seed=seed, device=device)
    weights = {name: term.weight for name, term in reward.terms.items()}
    ramps = {name: term.ramp_frames for name, term in reward.terms.items() if term.ramp_frames}
    # The decoder goes first: it keeps its own copy of the proprioception it decodes from.
    transforms = [] if decoder is None else [decoder]
    if mapped or mean_action:  # the identity map (zero, 1, affine) only to map the mean
        offset = base.stand_targets() if action_offset == "stand" else np.zeros(base.action_spec.shape[-1])
        transforms.append(
            JointTargetAffine(torch.as_tensor(offset), action_scale, action_map=action_map, map_mean=mean_action)
        )
    frames = (lambda: base.curriculum_frames) if ramps else None
    transforms += [
        WeightedRewardSum(weights, ramp_frames=ramps, frames=frames),
        ObservationAssembly(env.observation_keys),
    ]
    return TransformedEnv(base, Compose(*transforms))
