"""Env/task options of issue 18 on real MuJoCo physics: target advancement through the env at
the configured radius, foot forces that add up to the body weight, termination terms (height,
self-collision, divergence, tilt, step limit), reset offsets and pushes, heading-free
orientation, the asymmetric action map, the mean-action smoothness term and weight ramps, and
the thesis settings of experiment=paper."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest
import torch
from tensordict import TensorDict

from footsteps.envs.config import (
    EnvConfig,
    RandomizationConfig,
    RewardConfig,
    RewardTermConfig,
    TaskConfig,
    TerminationConfig,
)
from footsteps.envs.factory import make_env
from footsteps.envs.transforms import JointTargetAffine
from footsteps.rewards import THESIS_WEIGHTS
from footsteps.task.planner import PlannerConfig
from footsteps.task.termination import TERMINATION_CAUSES, TerminationTerms, tilt_cosine
from footsteps.training.episode_stats import episode_stats

STANDING = TaskConfig(planner=PlannerConfig(mode_probs={"standing": 1.0}))
NO_COLLISION = TerminationConfig(self_collision=False)


def zeros(env) -> torch.Tensor:
    return torch.zeros(env.action_spec.shape)


def stand_env(num_envs=2, seed=0, **env_kwargs):
    """Standing plans; a zero action holds the stand pose (gravity-compensated targets)."""
    env_kwargs.setdefault("termination", NO_COLLISION)
    cfg = EnvConfig(num_envs=num_envs, num_threads=1, **env_kwargs)
    return make_env(cfg, STANDING, seed=seed, action_offset="stand")


# -- targets: the configured radius through the env ---------------------------------------------


@pytest.mark.parametrize("distance,advances", [(0.21, False), (0.19, True)])
def test_a_foot_held_near_t1_advances_only_within_the_radius(distance, advances):
    """T1 is put `distance` from the left sole (away from the right foot) before every step, so
    the foot is held there for more than the dwell time; radius 0.2 m (the configured one)."""
    env = stand_env(num_envs=1, seed=2)
    base = env.base_env
    assert base.task_cfg.targets.radius == 0.2
    try:
        td = env.reset()
        dwell = base.dwell_steps
        index = []
        for _ in range(dwell + 3):
            feet = base._sole_points()[0]
            outward = (feet[0, :2] - feet[1, :2]) / np.linalg.norm(feet[0, :2] - feet[1, :2])
            plan = base.episode.footsteps[0].copy()
            k = int(base.episode.index[0])
            plan[k, :2] = feet[0, :2] + distance * outward
            plan[k, 2] = feet[0, 2]
            base.episode.set_rows("footsteps", np.array([0]), plan[None])
            before = np.linalg.norm(base._sole_points()[0, :, :2] - plan[k, :2], axis=-1)
            td["action"] = zeros(env)
            td = env.step(td)["next"]
            after = np.linalg.norm(base._sole_points()[0, :, :2] - plan[k, :2], axis=-1)
            # The foot is held: it moved well under the 1 cm margin during the step.
            assert abs(after[0] - before[0]) < 0.002 and after[1] > 0.3
            index.append(int(td["task", "target_index"][0]))
        if advances:
            assert index[dwell - 2] == 0 and index[dwell - 1] == 1, index
        else:
            assert index == [0] * len(index), index
            assert int(base.episode.dwell[0]) == 0
    finally:
        env.close()


# -- foot forces --------------------------------------------------------------------------------


def _hold_and_sum(env, steps=30, skip=9):
    base = env.base_env
    td = env.reset()
    published, touch, grf = [], [], []
    for t in range(steps):
        td["action"] = zeros(env)
        td = env.step(td)["next"]
        assert not td["done"].any()
        if t >= skip:  # settled on both feet
            published.append(td["task", "foot_force"].sum(-1).numpy())
            touch.append(base.physics.arrays.sensordata[:, base.hm.foot_touch_adr].sum(axis=(1, 2)))
            grf.append(td["reward_terms", "grf"].numpy())
    weight = base.hm.body_weight
    return np.array(published) / weight, np.array(touch) / weight, np.array(grf)


def test_feet_carry_the_body_weight_holding_the_stand_pose():
    env = stand_env(num_envs=4, seed=1, foot_force="contact")
    try:
        published, touch, grf = _hold_and_sum(env)
        np.testing.assert_allclose(published, 1.0, atol=0.05)
        # The thesis's touch sensors see only the forefoot: a quarter of the weight is missing.
        assert touch.mean() < 0.85
        # In stance the grf term can now be earned almost in full (each foot near half the weight).
        assert grf.mean() > 0.85
    finally:
        env.close()


def test_touch_is_the_default_foot_force_and_misses_the_heel():
    env = stand_env(num_envs=2, seed=1)
    try:
        assert env.base_env.cfg.foot_force == "touch"
        published, touch, grf = _hold_and_sum(env)
        np.testing.assert_allclose(published, touch, rtol=1e-5)
        assert 0.6 < published.mean() < 0.85
        assert grf.mean() < 0.6  # the full score is out of reach standing still
    finally:
        env.close()


def test_contact_foot_force_is_refused_on_warp():
    from footsteps.sim.backend import make_physics_batch
    from footsteps.sim.model import build_humanoid_model

    with pytest.raises(ValueError, match="foot_force=contact is not supported with env.backend=warp"):
        make_physics_batch(
            build_humanoid_model(num_step_boxes=0), EnvConfig(num_envs=1, backend="warp", foot_force="contact"), "cpu"
        )


# -- termination terms --------------------------------------------------------------------------


def _place_root(env, i, tilt_about_x: float, height: float):
    """Put env i's walker, in its current joint pose, tilted by `tilt_about_x` about the world x
    axis with its root `height` above the floor, at rest, holding its joint angles."""
    base = env.base_env
    hm, d = base.hm, base.physics.datas[i]
    adr = hm.root_qpos_adr
    half = 0.5 * tilt_about_x
    tilt = np.array([math.cos(half), math.sin(half), 0.0, 0.0])
    quat = np.zeros(4)
    mujoco.mju_mulQuat(quat, tilt, d.qpos[adr + 3 : adr + 7].copy())
    d.qpos[adr + 2] = height
    d.qpos[adr + 3 : adr + 7] = quat
    d.qvel[:] = 0.0
    mujoco.mj_forward(hm.model, d)
    base.physics.arrays.gather(i, d)


def _causes(td) -> dict[str, list[bool]]:
    return {c: td["termination", c].flatten().tolist() for c in TERMINATION_CAUSES}


def _step(env, td):
    td["action"] = zeros(env)
    return env.step(td)["next"]


def test_height_term_ends_a_lying_walker_not_the_stand_pose():
    env = stand_env(num_envs=2, seed=0)
    try:
        td = env.reset()
        _place_root(env, 0, math.pi / 2, 0.35)  # lying on its side
        td = _step(env, td)
        causes = _causes(td)
        assert causes["height"] == [True, False]
        assert causes["tilt"] == [False, False]  # off by default (max_tilt null)
        assert td["terminated"].flatten().tolist() == [True, False]
        assert not td["truncated"].any()
    finally:
        env.close()


def test_tilt_term_ends_a_tilted_walker_above_the_height_threshold():
    term = TerminationConfig(self_collision=False, max_tilt=0.5)
    env = stand_env(num_envs=2, seed=0, termination=term)
    base = env.base_env
    try:
        td = env.reset()
        stand_height = float(base.physics.arrays.xpos[0, base.hm.root_body, 2])
        _place_root(env, 0, 0.7, stand_height + 0.3)  # 40 degrees, feet off the floor
        td = _step(env, td)
        causes = _causes(td)
        assert causes["tilt"] == [True, False]
        assert causes["height"] == [False, False]  # the root is still high
        assert td["terminated"].flatten().tolist() == [True, False]
        for _ in range(5):  # the stand pose stays within 0.5 rad
            td = _step(env, td)
            assert not td["done"][1] and not td["termination", "tilt"][1]
    finally:
        env.close()


def test_self_collision_and_divergence_terms_name_their_cause():
    from test_footstep_env import _cross_legs

    term = TerminationConfig(self_collision=True, max_tilt=0.5)
    env = stand_env(num_envs=3, seed=0, termination=term)
    base = env.base_env
    try:
        td = env.reset()
        _cross_legs(base, 0)
        base.physics.arrays.gather(0, base.physics.datas[0])
        base.physics.datas[1].qvel[:] = 1e10
        td = _step(env, td)
        causes = _causes(td)
        assert causes["self_collision"] == [True, False, False]
        assert causes["diverged"] == [False, True, False]
        assert causes["height"][0] is False and causes["height"][2] is False
        assert causes["tilt"][0] is False
        assert td["terminated"].flatten().tolist() == [True, True, False]
    finally:
        env.close()


def test_step_limit_truncates_and_is_its_own_cause():
    env = stand_env(num_envs=2, seed=0, termination=TerminationConfig(self_collision=False, max_steps=3))
    try:
        td = env.reset()
        for step in range(1, 4):
            td = _step(env, td)
            assert _causes(td)["step_limit"] == [step == 3] * 2
        assert td["truncated"].all() and not td["terminated"].any()
        stats = episode_stats(TensorDict({"next": td.unsqueeze(-1)}, batch_size=[2, 1]), 3)
        assert stats["termination/step_limit"] == 1.0 and stats["truncation_rate"] == 1.0
        assert stats["termination/height"] == 0.0 and stats["termination/tilt"] == 0.0
    finally:
        env.close()


def test_termination_terms_on_constructed_arrays():
    upright = np.array([[1.0, 0, 0, 0]])
    tilted = np.array([[math.cos(0.3), math.sin(0.3), 0, 0]])  # 0.6 rad about x
    turned = np.array([[math.cos(1.0), 0, 0, math.sin(1.0)]])  # pure yaw: not a tilt
    state = {
        "root_height": np.array([1.1, 0.5, 1.1, 1.1]),
        "root_quat": np.concatenate([upright, upright, tilted, turned]),
        "self_collision": np.zeros(4, bool),
        "diverged": np.zeros(4, bool),
        "step_count": np.array([10, 10, 10, 800]),
    }
    np.testing.assert_allclose(np.arccos(tilt_cosine(state["root_quat"])), [0, 0, 0.6, 0], atol=1e-7)
    terms = TerminationTerms.from_config(TerminationConfig(max_tilt=0.5))
    causes, terminated, truncated = terms(state, np.zeros(4, bool))
    assert causes["height"].tolist() == [False, True, False, False]
    assert causes["tilt"].tolist() == [False, False, True, False]
    assert terminated.tolist() == [False, True, True, False]
    assert truncated.tolist() == [False, False, False, True]
    assert causes["step_limit"].tolist() == [False, False, False, True]
    off = TerminationTerms.from_config(TerminationConfig())
    assert "tilt" not in off.names
    assert off(state, np.zeros(4, bool))[0]["tilt"].tolist() == [False] * 4
    with pytest.raises(ValueError, match="max_tilt must be in"):
        TerminationTerms.from_config(TerminationConfig(max_tilt=-1.0))


def test_tilt_term_ends_a_stand_hold_fall_earlier_than_the_height_term():
    """Zero action (stand-hold targets): the walker tips over as an inverted pendulum."""

    def fall_steps(max_tilt):
        term = TerminationConfig(self_collision=False, max_tilt=max_tilt)
        env = stand_env(num_envs=4, seed=3, termination=term)
        try:
            td, ended, causes = env.reset(), np.zeros(4, dtype=int), {}
            for t in range(1, 200):
                td = _step(env, td)
                done = td["done"].flatten().numpy() & (ended == 0)
                ended[done] = t
                for c in TERMINATION_CAUSES:
                    causes[c] = causes.get(c, 0) + int(td["termination", c].flatten()[done].sum())
                if ended.all():
                    return ended, causes
            raise AssertionError("the stand hold did not fall within 200 steps")
        finally:
            env.close()

    height_only, by_height = fall_steps(None)
    tilt, by_tilt = fall_steps(math.radians(30))
    assert by_height["height"] == 4 and by_tilt["tilt"] == 4
    assert (height_only - tilt >= 5).all(), (height_only, tilt)


# -- reset randomization and pushes -------------------------------------------------------------


def test_reset_offsets_and_velocities_stay_within_their_ranges():
    rand = RandomizationConfig(joint_offset=0.05, joint_velocity=0.5)
    env = stand_env(num_envs=8, seed=4, randomization=rand)
    base = env.base_env
    hm = base.hm
    try:
        q0 = base.stand.joints
        low, high = hm.joint_range.T
        lo = np.clip(np.minimum(q0 * 0.98, q0 * 1.02) - 0.05, low, high)
        hi = np.clip(np.maximum(q0 * 0.98, q0 * 1.02) + 0.05, low, high)
        qs, vs = [], []
        for _ in range(4):
            env.reset()
            qs.append(base.physics.arrays.qpos[:, hm.joint_qpos_adr].copy())
            vs.append(base.physics.arrays.qvel.copy())
        q, v = np.concatenate(qs), np.concatenate(vs)
        assert ((q >= lo - 1e-9) & (q <= hi + 1e-9)).all()
        joint_v = v[:, hm.joint_dof_adr]
        assert (np.abs(joint_v) <= 0.5).all()
        assert joint_v.std() > 0.2  # spread over the range (uniform: 0.29)
        root = np.r_[hm.root_dof_adr : hm.root_dof_adr + 6]
        assert (v[:, root] == 0).all()
        # Offsets beyond the multiplicative noise really occur.
        assert (np.abs(q - q0) > np.abs(0.02 * q0) + 0.02).any()
    finally:
        env.close()


def test_default_starts_have_no_velocity_and_the_thesis_noise():
    env = stand_env(num_envs=4, seed=4)
    base = env.base_env
    try:
        env.reset()
        assert (base.physics.arrays.qvel == 0).all()
        q = base.physics.arrays.qpos[:, base.hm.joint_qpos_adr]
        q0 = base.stand.joints
        assert (np.abs(q - q0) <= np.abs(0.02 * q0) + 1e-9).all()
    finally:
        env.close()


def test_pushes_follow_their_force_duration_and_interval():
    rand = RandomizationConfig(push_force=150.0, push_duration=0.09, push_interval=[0.15, 0.15])
    env = stand_env(num_envs=2, seed=5, randomization=rand)
    base = env.base_env
    root = base.hm.root_body
    try:
        td = env.reset()
        pushed = []
        for _ in range(24):
            td = _step(env, td)
            force = np.array([d.xfrc_applied[root, :3] for d in base.physics.datas])
            assert (force[:, 2] == 0).all() and (np.linalg.norm(force, axis=1) <= 150.0).all()
            pushed.append(np.linalg.norm(force, axis=1) > 0)
        pushed = np.array(pushed)
        # 5 unpushed steps, then 3 pushed ones: 3 pushes in 24 steps.
        assert pushed.sum(0).tolist() == [9, 9]
        assert pushed[:5].sum() == 0 and pushed[5:8].all() and not pushed[8:13].any()
    finally:
        env.close()
    env = stand_env(num_envs=1, seed=5)
    try:
        td = env.reset()
        for _ in range(10):
            td = _step(env, td)
            assert not env.base_env.physics.datas[0].xfrc_applied.any()
    finally:
        env.close()


# -- heading-free orientation -------------------------------------------------------------------


def test_spawn_frame_orientation_drops_the_spawn_yaw():
    world = stand_env(num_envs=4, seed=6)
    spawn = stand_env(num_envs=4, seed=6, orientation_frame="spawn")
    try:
        a, b = world.reset(), spawn.reset()
        yaw = spawn.base_env.episode.spawn_yaw
        assert np.ptp(yaw) > 0.5
        # Different yaws in the world frame, one matrix relative to the spawn heading.
        assert np.ptp(a["orientation"].numpy(), axis=0).max() > 0.3
        np.testing.assert_allclose(b["orientation"].numpy(), b["orientation"][:1].expand(4, 9).numpy(), atol=1e-6)
        # Rz(-yaw) applied to the world matrix; the z row (world_zaxis) is unchanged.
        r = a["orientation"].numpy().reshape(4, 3, 3).astype(np.float64)
        for i in range(4):
            c, s = math.cos(yaw[i]), math.sin(yaw[i])
            rz = np.array([[c, s, 0], [-s, c, 0], [0, 0, 1]])
            np.testing.assert_allclose(b["orientation"][i].numpy().reshape(3, 3), rz @ r[i], atol=1e-6)
        np.testing.assert_allclose(a["world_zaxis"], b["world_zaxis"])
        for _ in range(3):
            a, b = _step(world, a), _step(spawn, b)
        np.testing.assert_allclose(b["world_zaxis"], b["orientation"][:, 6:], atol=1e-6)
    finally:
        world.close()
        spawn.close()


# -- actions around the stand pose --------------------------------------------------------------


def test_asymmetric_map_reaches_the_limits_and_clips_no_sample():
    env = stand_env(num_envs=1, seed=0)
    try:
        offset = torch.as_tensor(env.base_env.stand_targets(), dtype=torch.float32)
    finally:
        env.close()
    near = offset.abs() > 0.9
    assert near.sum() >= 5  # stand targets at or near a limit (the knees at -0.985)
    affine = JointTargetAffine(offset, 0.5)
    asym = JointTargetAffine(offset, 0.5, action_map="asymmetric")
    full = JointTargetAffine(offset, 1.0, action_map="asymmetric")
    torch.testing.assert_close(full.joint_targets(torch.ones(56)), torch.ones(56))
    torch.testing.assert_close(full.joint_targets(-torch.ones(56)), -torch.ones(56))
    samples = (torch.randn(20000, 56, generator=torch.Generator().manual_seed(0)) * 0.15).clamp(-1, 1)

    def clipped(t):
        at_limit = t.joint_targets(samples).abs() >= 1.0
        unclipped_at_limit = ((offset + 0.5 * samples).abs() >= 1.0) * (t is affine)
        return (at_limit | unclipped_at_limit).float().mean(0)

    assert clipped(affine)[near].max() > 0.4  # about half the samples at the nearest limit
    hits = asym.joint_targets(samples).abs() >= 1.0
    assert hits.float().mean() == 0.0
    # Stand targets at a limit itself are centred 0.01 inside it; the others (knees) are kept.
    centre = asym.joint_targets(torch.zeros(56))
    torch.testing.assert_close(centre, offset.clamp(-0.99, 0.99))
    assert (centre[offset.abs() < 0.99] == offset[offset.abs() < 0.99]).all()
    # Monotone: the policy's order of actions is kept per joint.
    a = torch.linspace(-1, 1, 101)[:, None].expand(101, 56)
    assert (asym.joint_targets(a).diff(dim=0) >= 0).all()


def test_asymmetric_map_through_make_env():
    cfg = EnvConfig(num_envs=1, num_threads=1, termination=NO_COLLISION)
    env = make_env(cfg, STANDING, seed=0, action_offset="stand", action_map="asymmetric")
    try:
        maps = [t for t in env.transform if isinstance(t, JointTargetAffine)]
        assert len(maps) == 1 and maps[0].action_map == "asymmetric"
        td = env.reset()
        td["action"] = torch.ones(1, 56)
        env.step(td)
        np.testing.assert_allclose(env.base_env.physics.datas[0].ctrl, 1.0)
    finally:
        env.close()
    with pytest.raises(ValueError, match="arch.action_map must be one of"):
        make_env(cfg, action_map="tanh")


# -- smoothness terms: mean action and weight ramps ---------------------------------------------


def _reward_cfg(**action_term):
    terms = {name: RewardTermConfig(weight=w) for name, w in THESIS_WEIGHTS.items()}
    terms["action"] = RewardTermConfig(weight=0.05, **action_term)
    return RewardConfig(terms=terms)


def test_action_term_on_the_mean_action_ignores_the_exploration_noise():
    cfg = EnvConfig(num_envs=2, num_threads=1, termination=NO_COLLISION)
    sampled = make_env(cfg, STANDING, _reward_cfg(), seed=0, action_offset="stand")
    mean = make_env(cfg, STANDING, _reward_cfg(params={"mean_action": True}), seed=0, action_offset="stand")
    try:
        noise = torch.Generator().manual_seed(0)
        ta, tb = sampled.reset(), mean.reset()
        for _ in range(4):
            loc = torch.zeros(2, 56)
            action = loc + 0.15 * torch.randn(2, 56, generator=noise)
            ta = sampled.step(ta.set("action", action).set("loc", loc))["next"]
            tb = mean.step(tb.set("action", action).set("loc", loc))["next"]
        # Same physics, same sampled actions; the mean did not change after the first step.
        torch.testing.assert_close(ta["joints_pos"], tb["joints_pos"])
        torch.testing.assert_close(tb["reward_terms", "action"], torch.ones(2, 1))
        assert (ta["reward_terms", "action"] < 0.8).all()
        assert "action_mean" not in tb.keys()  # only the base env saw it
    finally:
        sampled.close()
        mean.close()


def test_mean_action_needs_joint_target_actions():
    from footsteps.envs.factory import uses_mean_action

    assert uses_mean_action(_reward_cfg(params={"mean_action": True}))
    assert not uses_mean_action(_reward_cfg())
    with pytest.raises(ValueError, match="mean_action needs the policy's mean as joint targets"):
        make_env(EnvConfig(num_envs=1), reward=_reward_cfg(params={"mean_action": True}), decoder=torch.nn.Identity())


def test_ramped_weight_follows_set_progress():
    cfg = EnvConfig(num_envs=2, num_threads=1, termination=NO_COLLISION)
    env = make_env(cfg, STANDING, _reward_cfg(ramp_frames=1000), seed=0, action_offset="stand")
    base = env.base_env
    try:
        td = env.reset()
        for frames, scale in ((0, 0.0), (250, 0.25), (1000, 1.0), (5000, 1.0)):
            base.set_progress(frames=frames)
            td = env.step(td.set("action", 0.1 * torch.randn(2, 56)))["next"]
            terms = td["reward_terms"]
            expected = sum(w * terms[k] for k, w in THESIS_WEIGHTS.items() if k != "action")
            expected = expected + scale * 0.05 * terms["action"]
            torch.testing.assert_close(td["reward"], expected)
    finally:
        env.close()


# -- config checks and experiment=paper ---------------------------------------------------------


@pytest.mark.parametrize(
    "override,match",
    [
        ("env.termination.max_tilt=-0.2", "env.termination.max_tilt"),
        ("env.foot_force=sensor", "env.foot_force must be one of"),
        ("env.orientation_frame=heading", "env.orientation_frame"),
        ("arch.action_map=tanh", "arch.action_map='tanh' is not one of"),
        ("env.randomization.push_interval=[3.0,2.0]", "push_interval"),
        ("env.randomization.joint_velocity=-1", "joint_velocity"),
        ("reward.terms.action.ramp_frames=-5", "ramp_frames"),
    ],
)
def test_out_of_range_options_are_reported(override, match):
    """At compose (the env dataclasses check themselves) or by config_problems."""
    from test_configs import make_config

    from footsteps.config_checks import config_problems

    try:
        problems = config_problems(make_config([override]))
    except ValueError as err:
        problems = [str(err)]
    assert any(match in p for p in problems), problems


def test_mean_action_with_a_decoder_arch_is_reported():
    from test_configs import make_config

    from footsteps.config_checks import config_problems

    cfg = make_config(["arch=locomotion", "+reward.terms.action.params.mean_action=true"])
    assert any("mean_action=true needs arch=simple" in p for p in config_problems(cfg))
    assert config_problems(make_config(["+reward.terms.action.params.mean_action=true"])) == []


@pytest.mark.parametrize("arch", ["simple", "locomotion", "general"])
def test_experiment_paper_is_the_thesis_env_task_and_reward(arch):
    """Thesis Tables 5.2, 5.3, 7.1 and sections 5.4-5.6 (FACTS.md section 1), composed."""
    from test_configs import make_config

    cfg = make_config([f"arch={arch}", "experiment=paper"])
    env, task, reward = cfg.env, cfg.task, cfg.reward
    assert (env.physics_timestep, env.control_timestep) == (0.005, 0.03)
    assert env.foot_force == "touch" and env.orientation_frame == "world"
    rand = env.randomization
    assert (rand.spawn_xy, rand.spawn_yaw, rand.joint_fraction) == (2.5, math.pi, 0.02)
    assert list(rand.initial_phase) == [0.0, 0.5]
    assert (rand.joint_offset, rand.joint_velocity, rand.push_force) == (0.0, 0.0, 0.0)
    term = env.termination
    assert term.min_root_height == 0.6 and term.self_collision is True
    assert term.self_collision_after_frames == 0 and term.self_collision_min_tree_distance == 1
    assert term.max_steps == 800 and term.max_tilt is None
    assert list(env.observation_keys)[-2:] == ["clock", "footsteps"]
    assert len(env.observation_keys) == 15
    assert {k: t.weight for k, t in reward.terms.items()} == dict(THESIS_WEIGHTS, balance=0.0, clearance=0.0)
    assert all(t.ramp_frames == 0 and not t.params.get("mean_action", False) for t in reward.terms.values())
    assert dict(task.planner.mode_probs) == {
        "standing": 0.05,
        "forward": 0.3,
        "backward": 0.2,
        "lateral": 0.3,
        "curved": 0.15,
    }
    planner = task.planner
    assert (
        planner.step_length,
        planner.backward_step_length,
        planner.lateral_step_length,
        planner.step_width,
        planner.num_steps,
    ) == (0.3, 0.1, 0.4, 0.15, 20)
    assert (task.phase.swing_duration, task.phase.stance_duration, task.phase.shrink) == (0.75, 0.35, 0.1)
    assert (task.targets.radius, task.targets.dwell_time) == (0.2, 0.75)
    assert (task.stairs_curriculum.start_frames, task.stairs_curriculum.end_frames) == (30e6, 80e6)
    assert task.stairs_curriculum.max_height == 0.1
    assert task.balance_assist.stiffness == 0.0 and task.balance_assist.damping == 0.0
    assert cfg.arch.action_map == "affine"
    assert (cfg.arch.action_offset, cfg.arch.action_scale) == ("zero", 1.0)
    assert cfg.algo.lr == 1e-4 and cfg.algo.epochs == 4 and cfg.algo.target_kl == 0.3
