"""Assemble the env the policy sees: base env, reward sum, optional decoder, observation."""

from __future__ import annotations

import numpy as np
import torch
from torchrl.envs import Compose, TransformedEnv
from torchrl.envs.transforms import Transform

from footsteps.envs.config import EnvConfig, RewardConfig, TaskConfig
from footsteps.envs.footstep_env import FootstepEnv
from footsteps.envs.transforms import (
    ACTION_JOINTS,
    ACTION_MAPS,
    JointSubset,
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


def _check_action_options(
    action_offset: str, action_map: str, action_joints: str, decoded: bool, mapped: bool, mean_action: bool
) -> None:
    """make_env's action options against each other and the arch (`decoded`: a decoder arch)."""
    if action_offset not in ACTION_OFFSETS:
        raise ValueError(f"arch.action_offset must be one of {ACTION_OFFSETS} (got {action_offset!r})")
    if action_map not in ACTION_MAPS:
        raise ValueError(f"arch.action_map must be one of {ACTION_MAPS} (got {action_map!r})")
    if action_joints not in ACTION_JOINTS:
        raise ValueError(f"arch.action_joints must be one of {list(ACTION_JOINTS)} (got {action_joints!r})")
    if mapped and decoded:
        raise ValueError(
            "arch.action_offset / arch.action_scale / arch.action_map apply to joint-target "
            "actions (arch=simple); a decoder arch outputs latents: leave them at zero / 1.0 / affine"
        )
    if action_joints != "all" and (decoded or mean_action):
        raise ValueError(
            f"arch.action_joints={action_joints} drives a subset of the joint targets (arch=simple, "
            "no reward params.mean_action): leave it at all with a decoder arch or mean_action"
        )
    if mean_action and decoded:
        raise ValueError(
            "reward params.mean_action needs the policy's mean as joint targets (arch=simple); "
            "with a decoder arch the mean is a latent: set mean_action=false"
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
    action_joints: str = "all",
) -> TransformedEnv:
    """FootstepEnv + (LowLevelDecoder) + (JointTargetAffine) + WeightedRewardSum + ObservationAssembly.

    The transforms run in that order. The decoder is an action transform: the policy's action
    is its latent, and the decoder reads the raw observation entries, which the assembly keeps
    in the tensordict. `action_offset` / `action_scale` (arch=simple only): joint target =
    offset + scale * action, offset "zero" (mid-range targets) or "stand" (the stand pose's
    targets); `action_map` "affine" (that line, clipped) or "asymmetric" (each side of the offset
    scaled up to its own joint limit: footsteps.envs.transforms.JointTargetAffine).
    A reward term with params.mean_action (arch=simple only) reads the policy's mean action,
    mapped the same way; ramped term weights (reward.terms.<name>.ramp_frames) follow the base
    env's curriculum_frames.

    Args:
        env: the env section (num_envs, backend, timesteps, observation_keys, ...); None:
            EnvConfig(), the thesis's defaults.
        task: the task section (planner, phase, targets, curricula); None: TaskConfig().
        reward: the reward terms' weights, params and ramps; None: RewardConfig(), the thesis's.
        decoder: a LowLevelDecoder (footsteps.rollouts.env.make_decoder) for the latent archs;
            None: the policy's action is the 56 joint targets.
        seed: seeds the per-simulation random streams (None: fresh OS entropy).
        device: the torch device of the env's tensors (and of the physics with env.backend=warp).
        action_offset: "zero" | "stand", the joint targets a zero action gives (arch=simple).
        action_scale: joint targets per unit of action (arch=simple).
        action_map: "affine" | "asymmetric" (arch=simple), see above.
        action_joints: "all" | "legs_and_trunk" | "legs" (arch=simple): the actuators the
            policy drives (footsteps.envs.transforms.JointSubset); the rest get a zero action,
            their offset's target.

    Returns:
        TransformedEnv over the FootstepEnv (batch size [env.num_envs]). The policy reads
        "observation" (env.observation_keys concatenated in order; the entries stay) and writes
        "action": [-1, 1]^56 joint targets, or the decoder's +-max_latent latents. "reward" [N, 1]
        is the weighted sum of ("reward_terms", name); with a decoder, "decoder_proprio" holds
        its raw input; with params.mean_action, "loc" is mapped into "action_mean" for the env.
        JointTargetAffine is left out when the map is the identity (zero, 1.0, affine) and no
        term reads the mean action.

    Raises:
        ValueError: `action_offset` or `action_map` is not a known value; a decoder with a
            non-identity action map or with a params.mean_action term; every reward term has
            weight 0 or one has unknown keys / params; an invalid env setting (FootstepEnv);
            action_map=asymmetric with offsets outside [-1, 1].
        RuntimeError: a cuda `device` without a CUDA GPU, or env.backend=warp without MuJoCo
            Warp installed (footsteps.sim.backend.make_physics_batch).
    """
    env, reward = env or EnvConfig(), reward or RewardConfig()
    mapped = action_offset != "zero" or action_scale != 1.0 or action_map != "affine"
    mean_action = uses_mean_action(reward)
    _check_action_options(action_offset, action_map, action_joints, decoder is not None, mapped, mean_action)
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
    if ACTION_JOINTS[action_joints] is not None:  # after the affine map: its inverse runs first
        transforms.append(JointSubset(base.actuator_names, ACTION_JOINTS[action_joints]))
    frames = (lambda: base.curriculum_frames) if ramps else None
    transforms += [
        WeightedRewardSum(weights, ramp_frames=ramps, frames=frames),
        ObservationAssembly(env.observation_keys),
    ]
    return TransformedEnv(base, Compose(*transforms))
