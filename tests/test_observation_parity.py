"""Parity of the batched walker observables with dm_control's own (issue 2, item 3).

dm_control is the reference: its observables (`hm.walker.observables.<name>`) are evaluated on
`hm.physics`, a dm_control mjcf.Physics over the very MjModel the env steps. In dm_control
1.0.x `Observable.observation_callable` already wraps the raw callable with the observable's
corruptor (touch binarization, torque tanh scaling), which is what the composer observation
updater calls; the tests use it as is and check that the corruptors are set and do act.
"""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
import torch

from footsteps.envs.config import EnvConfig, TerminationConfig
from footsteps.envs.footstep_env import FootstepEnv
from footsteps.sim.model import WALKER_OBSERVABLES
from footsteps.sim.observations import SimArrays, body_linear_velocity, walker_observations

TOL = 1e-6
NUM_ENVS = 4
EXPECTED_SIZES = {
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
}


@pytest.fixture(scope="module")
def env():
    # Self-collision termination off: random actions must not end episodes, the states are
    # what matters here. Falls still end episodes; the tests only read the states.
    cfg = EnvConfig(num_envs=NUM_ENVS, termination=TerminationConfig(self_collision=False))
    env = FootstepEnv(cfg, seed=123)
    yield env
    env.close()


@pytest.fixture(scope="module")
def hm(env):
    return env.hm


def dm_control_observations(hm) -> dict[str, np.ndarray]:
    """dm_control's observables on hm.physics (corruptors included), each flattened."""
    out = {}
    for name in WALKER_OBSERVABLES:
        obs = getattr(hm.walker.observables, name)
        # observation_callable applies obs.corruptor itself (dm_control composer base.py).
        value = np.asarray(obs.observation_callable(hm.physics, None)(), dtype=float)
        out[name] = value.reshape(-1)
    return out


def test_dm_control_corrupts_touch_and_torque_only(hm):
    corrupted = {n for n in WALKER_OBSERVABLES if getattr(hm.walker.observables, n).corruptor is not None}
    assert corrupted == {"sensors_touch", "sensors_torque"}
    touch = hm.walker.observables.sensors_touch.corruptor
    torque = hm.walker.observables.sensors_torque.corruptor
    np.testing.assert_array_equal(touch(np.array([0.0, 1e-3, 2e-3, 50.0]), random_state=None), [0.0, 0.0, 1.0, 1.0])
    np.testing.assert_allclose(
        torque(np.array([-90.0, 0.0, 30.0]), random_state=None), np.tanh(np.array([-3.0, 0.0, 1.0]))
    )


def ours_on(hm, data) -> dict[str, np.ndarray]:
    arrays = SimArrays.empty(hm, 1)
    arrays.gather(0, data)
    return {k: v[0] for k, v in walker_observations(hm, arrays).items()}


def assert_parity(hm, ours: dict, ref: dict, tol: float = TOL, where: str = ""):
    assert list(ours) == list(WALKER_OBSERVABLES)
    for name in WALKER_OBSERVABLES:
        assert ours[name].shape == (EXPECTED_SIZES[name],), (name, ours[name].shape)
        assert ref[name].shape == ours[name].shape, (name, ref[name].shape)
        np.testing.assert_allclose(
            ours[name], ref[name], rtol=0, atol=tol, err_msg=f"{name} differs from dm_control {where}"
        )


def load_state(hm, qpos, qvel, act, ctrl, mocap_pos=None, mocap_quat=None):
    """Write a state into dm_control's physics and recompute everything (mj_forward)."""
    data = hm.physics.data.ptr
    mujoco.mj_resetData(hm.model, data)
    data.qpos[:] = qpos
    data.qvel[:] = qvel
    data.act[:] = act
    data.ctrl[:] = ctrl
    if mocap_pos is not None:
        data.mocap_pos[:] = mocap_pos
        data.mocap_quat[:] = mocap_quat
    hm.physics.forward()
    return data


def random_state(hm, rng):
    m = hm.model
    qpos = m.qpos0.copy()
    low, high = hm.joint_range.T
    qpos[hm.joint_qpos_adr] = rng.uniform(low, high)
    adr = hm.root_qpos_adr
    qpos[adr : adr + 3] = [*rng.uniform(-2, 2, 2), rng.uniform(0.2, 1.3)]
    quat = rng.normal(size=4)
    qpos[adr + 3 : adr + 7] = quat / np.linalg.norm(quat)
    qvel = rng.normal(0.0, 2.0, m.nv)
    act = rng.uniform(-1, 1, m.na)
    ctrl = rng.uniform(-1, 1, m.nu)
    return qpos, qvel, act, ctrl


def hold_action(env) -> torch.Tensor:
    """Joint targets that hold each env's current joint angles."""
    hm = env.hm
    low, high = hm.joint_range.T
    q = env.physics.arrays.qpos[:, hm.joint_qpos_adr]
    return torch.as_tensor(np.clip((2 * q - (high + low)) / (high - low), -1, 1), dtype=torch.float32)


def noise(rng, scale) -> torch.Tensor:
    return torch.as_tensor(rng.uniform(-scale, scale, (NUM_ENVS, 56)), dtype=torch.float32)


# -- dm_control's observables match ours on the same states -----------------------------------


def test_random_states_match_dm_control(hm):
    rng = np.random.default_rng(0)
    touched, raw_touch_seen, torque_scaled = False, False, False
    for k in range(12):
        data = load_state(hm, *random_state(hm, rng))
        ours, ref = ours_on(hm, data), dm_control_observations(hm)
        assert_parity(hm, ours, ref, where=f"(random state {k})")
        # Our touch really is binarized, our torque really tanh-scaled.
        raw_touch = data.sensordata[hm.touch_adr]
        assert set(np.unique(ours["sensors_touch"])) <= {0.0, 1.0}
        np.testing.assert_array_equal(ours["sensors_touch"], (raw_touch > 1e-3).astype(float))
        raw_torque = data.sensordata[hm.torque_adr]
        np.testing.assert_allclose(ours["sensors_torque"], np.tanh(2 * raw_torque / 60), atol=1e-12)
        assert np.all(np.abs(ours["sensors_torque"]) < 1)
        touched |= ours["sensors_touch"].any()
        raw_touch_seen |= bool(np.any((raw_touch > 1e-3) & (np.abs(raw_touch - 1) > 1e-3)))
        torque_scaled |= bool(np.abs(ours["sensors_torque"] - raw_torque).max() > 1e-3)
        # dm_control's side is binary too: the parity covers the corrupted values.
        assert set(np.unique(ref["sensors_touch"])) <= {0.0, 1.0}
    # The random states exercise the corruptors (some limb is under the floor in most).
    assert touched and raw_touch_seen and torque_scaled


def test_stepped_states_match_dm_control(env, hm):
    """States reached by stepping with random actions: feet on the floor, torques nonzero."""
    rng = np.random.default_rng(1)
    td = env.reset()
    touched = np.zeros(10, dtype=bool)
    torque_nonzero = False
    for step in range(16):
        td["action"] = (0.6 * hold_action(env) + noise(rng, 0.4)).clamp(-1, 1)
        td = env.step(td)["next"]
        if step % 3 != 2:
            continue
        for i, d in enumerate(env.physics.datas):
            data = load_state(hm, d.qpos, d.qvel, d.act, d.ctrl, d.mocap_pos, d.mocap_quat)
            ours, ref = ours_on(hm, data), dm_control_observations(hm)
            assert_parity(hm, ours, ref, where=f"(env {i}, step {step})")
            touched |= ours["sensors_touch"] > 0
            torque_nonzero |= bool(np.abs(ours["sensors_torque"]).max() > 1e-3)
        if td["done"].any():
            td = env.reset(td.set("_reset", td["done"].clone()))
    # Both feet's sole sensors touched the floor at some point, and torques were nonzero.
    feet = [list(hm.touch_adr).index(a) for a in hm.foot_touch_adr[:, 0]]
    assert touched[feet].all() and torque_nonzero


def dm_control_control_step(hm, snapshot, action):
    """One control step the way dm_control's locomotion tasks take it, from `snapshot`.

    Task.before_step calls walker.apply_action (a binding write to ctrl, which marks the
    mjcf.Physics dirty), composer runs physics.step() once per substep (legacy step:
    mj_step2 then mj_step1), and the observables read afterwards trigger physics.forward().
    """
    mujoco.mj_copyData(hm.physics.data.ptr, hm.model, snapshot)
    hm.walker.apply_action(hm.physics, np.asarray(action, dtype=float), None)
    assert hm.physics.is_dirty
    for _ in range(hm.control_substeps):
        hm.physics.step()
    return dm_control_observations(hm)


def test_env_step_matches_dm_control_control_step(env, hm):
    """From the same state and action, the env's control step and dm_control's give the same
    state and the same 13 observables, acceleration-stage sensors included."""
    rng = np.random.default_rng(2)
    td = env.reset()
    snapshot = [mujoco.MjData(hm.model) for _ in range(NUM_ENVS)]
    for k in range(6):
        for i, d in enumerate(env.physics.datas):
            mujoco.mj_copyData(snapshot[i], hm.model, d)
        action = (0.7 * hold_action(env) + noise(rng, 0.3)).clamp(-1, 1)
        td["action"] = action
        out = env.step(td)["next"]
        for i in range(NUM_ENVS):
            ref = dm_control_control_step(hm, snapshot[i], action[i].double().numpy())
            np.testing.assert_array_equal(env.physics.datas[i].qpos, hm.physics.data.qpos)
            np.testing.assert_array_equal(env.physics.datas[i].qvel, hm.physics.data.qvel)
            np.testing.assert_array_equal(env.physics.datas[i].act, hm.physics.data.act)
            ours = {n: v[i] for n, v in walker_observations(hm, env.physics.arrays).items()}
            assert_parity(hm, ours, ref, where=f"(env {i} after control step {k})")
            for name in WALKER_OBSERVABLES:  # the float32 outputs
                np.testing.assert_allclose(
                    out[name][i].numpy(), ref[name], rtol=1e-6, atol=1e-6, err_msg=f"{name}, env {i}, step {k}"
                )
        td = out
        if td["done"].any():
            td = env.reset(td.set("_reset", td["done"].clone()))


def test_acceleration_sensors_describe_the_new_state(env, hm):
    """After a control step every entry, touch, torque and accelerometer included, equals a
    fresh mj_forward of the new state. Without the extra acceleration stage they would be
    one substep stale (what a bare legacy Physics.step leaves in sensordata)."""
    rng = np.random.default_rng(4)
    td = env.reset()
    stale_seen = False
    for _ in range(3):
        d0 = env.physics.datas[0]
        snapshot = mujoco.MjData(hm.model)
        mujoco.mj_copyData(snapshot, hm.model, d0)
        td["action"] = (hold_action(env) + noise(rng, 0.2)).clamp(-1, 1)
        td = env.step(td)["next"]
        d = env.physics.datas[0]
        stepped = {n: v[0] for n, v in walker_observations(hm, env.physics.arrays).items()}
        # A full copy (solver warm start included), then mj_forward on it.
        fresh = mujoco.MjData(hm.model)
        mujoco.mj_copyData(fresh, hm.model, d)
        mujoco.mj_forward(hm.model, fresh)
        forward = ours_on(hm, fresh)
        for name in WALKER_OBSERVABLES:
            np.testing.assert_allclose(stepped[name], forward[name], atol=1e-9, err_msg=name)
        # The stale values a bare legacy step leaves behind really differ.
        bare = mujoco.MjData(hm.model)
        mujoco.mj_copyData(bare, hm.model, snapshot)
        bare.ctrl[:] = d.ctrl
        mujoco.mj_step2(hm.model, bare)
        mujoco.mj_step(hm.model, bare, hm.control_substeps - 1)
        mujoco.mj_step1(hm.model, bare)
        np.testing.assert_array_equal(bare.qpos, d.qpos)
        stale = bare.sensordata[hm.accelerometer_adr]
        stale_seen |= bool(np.abs(stale - stepped["sensors_accelerometer"]).max() > 1e-6)
    assert stale_seen


def test_reusing_the_acceleration_stage_is_bit_identical_to_mj_step2(hm):
    """PhysicsBatch skips mj_step2's second constraint solve (only act_dot depends on ctrl);
    over falls, contacts and random targets the states stay exactly those of plain mj_step2."""
    from footsteps.sim.batch import PhysicsBatch, ctrl_only_sets_act_dot

    assert ctrl_only_sets_act_dot(hm.model)
    fast, plain = PhysicsBatch(hm, 2, num_threads=1), PhysicsBatch(hm, 2, num_threads=1)
    plain._reuse_acceleration = False
    rng = np.random.default_rng(5)
    for batch in (fast, plain):
        for d in batch.datas:
            d.qpos[:] = hm.physics.data.qpos  # the walker's spawn pose, falling from there
            mujoco.mj_forward(hm.model, d)
    for _ in range(40):
        ctrl = rng.uniform(-1, 1, (2, hm.num_actuators))
        fast.step(ctrl)
        plain.step(ctrl)
    for a, b in zip(fast.datas, plain.datas):
        assert a.ncon > 0
        for field in ("qpos", "qvel", "act", "sensordata", "efc_force"):
            np.testing.assert_array_equal(getattr(a, field), getattr(b, field), err_msg=field)
    fast.close()
    plain.close()


def test_acceleration_reuse_is_off_where_ctrl_drives_the_force():
    from footsteps.sim.batch import ctrl_only_sets_act_dot

    xml = """<mujoco><worldbody><body><joint name="j"/><geom size="0.1"/></body></worldbody>
    <actuator>{}</actuator></mujoco>"""
    motor = mujoco.MjModel.from_xml_string(xml.format('<motor joint="j"/>'))
    early = mujoco.MjModel.from_xml_string(
        xml.format('<general joint="j" dyntype="filter" dynprm="0.03" actearly="true"/>')
    )
    filtered = mujoco.MjModel.from_xml_string(xml.format('<position joint="j" kp="1" timeconst="0.03"/>'))
    assert not ctrl_only_sets_act_dot(motor)
    assert not ctrl_only_sets_act_dot(early)
    assert ctrl_only_sets_act_dot(filtered)


# -- end to end: the env's outputs are the observables of its own MjData ----------------------


def fresh_observations(env) -> dict[str, np.ndarray]:
    arrays = SimArrays.empty(env.hm, env.cfg.num_envs)
    for i, d in enumerate(env.physics.datas):
        arrays.gather(i, d)
    return walker_observations(env.hm, arrays)


def test_reset_and_step_outputs_are_walker_observations_of_own_mjdata(env):
    td = env.reset()
    for name, value in fresh_observations(env).items():
        assert td[name].dtype == torch.float32
        np.testing.assert_allclose(td[name].numpy(), value, rtol=1e-6, atol=1e-6, err_msg=name)
    for _ in range(3):
        td["action"] = hold_action(env)
        out = env.step(td)["next"]
        for name, value in fresh_observations(env).items():
            np.testing.assert_allclose(out[name].numpy(), value, rtol=1e-6, atol=1e-6, err_msg=name)
        td = out


def test_body_linear_velocity_matches_mujoco_object_velocity(env, hm):
    """The foot speed used by the spd reward: body-origin velocity from MuJoCo's cvel."""
    rng = np.random.default_rng(3)
    for _ in range(4):
        data = load_state(hm, *random_state(hm, rng))
        arrays = SimArrays.empty(hm, 1)
        arrays.gather(0, data)
        bodies = np.array([*hm.foot_bodies, hm.head_body])
        ours = body_linear_velocity(arrays, bodies, hm.root_body)[0]
        ref = np.zeros((len(bodies), 6))
        for j, b in enumerate(bodies):
            mujoco.mj_objectVelocity(hm.model, data, mujoco.mjtObj.mjOBJ_XBODY, int(b), ref[j], 0)
        np.testing.assert_allclose(ours, ref[:, 3:], rtol=0, atol=1e-6)
