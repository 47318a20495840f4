"""arch.action_offset / arch.action_scale: joint target = offset + scale * action."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from footsteps.envs.config import EnvConfig, RandomizationConfig, TaskConfig
from footsteps.envs.factory import make_env
from footsteps.task.planner import PlannerConfig

STANDING = TaskConfig(planner=PlannerConfig(mode_probs={"standing": 1.0}))
NO_NOISE = RandomizationConfig(spawn_xy=0.0, spawn_yaw=0.0, joint_fraction=0.0)


def rollout(env, actions, seed=4):
    env.set_seed(seed)
    td = env.reset()
    heights, done_at = [], None
    for t, action in enumerate(actions):
        td["action"] = action
        td = env.step(td)["next"]
        heights.append(td["body_height"].clone())
        if done_at is None and td["done"].any():
            done_at = t
    return torch.stack(heights), done_at


def test_stand_offset_with_zero_actions_is_the_stand_pose_hold():
    cfg = EnvConfig(num_envs=2, num_threads=1)
    stand = make_env(cfg, STANDING, seed=4, action_offset="stand", action_scale=0.5)
    plain = make_env(cfg, STANDING, seed=4)
    try:
        targets = torch.as_tensor(stand.base_env.stand_targets(), dtype=torch.float32).expand(2, 56)
        steps = 15
        held, _ = rollout(stand, [torch.zeros(2, 56)] * steps)
        reference, _ = rollout(plain, [targets.clone()] * steps)
        torch.testing.assert_close(held, reference, rtol=0, atol=0)  # the same simulation
        # and a zero action without the offset is something else (mid-range targets)
        mid, _ = rollout(plain, [torch.zeros(2, 56)] * steps)
        assert (mid - reference).abs().max() > 1e-3
        # scale: action a gives offset + 0.5 a, clipped to [-1, 1]
        a = torch.linspace(-1, 1, 56).expand(2, 56)
        moved, _ = rollout(stand, [a] * 3)
        expected, _ = rollout(plain, [(targets + 0.5 * a).clamp(-1, 1)] * 3)
        torch.testing.assert_close(moved, expected, rtol=0, atol=0)
    finally:
        stand.close()
        plain.close()


def _joint_drift(env, action, steps=20):
    """Largest |q - q_stand| over the joints after `steps` control steps of `action`."""
    base = env.base_env
    env.set_seed(0)
    td = env.reset()
    start = base.physics.datas[0].qpos[base.hm.joint_qpos_adr].copy()
    for _ in range(steps):
        td["action"] = action
        td = env.step(td)["next"]
    return np.abs(base.physics.datas[0].qpos[base.hm.joint_qpos_adr] - start)


def test_stand_targets_carry_the_static_load():
    """The stand targets add tau / kp to the pose's angles: without it the spine sags 0.36 rad
    within 24 steps (the pose's own angles as targets); with it every joint stays within 0.1."""
    cfg = EnvConfig(num_envs=1, num_threads=1, randomization=NO_NOISE)
    env = make_env(cfg, STANDING, seed=0)
    try:
        base = env.base_env
        low, high = base.hm.joint_range.T
        angles = np.clip(base.stand.joints, low, high)
        own_angles = torch.as_tensor((2 * angles - (high + low)) / (high - low), dtype=torch.float32)
        compensated = torch.as_tensor(base.stand_targets(), dtype=torch.float32)
        sag = _joint_drift(env, own_angles[None])
        held = _joint_drift(env, compensated[None])
        model = base.hm.model
        spine = [
            int(np.flatnonzero(base.hm.joint_qpos_adr == model.joint(f"walker/{j}").qposadr[0])[0])
            for j in ("lowerbackrx", "upperbackrx")
        ]
        assert sag[spine].min() > 0.2, sag[spine]
        assert held.max() < 0.1, (held.max(), int(held.argmax()))
        # the compensation is the static torque over the servo gain: largest where the load is
        assert np.abs(compensated.numpy() - own_angles.numpy())[spine].min() > 0.05
    finally:
        env.close()


def test_bad_action_parametrization_is_a_clear_error():
    with pytest.raises(ValueError, match="arch.action_offset must be one of"):
        make_env(EnvConfig(num_envs=1), action_offset="default")
    with pytest.raises(ValueError, match="arch.action_scale must be > 0"):
        make_env(EnvConfig(num_envs=1, num_threads=1), action_offset="stand", action_scale=0.0)


def test_action_joints_drive_a_subset_and_hold_the_rest_at_the_offset():
    """arch.action_joints=legs: a 14-dim action lands on the leg actuators, the other 42 get a zero
    action (the stand pose with the stand offset): the same simulation as the full action
    with those zeros filled in."""
    from footsteps.envs.transforms import LEGS

    cfg = EnvConfig(num_envs=2, num_threads=1)
    legs = make_env(cfg, STANDING, seed=4, action_offset="stand", action_scale=0.5, action_joints="legs")
    full = make_env(cfg, STANDING, seed=4, action_offset="stand", action_scale=0.5)
    try:
        assert legs.action_spec.shape == (2, 14)
        assert legs.base_env.action_spec.shape == (2, 56)
        names = full.base_env.actuator_names
        index = torch.tensor([names.index(j) for j in LEGS])
        a = torch.linspace(-1, 1, 14).expand(2, 14)
        spread = torch.zeros(2, 56)
        spread[:, index] = a
        moved, _ = rollout(legs, [a] * 4)
        expected, _ = rollout(full, [spread] * 4)
        torch.testing.assert_close(moved, expected, rtol=0, atol=0)
        held, _ = rollout(legs, [torch.zeros(2, 14)] * 4)
        assert (held - moved).abs().max() > 1e-4  # the legs' actions do act
    finally:
        legs.close()
        full.close()


@pytest.mark.parametrize(
    "overrides, message",
    [
        (["arch.action_joints=arms"], "arch.action_joints='arms' is not one of"),
        (["arch=locomotion", "arch.action_joints=legs"], "arch.action_joints='legs' applies to joint-target actions"),
        (["arch.action_joints=legs", "algo.mirror_coef=0.1"], "the mirror loss permutes all 56"),
        (
            ["arch.action_joints=legs_and_trunk", "+reward.terms.action.params.mean_action=true"],
            "reward.terms.action.params.mean_action=true with arch.action_joints=legs_and_trunk",
        ),
    ],
)
def test_bad_action_joints_are_refused(overrides, message):
    from footsteps.config_checks import ConfigError, check_config
    from tests.test_ppo_trust_region import make_config

    with pytest.raises(ConfigError, match=message):
        check_config(make_config(*overrides))
    with pytest.raises(ValueError, match="arch.action_joints must be one of"):
        make_env(EnvConfig(num_envs=1, num_threads=1), action_joints="arms")
