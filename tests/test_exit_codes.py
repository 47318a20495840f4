"""What a script or scheduler sees: exit statuses, messages without tracebacks, honest summaries."""

from __future__ import annotations

import json
import logging
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def train_cli(tmp_path: Path, *overrides: str) -> subprocess.CompletedProcess:
    args = [
        sys.executable,
        "-m",
        "footsteps.train",
        "experiment=smoke",
        "logger=csv",
        f"run_dir={tmp_path / 'run'}",
        f"hydra.run.dir={tmp_path / 'hydra'}",
        *overrides,
    ]
    return subprocess.run(
        args, env={**os.environ, "PYTHONPATH": str(ROOT)}, cwd=tmp_path, capture_output=True, text=True, timeout=300
    )


def test_bad_input_is_one_message_and_status_2(tmp_path):
    missing = tmp_path / "nowhere" / "model.ckpt"
    out = train_cli(tmp_path, "arch=locomotion", f"decoder.checkpoint={missing}")
    assert out.returncode == 2, out.stderr[-3000:]
    assert f"error: decoder checkpoint {missing} (decoder.checkpoint) does not exist" in out.stderr
    assert "Traceback" not in out.stderr + out.stdout
    status = json.loads((tmp_path / "run" / "status.json").read_text())
    assert status["state"] == "failed" and "does not exist" in status["error"]


def test_summary_does_not_count_evaluations_as_jobs(tmp_path):
    from footsteps.sweep_summary import find_jobs, main

    job = tmp_path / "sweep" / "arch=simple"
    (job / "eval").mkdir(parents=True)
    (job / "status.json").write_text(json.dumps({"state": "done", "frames": 512, "total_frames": 512}))
    (job / "metrics.csv").write_text("step,train/reward\n512,0.5\n")
    (job / "eval" / "metrics.csv").write_text("mode,fall_rate\nforward,0.0\n")
    assert find_jobs(tmp_path / "sweep") == [job]
    assert main([str(tmp_path / "sweep"), "--check", "--quiet"]) == 0


def test_stand_pose_fallback_said_once(caplog):
    from footsteps.sim import stand_pose
    from footsteps.sim.model import build_humanoid_model

    stand_pose._FALLBACK_SAID = False
    hm = build_humanoid_model()
    with caplog.at_level(logging.INFO, logger="footsteps.sim.stand_pose"):
        for _ in range(3):
            stand_pose.load_stand_pose(hm)
    said = [r for r in caplog.records if "solving a standing pose instead" in r.getMessage()]
    assert len(said) <= 1  # none when the mocap file is installed


def test_compare_names_mixed_evaluation_settings(caplog):
    from footsteps.evaluation.comparison import _warn_on_mixed_settings, mixed_settings

    def entry(label, **settings):
        return {
            "label": label,
            "metrics": {"settings": {"episodes": 10, "max_steps": 800, "modes": ["forward"], "seed": 0, **settings}},
        }

    same = [entry("a"), entry("b")]
    assert mixed_settings(same) == {}
    mixed = [entry("a"), entry("b", episodes=2, modes=["forward", "stairs"])]
    assert mixed_settings(mixed) == {
        "episodes": {"a": 10, "b": 2},
        "modes": {"a": ["forward"], "b": ["forward", "stairs"]},
    }
    with caplog.at_level(logging.WARNING):
        _warn_on_mixed_settings(mixed)
    assert "different episodes (a: 10, b: 2)" in caplog.text and "different modes" in caplog.text


def test_no_divisibility_warning_from_the_collector(tmp_path):
    # 100 M thesis frames are not a multiple of 57,600: the collector is asked for whole batches.
    out = train_cli(
        tmp_path,
        "env.num_envs=2",
        "algo.frames_per_batch=64",
        "algo.minibatch_size=32",
        "algo.total_frames=100",
        "torch_threads=1",
    )
    assert out.returncode == 0, out.stderr[-3000:]
    assert "divisible" not in out.stderr + out.stdout
