"""PPO's advantages, value targets and trust region (issue 18): the exact KL, its early stop, the
std floor and the normalizer's warm start. Each GAE test exists to catch one mutation: gamma and
lambda swapped, or `truncated` read as the terminated key (bootstrapping from falls)."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch
from tensordict import TensorDict

from footsteps.learners.ppo.kl import gaussian_kl

CONF = str(Path(__file__).resolve().parents[1] / "conf")


def make_config(*extra):
    from hydra import compose, initialize_config_dir
    from omegaconf import OmegaConf

    from footsteps.config import register_configs

    register_configs()
    overrides = [
        "experiment=smoke",
        "logger=none",
        "env.num_envs=2",
        "env.num_threads=1",
        "torch_threads=1",
        "algo.normalize_rewards=false",
        "resume=false",
        *extra,
    ]
    with initialize_config_dir(config_dir=CONF, version_base="1.3"):
        return OmegaConf.to_object(compose("config", overrides=overrides))


@pytest.fixture(scope="module")
def env():
    from footsteps.rollouts.env import make_env

    env = make_env(make_config(), seed=0)
    yield env
    env.close()


def make_learner(env, *extra):
    from footsteps.learners import make_learner

    torch.manual_seed(0)
    return make_learner(make_config(*extra), env)


def fixed_batch(learner, env, steps=4, seed=1):
    """[2 envs, steps] of random observations acted on by the learner's policy; env 0's step 1
    terminated (a fall), env 1's step 1 truncated (the step limit)."""
    g = torch.Generator().manual_seed(seed)
    size = env.observation_spec["observation"].shape[-1]
    n = 2
    data = TensorDict({"observation": torch.randn(n, steps, size, generator=g)}, batch_size=[n, steps])
    with torch.no_grad():
        learner.policy(data)
    terminated = torch.zeros(n, steps, 1, dtype=torch.bool)
    truncated = torch.zeros(n, steps, 1, dtype=torch.bool)
    terminated[0, 1] = True
    truncated[1, 1] = True
    data.set(
        "next",
        TensorDict(
            {
                "observation": torch.randn(n, steps, size, generator=g),
                "reward": torch.randn(n, steps, 1, generator=g),
                "terminated": terminated,
                "truncated": truncated,
                "done": terminated | truncated,
            },
            batch_size=[n, steps],
        ),
    )
    return data


def values(learner, observation):
    with torch.no_grad():
        return learner.critic(TensorDict({"observation": observation}, observation.shape[:-1]))["state_value"]


def test_advantages_are_gae_with_the_configured_gamma_and_lambda(env):
    learner = make_learner(env, "algo.gamma=0.9", "algo.gae_lambda=0.5")
    data = fixed_batch(learner, env, steps=5)
    learner._advantages(data)
    gamma, lmbda = 0.9, 0.5
    v, v_next = values(learner, data["observation"]), values(learner, data["next", "observation"])
    r, term, done = data["next", "reward"], data["next", "terminated"].float(), data["next", "done"].float()
    expected = torch.zeros_like(r)
    for env_i in range(2):
        running = torch.zeros(1)
        for t in reversed(range(5)):
            delta = r[env_i, t] + gamma * v_next[env_i, t] * (1 - term[env_i, t]) - v[env_i, t]
            running = delta + gamma * lmbda * (1 - done[env_i, t]) * running
            expected[env_i, t] = running
    torch.testing.assert_close(data["advantage"], expected, rtol=1e-5, atol=1e-5)


def test_value_target_is_the_reward_at_a_fall_and_bootstraps_at_the_step_limit(env):
    learner = make_learner(env)
    gamma = learner.cfg.algo.gamma
    data = fixed_batch(learner, env)
    learner._advantages(data)
    target, r = data["value_target"], data["next", "reward"]
    v_next = values(learner, data["next", "observation"])
    # env 0, step 1: terminated, so the value target is the reward alone
    torch.testing.assert_close(target[0, 1], r[0, 1], rtol=1e-5, atol=1e-6)
    # env 1, step 1: truncated, so it bootstraps from the state the step led to
    torch.testing.assert_close(target[1, 1], r[1, 1] + gamma * v_next[1, 1], rtol=1e-5, atol=1e-6)
    assert not torch.allclose(target[1, 1], r[1, 1])


def test_closed_form_kl_equals_a_monte_carlo_estimate():
    g = torch.Generator().manual_seed(0)
    dims = 6
    loc_p, loc_q = torch.randn(dims, generator=g), torch.randn(dims, generator=g)
    scale_p, scale_q = torch.rand(dims, generator=g) + 0.3, torch.rand(dims, generator=g) + 0.3
    p, q = torch.distributions.Normal(loc_p, scale_p), torch.distributions.Normal(loc_q, scale_q)
    x = p.sample((400_000,))
    monte_carlo = (p.log_prob(x) - q.log_prob(x)).sum(-1).mean()
    exact = gaussian_kl(loc_p, scale_p, loc_q, scale_q)
    assert float(exact) == pytest.approx(float(monte_carlo), rel=0.02)
    assert float(exact) == pytest.approx(float(torch.distributions.kl_divergence(p, q).sum()), rel=1e-5)
    assert float(gaussian_kl(loc_p, scale_p, loc_p, scale_p)) == pytest.approx(0.0, abs=1e-7)


def test_train_kl_is_the_exact_kl_of_the_update(env):
    learner = make_learner(
        env,
        "algo.target_kl=null",
        "algo.epochs=3",
        "algo.lr=1e-3",
        "algo.frames_per_batch=64",
        "algo.minibatch_size=16",
    )
    data = fixed_batch(learner, env, steps=32)
    old = data.select("observation", "loc", "scale").clone()
    metrics = learner.update(data, stop=False)
    with torch.no_grad():
        loc, scale = learner.models.head(old["observation"])
    exact = gaussian_kl(old["loc"], old["scale"], loc, scale).mean()
    # train/kl is measured before the observation statistics move with this batch
    assert metrics["train/kl"] > 0
    assert metrics["train/kl"] == pytest.approx(float(exact), rel=0.5)
    assert 0.0 <= metrics["train/clip_fraction"] <= 1.0


@pytest.mark.parametrize("target_kl, expect_stop", [(1e-12, True), (1e6, False)])
def test_the_kl_early_stop_fires_once_the_kl_passes_the_threshold_and_not_before(env, target_kl, expect_stop):
    learner = make_learner(
        env,
        f"algo.target_kl={target_kl}",
        "algo.epochs=3",
        "algo.lr=1e-3",
        "algo.frames_per_batch=64",
        "algo.minibatch_size=16",
    )
    data = fixed_batch(learner, env, steps=32)
    metrics = learner.update(data, stop=False)
    all_steps = 3 * 64 // 16
    if expect_stop:
        # before the first step the policy has not moved (KL 0, not above any threshold): one
        # step is taken; the next test sees it moved and stops
        assert metrics["loss/minibatch_steps"] == 1 and metrics["loss/kl_early_stop"] == 1.0
    else:
        assert metrics["loss/minibatch_steps"] == all_steps and metrics["loss/kl_early_stop"] == 0.0


def test_with_kl_stop_scope_policy_the_value_function_trains_on_after_the_stop(env):
    learner = make_learner(
        env,
        "algo.target_kl=1e-12",  # stops after the first step, as above
        "algo.kl_stop_scope=policy",
        "algo.epochs=3",
        "algo.lr=1e-3",
        "algo.frames_per_batch=64",
        "algo.minibatch_size=16",
    )
    data = fixed_batch(learner, env, steps=32)
    actor = {k: v.clone() for k, v in learner.models.actor.state_dict().items()}
    critic = {k: v.clone() for k, v in learner.models.critic.state_dict().items()}
    torch.manual_seed(0)
    metrics = learner.update(data.clone(), stop=False)
    assert metrics["loss/minibatch_steps"] == 1 and metrics["loss/kl_early_stop"] == 1.0
    assert metrics["loss/value_only_steps"] == 3 * 64 // 16 - 1  # every other minibatch
    moved_actor = {k for k, v in learner.models.actor.state_dict().items() if not torch.equal(v, actor[k])}
    moved_critic = {k for k, v in learner.models.critic.state_dict().items() if not torch.equal(v, critic[k])}
    assert moved_critic and moved_actor
    reference = make_learner(
        env,
        "algo.target_kl=1e-12",
        "algo.epochs=3",
        "algo.lr=1e-3",
        "algo.frames_per_batch=64",
        "algo.minibatch_size=16",
    )
    reference.models.actor.load_state_dict(actor)  # the same start, scope=all: the same one step
    reference.models.critic.load_state_dict(critic)
    torch.manual_seed(0)
    reference.update(data.clone(), stop=False)
    for k, v in learner.models.actor.state_dict().items():  # the value steps left the policy alone
        torch.testing.assert_close(v, reference.models.actor.state_dict()[k], rtol=0, atol=0)
    changed = [
        k
        for k, v in learner.models.critic.state_dict().items()
        if not torch.equal(v, reference.models.critic.state_dict()[k])
    ]
    assert changed  # and the value function went further than the stopped one


def test_the_value_warmup_trains_the_critic_alone_for_its_frames(env):
    """algo.value_warmup_frames: the first batches step the value function on every minibatch
    and leave the policy (and its Adam moments) alone; then PPO's updates begin. The count is
    in the learner's state (a resume goes on with it); init_from starts it again."""
    args = ("algo.epochs=2", "algo.lr=1e-3", "algo.frames_per_batch=64", "algo.minibatch_size=16")
    learner = make_learner(env, "algo.value_warmup_frames=64", "algo.target_kl=1e6", *args)
    data = fixed_batch(learner, env, steps=32)
    actor = {k: v.clone() for k, v in learner.models.actor.state_dict().items()}
    critic = {k: v.clone() for k, v in learner.models.critic.state_dict().items()}
    metrics = learner.update(data.clone(), stop=False)
    assert metrics["train/value_warmup"] == 1.0 and metrics["train/kl"] == 0.0
    assert metrics["loss/minibatch_steps"] == 0 and metrics["loss/value_only_steps"] == 2 * 64 // 16
    for k, v in learner.models.actor.state_dict().items():
        if ".stats." not in k:  # the observation statistics move after every update, as always
            torch.testing.assert_close(v, actor[k], rtol=0, atol=0)
    assert any(not torch.equal(v, critic[k]) for k, v in learner.models.critic.state_dict().items())
    assert learner.state_dict()["frames_seen"] == 64
    metrics = learner.update(fixed_batch(learner, env, steps=32, seed=2), stop=False)
    assert metrics["train/value_warmup"] == 0.0 and metrics["loss/minibatch_steps"] == 8
    assert metrics["train/kl"] > 0.0
    again = make_learner(env, "algo.value_warmup_frames=64", "algo.target_kl=1e6", *args)
    again.load_state_dict(learner.state_dict())
    assert again.frames_seen == 128
    again.load_weights(learner.state_dict())  # init_from: this run's own warm-up
    assert again.frames_seen == 0


def test_the_early_stop_threshold_sits_between_two_tested_kls(env):
    """With the threshold between the KLs tested before steps k - 1 and k, exactly k steps are
    taken: the stop reads the exact KL of the minibatch about to be stepped."""
    args = ("algo.epochs=2", "algo.lr=3e-3", "algo.frames_per_batch=64", "algo.minibatch_size=16")
    free = make_learner(env, "algo.target_kl=1e6", *args)
    data = fixed_batch(free, env, steps=32)
    torch.manual_seed(5)
    free.update(data.clone(), stop=False)
    kls = free.tested_kls
    assert len(kls) == 8 and kls[0] == pytest.approx(0.0, abs=1e-9)
    k = next(i for i in range(2, len(kls)) if kls[i] > kls[i - 1] * 1.05)
    threshold = (kls[k - 1] + kls[k]) / 2  # below kls[k], above every earlier one
    if max(kls[:k]) >= threshold:
        pytest.skip("the tested KLs do not rise monotonically on this batch")
    stopped = make_learner(env, f"algo.target_kl={threshold / 1.5}", *args)
    torch.manual_seed(5)
    metrics = stopped.update(data.clone(), stop=False)
    assert metrics["loss/minibatch_steps"] == k
    assert metrics["loss/kl_early_stop"] == 1.0


def test_the_std_floor_holds(env):
    learner = make_learner(env, "algo.min_std=0.2")
    with torch.no_grad():
        learner.models.head.log_std.fill_(-5.0)  # std 0.007, far below the floor
    data = fixed_batch(learner, env)
    assert torch.allclose(data["scale"], torch.full_like(data["scale"], 0.2))


def train_watching_updates(cfg, run_dir, watch) -> list:
    """Train `cfg` into `run_dir` and return watch(learner, batch) of each batch, taken just
    before the learner's update sees it."""
    from footsteps.training.loop import Trainer
    from footsteps.training.stop import StopRequest

    trainer = Trainer(cfg, run_dir)
    seen = []
    real_update = trainer.learner.update

    def watched(batch, stop):
        seen.append(watch(trainer.learner, batch))
        return real_update(batch, stop)

    trainer.learner.update = watched
    try:
        with StopRequest() as stop:
            trainer.train(stop)
    finally:
        trainer.close()
    return seen


def test_observation_statistics_exist_before_the_first_update(tmp_path):
    cfg = make_config("algo.obs_norm_warmup_frames=64", "algo.total_frames=512", "algo.frames_per_batch=512")
    seen = train_watching_updates(cfg, tmp_path / "run", lambda learner, batch: float(learner.obs_norm.stats.count))
    assert seen and seen[0] >= 64  # the first batch was collected and trained on with statistics
    state = torch.load(tmp_path / "run" / "checkpoints" / "checkpoint.pt", weights_only=True)
    counts = [float(v) for k, v in state["policy"].items() if k.endswith("stats.count")]
    assert counts and counts[0] >= 64 + 512


def test_the_observation_statistics_hold_after_obs_norm_frames(env):
    """algo.obs_norm_frames: the statistics update after the updates of a run's first frames
    only (rsl_rl's `until`), then hold; 0 keeps the warm start's; null (SB3's) never holds."""
    args = ("algo.epochs=1", "algo.frames_per_batch=64", "algo.minibatch_size=64")

    def counts(*extra):
        learner = make_learner(env, *args, *extra)
        seen, moved = [], []
        for seed in (1, 2, 3):
            metrics = learner.update(fixed_batch(learner, env, steps=32, seed=seed), stop=False)
            seen.append(round(float(learner.obs_norm.stats.count)))
            moved.append(metrics.get("train/kl_obs_norm"))
        return seen, moved

    seen, moved = counts()
    assert seen == [64, 128, 192] and all(kl > 0 for kl in moved)  # the statistics moved the policy
    seen, moved = counts("algo.obs_norm_frames=64")
    assert seen == [64, 64, 64] and moved[0] > 0 and moved[1:] == [None, None]
    assert counts("algo.obs_norm_frames=0") == ([0, 0, 0], [None, None, None])


def test_kl_obs_norm_is_the_exact_kl_of_the_statistics_update(env):
    learner = make_learner(env, "algo.epochs=1", "algo.frames_per_batch=64", "algo.minibatch_size=64", "algo.lr=1e-9")
    data = fixed_batch(learner, env, steps=32)
    flat = data.reshape(-1)
    with torch.no_grad():
        before = learner.models.head(flat.get("observation"))
    metrics = learner.update(data, stop=False)
    with torch.no_grad():
        after = learner.models.head(flat.get("observation"))  # lr 1e-9: the statistics moved it, not Adam
    assert metrics["train/kl_obs_norm"] == pytest.approx(float(gaussian_kl(*before, *after).mean()), rel=1e-3)


def test_obs_norm_frames_below_zero_is_refused():
    from footsteps.config_checks import ConfigError, check_config

    said = r"algo.obs_norm_frames=-1 is out of range: it must be an integer >= 0, or null"
    with pytest.raises(ConfigError, match=said):
        check_config(make_config("algo.obs_norm_frames=-1"))


def test_a_preserving_statistics_update_leaves_the_networks_functions_unchanged():
    """update_preserving: new statistics, the same outputs for the same raw observations."""
    from torch import nn

    from footsteps.learners.normalization import ObservationNorm, update_preserving

    torch.manual_seed(0)
    norm = ObservationNorm(5)
    norm.update(torch.randn(100, 5) * 2 + 1)
    nets = [nn.Sequential(norm, nn.Linear(5, 7), nn.Tanh(), nn.Linear(7, 3)) for _ in range(2)]
    x = torch.randn(50, 5) * 2 + 1
    with torch.no_grad():
        before = [net(x) for net in nets]
        mean, var = norm.stats.mean.clone(), norm.stats.var.clone()
        update_preserving(norm, torch.randn(400, 5) * 3 - 2, [net[1] for net in nets])
        assert not torch.allclose(norm.stats.mean, mean) and not torch.allclose(norm.stats.var, var)
        for net, out in zip(nets, before):
            torch.testing.assert_close(net(x), out, rtol=1e-5, atol=1e-5)


def test_with_obs_norm_preserve_the_statistics_update_does_not_move_the_policy(env):
    args = ("algo.epochs=1", "algo.frames_per_batch=64", "algo.minibatch_size=64")
    moving = make_learner(env, *args).update(fixed_batch(make_learner(env, *args), env, steps=32), stop=False)
    learner = make_learner(env, *args, "algo.obs_norm_preserve=true")
    metrics = learner.update(fixed_batch(learner, env, steps=32), stop=False)
    assert float(learner.obs_norm.stats.count) == pytest.approx(64)  # they did update
    assert moving["train/kl_obs_norm"] > 1e-4 and metrics["train/kl_obs_norm"] < 1e-6
