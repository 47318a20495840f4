"""The batched footstep env on real MuJoCo physics (issue 2): specs, observation assembly,
reward sum, termination, partial resets, bad input, divergence, seeding, randomization,
stairs and targets."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest
import torch
from tensordict import TensorDict
from torchrl.envs.utils import check_env_specs

from footsteps.envs.config import (
    EnvConfig,
    RandomizationConfig,
    RewardConfig,
    TaskConfig,
    TerminationConfig,
)
from footsteps.envs.factory import make_env
from footsteps.envs.footstep_env import FootstepEnv
from footsteps.rewards import THESIS_WEIGHTS
from footsteps.sim.model import HIDDEN_Z, WALKER_OBSERVABLES
from footsteps.task.curriculum import StairsCurriculum
from footsteps.task.planner import PLAN_MODES, PlannerConfig
from footsteps.task.targets import current_targets

# -- helpers ------------------------------------------------------------------------------------


def base_of(env):
    return getattr(env, "base_env", env)


def hold_action(env) -> torch.Tensor:
    """Joint targets that hold every env's current joint angles (normalized to [-1, 1])."""
    env = base_of(env)
    hm = env.hm
    low, high = hm.joint_range.T
    q = env.physics.arrays.qpos[:, hm.joint_qpos_adr]
    return torch.as_tensor(np.clip((2 * q - (high + low)) / (high - low), -1, 1), dtype=torch.float32)


def step_holding(env, td, steps=1):
    for _ in range(steps):
        td["action"] = hold_action(env)
        td = env.step(td)["next"]
    return td


def heading_yaw(env) -> np.ndarray:
    """Root heading, computed from the root's xmat and the walker's upright orientation."""
    hm = base_of(env).hm
    up = np.asarray(hm.walker.upright_pose.xquat, dtype=float)
    up_mat = np.zeros(9)
    mujoco.mju_quat2Mat(up_mat, up / np.linalg.norm(up))
    yaws = []
    for d in base_of(env).physics.datas:
        rel = d.xmat[hm.root_body].reshape(3, 3) @ up_mat.reshape(3, 3).T
        yaws.append(math.atan2(rel[1, 0], rel[0, 0]))
    return np.array(yaws)


def wrap(a):
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


def quat_yaw(q):
    w, x, y, z = q
    return math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def reset_mask(env, mask) -> TensorDict:
    n = base_of(env).cfg.num_envs
    return TensorDict({"_reset": torch.as_tensor(mask, dtype=torch.bool).reshape(n, 1)}, batch_size=[n])


# -- fixtures (each env compiled once per module) -------------------------------------------


@pytest.fixture(scope="module")
def env():
    env = FootstepEnv(EnvConfig(num_envs=4), seed=0)
    yield env
    env.close()


@pytest.fixture(scope="module")
def short_env():
    """Truncation after 5 steps."""
    env = FootstepEnv(EnvConfig(num_envs=2, termination=TerminationConfig(max_steps=5)), seed=1)
    yield env
    env.close()


@pytest.fixture(scope="module")
def stairs_env():
    task = TaskConfig(planner=PlannerConfig(mode_probs={"forward": 1.0}))
    env = FootstepEnv(EnvConfig(num_envs=8), task=task, seed=5)
    yield env
    env.close()


# -- specs and observation assembly -----------------------------------------------------------


@pytest.mark.parametrize("num_envs", [1, 16])
@pytest.mark.parametrize("wrapped", [False, True], ids=["bare", "make_env"])
def test_check_env_specs(num_envs, wrapped):
    cfg = EnvConfig(num_envs=num_envs)
    env = make_env(cfg, seed=0) if wrapped else FootstepEnv(cfg, seed=0)
    try:
        check_env_specs(env)
        assert env.batch_size == torch.Size([num_envs])
        assert env.action_spec.shape == (num_envs, 56)
    finally:
        env.close()


def test_observation_assembly_order_and_size():
    env = make_env(EnvConfig(num_envs=2), seed=0)
    try:
        keys = list(base_of(env).cfg.observation_keys)
        assert keys == [*WALKER_OBSERVABLES, "clock", "footsteps"]
        sizes = {
            "joints_pos": 56,
            "joints_vel": 56,
            "actuator_activation": 56,
            "body_height": 1,
            "end_effectors_pos": 12,
            "appendages_pos": 15,
            "world_zaxis": 3,
            "orientation": 9,
            "sensors_gyro": 3,
            "sensors_velocimeter": 3,
            "sensors_accelerometer": 3,
            "sensors_torque": 6,
            "sensors_touch": 10,
            "clock": 2,
            "footsteps": 8,
        }
        assert sum(sizes[k] for k in keys) == 243  # thesis Table 5.1
        td = env.reset()
        assert env.observation_spec["observation"].shape == (2, 243)
        assert td["observation"].shape == (2, 243)
        for k in keys:
            assert td[k].shape == (2, sizes[k]), k
        torch.testing.assert_close(td["observation"], torch.cat([td[k] for k in keys], -1))
        td = step_holding(env, td)
        torch.testing.assert_close(td["observation"], torch.cat([td[k] for k in keys], -1))
    finally:
        env.close()


def test_observation_assembly_keeps_configured_order():
    keys = ["footsteps", "sensors_touch", "clock", "joints_pos"]  # not sorted
    env = make_env(EnvConfig(num_envs=2, observation_keys=keys), seed=0)
    try:
        td = env.reset()
        assert td["observation"].shape == (2, 8 + 10 + 2 + 56)
        torch.testing.assert_close(td["observation"], torch.cat([td[k] for k in keys], -1))
    finally:
        env.close()


# -- reward -------------------------------------------------------------------------------------


def _check_weighted_sum(env, weights):
    td = env.reset()
    for _ in range(3):
        td = step_holding(env, td)
        terms = td["reward_terms"]
        assert set(terms.keys()) == {k for k, w in weights.items() if w != 0}
        expected = sum(w * terms[k] for k, w in weights.items() if w != 0)
        assert td["reward"].shape == (env.batch_size[0], 1)
        torch.testing.assert_close(td["reward"], expected, rtol=1e-6, atol=1e-6)
        for k in terms.keys():
            assert torch.isfinite(terms[k]).all(), k
    return td


def test_reward_is_weighted_sum_of_thesis_terms():
    env = make_env(EnvConfig(num_envs=2), seed=0)
    try:
        assert set(env.reward_spec.keys(True, True)) >= {"reward"}
        _check_weighted_sum(env, THESIS_WEIGHTS)
    finally:
        env.close()


def test_reward_weights_from_config_and_zero_weight_skipped():
    reward = RewardConfig()
    reward.terms["step"].weight = 0.9
    reward.terms["torque"].weight = 0.0
    env = make_env(EnvConfig(num_envs=2), reward=reward, seed=0)
    try:
        weights = dict(THESIS_WEIGHTS, step=0.9, torque=0.0)
        td = _check_weighted_sum(env, weights)
        assert "torque" not in td["reward_terms"].keys()
        assert ("reward_terms", "torque") not in env.reward_spec.keys(True, True)
        assert "torque" not in base_of(env).rewards.names
        # The new weight really changes the sum: with the thesis weight it would differ.
        thesis = sum(THESIS_WEIGHTS[k] * td["reward_terms"][k] for k in td["reward_terms"].keys())
        assert not torch.allclose(thesis, td["reward"])
    finally:
        env.close()


def test_all_zero_weights_is_an_error():
    reward = RewardConfig()
    for term in reward.terms.values():
        term.weight = 0.0
    with pytest.raises(ValueError, match="weight"):
        FootstepEnv(EnvConfig(num_envs=1), reward=reward, seed=0)


# -- termination and truncation ---------------------------------------------------------------


def test_truncated_at_max_steps_not_terminated(short_env):
    td = short_env.reset()
    for t in range(1, 6):
        td = step_holding(short_env, td)
        assert td["step_count"].flatten().tolist() == [t, t]
        assert not td["terminated"].any()
        assert td["truncated"].all() == (t == 5)
        assert torch.equal(td["done"], td["truncated"])


def test_first_step_terminates_when_min_root_height_is_unreachable():
    env = FootstepEnv(
        EnvConfig(num_envs=2, termination=TerminationConfig(min_root_height=5.0, max_steps=1)),
        seed=0,
    )
    try:
        td = step_holding(env, env.reset())
        # Terminated and truncated are kept apart: a termination is never also a truncation.
        assert td["terminated"].all() and not td["truncated"].any() and td["done"].all()
    finally:
        env.close()


def test_a_real_fall_terminates():
    env = FootstepEnv(EnvConfig(num_envs=4, termination=TerminationConfig(self_collision=False)), seed=3)
    try:
        rng = np.random.default_rng(0)
        td = env.reset()
        for _ in range(80):
            td["action"] = torch.as_tensor(rng.choice([-1.0, 1.0], (4, 56)), dtype=torch.float32)
            td = env.step(td)["next"]
            if td["done"].any():
                break
        done = td["done"].flatten().numpy()
        assert done.any(), "extreme actions for 2.4 s should make a walker fall"
        assert td["terminated"].flatten().numpy()[done].all()
        assert not td["truncated"].any()
        root_above_ground = env.physics.arrays.xpos[:, env.hm.root_body, 2] - env.episode.ground_z
        assert (root_above_ground[done] < 0.60).all()
        assert (root_above_ground[~done] >= 0.60).all()
    finally:
        env.close()


def test_standing_still_does_not_terminate(env):
    td = env.reset()
    for _ in range(10):
        td = step_holding(env, td)
        assert not td["done"].any()
    assert not env.physics.contacts.self_collision.any()
    # Both feet rest on the floor (foot contacts at floor height).
    np.testing.assert_allclose(env.physics.contacts.ground_z, 0.0, atol=0.01)


def _cross_legs(env, i):
    """Rotate env i's left femur inward to its limit: the thighs interpenetrate."""
    hm = env.hm
    names = [j.name for j in hm.walker.observable_joints]
    k = names.index("lfemurrz")
    d = env.physics.datas[i]
    d.qpos[hm.joint_qpos_adr[k]] = hm.joint_range[k, 0]
    low, high = hm.joint_range.T
    q = d.qpos[hm.joint_qpos_adr]
    d.act[hm.act_adr] = d.ctrl[:] = np.clip((2 * q - (high + low)) / (high - low), -1, 1)
    mujoco.mj_forward(hm.model, d)
    walker = hm.walker_geom
    pairs = [(c.geom[0], c.geom[1], c.dist) for c in d.contact[: d.ncon] if walker[c.geom[0]] and walker[c.geom[1]]]
    assert pairs and min(p[2] for p in pairs) < -0.05  # a deep self-contact


@pytest.mark.parametrize("enabled", [True, False])
def test_self_collision_terminates(enabled):
    env = FootstepEnv(EnvConfig(num_envs=2, termination=TerminationConfig(self_collision=enabled)), seed=0)
    try:
        td = env.reset()
        _cross_legs(env, 0)
        env.physics.arrays.gather(0, env.physics.datas[0])  # hold_action reads the arrays
        td = step_holding(env, td)
        np.testing.assert_array_equal(env.physics.contacts.self_collision, [True, False])
        # Not a fall: the root is well above the feet.
        root = env.physics.arrays.xpos[:, env.hm.root_body, 2] - env.episode.ground_z
        assert (root > 0.9).all()
        assert td["terminated"].flatten().tolist() == [enabled, False]
        assert not td["truncated"].any()
    finally:
        env.close()


def test_contact_summary_ignores_walker_floor_contacts(env):
    env.reset()
    d = env.physics.datas[0]
    hm = env.hm
    assert d.ncon > 0  # feet on the floor
    assert all(not (hm.walker_geom[c.geom[0]] and hm.walker_geom[c.geom[1]]) for c in d.contact[: d.ncon])
    assert not env.physics.contacts.self_collision[0]
    # The lowest foot-floor contact is found.
    foot_floor = [
        c.pos[2]
        for c in d.contact[: d.ncon]
        if (hm.foot_geom_side[c.geom[0]] >= 0) != (hm.foot_geom_side[c.geom[1]] >= 0)
    ]
    assert env.physics.contacts.ground_z[0] == pytest.approx(min(foot_floor))


# -- partial reset and TorchRL's auto-reset ---------------------------------------------------


def test_partial_reset_resets_only_masked_envs(env):
    td = step_holding(env, env.reset(), steps=3)
    before_qpos = [d.qpos.copy() for d in env.physics.datas]
    before = td.clone()
    # As TorchRL does it: the current tensordict plus a "_reset" mask (entries of the envs
    # that are not reset come from it).
    mask = torch.tensor([[True], [False], [True], [False]])
    out = env.reset(td.clone().set("_reset", mask))
    assert out["step_count"].flatten().tolist() == [0, 3, 0, 3]
    for i in (1, 3):
        np.testing.assert_array_equal(env.physics.datas[i].qpos, before_qpos[i])
        for key in WALKER_OBSERVABLES + ("clock", "footsteps"):
            torch.testing.assert_close(out[key][i], before[key][i], rtol=0, atol=0)
    for i in (0, 2):
        assert not np.array_equal(env.physics.datas[i].qpos, before_qpos[i])
        assert not np.any(env.physics.datas[i].qvel)  # fresh episode, at rest
    out = step_holding(env, out)
    assert out["step_count"].flatten().tolist() == [1, 4, 1, 4]


def test_env_internal_reset_output_covers_every_env(env):
    """_reset itself returns the current entries of the envs it does not reset."""
    td = step_holding(env, env.reset(), steps=2)
    out = env._reset(reset_mask(env, [False, True, False, False]))
    assert out["step_count"].flatten().tolist() == [2, 0, 2, 2]
    for i in (0, 2, 3):
        assert torch.equal(out["joints_pos"][i], td["joints_pos"][i])


def test_outputs_are_not_aliased_to_env_state(env):
    """Tensors handed out earlier keep their values when the env steps or resets later."""
    first = step_holding(env, env.reset())
    kept = first.clone()
    second = step_holding(env, first.clone())
    env.reset()
    for key in (
        "step_count",
        "footsteps_reached",
        "terminated",
        "truncated",
        "done",
        *WALKER_OBSERVABLES,
        "clock",
        "footsteps",
    ):
        assert torch.equal(first[key], kept[key]), key
    assert first["step_count"].flatten().tolist() == [1] * 4
    assert second["step_count"].flatten().tolist() == [2] * 4


def test_rollout_resets_ended_episodes_in_place(short_env):
    short_env.reset()
    policy = lambda td: td.set("action", hold_action(short_env))  # noqa: E731
    roll = short_env.rollout(12, policy, break_when_any_done=False)
    assert roll.batch_size == torch.Size([2, 12])
    expected_next = [1, 2, 3, 4, 5, 1, 2, 3, 4, 5, 1, 2]
    for i in range(2):
        assert roll["next", "step_count"][i].flatten().tolist() == expected_next
        assert roll["step_count"][i].flatten().tolist() == [0, 1, 2, 3, 4] * 2 + [0, 1]
        truncated = roll["next", "truncated"][i].flatten().tolist()
        assert truncated == [t == 5 for t in expected_next]
    assert not roll["next", "terminated"].any()


def test_reset_does_not_recompile(env):
    model, datas = env.hm.model, list(env.physics.datas)
    for _ in range(3):
        env.reset()
        step_holding(env, env.reset())
    assert env.hm.model is model
    assert all(a is b for a, b in zip(env.physics.datas, datas))
    assert env.hm.physics.model.ptr is model


def test_reset_activation_holds_the_pose(env):
    """The initial actuator state targets the initial joint angles: no actuator force."""
    env.reset()
    for d in env.physics.datas:
        assert np.abs(d.actuator_force).max() < 1e-9
        np.testing.assert_array_equal(d.act, d.ctrl)


# -- bad input ---------------------------------------------------------------------------------


def test_wrong_action_shape_raises(env):
    td = env.reset()
    td["action"] = torch.zeros(4, 55)
    with pytest.raises(ValueError, match=r"shape \(4, 56\)"):
        env.step(td)


@pytest.mark.parametrize("bad", [float("nan"), float("inf")])
def test_non_finite_action_raises_and_does_not_step(env, bad):
    td = env.reset()
    qpos = [d.qpos.copy() for d in env.physics.datas]
    action = hold_action(env)
    action[2, 7] = bad
    td["action"] = action
    with pytest.raises(ValueError, match=r"NaN or inf.*\[2\]"):
        env.step(td)
    assert env.episode.step_count.tolist() == [0, 0, 0, 0]
    for d, q in zip(env.physics.datas, qpos):
        np.testing.assert_array_equal(d.qpos, q)


def test_out_of_range_action_raises_in_error_mode():
    env = FootstepEnv(EnvConfig(num_envs=2, action_bounds="error"), seed=0)
    try:
        td = env.reset()
        td["action"] = torch.full((2, 56), 1.5)
        with pytest.raises(ValueError, match=r"outside \[-1, 1\]"):
            env.step(td)
        td["action"] = torch.full((2, 56), 1.0)  # the bound itself is fine
        env.step(td)
    finally:
        env.close()


def test_out_of_range_action_is_clipped_by_default(env):
    td = env.reset()
    rng = np.random.default_rng(0)
    action = rng.uniform(-3, 3, (4, 56))
    td["action"] = torch.as_tensor(action, dtype=torch.float32)
    env.step(td)
    applied = np.stack([d.ctrl for d in env.physics.datas])
    np.testing.assert_allclose(applied, np.clip(action.astype(np.float32), -1, 1), atol=0)
    assert (np.abs(action) > 1).any()


def test_invalid_action_bounds_mode():
    with pytest.raises(ValueError, match="action_bounds"):
        EnvConfig(action_bounds="wrap")


# -- divergence --------------------------------------------------------------------------------


@pytest.mark.parametrize("field,value", [("qvel", np.nan), ("qvel", 1e10), ("act", np.nan)])
def test_diverged_env_terminates_counts_and_recovers(field, value):
    env = FootstepEnv(EnvConfig(num_envs=3), seed=0)
    try:
        td = env.reset()
        getattr(env.physics.datas[1], field)[:] = value
        count = env.diverged_count
        td["action"] = hold_action(env).nan_to_num(0.0)
        out = env.step(td)["next"]  # must not raise
        assert out["terminated"].flatten().tolist() == [False, True, False]
        assert not out["truncated"].any()
        assert env.diverged_count == count + 1
        assert env.physics.diverged.tolist() == [False, True, False]
        for key in WALKER_OBSERVABLES:  # MuJoCo reset the state: nothing non-finite leaks out
            assert torch.isfinite(out[key]).all(), key
        out = env.reset(out.clone().set("_reset", out["done"].clone()))
        assert not env.physics.diverged.any()
        assert env.physics.datas[1].warning[mujoco.mjtWarning.mjWARN_BADQVEL].number == 0
        for d in env.physics.datas:
            assert np.isfinite(d.qpos).all() and np.isfinite(d.qvel).all()
        out = step_holding(env, out)
        assert not out["done"].any()
        assert env.diverged_count == count + 1
        assert float(out["body_height"][1]) > 1.0  # standing again
    finally:
        env.close()


# -- seeding -----------------------------------------------------------------------------------


def _rollout(env, steps, seed):
    rng = np.random.default_rng(seed)
    td = env.reset()
    outs = [td.clone()]
    for _ in range(steps):
        td["action"] = (
            hold_action(env) + torch.as_tensor(rng.uniform(-0.2, 0.2, (env.cfg.num_envs, 56)), dtype=torch.float32)
        ).clamp(-1, 1)
        td = env.step(td)["next"]
        outs.append(td.clone())
    return outs


def _obs_equal(a, b):
    return all(torch.equal(a[k], b[k]) for k in (*WALKER_OBSERVABLES, "clock", "footsteps"))


def test_same_seed_same_episodes_different_seed_differs():
    envs = [FootstepEnv(EnvConfig(num_envs=3), seed=s) for s in (7, 7, 8)]
    try:
        a, b, c = (_rollout(e, 5, seed=0) for e in envs)
        for x, y in zip(a, b):
            assert _obs_equal(x, y)
        for x, y in zip(a[1:], b[1:]):
            for k in x["reward_terms"].keys():
                assert torch.equal(x["reward_terms", k], y["reward_terms", k])
        assert not torch.equal(a[0]["joints_pos"], c[0]["joints_pos"])
        assert not torch.equal(a[0]["footsteps"], c[0]["footsteps"])
        # The envs of one batch get different episodes.
        assert not torch.equal(a[0]["joints_pos"][0], a[0]["joints_pos"][1])
        # set_seed restarts the random streams: the first episode comes again.
        envs[0].set_seed(7)
        again = _rollout(envs[0], 5, seed=0)
        for x, y in zip(a, again):
            assert _obs_equal(x, y)
    finally:
        for e in envs:
            e.close()


# -- randomization (thesis Table 5.3) ---------------------------------------------------------


def test_randomization_ranges_over_many_resets():
    env = FootstepEnv(EnvConfig(num_envs=16), seed=11)
    try:
        hm, q0 = env.hm, env.stand.joints
        period = env.clock.period
        allowed_phases = {0, period // 2}
        xy, yaw, rel, phases, clocks = [], [], [], [], []
        for _ in range(5):
            td = env.reset()
            qpos = env.physics.arrays.qpos
            xy.append(qpos[:, hm.root_qpos_adr : hm.root_qpos_adr + 2].copy())
            yaw.append(heading_yaw(env))
            q = qpos[:, hm.joint_qpos_adr]
            low, high = hm.joint_range.T
            assert (q >= low - 1e-12).all() and (q <= high + 1e-12).all()
            assert (np.abs(q - q0) <= 0.02 * np.abs(q0) + 1e-12).all()
            rel.append(np.abs(q - q0)[:, np.abs(q0) > 0.05] / np.abs(q0[np.abs(q0) > 0.05]))
            phases.append(env.episode.phase.copy())
            clocks.append(td["clock"].numpy())
            assert not np.any(env.physics.arrays.qvel)
            assert (td["step_count"] == 0).all()
            # The walker stands upright at the stand pose's height above the spawn ground.
            np.testing.assert_allclose(
                td["body_height"].flatten().numpy(), env.stand.root_height + env.episode.ground_z, atol=1e-5
            )
        xy, yaw, rel = np.concatenate(xy), np.concatenate(yaw), np.concatenate(rel)
        phases, clocks = np.concatenate(phases), np.concatenate(clocks)
        assert (np.abs(xy) <= 2.5).all() and np.abs(xy).max() > 2.0
        assert (np.abs(yaw) <= np.pi + 1e-9).all()
        assert yaw.min() < -2.5 and yaw.max() > 2.5
        assert rel.max() > 0.015 and rel.max() <= 0.02 + 1e-9  # the noise spans +-2 % of q0
        assert set(phases.tolist()) == allowed_phases
        expected = np.stack([np.sin(2 * np.pi * phases / period), np.cos(2 * np.pi * phases / period)], -1)
        np.testing.assert_allclose(clocks, expected, atol=1e-6)
    finally:
        env.close()


def test_randomization_can_be_switched_off():
    rand = RandomizationConfig(spawn_xy=0.0, spawn_yaw=0.0, joint_fraction=0.0, initial_phase=[0.5])
    env = FootstepEnv(EnvConfig(num_envs=3, randomization=rand), seed=0)
    try:
        env.reset()
        hm = env.hm
        qpos = env.physics.arrays.qpos
        np.testing.assert_array_equal(qpos[:, hm.root_qpos_adr : hm.root_qpos_adr + 2], 0.0)
        np.testing.assert_allclose(heading_yaw(env), 0.0, atol=1e-12)
        np.testing.assert_array_equal(qpos[:, hm.joint_qpos_adr], np.broadcast_to(env.stand.joints, (3, 56)))
        assert (env.episode.phase == env.clock.period // 2).all()
    finally:
        env.close()


# -- targets and the footsteps observation ----------------------------------------------------


def _check_targets(env, td):
    hm, ep = env.hm, env.episode
    t1, t2 = current_targets(ep.footsteps, ep.index)
    root = env.physics.arrays.xpos[:, hm.root_body]
    yaw = heading_yaw(env)
    for i, d in enumerate(env.physics.datas):
        # The markers sit at T1 and T2, turned to their yaw.
        np.testing.assert_allclose(d.mocap_pos[hm.marker_mocap], [t1[i, :3], t2[i, :3]], atol=1e-12)
        for m, t in zip(hm.marker_mocap, (t1[i], t2[i])):
            assert wrap(quat_yaw(d.mocap_quat[m]) - t[3]) == pytest.approx(0.0, abs=1e-9)
        # The footsteps observation is T1, T2 in the root's heading frame.
        c, s = math.cos(yaw[i]), math.sin(yaw[i])
        expected = []
        for t in (t1[i], t2[i]):
            dx, dy = t[0] - root[i, 0], t[1] - root[i, 1]
            expected += [c * dx + s * dy, -s * dx + c * dy, t[2] - root[i, 2], wrap(t[3] - yaw[i])]
        obs = td["footsteps"][i].double().numpy()
        np.testing.assert_allclose(obs[[0, 1, 2, 4, 5, 6]], np.array(expected)[[0, 1, 2, 4, 5, 6]], atol=1e-5)
        for j in (3, 7):
            assert wrap(obs[j] - expected[j]) == pytest.approx(0.0, abs=1e-5)


def test_targets_markers_and_footsteps_observation(env):
    td = env.reset()
    _check_targets(env, td)
    td = step_holding(env, td, steps=4)
    _check_targets(env, td)


def test_first_target_is_under_the_stance_foot_and_walker_faces_its_heading(env):
    for _ in range(3):
        td = env.reset()
        hm, ep = env.hm, env.episode
        t1, _ = current_targets(ep.footsteps, ep.index)
        feet = env.physics.arrays.xpos[:, hm.foot_bodies]  # left, right
        toes = np.stack(
            [d.xpos[[hm.model.body("walker/ltoes").id, hm.model.body("walker/rtoes").id]] for d in env.physics.datas]
        )
        yaw = heading_yaw(env)
        for i in range(4):
            c, s = math.cos(yaw[i]), math.sin(yaw[i])
            to_local = lambda p: np.array([c * p[0] + s * p[1], -s * p[0] + c * p[1]])  # noqa
            lf, rf = to_local(feet[i, 0]), to_local(feet[i, 1])
            assert lf[1] > rf[1]  # left foot on the left of the heading
            assert to_local(toes[i, 0])[0] > lf[0]  # toes ahead: facing the heading
            # Phase 0 starts the right swing: the left foot holds footstep 0 (and vice versa).
            stance = 0 if ep.phase[i] < env.clock.period // 2 else 1
            dist = np.linalg.norm(feet[i, :, :2] - t1[i, :2], axis=-1)
            assert dist[stance] < 0.1 and dist[stance] < dist[1 - stance]
            side = 1.0 if stance == 0 else -1.0
            assert np.sign(float(td["footsteps"][i, 1])) == side


# -- stairs ------------------------------------------------------------------------------------


def _box_state(env, i):
    hm = env.hm
    d = env.physics.datas[i]
    pos, quat = d.mocap_pos[hm.box_mocap], d.mocap_quat[hm.box_mocap]
    top = pos[:, 2] + hm.box_half_size[:, 2]
    return pos, quat, top


def test_stairs_boxes_under_footsteps(stairs_env):
    env, hm = stairs_env, stairs_env.hm
    assert env.curriculum_frames == 0
    env.curriculum_frames = int(StairsCurriculum().end_frames) + 1
    seen_signs = set()
    try:
        for _ in range(3):
            td = env.reset()
            ep = env.episode
            assert (ep.mode == PLAN_MODES.index("stairs")).all()
            for i in range(env.cfg.num_envs):
                steps = ep.footsteps[i]
                rise = np.diff(steps[:, 2])
                np.testing.assert_allclose(np.abs(rise), 0.1, atol=1e-12)
                assert np.all(np.sign(rise) == np.sign(rise[0]))
                seen_signs.add(float(np.sign(rise[0])))
                assert steps[:, 2].min() == pytest.approx(0.0, abs=1e-12)
                pos, quat, top = _box_state(env, i)
                visible = pos[:, 2] > HIDDEN_Z / 2
                assert (top[~visible] < 0).all()  # hidden boxes are below the floor
                raised = steps[:, 2] > 1e-9
                assert visible.sum() == raised.sum()
                for k, step in enumerate(steps):
                    # Footstep xy inside each visible box's footprint (box frame).
                    inside = []
                    for b in np.flatnonzero(visible):
                        by = quat_yaw(quat[b])
                        c, s = math.cos(by), math.sin(by)
                        dx, dy = step[0] - pos[b, 0], step[1] - pos[b, 1]
                        lx, ly = c * dx + s * dy, -s * dx + c * dy
                        half = hm.box_half_size[b]
                        if abs(lx) <= half[0] + 1e-9 and abs(ly) <= half[1] + 1e-9:
                            inside.append(b)
                    if raised[k]:
                        assert len(inside) == 1, (i, k, inside)
                        assert top[inside[0]] == pytest.approx(step[2], abs=1e-9)
                    else:
                        assert not inside, (i, k)  # floor-level footsteps are on the floor
                # The walker spawns on footstep 0's ground and stands there.
                assert ep.ground_z[i] == pytest.approx(steps[0, 2])
                assert float(td["body_height"][i]) == pytest.approx(steps[0, 2] + env.stand.root_height, abs=1e-6)
            td = step_holding(env, td, steps=5)
            assert not td["done"].any()
            np.testing.assert_allclose(env.physics.contacts.ground_z, env.episode.footsteps[:, 0, 2], atol=0.01)
            _check_targets(env, td)
        assert seen_signs == {-1.0, 1.0}  # ascending and descending both drawn
        # Back at the curriculum start the plans are flat again and every box is hidden.
        env.curriculum_frames = 0
        env.reset()
        assert (env.episode.mode == PLAN_MODES.index("forward")).all()
        for i in range(env.cfg.num_envs):
            _, _, top = _box_state(env, i)
            assert (top < 0).all()
    finally:
        env.curriculum_frames = 0
