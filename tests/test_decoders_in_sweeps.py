"""Decoders in mixed sweeps: per-architecture files, arch=simple ignoring them, short folders."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from footsteps.rollouts.env import decoder_file, make_decoder
from footsteps.testing import compose_train_config
from footsteps.training.job_folder import job_folder_name

ROOT = Path(__file__).resolve().parents[1]


def test_each_arch_takes_its_own_decoder_file(tmp_path):
    files = {"locomotion": "/data/loco/model.ckpt", "general": "/data/gen/model.ckpt"}
    overrides = [f"decoder.checkpoints.{a}={p}" for a, p in files.items()]
    for arch in ("locomotion", "general"):
        cfg = compose_train_config([f"arch={arch}", *overrides])
        assert decoder_file(cfg.decoder) == files[arch]
    cfg = compose_train_config(["arch=general", *overrides, "decoder.checkpoint=/x/one.ckpt"])
    assert decoder_file(cfg.decoder) == "/x/one.ckpt"  # the single-file setting wins


def test_simple_ignores_decoder_settings():
    cfg = compose_train_config(
        ["arch=simple", "decoder.checkpoint=/nowhere/model.ckpt", "decoder.checkpoints.locomotion=/nowhere/l.ckpt"]
    )
    assert make_decoder(cfg.decoder) is None  # no error for the missing files


def test_path_values_become_short_tokens():
    name = "arch=locomotion,decoder.checkpoints.locomotion=/data/mocapact/locomotion/model.ckpt,seed=0"
    short = job_folder_name(name)
    assert "/" not in short and short.startswith("arch=locomotion,decoder.checkpoints.locomotion=model-")
    assert short.endswith(",seed=0")
    other = job_folder_name(name.replace("/locomotion/", "/general/"))
    assert other != short, "two paths, two folders"
    assert job_folder_name(name) == short, "stable across launches"
    assert job_folder_name("seed=0,torch_threads=2") == "seed=0,torch_threads=2"
    assert job_folder_name("") == ""


def test_simple_job_of_a_mixed_sweep_trains_in_a_short_folder(tmp_path):
    # arch=simple with a (missing) locomotion decoder file, as in -m arch=simple,locomotion
    decoder = tmp_path / "decoders" / "locomotion" / "model.ckpt"
    sweep = tmp_path / "sweep"
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "footsteps.train",
            "-m",
            "arch=simple",
            f"decoder.checkpoints.locomotion={decoder}",
            "experiment=smoke",
            "logger=csv",
            "env.num_envs=2",
            "algo.frames_per_batch=64",
            "algo.minibatch_size=32",
            "algo.total_frames=64",
            "torch_threads=1",
            f"hydra.sweep.dir={sweep}",
        ],
        env={**os.environ, "PYTHONPATH": str(ROOT)},
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert out.returncode == 0, out.stderr[-3000:]
    (job,) = [p for p in sweep.iterdir() if p.is_dir()]
    assert ",arch=simple,decoder.checkpoints.locomotion=model-" in job.name and "/" not in job.name, job.name
    assert (job / "checkpoints" / "checkpoint.pt").is_file()
