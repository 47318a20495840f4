"""Mirror maps (derived from the model) and the mirror-symmetry loss (algo.mirror_coef)."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
import torch

from footsteps.envs.config import EnvConfig, TaskConfig
from footsteps.envs.footstep_env import FootstepEnv
from footsteps.learners.mirror import WORLD_MIRROR, MirrorLoss, MirrorMaps
from footsteps.sim.model import WALKER_OBSERVABLES
from footsteps.task.phase import PhaseConfig
from footsteps.task.planner import PlannerConfig

KEYS = [*WALKER_OBSERVABLES, "clock", "footsteps"]
# Contact-force driven entries: the model's few-mm asymmetry moves contact forces most.
LOOSE = {
    "joints_vel",
    "sensors_accelerometer",
    "sensors_gyro",
    "sensors_velocimeter",
    "sensors_torque",
    "sensors_touch",
}
# 2 * (0.75 + 0.36) / 0.03 = 74 steps per cycle: even, so half a cycle is a whole phase shift.
EVEN_CLOCK = PhaseConfig(swing_duration=0.75, stance_duration=0.36)


@pytest.fixture(scope="module")
def env():
    task = TaskConfig(planner=PlannerConfig(mode_probs={"forward": 1.0}), phase=EVEN_CLOCK)
    env = FootstepEnv(EnvConfig(num_envs=2, num_threads=1), task=task, seed=2)
    yield env
    env.close()


@pytest.fixture(scope="module")
def maps(env):
    return MirrorMaps(env.hm)


def test_mirror_of_mirror_is_the_identity(env, maps):
    obs = maps.observation(KEYS)
    assert len(obs) == env.observation_spec["joints_pos"].shape[-1] * 3 + sum(
        env.observation_spec[k].shape[-1] for k in KEYS[3:]
    )
    x = torch.randn(5, len(obs), dtype=torch.float64)
    torch.testing.assert_close(obs(obs(x)), x)
    a = torch.rand(5, 56, dtype=torch.float64) * 2 - 1
    torch.testing.assert_close(maps.action(maps.action(a)), a)
    # Not the identity itself, and left/right joints swap.
    names = maps.joint_names
    k = names.index("lfemurrx")
    assert maps.joints.index[names.index("rfemurrx")] == k and maps.joints.sign[k] == 1
    assert maps.joints.sign[names.index("lfemurrz")] == -1  # yaw flips
    assert maps.joints.index[names.index("lowerbackrz")] == names.index("lowerbackrz")


def _quat_of(mat):
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, mat.reshape(-1))
    return q


def mirror_env(env, maps, src: int, dst: int) -> None:
    """Put env dst into the mirror image of env src: physics state, plan, phase, task state."""
    hm, ep = env.hm, env.episode
    a, b = env.physics.datas[src], env.physics.datas[dst]
    adr, dof = hm.root_qpos_adr, hm.root_dof_adr
    root_reflection = maps.reflection_in("body", hm.root_body)
    b.qpos[:] = a.qpos
    b.qpos[adr : adr + 3] = WORLD_MIRROR @ a.qpos[adr : adr + 3]
    rot = np.zeros(9)
    mujoco.mju_quat2Mat(rot, a.qpos[adr + 3 : adr + 7])
    b.qpos[adr + 3 : adr + 7] = _quat_of(WORLD_MIRROR @ rot.reshape(3, 3) @ root_reflection)
    b.qpos[hm.joint_qpos_adr] = maps.joints(a.qpos[hm.joint_qpos_adr])
    b.qvel[:] = a.qvel
    b.qvel[dof : dof + 3] = WORLD_MIRROR @ a.qvel[dof : dof + 3]
    b.qvel[dof + 3 : dof + 6] = -root_reflection @ a.qvel[dof + 3 : dof + 6]  # local, pseudo
    b.qvel[hm.joint_dof_adr] = maps.joints(a.qvel[hm.joint_dof_adr])
    b.act[hm.act_adr] = maps.action(a.act[hm.act_adr])
    b.ctrl[:] = maps.action(a.ctrl)
    plan = ep.footsteps[src].copy()
    plan[:, 1] *= -1
    plan[:, 3] *= -1
    ep.footsteps[dst] = plan
    for name in ("index", "dwell", "standing", "mode", "step_count", "reached"):
        getattr(ep, name)[dst] = getattr(ep, name)[src]
    ep.phase[dst] = (ep.phase[src] + env.clock.period // 2) % env.clock.period
    ep.ground_z[dst] = ep.ground_z[src]
    ep.prev_action[dst] = maps.action(ep.prev_action[src])
    torque = maps.observable("sensors_torque")
    ep.prev_torque[dst] = torque(ep.prev_torque[src])
    mujoco.mj_forward(hm.model, b)
    env.physics._after_change([dst])
    env._move_markers(np.arange(env.cfg.num_envs) == dst)


def _observations(env):
    return env._observe()[0]  # walker and task observations of the current state


def test_mirrored_rollout_keeps_mirrored_observations(env, maps):
    """Env 1 starts in the mirror image of env 0 (state and plan) and is stepped with the mirror
    of env 0's actions for 12 control steps. The model is only nearly symmetric: its arms mirror
    to within 2.6 mm at the zero pose, and humerusrz's range is not mirrored (-1.1..1.571 rad on
    both sides), so that joint is held at angle 0, which mirrors into range. Measured here:
    position-level entries stay within 0.023 (relative to max(1, |value|)); velocity-level ones
    drift further through the foot contacts (joint velocities 0.54, accelerometer 0.74, gyro 0.32;
    a touch sensor flips), so they are held to 1.0 only, which still catches a wrong sign of a
    large entry only loosely. A wrong map of any position-level entry fails the 0.05 bound."""
    assert env.clock.period % 2 == 0
    hm = env.hm
    unmirrored = np.flatnonzero(np.abs(maps.action.offset) > 1e-9)
    assert [maps.joint_names[k] for k in unmirrored] == ["lhumerusrz", "rhumerusrz"]
    low, high = hm.joint_range.T
    zero_angle = -(high + low) / (high - low)  # the normalized target of angle 0
    td = env.reset()
    d = env.physics.datas[0]
    d.qpos[hm.joint_qpos_adr[unmirrored]] = 0.0
    d.act[hm.act_adr[unmirrored]] = d.ctrl[unmirrored] = zero_angle[unmirrored]
    mujoco.mj_forward(hm.model, d)
    env.physics._after_change([0])
    mirror_env(env, maps, 0, 1)
    worst = {}

    def compare():
        obs = _observations(env)
        for key in KEYS:
            err = np.abs(obs[key][1] - maps.observable(key)(obs[key][0])).max()
            worst[key] = max(worst.get(key, 0.0), err / max(1.0, np.abs(obs[key][0]).max()))

    compare()
    assert max(worst[k] for k in KEYS if k not in LOOSE) < 3e-3  # the model's own asymmetry
    rng = np.random.default_rng(0)
    for _ in range(12):
        a = np.clip(env.stand_targets() + 0.05 * rng.standard_normal(56), -1, 1)
        a[unmirrored] = zero_angle[unmirrored]
        td["action"] = torch.as_tensor(np.stack([a, maps.action(a)]), dtype=torch.float32)
        td = env.step(td)["next"]
        assert not td["done"].any()
        compare()
    for key, err in worst.items():
        assert err < (1.0 + 1e-6 if key in LOOSE else 0.05), (key, err, worst)
    # The reward terms that read positions are mirror-invariant: equal in both envs.
    for name in ("height", "upper", "orient", "step"):
        assert float(td["reward_terms", name][0]) == pytest.approx(float(td["reward_terms", name][1]), abs=0.05)


def test_mirror_loss_is_zero_for_an_equivariant_policy_and_trains_towards_it(maps):
    obs_map = maps.observation(KEYS)
    n = len(obs_map)
    net = torch.nn.Sequential(torch.nn.Linear(n, 32), torch.nn.Tanh(), torch.nn.Linear(32, 56)).double()
    loss = MirrorLoss(maps, KEYS, net)
    obs = torch.randn(64, n, dtype=torch.float64)
    from tensordict import TensorDict

    batch = TensorDict({"observation": obs}, batch_size=[64])
    # Symmetrized: f(x) = (g(x) + A g(M x)) / 2 with the affine action map A is exactly equivariant.
    a = maps.action

    def symmetric(x):
        return 0.5 * (net(x) + a(net(obs_map(x))))

    assert MirrorLoss(maps, KEYS, symmetric)(batch).detach().item() < 1e-20
    first = loss(batch).detach().item()
    opt = torch.optim.Adam(net.parameters(), lr=1e-2)
    for _ in range(50):
        opt.zero_grad()
        value = loss(batch)
        value.backward()
        opt.step()
    assert first > 0 and loss(batch).detach().item() < 0.2 * first


def test_trainer_adds_the_mirror_loss(tmp_path):
    from pathlib import Path

    from hydra import compose, initialize_config_dir
    from omegaconf import OmegaConf

    from footsteps.config import register_configs
    from footsteps.training.loop import Trainer

    register_configs()
    conf = str(Path(__file__).resolve().parents[1] / "conf")
    overrides = [
        "experiment=smoke",
        "logger=none",
        "env.num_envs=2",
        "env.num_threads=1",
        "torch_threads=1",
        "algo.frames_per_batch=64",
        "algo.minibatch_size=32",
        "algo.total_frames=64",
        "algo.mirror_coef=0.5",
        "resume=false",
    ]
    with initialize_config_dir(config_dir=conf, version_base="1.3"):
        cfg = OmegaConf.to_object(compose("config", overrides=overrides))
    trainer = Trainer(cfg, tmp_path / "run")
    try:
        metrics = trainer.train(False)
    finally:
        trainer.close()
    assert metrics["loss/mirror"] > 0


def test_decoder_mirror_loss_compares_decoded_joint_targets(tmp_path, maps):
    from tensordict import TensorDict

    from footsteps.decoders import LowLevelDecoder
    from footsteps.decoders.testing import write_mocapact_checkpoint

    path, _ = write_mocapact_checkpoint(tmp_path / "m.ckpt", embed_size=4)
    decoder = LowLevelDecoder.from_checkpoint(path, max_latent=3.0)
    obs_map = maps.observation(KEYS)
    proprio_map = maps.observation(list(decoder.in_keys))
    assert len(proprio_map) == 205
    torch.manual_seed(0)
    net = torch.nn.Linear(len(obs_map), 4)
    loss = MirrorLoss(maps, KEYS, net, decoder)
    batch = TensorDict(
        {"observation": torch.randn(16, len(obs_map)), "decoder_proprio": torch.randn(16, 205)}, batch_size=[16]
    )
    value = loss(batch)
    value.backward()
    assert value > 0 and net.weight.grad.abs().sum() > 0  # gradients reach the policy
    assert all(p.grad is None for p in decoder.decoder.parameters())  # the decoder stays frozen
    # By hand: decoded targets on mirrored inputs against the mirror of decoded targets.
    with torch.no_grad():
        obs, proprio = batch["observation"], batch["decoder_proprio"]
        plain = decoder.decoder(proprio, net(obs).clamp(-3, 3))
        mirrored = decoder.decoder(proprio_map(proprio), net(obs_map(obs)).clamp(-3, 3))
        expected = (mirrored - maps.action(plain)).square().mean()
    assert value.detach().item() == pytest.approx(float(expected), rel=1e-5)
