"""algo=sac through the one Trainer: every arch trains for a few frames, the checkpoint holds
everything a SAC run needs (and evaluation rebuilds its policy), a resumed learner is the saved
one exactly, and a SIGKILLed run resumes with a monotonic history."""

from __future__ import annotations

import csv
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from footsteps.checkpoint import checkpoint_path, load_checkpoint
from footsteps.config import register_configs

ROOT = Path(__file__).resolve().parents[1]
CONF = ROOT / "conf"
EMBED = {"locomotion": 5, "general": 8}
NUM_ENVS, FRAMES_PER_BATCH = 4, 128
SMALL = [
    "experiment=smoke_sac",
    "logger=csv",
    f"env.num_envs={NUM_ENVS}",
    "env.num_threads=1",
    f"algo.frames_per_batch={FRAMES_PER_BATCH}",
    "algo.warmup_frames=128",
    "algo.batch_size=32",
    "algo.utd_ratio=0.125",
    "torch_threads=1",
]
STARTUP_TIMEOUT = 240

register_configs()


def make_config(overrides):
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        return OmegaConf.to_object(compose("config", overrides=list(overrides)))


def read_steps(run_dir: Path) -> list[int]:
    with open(run_dir / "metrics.csv", newline="") as f:
        return [int(row["step"]) for row in csv.DictReader(f)]


def arch_overrides(arch: str, root: Path) -> list[str]:
    from footsteps.decoders.testing import write_mocapact_checkpoint

    if arch == "simple":
        return ["arch=simple"]
    ckpt, _ = write_mocapact_checkpoint(root / f"{arch}.ckpt", embed_size=EMBED[arch])
    return [f"arch={arch}", f"decoder.checkpoint={ckpt}"]


@pytest.mark.parametrize("arch, variant", [("simple", "sac"), ("locomotion", "crossq"), ("general", "sac")])
def test_every_arch_trains_with_sac_and_its_policy_evaluates(tmp_path, arch, variant):
    from footsteps.learners import make_policy
    from footsteps.rollouts.env import make_env
    from footsteps.train import run_training

    cfg = make_config([*SMALL, f"algo={variant}", *arch_overrides(arch, tmp_path), "algo.total_frames=384"])
    assert (cfg.algo.variant, cfg.algo.critic_type) == (variant, "batchrenorm" if variant == "crossq" else "layernorm")
    run_dir = tmp_path / "run"
    metrics = run_training(cfg, run_dir)
    for key in (
        "train/q_mean",
        "loss/critic",
        "loss/actor",
        "train/alpha",
        "train/entropy",
        "train/replay_size",
        "time/updates_per_s",
        "time/fps",
        "train/episode_length",
    ):
        assert key in metrics, key
    assert metrics["train/replay_size"] == 384
    state = load_checkpoint(checkpoint_path(run_dir))
    assert state["algo"] == "sac" and state["frames"] == 384
    learner = state["learner"]
    assert learner["replay"]["len"] == 384 and learner["replay"]["added"] == 384
    assert (checkpoint_path(run_dir).parent / learner["replay"]["file"]).is_file()
    env = make_env(cfg, seed=0)
    try:
        policy = make_policy(cfg, env)
        policy.load_state_dict(state["policy"])  # what evaluation does with the checkpoint
        size = 56 if arch == "simple" else EMBED[arch]
        from torchrl.envs.utils import ExplorationType, set_exploration_type

        with set_exploration_type(ExplorationType.DETERMINISTIC), torch.no_grad():
            rollout = env.rollout(3, policy, break_when_any_done=False)
        assert rollout["action"].shape == (NUM_ENVS, 3, size)
        assert rollout["action"].abs().max() <= float(env.action_spec.space.high.max())
    finally:
        env.close()


def test_a_resumed_sac_learner_is_the_saved_one(tmp_path):
    from footsteps.train import run_training
    from footsteps.training.loop import Trainer

    run_dir = tmp_path / "run"
    first = make_config([*SMALL, "algo.total_frames=384", "checkpoint_every=1"])
    run_training(first, run_dir)
    saved = load_checkpoint(checkpoint_path(run_dir))
    # the same run to twice the frames: it resumes from the checkpoint
    trainer = Trainer(make_config([*SMALL, "algo.total_frames=768", "checkpoint_every=1"]), run_dir)
    try:
        assert trainer.frames == 384
        learner = trainer.learner
        ours = learner.state_dict()
        for name in ("loss", "optimizers"):
            assert_same(ours[name], saved["learner"][name], name)
        assert_same(trainer.policy.state_dict(), saved["policy"], "policy")
        assert len(learner.replay) == 384
        assert ours["replay"] == saved["learner"]["replay"]
        assert torch.equal(torch.get_rng_state(), saved["rng"]["torch"])
    finally:
        trainer.close()


def assert_same(actual, expected, what):
    if isinstance(expected, dict):
        assert set(actual) == set(expected), what
        for key in expected:
            assert_same(actual[key], expected[key], f"{what}.{key}")
    elif isinstance(expected, (list, tuple)):
        assert len(actual) == len(expected), what
        for i, (a, e) in enumerate(zip(actual, expected)):
            assert_same(a, e, f"{what}[{i}]")
    elif isinstance(expected, torch.Tensor):
        assert torch.equal(actual, expected), what
    else:
        assert actual == expected, what


def test_a_sigkilled_sac_run_resumes_with_a_monotonic_history(tmp_path):
    run_dir = tmp_path / "run"
    total = 8 * FRAMES_PER_BATCH
    args = [
        *SMALL,
        f"algo.total_frames={total}",
        "checkpoint_every=2",
        f"run_dir={run_dir}",
        f"hydra.run.dir={tmp_path / 'hydra'}",
    ]
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")]))}

    def start(log: Path) -> subprocess.Popen:
        with open(log, "w") as out:
            return subprocess.Popen(
                [sys.executable, "-m", "footsteps.train", *args],
                cwd=tmp_path,
                env=env,
                stdout=out,
                stderr=subprocess.STDOUT,
            )

    path = checkpoint_path(run_dir)
    proc = start(tmp_path / "first.log")
    deadline = time.monotonic() + STARTUP_TIMEOUT
    try:
        while not path.exists():
            if proc.poll() is not None:
                pytest.fail(
                    f"exited ({proc.returncode}) before its first checkpoint:\n"
                    f"{(tmp_path / 'first.log').read_text()[-3000:]}"
                )
            assert time.monotonic() < deadline, "no checkpoint in time"
            time.sleep(0.05)
        # past the first checkpoint, before the end: a kill with no chance to save
        while len(read_steps(run_dir)) < 3 and proc.poll() is None:
            time.sleep(0.05)
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    killed_at = load_checkpoint(path)["frames"]
    assert 0 < killed_at < total
    proc = start(tmp_path / "second.log")
    assert proc.wait(timeout=STARTUP_TIMEOUT) == 0, (tmp_path / "second.log").read_text()[-3000:]
    steps = read_steps(run_dir)
    assert steps == sorted(set(steps)), steps  # cut back to the checkpoint, then continued
    assert steps[-1] == total
    final = load_checkpoint(path)
    assert final["frames"] == total
    assert final["learner"]["replay"]["len"] == total  # the batches after the checkpoint, again
    replays = sorted(p.name for p in path.parent.glob("replay-*.pt"))
    assert final["learner"]["replay"]["file"] in replays


def _benchmark_on_a_smoke_checkpoint(tmp_path, name: str):
    """(the module benchmarks/<name>.py, the checkpoint of a 256-frame smoke SAC run)."""
    import importlib.util

    from footsteps.train import run_training

    run_dir = tmp_path / "run"
    run_training(make_config([*SMALL, "algo.total_frames=256"]), run_dir)
    spec = importlib.util.spec_from_file_location(name, ROOT / "benchmarks" / f"{name}.py")
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    return bench, str(checkpoint_path(run_dir))


def test_the_value_check_benchmark_compares_critics_with_returns(tmp_path):
    import math

    bench, ckpt = _benchmark_on_a_smoke_checkpoint(tmp_path, "sac_value_check")
    rows = bench.main([ckpt, "--envs", "2", "--steps", "20"])
    assert [row["mode"] for row in rows] == ["random", "deterministic"]
    for row in rows:
        assert len(row["q"]) == 2 and all(math.isfinite(q) for q in row["q"])
        assert row["return"] > 0 and "grf" in row["terms"]


def test_the_fall_diagnosis_benchmark_reads_a_checkpoint_per_mode(tmp_path):
    import math

    bench, ckpt = _benchmark_on_a_smoke_checkpoint(tmp_path, "fall_diagnosis")
    rows = bench.main([ckpt, "--modes", "forward", "standing", "--episodes", "2"])
    forward, standing = rows
    assert forward["mode"] == "forward" and len(forward["length"]) == 2 and min(forward["length"]) > 0
    assert all(math.isfinite(x) for x in forward["root_along_plan"])  # a forward plan has a direction
    assert all(math.isnan(x) for x in standing["root_along_plan"])  # a standing plan has none
    assert all(0.0 <= x <= 1.0 for x in forward["foot_off_ground"]) and "step" in forward["terms"]
