"""algo=sac (footsteps/learners/sac/): the gradient step, bootstrapping, alpha, the replay file,
the policy, and a few frames on every arch through make_env.

Most tests run the real learner on `Track1D`, a TorchRL env of 4 batched copies of a 1-D task
(observation x ~ U(-1, 1), reward -(a - x)^2, truncated after 5 steps by StepCounter), with small
networks; the arch tests build the footstep env with make_env.
"""

from __future__ import annotations

import copy
import math
from pathlib import Path

import pytest
import torch
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf
from tensordict import TensorDict
from torchrl.collectors import Collector
from torchrl.data import Bounded, Composite, Unbounded
from torchrl.envs import Compose, EnvBase, StepCounter, TransformedEnv
from torchrl.envs.utils import ExplorationType, set_exploration_type

from footsteps.checkpoint import CheckpointError
from footsteps.config import register_configs
from footsteps.learners import make_learner, make_policy

CONF = Path(__file__).resolve().parents[1] / "conf"
register_configs()
SMALL = [
    "algo.hidden_sizes=[32,32]",
    "algo.critic_hidden_sizes=[32,32]",
    "algo.batch_size=32",
    "algo.buffer_size=4096",
    "algo.warmup_frames=0",
    "algo.utd_ratio=1.0",
]


@pytest.fixture(autouse=True)
def one_thread():
    """One torch thread: on a loaded 2-core machine a second one makes each step several times slower."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def sac_config(*overrides):
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        return OmegaConf.to_object(
            compose(
                "config", overrides=["algo=sac", "experiment=paper", "logger=none", "arch=simple", *SMALL, *overrides]
            )
        )


class Track1D(EnvBase):
    """Observation x ~ U(-1, 1); action a in [-1, 1]; reward -(a - x)^2; a new x every step."""

    def __init__(self, num_envs: int = 4, seed: int = 0):
        super().__init__(batch_size=torch.Size([num_envs]))
        self.observation_spec = Composite(observation=Unbounded(shape=(num_envs, 1)), shape=(num_envs,))
        self.action_spec = Bounded(-1.0, 1.0, shape=(num_envs, 1))
        self.reward_spec = Unbounded(shape=(num_envs, 1))
        self.generator = torch.Generator().manual_seed(seed)
        self.x = torch.zeros(num_envs, 1)

    def _draw(self, mask=None):
        new = torch.rand(self.x.shape, generator=self.generator) * 2 - 1
        self.x = new if mask is None else torch.where(mask, new, self.x)
        return self.x.clone()

    def _reset(self, tensordict=None, **kwargs):
        mask = None if tensordict is None or "_reset" not in tensordict.keys() else tensordict["_reset"]
        false = torch.zeros(*self.batch_size, 1, dtype=torch.bool)
        return TensorDict(
            {"observation": self._draw(mask), "done": false, "terminated": false.clone()}, batch_size=self.batch_size
        )

    def _step(self, tensordict):
        reward = -((tensordict["action"] - self.x) ** 2)
        false = torch.zeros(*self.batch_size, 1, dtype=torch.bool)
        return TensorDict(
            {"observation": self._draw(), "reward": reward, "done": false, "terminated": false.clone()},
            batch_size=self.batch_size,
        )

    def _set_seed(self, seed):
        self.generator.manual_seed(seed or 0)


def track_env(seed=0):
    return TransformedEnv(Track1D(seed=seed), StepCounter(max_steps=5))


def learner_for(*overrides, env=None):
    cfg = sac_config(*overrides)
    env = env or track_env()
    return make_learner(cfg, env), cfg, env


def random_batch(n=32, obs=1, act=1, terminated=None, done=None, seed=0):
    g = torch.Generator().manual_seed(seed)
    term = torch.zeros(n, 1, dtype=torch.bool) if terminated is None else terminated
    return TensorDict(
        {
            "observation": torch.rand(n, obs, generator=g) * 2 - 1,
            "action": torch.rand(n, act, generator=g) * 2 - 1,
            "next": {
                "observation": torch.rand(n, obs, generator=g) * 2 - 1,
                "reward": -torch.rand(n, 1, generator=g),
                "terminated": term,
                "done": term.clone() if done is None else done,
            },
        },
        batch_size=[n],
    )


def collect(learner, env, batches, frames_per_batch=32):
    collector = Collector(
        env,
        learner.policy,
        frames_per_batch=frames_per_batch,
        total_frames=batches * frames_per_batch,
        auto_register_policy_transforms=False,  # as footsteps' collectors: the env has what the policy reads
    )
    out = []
    try:
        for batch in collector:
            out.append(learner.update(batch, False))
            collector.update_policy_weights_()
    finally:
        collector.shutdown()
    return out


def critic_params(learner):
    return {k: v.detach().clone() for k, v in learner.loss.qvalue_network_params.items(True, True)}


# -- the gradient step --------------------------------------------------------------------------


@pytest.mark.parametrize(
    "variant,critic", [("sac", "mlp"), ("sac", "layernorm"), ("sac", "simba"), ("crossq", "batchrenorm")]
)
def test_critic_loss_falls_on_a_fixed_batch(variant, critic):
    torch.manual_seed(0)
    # gamma 0.5 and a small fixed alpha: the sampled next actions move the target little
    learner, _, _ = learner_for(
        f"algo.variant={variant}",
        f"algo.critic_type={critic}",
        "algo.critic_lr=1e-3",
        "algo.renorm_warmup_steps=10",
        "algo.gamma=0.5",
        "algo.fixed_alpha=true",
        "algo.init_alpha=0.01",
    )
    batch = random_batch()
    losses = [learner.gradient_step(batch.clone())["critic"].item() for _ in range(100)]
    assert all(math.isfinite(x) for x in losses)
    first, last = sorted(losses[:5])[2], sorted(losses[-10:])[5]
    assert last < 0.4 * first, losses[::10]


def test_target_critics_move_by_tau():
    torch.manual_seed(0)
    learner, cfg, _ = learner_for("algo.tau=0.1")
    target_before = {k: v.detach().clone() for k, v in learner.loss.target_qvalue_network_params.items(True, True)}
    learner.gradient_step(random_batch())
    critic_after = critic_params(learner)
    moved = False
    for key, before in target_before.items():
        after = learner.loss.target_qvalue_network_params.get(key)
        torch.testing.assert_close(after, 0.9 * before + 0.1 * critic_after[key])
        moved |= not torch.equal(after, before)
    assert moved


def test_target_critics_move_by_tau_after_a_state_is_loaded():
    """The soft update's tensor pairs are collected once: a loaded state (copied in place) must
    still be what it averages."""
    torch.manual_seed(0)
    learner, _, _ = learner_for("algo.tau=0.1")
    learner.gradient_step(random_batch())  # the update has collected its pairs
    other, _, _ = learner_for("algo.tau=0.1")
    other.gradient_step(random_batch())
    other.gradient_step(random_batch())
    learner.load_state_dict(other.state_dict())
    target_before = {k: v.detach().clone() for k, v in learner.loss.target_qvalue_network_params.items(True, True)}
    critic_before = critic_params(learner)
    assert all(torch.equal(critic_before[k], v) for k, v in critic_params(other).items())
    learner.target_updater.step()
    for key, before in target_before.items():
        after = learner.loss.target_qvalue_network_params.get(key)
        torch.testing.assert_close(after, 0.9 * before + 0.1 * critic_before[key])


def test_crossq_has_no_target_critics():
    learner, _, _ = learner_for("algo.variant=crossq", "algo.critic_type=batchrenorm")
    assert learner.target_updater is None
    assert not any(k.startswith("target_") for k in learner.state_dict()["loss"])


@pytest.mark.parametrize("target,direction", [(50.0, 1), (-50.0, -1)])
def test_alpha_moves_toward_the_target_entropy(target, direction):
    """Entropy below the target raises alpha (more exploration); above it lowers alpha."""
    torch.manual_seed(0)
    learner, _, _ = learner_for(f"algo.target_entropy={target}", "algo.alpha_lr=1e-2")
    before = learner.loss.log_alpha.item()
    batch = random_batch()
    for _ in range(10):
        metrics = learner.gradient_step(batch.clone())
    after = learner.loss.log_alpha.item()
    assert direction * (after - before) > 0.05, (before, after)
    assert metrics["alpha"].item() == pytest.approx(math.exp(learner.loss.log_alpha.item()), rel=0.2)


def test_fixed_alpha_stays():
    learner, _, _ = learner_for("algo.fixed_alpha=true", "algo.init_alpha=0.2")
    for _ in range(3):
        learner.gradient_step(random_batch())
    assert learner.loss.log_alpha.exp().item() == pytest.approx(0.2)
    assert "alpha" not in learner.optimizers


# -- bootstrapping: terminated, not done ---------------------------------------------------------


def test_sac_bootstraps_truncated_transitions_and_not_terminated_ones():
    learner, cfg, _ = learner_for("algo.gamma=0.9")
    n = 32
    no = torch.zeros(n, 1, dtype=torch.bool)
    yes = torch.ones(n, 1, dtype=torch.bool)

    def target(terminated, done):
        torch.manual_seed(1)  # the same next actions in every case
        return learner.loss._compute_target_v2(random_batch(n, terminated=terminated, done=done))

    running, truncated, fell = target(no, no), target(no, yes), target(yes, yes)
    reward = random_batch(n)["next", "reward"].squeeze(-1)
    torch.testing.assert_close(truncated, running)  # done alone does not stop the bootstrap
    torch.testing.assert_close(fell, reward)  # terminated: the reward alone
    assert not torch.allclose(running, reward)


def test_crossq_bootstraps_truncated_transitions_and_not_terminated_ones():
    learner, _, _ = learner_for("algo.variant=crossq", "algo.critic_type=batchrenorm", "algo.gamma=0.9")
    n = 8
    batch = random_batch(
        n, terminated=torch.tensor([[False], [True]] * (n // 2)), done=torch.ones(n, 1, dtype=torch.bool)
    )
    next_value = torch.full((n, 1), 2.0)
    out = learner.loss.value_estimator.value_estimate(batch, next_value=next_value).squeeze(-1)
    reward = batch["next", "reward"].squeeze(-1)
    expected = torch.where(batch["next", "terminated"].squeeze(-1), reward, reward + 0.9 * 2.0)
    torch.testing.assert_close(out, expected)


# -- update(): replay, warm-up, UTD, stop ---------------------------------------------------------


def test_update_stores_only_the_loss_keys_and_counts_steps():
    learner, _, env = learner_for("algo.utd_ratio=0.25", "algo.warmup_frames=40")
    metrics = collect(learner, env, batches=3, frames_per_batch=24)
    # warm-up reached with the second batch; each batch from then on buys 0.25 * 24 steps
    assert [m["train/gradient_steps"] for m in metrics] == [0, 6, 12]
    assert metrics[-1]["train/replay_size"] == 72
    for key in (
        "train/q_mean",
        "loss/critic",
        "loss/actor",
        "loss/alpha",
        "train/alpha",
        "train/entropy",
        "time/updates_per_s",
    ):
        assert math.isfinite(metrics[-1][key]), key
    stored = set(learner.replay.buffer._storage._storage.keys(True, True)) - {"index"}  # TorchRL's own
    assert stored == {
        "observation",
        "action",
        ("next", "observation"),
        ("next", "reward"),
        ("next", "terminated"),
        ("next", "done"),
    }
    # the statistics took in every collected observation before the steps
    assert learner.obs_norm.stats.count.item() == pytest.approx(72, abs=1e-3)


def test_fractional_utd_carries_over():
    learner, _, _ = learner_for("algo.utd_ratio=0.3")
    steps = []
    for i in range(4):
        learner.update(random_batch(5, seed=i), False)
        steps.append(learner.gradient_steps)
    assert steps == [1, 3, 4, 6]  # floor(0.3 * 5k): 1.5, 3.0, 4.5, 6.0


class StopAfter:
    def __init__(self, n):
        self.n = n

    def __bool__(self):
        self.n -= 1
        return self.n < 0


def test_stop_between_gradient_steps_keeps_the_batch_and_the_steps_owed():
    learner, _, _ = learner_for()
    metrics = learner.update(random_batch(10), StopAfter(4))
    assert learner.gradient_steps == 4 and metrics["train/gradient_steps"] == 4
    assert metrics["train/stopped_early"] == 1.0 and math.isfinite(metrics["loss/critic"])
    assert len(learner.replay) == 10
    assert learner.step_debt == pytest.approx(6)
    learner.update(random_batch(10, seed=1), False)
    assert learner.gradient_steps == 20


# -- checkpoint: state_dict and the replay file ----------------------------------------------------


def test_state_and_replay_round_trip(tmp_path):
    learner, cfg, env = learner_for("algo.buffer_size=50")
    collect(learner, env, batches=2, frames_per_batch=32)  # 64 frames into 50 slots: the ring wrapped
    assert len(learner.replay) == 50 and learner.replay.cursor == 14
    buf = tmp_path / "state.pt"
    torch.save({"policy": learner.policy.state_dict(), "learner": learner.state_dict()}, buf)
    learner.save_files(tmp_path)
    state = torch.load(buf, weights_only=True)

    other = make_learner(cfg, env)
    other.policy.load_state_dict(state["policy"])
    other.load_state_dict(state["learner"])
    other.load_files(tmp_path, state["learner"])
    a, b = learner.replay.buffer._storage._storage[:50], other.replay.buffer._storage._storage[:50]
    assert (a == b).all()
    assert other.replay.cursor == 14 and other.replay.added == 64 and len(other.replay) == 50
    assert other.gradient_steps == learner.gradient_steps and other.step_debt == learner.step_debt
    for k, v in learner.loss.state_dict().items():
        torch.testing.assert_close(other.loss.state_dict()[k], v, msg=k)
    for name, opt in learner.optimizers.items():
        assert opt.state_dict()["state"].keys() == other.optimizers[name].state_dict()["state"].keys()
    # both go on identically
    batch = random_batch(seed=3)
    torch.manual_seed(5)
    x = learner.gradient_step(batch.clone())
    torch.manual_seed(5)
    y = other.gradient_step(batch.clone())
    assert x["critic"].item() == y["critic"].item()


def test_replay_files_are_named_by_count_and_old_ones_removed(tmp_path):
    learner, _, _ = learner_for()
    names = []
    for i in range(3):
        learner.update(random_batch(8, seed=i), False)
        learner.save_files(tmp_path)
        names.append(learner.state_dict()["replay"]["file"])
    on_disk = sorted(p.name for p in tmp_path.glob("replay-*.pt"))
    assert on_disk == sorted(names[1:])  # the newest and the one the previous checkpoint names


def test_a_damaged_or_mismatched_replay_file_is_a_clear_error(tmp_path):
    learner, cfg, _ = learner_for()
    learner.update(random_batch(16), False)
    state = copy.deepcopy(learner.state_dict())
    path = tmp_path / state["replay"]["file"]
    learner.save_files(tmp_path)
    other, _, _ = learner_for()

    wrong_len = copy.deepcopy(state)
    wrong_len["replay"]["len"] = 12
    with pytest.raises(CheckpointError, match=r"replay-0+16\.pt.*len 16 \(the checkpoint recorded 12\)"):
        other.load_files(tmp_path, wrong_len)
    wrong_shape = copy.deepcopy(state)
    wrong_shape["replay"]["keys"]["observation"][0] = [3]
    with pytest.raises(CheckpointError, match="observation has shape"):
        other.load_files(tmp_path, wrong_shape)

    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(CheckpointError, match=r"not a readable replay buffer.*resume=false"):
        other.load_files(tmp_path, state)
    path.unlink()
    with pytest.raises(
        CheckpointError, match=r"replay-0+16\.pt: the replay buffer the checkpoint refers to is missing"
    ):
        other.load_files(tmp_path, state)


# -- the policy -------------------------------------------------------------------------------------


def test_make_policy_loads_the_learners_policy_and_is_deterministic():
    learner, cfg, env = learner_for()
    collect(learner, env, batches=1)  # statistics and weights moved from their initial values
    policy = make_policy(cfg, env)
    policy.load_state_dict(learner.policy.state_dict())
    obs = TensorDict({"observation": torch.linspace(-1, 1, 9)[:, None]}, batch_size=[9])
    with set_exploration_type(ExplorationType.DETERMINISTIC), torch.no_grad():
        a1 = policy(obs.clone())["action"]
        a2 = policy(obs.clone())["action"]
        ref = learner.policy(obs.clone())
    torch.testing.assert_close(a1, a2)
    torch.testing.assert_close(a1, ref["action"])
    torch.testing.assert_close(a1, torch.tanh(ref["loc"]))  # the tanh of the mean, box [-1, 1]
    with set_exploration_type(ExplorationType.RANDOM), torch.no_grad():
        assert not torch.allclose(policy(obs.clone())["action"], a1)


# -- it learns ----------------------------------------------------------------------------------------


def test_sac_improves_the_return_of_a_small_task():
    torch.manual_seed(0)
    learner, _, env = learner_for(
        "algo.hidden_sizes=[64,64]",
        "algo.critic_hidden_sizes=[64,64]",
        "algo.batch_size=64",
        "algo.gamma=0.5",
        "algo.actor_lr=1e-3",
        "algo.critic_lr=1e-3",
        "algo.warmup_frames=64",
        "algo.init_alpha=0.1",
    )
    eval_env = track_env(seed=123)

    def deterministic_return():
        with set_exploration_type(ExplorationType.DETERMINISTIC), torch.no_grad():
            eval_env.set_seed(123)
            return eval_env.rollout(5, learner.policy)["next", "reward"].sum(-2).mean().item()

    before = deterministic_return()
    collect(learner, env, batches=10, frames_per_batch=32)  # 320 frames; 9 batches past warm-up
    after = deterministic_return()
    assert learner.gradient_steps == 288
    assert after > 0.3 * before, (before, after)  # returns are <= 0: a third of the error or less
    assert after > -0.4, (before, after)


# -- the mirror-symmetry loss (algo.mirror_coef) ---------------------------------------------------


@pytest.fixture(scope="module")
def humanoid_maps():
    from footsteps.learners.mirror import MirrorMaps
    from footsteps.sim.model import build_humanoid_model

    return MirrorMaps(build_humanoid_model(num_step_boxes=0))


def humanoid_shaped(maps, *overrides, seed=0):
    """A learner over the humanoid's observation and action widths (specs only: the gradient
    steps are fed batches by hand), its config and that observation width."""
    from types import SimpleNamespace

    cfg = sac_config(*overrides)
    width = len(maps.observation(cfg.env.observation_keys))
    env = SimpleNamespace(
        observation_spec=Composite(observation=Unbounded(shape=(width,))),
        action_spec=Bounded(-1.0, 1.0, shape=(56,)),
        transform=Compose(),
    )
    torch.manual_seed(seed)
    return make_learner(cfg, env), cfg, width


def test_the_mirror_term_reaches_the_actor_only_in_the_actor_step(humanoid_maps):
    (plain, _, width), (mirrored, _, _) = (
        humanoid_shaped(humanoid_maps, f"algo.mirror_coef={c}", "algo.policy_delay=2") for c in (0.0, 0.5)
    )
    assert plain.mirror_loss is None and mirrored.mirror_loss is not None
    batch = random_batch(32, obs=width, act=56)
    # The mirror term's actor gradient at the starting weights, by autograd.
    expected = torch.autograd.grad(0.5 * mirrored.mirror_loss(batch), mirrored.actor_params)
    outs = []
    for learner in (plain, mirrored):
        torch.manual_seed(1)  # the same sampled actions in both
        outs.append([learner.gradient_step(batch.clone()) for _ in range(2)])  # critic only, then actor
    assert "mirror" not in outs[0][0] and "mirror" not in outs[1][0]  # no actor step: no mirror term
    assert "mirror" not in outs[0][1] and float(outs[1][1]["mirror"]) > 0
    assert float(outs[1][1]["actor"]) == pytest.approx(float(outs[0][1]["actor"]), rel=1e-5)
    for got, want in zip(critic_params(mirrored).values(), critic_params(plain).values()):
        assert torch.allclose(got, want, atol=1e-6)  # the critics are untouched by it
    # The actor's gradient is the plain one plus mirror_coef x the mirror loss's.
    for p_mirror, p_plain, extra in zip(mirrored.actor_params, plain.actor_params, expected):
        assert torch.allclose(p_mirror.grad - p_plain.grad, extra, atol=1e-5, rtol=1e-3)
    assert any(not torch.equal(a, b) for a, b in zip(mirrored.actor_params, plain.actor_params))
    metrics = mirrored.update(random_batch(32, obs=width, act=56, seed=2), False)  # 32 steps, 16 actor
    assert metrics["loss/mirror"] > 0 and "loss/mirror" not in plain.update(batch, False)


def test_the_sac_mirror_loss_is_that_of_the_deterministic_policy(humanoid_maps):
    learner, cfg, width = humanoid_shaped(humanoid_maps, "algo.mirror_coef=0.5")
    g = torch.Generator().manual_seed(3)
    learner.obs_norm.update(3 * torch.randn(256, width, generator=g) + 1)  # a normalization that matters
    obs = 3 * torch.randn(16, width, generator=g) + 1  # raw, as the replay buffer holds them
    batch = TensorDict({"observation": obs}, batch_size=[16])
    obs_map, action_map = humanoid_maps.observation(cfg.env.observation_keys), humanoid_maps.action
    with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
        action = learner.actor(batch.clone())["action"]
        mirrored = learner.actor(TensorDict({"observation": obs_map(obs)}, batch_size=[16]))["action"]
        assert torch.allclose(learner.mirror_loss.policy_mean(obs), action, atol=1e-6)
        expected = (mirrored - action_map(action)).square().mean()
        assert float(learner.mirror_loss(batch)) == pytest.approx(float(expected), rel=1e-5)
    # It is 0 for a policy mirror-equivariant by construction: a constant action that is its own
    # mirror, the midpoint (x + A x) / 2 of the affine involution A (the MLP's last bias as loc).
    x = torch.linspace(-0.5, 0.5, 56)
    fixed = (x + action_map(x)) / 2
    assert torch.allclose(action_map(fixed), fixed, atol=1e-6) and fixed.abs().max() < 0.9
    net = learner.actor.module[0].module[1]  # the MLP
    with torch.no_grad():
        for p in net.parameters():
            p.zero_()
        net[-1].bias[:56] = torch.atanh(fixed)  # the box is [-1, 1]: action = tanh(loc)
    assert float(learner.mirror_loss(batch).detach()) < 1e-10


def test_the_sac_mirror_loss_refuses_a_decoder_arch(tmp_path, humanoid_maps):
    from types import SimpleNamespace

    from footsteps.decoders import LowLevelDecoder
    from footsteps.decoders.testing import write_mocapact_checkpoint
    from footsteps.learners.sac.learner import sac_mirror_loss

    path, _ = write_mocapact_checkpoint(tmp_path / "m.ckpt", embed_size=4)
    decoder = LowLevelDecoder.from_checkpoint(path, max_latent=3.0)
    learner, cfg, _ = humanoid_shaped(humanoid_maps, "algo.mirror_coef=0.5")
    spec = Bounded(-3.0, 3.0, shape=(4,))
    with pytest.raises(ValueError, match="mirror loss needs arch=simple"):
        sac_mirror_loss(cfg, SimpleNamespace(transform=decoder), learner.actor, spec)


# -- settings -----------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "overrides,match",
    [
        (["algo.critic_type=batchrenorm"], "needs algo.variant=crossq"),
        (["algo.variant=td3"], "algo.variant must be one of"),
        (["algo.critic_type=simba", "algo.critic_hidden_sizes=[64,32]"], "residual blocks of one width"),
        (["algo.target_entropy=lots"], "'auto' or a number"),
    ],
)
def test_unsupported_settings_are_clear_errors(overrides, match):
    with pytest.raises(ValueError, match=match):
        learner_for(*overrides)


# -- every arch through make_env ------------------------------------------------------------------


@pytest.mark.parametrize("arch,variant,critic", [("simple", "sac", "simba"), ("locomotion", "crossq", "batchrenorm")])
def test_each_arch_builds_and_updates_through_make_env(tmp_path, arch, variant, critic):
    from footsteps.rollouts.env import make_env

    overrides = [
        f"arch={arch}",
        f"algo.variant={variant}",
        f"algo.critic_type={critic}",
        "env.num_envs=2",
        "algo.warmup_frames=16",
        "algo.batch_size=16",
        "algo.utd_ratio=0.25",
    ]
    if arch != "simple":
        from footsteps.decoders.testing import write_mocapact_checkpoint

        ckpt, _ = write_mocapact_checkpoint(tmp_path / f"{arch}.ckpt", embed_size=5)
        overrides.append(f"decoder.checkpoint={ckpt}")
    cfg = sac_config(*overrides)
    env = make_env(cfg)
    try:
        learner = make_learner(cfg, env)
        metrics = collect(learner, env, batches=2, frames_per_batch=16)
        assert learner.gradient_steps == 8
        assert math.isfinite(metrics[-1]["loss/critic"]) and math.isfinite(metrics[-1]["train/q_mean"])
        low, high = env.action_spec.space.low, env.action_spec.space.high
        stored = learner.replay.buffer._storage._storage["action"][: len(learner.replay)]
        assert (
            (stored >= low.reshape(-1, stored.shape[-1])[0]) & (stored <= high.reshape(-1, stored.shape[-1])[0])
        ).all()
        policy = make_policy(cfg, env)
        policy.load_state_dict(learner.policy.state_dict())
    finally:
        env.close()


def test_a_replay_file_holds_the_valid_part_only(tmp_path):
    """The stored slice is written, not the whole ring's storage behind it (a view would be)."""
    small, _, _ = learner_for("algo.buffer_size=100000")
    small.update(random_batch(16), False)
    small.save_files(tmp_path / "a")
    (path,) = (tmp_path / "a").glob("replay-*.pt")
    # 16 transitions of 6 small entries: a few KB, where the 100,000-slot ring is megabytes
    assert path.stat().st_size < 100_000, path.stat().st_size


@pytest.mark.parametrize("variant,critic", [("sac", "layernorm"), ("sac", "simba"), ("crossq", "batchrenorm")])
def test_the_critic_loop_computes_what_torchrls_pseudo_vmap_does(variant, critic):
    """critic_loop.CriticLoop (algo.critic_vmap=false) against TorchRL's own loop over the
    ensemble (the loss's parent _make_vmap with deactivate_vmap): three gradient steps from the
    same state on the same batches give the same losses, the same parameters (so the same
    gradients) and, for CrossQ, the same batch-renorm statistics."""
    from torchrl.objectives import CrossQLoss, SACLoss

    overrides = [f"algo.variant={variant}", f"algo.critic_type={critic}", "algo.critic_vmap=false"]
    if variant == "crossq":
        overrides.append("algo.renorm_warmup_steps=1")
    ours, _, _ = learner_for(*overrides)
    ref, _, _ = learner_for(*overrides)
    ref.load_state_dict(ours.state_dict())
    (SACLoss if variant == "sac" else CrossQLoss)._make_vmap(ref.loss)  # TorchRL's pseudo-vmap
    assert type(ref.loss._vmap_qnetworkN0) is not type(ours.loss._vmap_qnetworkN0)
    for step in range(3):
        batch = random_batch(64, seed=step)
        torch.manual_seed(step)
        out = ours.gradient_step(batch.clone())
        torch.manual_seed(step)
        out_ref = ref.gradient_step(batch.clone())
        for key in ("critic", "actor", "alpha_loss"):
            torch.testing.assert_close(out[key], out_ref[key], rtol=1e-5, atol=1e-6)
    theirs = ref.loss.state_dict()
    for key, value in ours.loss.state_dict().items():
        torch.testing.assert_close(value, theirs[key], rtol=1e-5, atol=1e-6, msg=key)


def test_sample_batches_draws_full_batches_of_stored_transitions():
    learner, _, _ = learner_for("algo.batch_size=8")
    learner.replay.extend(random_batch(40))
    stored = learner.replay.buffer._storage._storage[:40].get("observation")[:, 0]
    batches = learner.replay.sample_batches(5)
    assert [b.batch_size for b in batches] == [torch.Size([8])] * 5
    drawn = torch.cat([b.get("observation")[:, 0] for b in batches])
    assert torch.isin(drawn, stored).all() and len(drawn.unique()) > 8


@pytest.mark.parametrize("smooth", [False, True])
def test_batch_renorm_computes_what_torchrls_does_with_the_counter_clamped(smooth):
    """models.BatchRenorm's training path (its own variance, for speed) against TorchRL's
    BatchRenorm1d with the counter clamped in place after each call, through and past the
    warm-up: outputs, gradients and running statistics; evaluation is TorchRL's own."""
    from torchrl.modules import BatchRenorm1d

    from footsteps.learners.sac.models import BatchRenorm

    torch.manual_seed(0)
    ours = BatchRenorm(6, momentum=0.1, warmup_steps=3, smooth=smooth)
    ref = BatchRenorm1d(6, momentum=0.1, warmup_steps=3, smooth=smooth)
    with torch.no_grad():
        for m in (ours, ref):
            m.weight.copy_(torch.linspace(0.5, 1.5, 6))
            m.bias.copy_(torch.linspace(-1, 1, 6))
    for step in range(9):
        x = (3 * torch.randn(32, 6) + step).requires_grad_(True)
        x_ref = x.detach().clone().requires_grad_(True)
        out, out_ref = ours(x), ref(x_ref)
        ref.num_batches_tracked.clamp_(max=ref.warmup_steps)
        torch.testing.assert_close(out, out_ref, rtol=1e-5, atol=1e-5)
        (out * torch.arange(6.0)).sum().backward()
        (out_ref * torch.arange(6.0)).sum().backward()
        torch.testing.assert_close(x.grad, x_ref.grad, rtol=1e-4, atol=1e-5)
        for name in ("running_mean", "running_var", "num_batches_tracked"):
            torch.testing.assert_close(getattr(ours, name), getattr(ref, name), rtol=1e-5, atol=1e-6)
    torch.testing.assert_close(ours.weight.grad, ref.weight.grad, rtol=1e-4, atol=1e-5)
    assert int(ours.num_batches_tracked) == 3
    ours.eval(), ref.eval()
    x = torch.randn(5, 6)
    torch.testing.assert_close(ours(x), ref(x))
