"""The policy diagnostics of benchmarks/: how much action noise a checkpoint's policy stands,
and a PPO checkpoint distilled from another policy (the start of a fine-tuning probe)."""

from __future__ import annotations

import math

import pytest
import torch
from tensordict import TensorDict
from test_sac_training import _benchmark_on_a_smoke_checkpoint

from footsteps.checkpoint import load_checkpoint


def test_noise_tolerance_rolls_out_the_mean_with_clipped_noise(tmp_path):
    bench, ckpt = _benchmark_on_a_smoke_checkpoint(tmp_path, "noise_tolerance")

    def zero(td):
        td.set("action", torch.zeros(td.batch_size[0], 3))
        return td

    low, high = -torch.ones(3), torch.ones(3)
    noisy = bench.NoisyMean(zero, 10.0, low, high, seed=0)
    action = noisy(TensorDict({}, batch_size=[500])).get("action")
    assert action.abs().max() <= 1.0 and (action.abs() == 1.0).float().mean() > 0.8  # clipped to the box
    again = bench.NoisyMean(zero, 10.0, low, high, seed=0)(TensorDict({}, batch_size=[500])).get("action")
    assert torch.equal(action, again)  # one seed, one noise: every std sees comparable kicks
    rows = bench.main([ckpt, "--noise", "0", "0.5", "--episodes", "2"])
    assert [(r["mode"], r["std"]) for r in rows] == [("standing", 0.0), ("standing", 0.5)]
    for row in rows:
        assert 0 < row["min"] <= row["episode_length"] <= row["max"] and 0.0 <= row["fall_rate"] <= 1.0
        assert math.isfinite(row["footsteps_reached"])


def test_a_ppo_student_of_a_sac_policy_is_a_fresh_run_to_start_from(tmp_path):
    bench, teacher = _benchmark_on_a_smoke_checkpoint(tmp_path, "ppo_from_policy")
    small = ["env.num_envs=2", "env.num_threads=1", "torch_threads=1", "env.termination.max_steps=100"]
    with pytest.raises(SystemExit, match=r"arch.action_offset: 'zero' -> 'stand'.*with --set"):
        bench.main([teacher, "--out", str(tmp_path / "refused"), *(f"--set={o}" for o in small)])
    assert not (tmp_path / "refused").exists()  # refused before it made the folder
    teacher_map = ["arch.action_offset=zero", "arch.action_scale=1.0"]
    argv = [teacher, "--out", str(tmp_path / "student"), "--rounds", "2", "--steps", "4", "--fit-steps", "50"]
    path = bench.main([*argv, *(f"--set={o}" for o in [*small, *teacher_map])])
    state = load_checkpoint(path)
    assert state["algo"] == "ppo" and state["frames"] == 0
    mean = state["policy"]["module.0.module.net.0.stats.count"]
    assert float(mean) == pytest.approx(2 * 32 * 4, abs=1)  # the states of both rounds


def _load_benchmark(name: str):
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "benchmarks" / f"{name}.py"
    spec = importlib.util.spec_from_file_location(name, path)
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    return bench


def test_the_noise_scale_estimator_recovers_a_known_signal_and_noise():
    """Per-env gradients G + noise of per-frame covariance sigma^2 I over b frames each: the
    estimator's |G|^2, tr(Sigma) and their ratio are the ones put in."""
    bench = _load_benchmark("gradient_noise")
    gen = torch.Generator().manual_seed(0)
    dim, envs, frames, sigma = 200, 4000, 64, 0.5
    signal = torch.randn(dim, generator=gen, dtype=torch.float64) * 0.02
    grads = signal + torch.randn(envs, dim, generator=gen, dtype=torch.float64) * sigma / frames**0.5
    est = bench.noise_scale(grads, frames)
    truth = dim * sigma**2 / float(signal.square().sum())
    assert est["trace"] == pytest.approx(dim * sigma**2, rel=0.05)
    assert est["signal"] == pytest.approx(float(signal.square().sum()), rel=0.1)
    assert est["noise_scale"] == pytest.approx(truth, rel=0.1)
    # two independent batches of B frames: their cosine gives the same noise scale back
    batch = 4 * round(truth)
    a, b = (signal + torch.randn(dim, generator=gen, dtype=torch.float64) * sigma / batch**0.5 for _ in range(2))
    cos = float(torch.nn.functional.cosine_similarity(a, b, dim=0))
    assert bench.noise_scale_from_cosine(cos, batch) == pytest.approx(truth, rel=0.25)
    assert bench.noise_scale_from_cosine(-0.01, batch) == math.inf


def test_gradient_noise_of_a_ppo_checkpoint(tmp_path):
    """The per-env gradients average to the whole batch's policy gradient, and the benchmark
    reports a noise scale and consecutive batches' cosine for a real PPO run's checkpoint."""
    from test_ppo_trust_region import make_config

    from footsteps.checkpoint import checkpoint_path
    from footsteps.train import run_training

    small = ["algo.total_frames=128", "algo.frames_per_batch=64", "algo.minibatch_size=32"]
    small.append("env.termination.max_steps=40")
    run_training(make_config(*small), tmp_path / "run")
    bench = _load_benchmark("gradient_noise")
    ckpt = str(checkpoint_path(tmp_path / "run"))
    out = tmp_path / "noise.json"
    (summary,) = bench.main([ckpt, "--batches", "3", "--out", str(out)])
    assert summary["frames"] == 128 and summary["frames_per_batch"] == 64 and out.exists()
    assert set(summary["cos_by_param_mean"]) >= {"module.0.module.log_std"}
    (wider,) = bench.main([ckpt, "--batches", "2", "--envs", "3"])  # 3 envs of the run's 32 steps
    assert wider["frames_per_batch"] == 96
    assert len(summary["batches"]) == 3 and -1.0 <= summary["cos_mean"] <= 1.0
    assert summary["noise_scale_from_cos"] > 0
    assert all(r["trace"] > 0 for r in summary["batches"])

    # the per-env shares average to the gradient of the whole batch's objective
    from torchrl.envs.utils import ExplorationType, set_exploration_type

    from footsteps.checkpoint import load_checkpoint
    from footsteps.evaluation.runs import config_from_dict
    from footsteps.learners import make_learner
    from footsteps.rollouts.env import make_env
    from footsteps.training.init_from import apply_init_state

    state = load_checkpoint(ckpt)
    cfg = config_from_dict(state["config"], ckpt)
    env = make_env(cfg, seed=1)
    learner = make_learner(cfg, env)
    apply_init_state(learner.policy, learner, state, ckpt)
    with set_exploration_type(ExplorationType.RANDOM), torch.no_grad():
        batch = env.rollout(16, learner.policy, break_when_any_done=False)
    env.close()
    shares = bench.per_env_gradients(learner, batch.clone())
    learner._advantages(batch)
    adv = batch.get("advantage").squeeze(-1)
    adv = (adv - adv.mean()) / adv.std()
    params = [p for p in learner.policy.parameters() if p.requires_grad]
    log_prob = learner.policy.get_dist(batch.select("observation")).log_prob(batch.get("action"))
    whole = torch.autograd.grad(-(adv * log_prob).mean(), params)
    torch.testing.assert_close(shares.mean(0), torch.cat([g.reshape(-1) for g in whole]), rtol=1e-4, atol=1e-6)
