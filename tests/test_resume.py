"""Checkpoints that resume: SIGTERM a smoke run mid-way, resume it, and check it continues.

The run is a real `python -m footsteps.train` subprocess (signals), twice with the same command.
Between the two, a Trainer built in process on the run folder must start from the saved weights.
Also: a corrupt checkpoint gives load_checkpoint's clear error, and a save that fails before the
rename keeps the previous checkpoint and leaves no temporary file.
"""

from __future__ import annotations

import csv
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from footsteps.checkpoint import checkpoint_path, load_checkpoint, save_checkpoint
from footsteps.config import register_configs

ROOT = Path(__file__).resolve().parents[1]
CONF = ROOT / "conf"
FRAMES_PER_BATCH, UPDATES = 256, 4
TOTAL = FRAMES_PER_BATCH * UPDATES
STARTUP_TIMEOUT = 180  # s until the first checkpoint (imports, env, one update) on a busy machine

register_configs()


def overrides(run_dir: Path) -> list[str]:
    return [
        "experiment=smoke",
        "logger=csv",
        f"run_dir={run_dir}",
        "env.num_envs=4",
        f"algo.frames_per_batch={FRAMES_PER_BATCH}",
        "algo.minibatch_size=128",
        f"algo.total_frames={TOTAL}",
        "checkpoint_every=1",
        "torch_threads=1",
    ]


def make_config(args):
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        return OmegaConf.to_object(compose("config", overrides=list(args)))


def start(run_dir: Path, log: Path) -> subprocess.Popen:
    # Hydra's own output (.hydra/, train.log) goes beside the run, not into the repo's runs/.
    args = [*overrides(run_dir), f"hydra.run.dir={run_dir.parent / 'hydra'}"]
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")]))}
    with open(log, "w") as out:  # the child keeps its own copy of the descriptor
        return subprocess.Popen(
            [sys.executable, "-m", "footsteps.train", *args],
            cwd=run_dir.parent,
            env=env,
            stdout=out,
            stderr=subprocess.STDOUT,
        )


def read_steps(run_dir: Path) -> list[int]:
    with open(run_dir / "metrics.csv", newline="") as f:
        return [int(row["step"]) for row in csv.DictReader(f)]


def assert_same_tensors(actual: dict, expected: dict, what: str):
    assert actual.keys() == expected.keys(), what
    for key in expected:
        torch.testing.assert_close(actual[key], expected[key], rtol=0, atol=0, msg=f"{what}: {key}")


@pytest.fixture(scope="module")
def interrupted(tmp_path_factory):
    """A smoke run stopped by SIGTERM once its first checkpoint is written."""
    root = tmp_path_factory.mktemp("resume")
    run_dir = root / "run"
    log = root / "first.log"
    proc = start(run_dir, log)
    path = checkpoint_path(run_dir)
    deadline = time.monotonic() + STARTUP_TIMEOUT
    try:
        while not path.exists():
            if proc.poll() is not None:
                pytest.fail(f"run exited ({proc.returncode}) before its first checkpoint:\n{log.read_text()[-3000:]}")
            if time.monotonic() > deadline:
                pytest.fail(f"no checkpoint after {STARTUP_TIMEOUT} s:\n{log.read_text()[-3000:]}")
            time.sleep(0.05)
        proc.send_signal(signal.SIGTERM)
        returncode = proc.wait(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    state = load_checkpoint(path)
    return {
        "root": root,
        "dir": run_dir,
        "returncode": returncode,
        "output": log.read_text(),
        "state": state,
        "steps": read_steps(run_dir),
    }


@pytest.fixture(scope="module")
def resumed(interrupted):
    """The same command again, after the in-process checks of `interrupted`."""
    log = interrupted["root"] / "second.log"
    proc = start(interrupted["dir"], log)
    try:
        returncode = proc.wait(timeout=STARTUP_TIMEOUT)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    output = log.read_text()
    assert returncode == 0, output[-3000:]
    return {
        "output": output,
        "state": load_checkpoint(checkpoint_path(interrupted["dir"])),
        "steps": read_steps(interrupted["dir"]),
    }


def test_sigterm_saves_and_exits(interrupted):
    # a stopped run is not a finished one: 128 + SIGTERM, as a shell reports a signal
    assert interrupted["returncode"] == 128 + signal.SIGTERM, interrupted["output"][-3000:]
    assert "received SIGTERM" in interrupted["output"]
    # third-party noise stays out of a run's output
    for noise in ("DeprecationWarning", "opentelemetry", "No OpenGL_accelerate"):
        assert noise not in interrupted["output"], noise
    frames = interrupted["state"]["frames"]
    assert 0 < frames < TOTAL
    assert frames % FRAMES_PER_BATCH == 0
    assert interrupted["state"]["updates"] == frames // FRAMES_PER_BATCH
    # Every logged update is in the checkpoint, and only those.
    assert interrupted["steps"] == list(range(FRAMES_PER_BATCH, frames + 1, FRAMES_PER_BATCH))
    assert not list(checkpoint_path(interrupted["dir"]).parent.glob(".*tmp*"))


def test_trainer_starts_from_the_saved_state(interrupted):
    """Built on the run folder (resume=true), the Trainer holds exactly what was saved."""
    from footsteps.training.loop import Trainer

    saved = load_checkpoint(checkpoint_path(interrupted["dir"]))  # as on disk now
    trainer = Trainer(make_config(overrides(interrupted["dir"])), interrupted["dir"])
    try:
        assert trainer.frames == saved["frames"]
        assert trainer.updates == saved["updates"]
        assert_same_tensors(trainer.policy.state_dict(), saved["policy"], "policy")
        assert_same_tensors(trainer.learner.critic.state_dict(), saved["learner"]["critic"], "critic")
        assert_same_tensors(trainer.learner.return_norm.state_dict(), saved["learner"]["return_norm"], "return_norm")
        # The observation statistics travel inside the networks' state.
        stats = [k for k in saved["policy"] if k.endswith("stats.count")]
        assert stats and float(saved["policy"][stats[0]]) >= FRAMES_PER_BATCH
        optimizer = trainer.learner.optimizer.state_dict()
        assert optimizer["param_groups"] == saved["learner"]["optimizer"]["param_groups"]
        for index, entry in saved["learner"]["optimizer"]["state"].items():
            assert_same_tensors(optimizer["state"][index], entry, f"optimizer state {index}")
        assert trainer.base_env.rng_state() == saved["env_rng"]
        assert torch.equal(torch.get_rng_state(), saved["rng"]["torch"])
    finally:
        trainer.close()


def test_resume_continues_from_the_checkpoint(interrupted, resumed):
    frames = interrupted["state"]["frames"]
    assert f"at {frames} frames" in resumed["output"]
    assert "resumed" in resumed["output"]
    assert resumed["state"]["frames"] == TOTAL
    assert resumed["state"]["updates"] == UPDATES
    # Steps before the stop, then from F + frames_per_batch on: no gap, no duplicate.
    assert resumed["steps"][: len(interrupted["steps"])] == interrupted["steps"]
    after = resumed["steps"][len(interrupted["steps"]) :]
    assert after[0] == frames + FRAMES_PER_BATCH
    assert resumed["steps"] == list(range(FRAMES_PER_BATCH, TOTAL + 1, FRAMES_PER_BATCH))
    # The resumed run trained further from the saved weights.
    before, final = interrupted["state"]["policy"], resumed["state"]["policy"]
    assert any(not torch.equal(before[k], final[k]) for k in before)


def test_complete_run_is_not_retrained(interrupted, resumed):
    from footsteps.train import run_training

    metrics = run_training(make_config([*overrides(interrupted["dir"]), "logger=none"]), interrupted["dir"])
    assert metrics == {}
    assert load_checkpoint(checkpoint_path(interrupted["dir"]))["frames"] == TOTAL


def test_resume_with_another_arch_is_refused(interrupted, tmp_path):
    from footsteps.decoders.testing import write_mocapact_checkpoint
    from footsteps.run_folder import claim_run_folder
    from footsteps.training.loop import Trainer

    run_dir = claim_run_folder(tmp_path / "run")  # a run folder of ours, with that run's checkpoint
    shutil.copytree(interrupted["dir"] / "checkpoints", run_dir / "checkpoints")
    ckpt, _ = write_mocapact_checkpoint(tmp_path / "decoder.ckpt", embed_size=4)
    cfg = make_config(
        [
            *overrides(run_dir),
            "env.num_envs=2",
            "algo.frames_per_batch=128",
            "arch=locomotion",
            f"decoder.checkpoint={ckpt}",
        ]
    )
    with pytest.raises(RuntimeError, match="arch.name: 'simple' -> 'locomotion'"):
        Trainer(cfg, run_dir)


# -- checkpoint files ----------------------------------------------------------------------------


@pytest.mark.parametrize("damage", ["truncated", "garbage", "empty"])
def test_corrupt_checkpoint_is_a_clear_error(interrupted, tmp_path, damage):
    data = checkpoint_path(interrupted["dir"]).read_bytes()
    path = tmp_path / "checkpoints" / "checkpoint.pt"
    path.parent.mkdir()
    path.write_bytes({"truncated": data[: len(data) // 2], "garbage": os.urandom(4096), "empty": b""}[damage])
    with pytest.raises(RuntimeError, match="is not a readable footsteps checkpoint") as err:
        load_checkpoint(path)
    assert str(path) in str(err.value)
    assert "delete it" in str(err.value)


def test_corrupt_checkpoint_stops_the_resume(interrupted, tmp_path):
    from footsteps.run_folder import claim_run_folder
    from footsteps.train import run_training

    run_dir = claim_run_folder(tmp_path / "run")  # a run folder of ours whose checkpoint is damaged
    path = checkpoint_path(run_dir)
    path.parent.mkdir(parents=True)
    path.write_bytes(checkpoint_path(interrupted["dir"]).read_bytes()[:1000])
    cfg = make_config([*overrides(run_dir), "env.num_envs=2", "algo.frames_per_batch=128"])
    with pytest.raises(RuntimeError, match="is not a readable footsteps checkpoint"):
        run_training(cfg, run_dir)


def test_foreign_or_missing_checkpoint(tmp_path):
    path = tmp_path / "checkpoint.pt"
    with pytest.raises(FileNotFoundError, match="no checkpoint at"):
        load_checkpoint(path)
    torch.save({"state_dict": {}}, path)
    with pytest.raises(RuntimeError, match="not a footsteps checkpoint of format"):
        load_checkpoint(path)
    torch.save([1, 2], path)
    with pytest.raises(RuntimeError, match="not a footsteps checkpoint of format"):
        load_checkpoint(path)


@pytest.mark.parametrize(
    "failure", [OSError("No space left on device"), KeyboardInterrupt()], ids=["disk_full", "interrupted"]
)
def test_failed_save_keeps_the_old_checkpoint(tmp_path, monkeypatch, failure):
    path = tmp_path / "checkpoints" / "checkpoint.pt"
    save_checkpoint(path, {"frames": 256, "policy": {"w": torch.ones(3)}})
    before = path.read_bytes()

    def failing_save(obj, f, *args, **kwargs):  # dies halfway through writing the new file
        f.write(b"PK\x03\x04 partial")
        raise failure

    monkeypatch.setattr(torch, "save", failing_save)
    with pytest.raises(type(failure)):
        save_checkpoint(path, {"frames": 512, "policy": {"w": torch.zeros(3)}})
    monkeypatch.undo()
    assert path.read_bytes() == before
    assert sorted(p.name for p in path.parent.iterdir()) == ["checkpoint.pt"], "temp file left behind"
    assert load_checkpoint(path, validate=False)["frames"] == 256  # a partial state: only the writer is tested


def test_save_replaces_atomically(tmp_path):
    path = tmp_path / "checkpoints" / "checkpoint.pt"
    save_checkpoint(path, {"frames": 1})
    save_checkpoint(path, {"frames": 2})
    assert load_checkpoint(path, validate=False)["frames"] == 2
    assert sorted(p.name for p in path.parent.iterdir()) == ["checkpoint.pt"]
