"""The learning signal: the parts whose bugs would quietly ruin training and still pass the rest.

Each test names the mutation it exists to catch (issue 10, item 0): targets that never advance,
grf/spd indicators swapped in the env's reward state, a flipped PPO objective, a RunningMeanStd
merge without its delta^2 term, a return normalizer that never resets at done, the radius
boundary. (Table 8.1's legs and the decoder's zero variances: test_evaluate.py and
test_decoder_checkpoint.py.)
"""

from __future__ import annotations

import math
from pathlib import Path

import mujoco
import numpy as np
import pytest
import torch
from tensordict import TensorDict

from footsteps.envs.config import EnvConfig, RandomizationConfig, RewardConfig, TaskConfig
from footsteps.envs.footstep_env import FootstepEnv
from footsteps.learners.normalization import ObservationNorm, ReturnNormalizer, RunningMeanStd
from footsteps.rewards import terms as T
from footsteps.task.planner import PlannerConfig
from footsteps.task.targets import TargetConfig, advance_targets, current_targets

NO_RANDOMIZATION = RandomizationConfig(spawn_xy=0.0, spawn_yaw=0.0, joint_fraction=0.0, initial_phase=[0.0])


def stand_action(env: FootstepEnv) -> torch.Tensor:
    return torch.as_tensor(np.tile(env.stand_targets(), (env.cfg.num_envs, 1)), dtype=torch.float32)


@pytest.fixture(scope="module")
def forward_env():
    task = TaskConfig(planner=PlannerConfig(mode_probs={"forward": 1.0}))
    reward = RewardConfig()
    reward.terms["balance"].weight = 0.1  # every term on, so each is checked below
    reward.terms["clearance"].weight = 0.1
    env = FootstepEnv(EnvConfig(num_envs=2, randomization=NO_RANDOMIZATION), task=task, reward=reward, seed=3)
    yield env
    env.close()


def _shift_walker(env: FootstepEnv, i: int, dxy: np.ndarray) -> None:
    """Move env i's walker rigidly by dxy in the plane (through qpos), keeping its pose."""
    data, adr = env.physics.datas[i], env.hm.root_qpos_adr
    data.qpos[adr : adr + 2] += dxy
    mujoco.mj_forward(env.hm.model, data)
    env.physics.arrays.xpos[i] = data.xpos  # the env reads positions from the batch arrays


def _markers(env, i):
    return env.physics.datas[i].mocap_pos[env.hm.marker_mocap].copy()


def test_holding_a_foot_on_t1_for_the_dwell_time_advances_the_targets(forward_env):
    env = forward_env
    td = env.reset()
    ep = env.episode
    assert (ep.index == 0).all() and (td["footsteps_reached"] == 0).all()
    for target in (1, 2):
        # Put the foot nearest to the next footstep onto it, through qpos.
        t1, t2 = current_targets(ep.footsteps, ep.index)
        assert (ep.index == target - 1).all()
        feet = env._sole_points()
        for i in range(env.cfg.num_envs):
            foot = np.argmin(np.linalg.norm(feet[i, :, :2] - t1[i, :2], axis=-1))
            _shift_walker(env, i, t1[i, :2] - feet[i, foot, :2])
            np.testing.assert_allclose(_markers(env, i), [t1[i, :3], t2[i, :3]], atol=1e-12)
        for step in range(env.dwell_steps):
            td["action"] = stand_action(env)
            td = env.step(td)["next"]
            assert not td["done"].any(), "the walker fell while holding the stand pose"
            if step < env.dwell_steps - 1:
                assert (ep.index == target - 1).all(), f"advanced after {step + 1} steps"
        assert (ep.index == target).all()
        assert (td["footsteps_reached"].squeeze(-1) == target).all()
        new_t1, new_t2 = current_targets(ep.footsteps, ep.index)
        for i in range(env.cfg.num_envs):
            np.testing.assert_allclose(_markers(env, i), [new_t1[i, :3], new_t2[i, :3]], atol=1e-12)
            np.testing.assert_allclose(new_t1[i], t2[i])  # T1 <- T2


def test_target_radius_boundary():
    target = np.zeros((2, 3))
    # One foot 0.199 m (inside) and 0.201 m (outside) from T1 horizontally; the other far away.
    feet = np.array([[[0.199, 0.0, 0.0], [5.0, 0.0, 0.0]], [[0.0, 0.201, 0.0], [5.0, 0.0, 0.0]]])
    index, dwell = np.zeros(2, dtype=int), np.zeros(2, dtype=int)
    radius = TargetConfig().radius  # the configured default, FACTS 4: 0.20 m
    _, dwell, _ = advance_targets(feet, target, index, dwell, 10, radius=radius, dwell_steps=3)
    assert dwell.tolist() == [1, 0]

    def hit(d):  # at the default target_radius
        state = {
            "foot_pos": torch.tensor([[[d, 0.0, 0.0], [5.0, 0.0, 0.0]]]),
            "target_1": torch.zeros(1, 4),
            "target_2": torch.zeros(1, 4),
            "root_pos": torch.zeros(1, 3),
        }
        return T.step(TensorDict(state, batch_size=[1]), hit_weight=1.0)

    assert float(hit(0.199)) == pytest.approx(math.exp(-0.199 / 0.25), rel=1e-5)
    assert float(hit(0.201)) == 0.0


def _sensor(model, data, suffix: str) -> float:
    for i in range(model.nsensor):
        if model.sensor(i).name.endswith(suffix):
            return float(data.sensordata[model.sensor_adr[i]])
    raise KeyError(suffix)


def _independent_state(
    env: FootstepEnv, i: int, action: np.ndarray, prev_action: np.ndarray, prev_torque: np.ndarray, ground_z: float
) -> dict:
    """Env i's reward state from MuJoCo's named objects, the clock and the plan, not the env's
    own reward-state code."""
    model, data = env.hm.model, env.physics.datas[i]
    side = ("l", "r")
    force = [sum(_sensor(model, data, f"sensor_touch_{s}{part}") for part in ("foot", "toes")) for s in side]
    speed, foot_pos = [], []
    for s in side:
        body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, f"walker/{s}foot")
        vel = np.zeros(6)
        mujoco.mj_objectVelocity(model, data, mujoco.mjtObj.mjOBJ_XBODY, body, vel, 0)
        speed.append(np.linalg.norm(vel[3:]))
        foot_pos.append(data.xpos[body] - [0, 0, env._sole_offset])
    root = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "walker/root")
    head = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "walker/head")
    # Heading: the root's rotation relative to the upright pose (pure yaw when upright).
    up = env.stand.root_quat
    q = data.xquat[root]
    rel = np.zeros(4)
    mujoco.mju_mulQuat(rel, q, up * [1, -1, -1, -1])
    phase = env.episode.phase[i : i + 1]
    standing = env.episode.standing[i : i + 1]
    grf_ind = np.where(standing[:, None], 1.0, env.clock.grf_indicator(phase))[0]
    t1, t2 = current_targets(env.episode.footsteps[i : i + 1], env.episode.index[i : i + 1])
    torque = np.array(
        [
            data.sensordata[model.sensor_adr[k] + j]
            for k in range(model.nsensor)
            if model.sensor(k).type == mujoco.mjtSensor.mjSENS_TORQUE
            for j in range(3)
        ]
    )
    state = {
        "foot_force": force,
        "foot_speed": speed,
        "grf_indicator": grf_ind,
        "spd_indicator": -grf_ind,
        "foot_pos": np.array(foot_pos),
        "root_pos": data.xpos[root],
        "root_quat": rel,
        "head_pos": data.xpos[head],
        "target_1": t1[0],
        "target_2": t2[0],
        "ground_z": ground_z,
        "body_weight": env.hm.body_weight,
        "action": action,
        "prev_action": prev_action,
        "torque": torque,
        "prev_torque": prev_torque,
        "com_pos": data.subtree_com[root],
        "root_vel": data.qvel[:3],  # the root's free joint: world-frame linear velocity first
    }
    return TensorDict(
        {k: torch.as_tensor(np.asarray(v), dtype=torch.float32).unsqueeze(0) for k, v in state.items()}, batch_size=[1]
    )


def test_reward_terms_match_the_term_functions_on_independently_derived_state(forward_env):
    env = forward_env
    td = env.reset()
    prev_action = env.episode.prev_action.copy()
    prev_torque = env.episode.prev_torque.copy()
    rng = np.random.default_rng(0)
    checked_phases = set()
    for _ in range(12):
        action = np.clip(env.stand_targets() + 0.05 * rng.standard_normal((2, 56)), -1, 1)
        td["action"] = torch.as_tensor(action, dtype=torch.float32)
        out = env.step(td)["next"]
        for i in range(env.cfg.num_envs):
            state = _independent_state(env, i, action[i], prev_action[i], prev_torque[i], env.episode.ground_z[i])
            checked_phases.add(tuple(state["grf_indicator"][0].sign().tolist()))
            for name, term in T.REWARD_TERMS.items():
                params = {"goal": env.stand.root_height} if name == "height" else {}
                expected = float(term(state, **params)[0])
                assert float(out["reward_terms", name][i]) == pytest.approx(expected, abs=2e-4), name
        prev_action = action.astype(np.float64)
        prev_torque = env.episode.prev_torque.copy()
        td = out
    # The steps covered a phase where the feet's indicators differ (a swing), so a swap shows.
    assert any(a != b for a, b in checked_phases)


def test_running_mean_std_matches_numpy_over_merged_batches():
    rng = np.random.default_rng(0)
    batches = [
        rng.normal(loc, scale, size=(n, 3))
        for loc, scale, n in ((0.0, 1.0, 50), (5.0, 0.1, 7), (-3.0, 4.0, 200), (1.0, 2.0, 1))
    ]
    rms = RunningMeanStd((3,), eps=1e-12)
    for b in batches:
        rms.update(torch.as_tensor(b))
    everything = np.concatenate(batches)
    np.testing.assert_allclose(rms.mean.numpy(), everything.mean(0), rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(rms.var.numpy(), everything.var(0), rtol=1e-6)
    assert float(rms.count) == pytest.approx(len(everything))


def test_observation_norm_follows_its_statistics_through_updates_loads_and_moves():
    """ObservationNorm caches mean and std per change of its statistics: each change (update,
    load_state_dict, a write through .data as weight syncs do, a dtype move) must show at once."""

    def expected(norm, x):
        mean, var = norm.stats.mean.to(x.dtype), norm.stats.var.to(x.dtype)
        return ((x - mean) / torch.sqrt(var + norm.eps)).clamp(-norm.clip, norm.clip)

    torch.manual_seed(0)
    norm, x = ObservationNorm(3), torch.randn(5, 3)
    torch.testing.assert_close(norm(x), expected(norm, x))  # the initial statistics: the identity
    for loc in (4.0, -2.0):
        norm.update(loc + 3 * torch.randn(64, 3))
        torch.testing.assert_close(norm(x), expected(norm, x), rtol=0, atol=0)
    other = ObservationNorm(3)
    other.update(10 + torch.randn(64, 3))
    norm.load_state_dict(other.state_dict())
    torch.testing.assert_close(norm(x), other(x), rtol=0, atol=0)
    assert norm(x).mean() < -5  # the loaded mean of ~10, not the cached one
    torch.testing.assert_close(norm(x.double()), expected(norm, x.double()), rtol=0, atol=0)
    norm.stats.mean.data.copy_(torch.tensor([1.0, 2.0, 3.0], dtype=torch.float64))  # a collector's weight sync
    torch.testing.assert_close(norm(x), expected(norm, x), rtol=0, atol=0)
    norm.to(torch.float32)  # the buffers become other tensors
    norm.update(torch.randn(64, 3))
    torch.testing.assert_close(norm(x), expected(norm, x), rtol=0, atol=0)


def test_return_normalizer_scales_by_the_std_of_hand_computed_discounted_returns():
    gamma = 0.9
    reward = torch.tensor([[1.0, 2.0, 3.0, 4.0, 5.0], [0.5, -1.0, 2.0, 0.0, 1.0]]).unsqueeze(-1)
    done = torch.zeros(2, 5, 1, dtype=torch.bool)
    done[0, 2] = True  # env 0's episode ends at t = 2: its return restarts at t = 3
    norm = ReturnNormalizer(gamma, clip=1e9, eps=0.0)
    scaled = norm(reward, done)
    returns = []
    for env in range(2):
        g, row = 0.0, []
        for t in range(5):
            g = gamma * g + float(reward[env, t])
            row.append(g)
            if done[env, t]:
                g = 0.0
        returns.append(row)
    returns = np.array(returns)
    assert returns[0, 3] == 4.0  # the reset shows
    # RunningMeanStd starts with count eps (1e-8) of mean 0, var 1: negligible here.
    std = np.sqrt(returns.reshape(-1).var())
    np.testing.assert_allclose(scaled.squeeze(-1).numpy(), reward.squeeze(-1).numpy() / std, rtol=1e-5)


def _trainer_and_batch(tmp_path, *extra):
    """The smoke trainer (2 envs) and a fixed batch of 2 x 32 one-step episodes rewarded +1 / -1
    alternately, so after GAE (and its normalization) the advantage has the reward's sign."""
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
        "algo.epochs=1",
        "algo.frames_per_batch=64",
        "algo.minibatch_size=64",
        "algo.target_kl=null",
        "algo.lr=1e-3",
        "resume=false",
        *extra,
    ]
    with initialize_config_dir(config_dir=conf, version_base="1.3"):
        cfg = OmegaConf.to_object(compose("config", overrides=overrides))
    trainer = Trainer(cfg, tmp_path / "run")
    torch.manual_seed(0)
    n_env, steps = 2, 32
    obs_size = trainer.env.observation_spec["observation"].shape[-1]
    data = TensorDict({"observation": torch.randn(n_env, steps, obs_size)}, batch_size=[n_env, steps])
    with torch.no_grad():
        trainer.policy(data)
    reward = torch.where(torch.arange(steps) % 2 == 0, 1.0, -1.0).expand(n_env, steps).unsqueeze(-1)
    ones = torch.ones(n_env, steps, 1, dtype=torch.bool)
    data.set(
        "next",
        TensorDict(
            {
                "observation": torch.randn(n_env, steps, obs_size),
                "reward": reward.clone(),
                "done": ones,
                "terminated": ones,
                "truncated": ~ones,
            },
            batch_size=[n_env, steps],
        ),
    )
    return trainer, data, reward


def test_one_ppo_update_raises_positive_and_lowers_negative_advantage_actions(tmp_path):
    """The trainer's own update (loss composition, signs, optimizer) on a fixed batch."""
    trainer, data, reward = _trainer_and_batch(tmp_path)
    try:
        key = trainer.learner.loss.tensor_keys.sample_log_prob
        assert key in data.keys()
        before = trainer.policy.get_dist(data).log_prob(data["action"]).detach()
        trainer.learner.update(data.clone(), stop=False)
        after = trainer.policy.get_dist(data).log_prob(data["action"]).detach()
    finally:
        trainer.close()
    change = (after - before).reshape(-1)
    positive = reward.reshape(-1) > 0
    assert change[positive].mean() > 0
    assert change[~positive].mean() < 0


@pytest.mark.parametrize("desired_kl, moves", [(1e-9, "down"), (10.0, "up")])
def test_kl_adaptive_lr_follows_the_kl_of_each_step(tmp_path, desired_kl, moves):
    """rsl_rl's schedule: every minibatch step whose KL is above 2 x desired divides the lr by
    1.5, below desired / 2 multiplies it; the lr is logged and kept in the checkpoint."""
    from footsteps.checkpoint import load_checkpoint

    trainer, data, _ = _trainer_and_batch(
        tmp_path, "algo.lr_schedule=kl_adaptive", f"algo.desired_kl={desired_kl}", "algo.epochs=3"
    )
    try:
        metrics = trainer.learner.update(data.clone(), stop=False)
        steps = int(metrics["loss/minibatch_steps"])
        expected = 1e-3 / 1.5**steps if moves == "down" else min(1e-2, 1e-3 * 1.5**steps)
        assert steps == 3
        assert metrics["loss/lr"] == pytest.approx(expected, rel=1e-9)
        state = load_checkpoint(trainer.save())
    finally:
        trainer.close()
    # resume loads the optimizer's state dict, param-group lr included
    assert state["learner"]["optimizer"]["param_groups"][0]["lr"] == pytest.approx(expected, rel=1e-9)


def test_policy_starts_at_the_action_offset_with_orthogonal_init():
    """SB3's ortho_init (head gain 0.01): the initial mean action is about 0 in every state, so
    a stand offset is held; PyTorch's default init gives a state-dependent posture instead."""
    from torchrl.data import Bounded

    from footsteps.learners.ppo.models import make_models

    spec = Bounded(-1.0, 1.0, shape=(56,))
    obs = TensorDict({"observation": 3 * torch.randn(512, 300)}, batch_size=[512])
    means = {}
    for ortho in (True, False):
        torch.manual_seed(0)
        actor, critic, _ = make_models(300, spec, [256, 256], "tanh", 0.15, ortho_init=ortho)
        with torch.no_grad():
            means[ortho] = actor(obs.clone())["loc"].abs().mean().item()
    assert means[True] < 0.02
    assert means[False] > 0.1
