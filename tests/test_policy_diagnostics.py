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
