"""PPO with generalized state-dependent exploration (algo.exploration=gsde): the noise is
phi(s) @ E with E held for sde_sample_freq steps, the log-probabilities and the std are those of
N(mu(s), sqrt(phi(s)^2 @ sigma^2)), the mean is the deterministic action, and a run trains,
checkpoints and evaluates with it."""

from __future__ import annotations

import pytest
import torch
from tensordict import TensorDict
from torchrl.envs.utils import ExplorationType, set_exploration_type

from tests.test_ppo_trust_region import fixed_batch, make_config, make_learner, train_watching_updates


@pytest.fixture(scope="module")
def env():
    from footsteps.rollouts.env import make_env

    env = make_env(make_config(), seed=0)
    yield env
    env.close()


def observations(env, n=2, seed=3):
    size = env.observation_spec["observation"].shape[-1]
    g = torch.Generator().manual_seed(seed)
    return TensorDict({"observation": torch.randn(n, size, generator=g)}, batch_size=[n])


def test_the_noise_is_a_held_linear_function_of_the_features(env):
    learner = make_learner(env, "algo.exploration=gsde", "algo.sde_sample_freq=3")
    head, policy = learner.models.head, learner.policy
    offsets = []
    with torch.no_grad():
        for call in range(7):  # draws at calls 0, 3 and 6
            td = observations(env, seed=call)
            policy(td)
            phi = head.features(td["observation"])
            offset = td["action"] - td["loc"]
            held = policy._noise.matrix  # [envs, features, actions]
            assert torch.allclose(offset, (phi.unsqueeze(-2) @ held).squeeze(-2), atol=1e-6)
            offsets.append((td["observation"], held.clone()))
    draws = [held for _, held in offsets]
    assert torch.equal(draws[0], draws[1]) and torch.equal(draws[1], draws[2])
    assert not torch.equal(draws[2], draws[3])
    assert torch.equal(draws[3], draws[5]) and not torch.equal(draws[5], draws[6])


def test_log_prob_and_scale_are_the_gaussian_of_the_features(env):
    learner = make_learner(env, "algo.exploration=gsde")
    head, policy = learner.models.head, learner.policy
    td = observations(env, n=5)
    with torch.no_grad():
        policy(td)
        phi = head.features(td["observation"])
        expected_scale = (phi.square() @ head.log_std.exp().square()).sqrt()
        dist = policy.get_dist(td.select("observation"))
    assert torch.allclose(td["scale"], expected_scale, rtol=1e-5)
    assert torch.allclose(td["action_log_prob"], dist.log_prob(td["action"]), rtol=1e-5, atol=1e-4)
    assert torch.isfinite(td["action_log_prob"]).all()


def test_the_deterministic_action_is_the_mean(env):
    learner = make_learner(env, "algo.exploration=gsde")
    td = observations(env)
    with set_exploration_type(ExplorationType.DETERMINISTIC), torch.no_grad():
        learner.policy(td)
    assert torch.equal(td["action"], td["loc"])


def test_an_update_moves_sigma_and_keeps_the_trust_region_measured(env):
    learner = make_learner(
        env,
        "algo.exploration=gsde",
        "algo.target_kl=null",
        "algo.epochs=2",
        "algo.lr=1e-3",
        "algo.frames_per_batch=64",
        "algo.minibatch_size=16",
    )
    before = learner.models.head.log_std.detach().clone()
    metrics = learner.update(fixed_batch(learner, env, steps=32), stop=False)
    assert not torch.equal(before, learner.models.head.log_std.detach())
    assert metrics["train/kl"] > 0 and torch.isfinite(torch.tensor(metrics["train/policy_entropy"]))
    assert metrics["loss/action_std"] > 0


def test_the_warm_start_centres_the_std_on_init_std(tmp_path):
    cfg = make_config(
        "algo.exploration=gsde",
        "algo.obs_norm_warmup_frames=64",
        "algo.total_frames=256",
        "algo.frames_per_batch=128",
        "algo.minibatch_size=64",
        "arch.init_std=0.2",
    )
    seen = train_watching_updates(cfg, tmp_path / "run", lambda learner, batch: float(batch["scale"].mean()))
    # the first batch's std is near init_std (centred on the warm-up states, not these)
    assert seen and 0.1 < seen[0] < 0.4
    state = torch.load(tmp_path / "run" / "checkpoints" / "checkpoint.pt", weights_only=True)
    shapes = [tuple(v.shape) for k, v in state["policy"].items() if k.endswith("log_std")]
    assert len(shapes) == 1 and len(shapes[0]) == 2  # the [features, actions] sigma matrix


@pytest.mark.parametrize(
    "override, message",
    [
        ("algo.exploration=pink", "algo.exploration='pink' is not one of"),
        ("algo.sde_sample_freq=0", "algo.sde_sample_freq=0 is out of range"),
        ("algo.min_std=0.1", "algo.min_std=0.1 does not apply with algo.exploration=gsde"),
    ],
)
def test_bad_gsde_settings_are_refused(override, message):
    from footsteps.config_checks import ConfigError, check_config

    extra = [] if override.startswith("algo.exploration") else ["algo.exploration=gsde"]
    with pytest.raises(ConfigError, match=message.replace("(", r"\(").replace("[", r"\[")):
        check_config(make_config(*extra, override))
