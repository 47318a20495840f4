"""Reward terms of thesis Table 5.2 (after Singh et al. 2022), as pure batched functions.

Every term has the form ``term(state, *, <params>) -> Tensor[N]``: it reads the tensors it
needs from the environment's ``state`` TensorDict (batch size [N]) and returns one reward per
environment. Terms hold no state of their own; everything that changes over an episode (phase
indicators, current targets, previous action and torque) is part of ``state``.

State keys read here (float32, world frame, SI units):

    foot_force [N,2]       contact force norm of the (left, right) foot against the floor
    foot_speed [N,2]       linear speed of the (left, right) foot body
    grf_indicator [N,2]    phase indicator I(phi) in [-1, 1] for the foot force
    spd_indicator [N,2]    phase indicator I(phi) in [-1, 1] for the foot speed
    foot_pos [N,2,3]       (left, right) foot positions
    root_pos [N,3], root_quat [N,4] (w, x, y, z), head_pos [N,3]
    target_1 [N,4], target_2 [N,4]   current and next footstep (x, y, z, yaw)
    ground_z [N]           height of the lowest foot-floor contact point
    body_weight [N]        m * g of the walker
    action, prev_action [N,A]        joint targets now and at the previous step
    action_mean, prev_action_mean [N,A]  the policy's mean joint targets now and before (the
                                     sampled ones where the policy's mean is not at hand)
    torque, prev_torque [N,6]        torque sensor readings now and at the previous step
    com_pos [N,3]          the whole body's centre of mass
    root_vel [N,3]         the root's (pelvis') linear velocity, which tracks the centre of mass's
                           in a standing body (the balance assist reads the same)
"""

import math
from collections.abc import Callable

import torch
from tensordict import TensorDict

from footsteps.geometry import yaw_quat


def _phase_score(magnitude: torch.Tensor, limit: float | torch.Tensor, indicator: torch.Tensor) -> torch.Tensor:
    """Mean over both feet of tan(pi/4 * I * n), with n = magnitude mapped onto [-1, 1].

    The magnitude saturates at ``limit`` (n = +1) and zero maps to n = -1. With I = +1 the foot
    is rewarded for a large magnitude, with I = -1 for a small one; tan stretches the score so
    that the best and worst cases give +-1 per foot while intermediate values stay moderate.
    """
    normalized = 2.0 * magnitude.clamp(max=limit) / limit - 1.0
    return torch.tan(math.pi / 4.0 * indicator * normalized).mean(dim=-1)


def grf(state: TensorDict, *, max_force_fraction: float = 0.5) -> torch.Tensor:
    """Foot-floor force following the gait clock: firm contact in stance, none in swing.

    A foot carrying ``max_force_fraction`` of the body weight counts as fully loaded.
    """
    full_load = (max_force_fraction * state["body_weight"]).unsqueeze(-1)
    return _phase_score(state["foot_force"], full_load, state["grf_indicator"])


def spd(state: TensorDict, *, max_speed: float = 0.2) -> torch.Tensor:
    """Foot speed following the gait clock: moving in swing, still in stance.

    A foot moving at ``max_speed`` (m/s) or faster counts as fully swinging.
    """
    return _phase_score(state["foot_speed"], max_speed, state["spd_indicator"])


def step(
    state: TensorDict,
    *,
    hit_weight: float = 0.8,
    hit_scale: float = 0.25,
    target_radius: float = 0.2,
    progress_scale: float = 2.0,
) -> torch.Tensor:
    """Placing a foot on the current target T1 (hit) and moving the root along the plan (progress).

    hit = exp(-d / hit_scale) while the nearer foot is within ``target_radius`` of T1, else 0.
    As in Singh et al., d is the 3D distance, so on stairs a foot hovering above or short of the
    box top does not count as on target. (The thesis prints exp(+d/0.25), a sign typo.)
    progress = exp(-|root_xy - midpoint(T1_xy, T2_xy)| / progress_scale) gives a dense signal
    towards the next pair of steps while no foot is near T1.
    """
    target_1, target_2 = state["target_1"], state["target_2"]
    foot_to_target = state["foot_pos"] - target_1[:, None, :3]
    nearest_foot_dist = torch.linalg.vector_norm(foot_to_target, dim=-1).amin(dim=-1)
    hit = torch.where(
        nearest_foot_dist < target_radius,
        torch.exp(-nearest_foot_dist / hit_scale),
        torch.zeros_like(nearest_foot_dist),
    )

    midpoint = 0.5 * (target_1[:, :2] + target_2[:, :2])
    root_dist = torch.linalg.vector_norm(state["root_pos"][:, :2] - midpoint, dim=-1)
    progress = torch.exp(-root_dist / progress_scale)
    return hit_weight * hit + (1.0 - hit_weight) * progress


def orient(state: TensorDict, *, scale: float = 10.0) -> torch.Tensor:
    """Root orientation matching the upright, yaw-only pose of target T1.

    1 - <q_ref, q>^2 is 0 for equal rotations and 1 for rotations 180 degrees apart; squaring
    the dot product makes q and -q (the same rotation) score the same.
    """
    reference = yaw_quat(state["target_1"][:, 3])
    alignment = (reference * state["root_quat"]).sum(dim=-1)
    return torch.exp(-scale * (1.0 - alignment.square()))


def height(state: TensorDict, *, goal: float, scale: float = 40.0, deadzone: float = 0.02) -> torch.Tensor:
    """Root height above the lowest foot contact staying near ``goal`` (m).

    The env sets ``goal`` to the stand pose's root height unless the config gives one
    (reward.terms.height.params.goal), so the walker's own model sets the target height.

    Measuring from the contact point rather than from z = 0 keeps the goal valid on stairs.
    Errors within ``deadzone`` are free, so the natural bob of the gait is not penalized; the
    deadzone is subtracted rather than used as a cut-off so the reward has no jump at its edge.
    """
    error = (state["root_pos"][:, 2] - state["ground_z"] - goal).abs()
    error = (error - deadzone).clamp_min(0.0)
    return torch.exp(-scale * error.square())


def upper(state: TensorDict, *, scale: float = 10.0) -> torch.Tensor:
    """Upright posture: the head stays above the root in the horizontal plane."""
    lean = state["head_pos"][:, :2] - state["root_pos"][:, :2]
    return torch.exp(-scale * lean.square().sum(dim=-1))


def action(state: TensorDict, *, scale: float = 5.0, mean_action: bool = False) -> torch.Tensor:
    """Smooth control: penalizes the mean absolute change of the joint targets per step.

    mean_action: on the policy's mean action (action_mean, prev_action_mean) rather than the
    sampled one, so the exploration noise itself is not penalized (not in the thesis).
    """
    if mean_action:
        change = (state["action_mean"] - state["prev_action_mean"]).abs().mean(dim=-1)
    else:
        change = (state["action"] - state["prev_action"]).abs().mean(dim=-1)
    return torch.exp(-scale * change)


def torque(state: TensorDict, *, scale: float = 0.25) -> torch.Tensor:
    """Smooth effort: penalizes the mean absolute change of the torque sensor readings (N m)."""
    change = (state["torque"] - state["prev_torque"]).abs().mean(dim=-1)
    return torch.exp(-scale * change)


def balance(state: TensorDict, *, scale: float = 100.0, gravity: float = 9.81) -> torch.Tensor:
    """Capture point over the feet: a dense balance signal (not in the thesis; weight 0 there).

    The capture point (Pratt et al. 2006) is where the walker, as a linear inverted pendulum,
    would come to rest: com_xy + v_xy * sqrt(h / g), with h the centre of mass's height above the
    lowest foot contact and v the pelvis' velocity standing in for the centre of mass's. It is
    scored against the soles' midpoint, exp(-scale * d^2) (scale 100: 0.78 at 5 cm, 0.37 at
    10 cm). The thesis terms say nothing about balance until a fall ends the episode, seconds
    after its cause; this one scores a lean the step it starts.
    """
    com = state["com_pos"]
    pendulum = (com[:, 2] - state["ground_z"]).clamp_min(0.1)
    capture = com[:, :2] + state["root_vel"][:, :2] * torch.sqrt(pendulum / gravity).unsqueeze(-1)
    support = state["foot_pos"][:, :, :2].mean(dim=1)
    return torch.exp(-scale * (capture - support).square().sum(dim=-1))


def clearance(state: TensorDict, *, height: float = 0.1) -> torch.Tensor:
    """Swing feet lifted: the sole height above the lowest foot contact of the foot (or feet) the
    gait clock puts in swing, as a fraction of ``height`` (m; capped at 1) (not in the thesis;
    weight 0 there).

    The spd term pays a swinging foot for speed, which a shuffle earns without lifting it; a
    0.1 m stair tread needs the sole 0.1 m up. With no foot in swing (double stance, standing)
    the term is 0.
    """
    swing = state["spd_indicator"].clamp_min(0.0)  # the swing weight of each foot, 0 in stance
    lift = (state["foot_pos"][:, :, 2] - state["ground_z"].unsqueeze(-1)).clamp(0.0, height) / height
    return (swing * lift).sum(dim=-1) / swing.sum(dim=-1).clamp_min(1e-6)


REWARD_TERMS: dict[str, Callable[..., torch.Tensor]] = {
    "grf": grf,
    "spd": spd,
    "step": step,
    "orient": orient,
    "height": height,
    "upper": upper,
    "action": action,
    "torque": torque,
    "balance": balance,
    "clearance": clearance,
}

# Thesis Eq. 5.1 / Table 5.2; the weights sum to 1. The one copy: RewardConfig's default
# (reward=thesis) is built from it.
THESIS_WEIGHTS: dict[str, float] = {
    "grf": 0.15,
    "spd": 0.15,
    "step": 0.45,
    "orient": 0.05,
    "height": 0.05,
    "upper": 0.05,
    "action": 0.05,
    "torque": 0.05,
}
