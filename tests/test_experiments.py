"""Every experiment (conf/experiment/*.yaml) trains for two updates at toy sizes, its own
settings otherwise kept: a recipe that composes but cannot run fails here, not in a user's
first minute."""

from __future__ import annotations

import csv
from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from footsteps.config import register_configs

CONF = Path(__file__).resolve().parents[1] / "conf"
EXPERIMENTS = sorted(p.stem for p in (CONF / "experiment").glob("*.yaml"))
NUM_ENVS, FRAMES_PER_BATCH = 4, 64
TINY = {  # sizes only: each recipe keeps its learner, task, reward and termination settings
    "ppo": ["algo.minibatch_size=32", "algo.hidden_sizes=[32,32]"],
    "sac": [
        "algo.warmup_frames=64",
        "algo.batch_size=16",
        "algo.buffer_size=512",
        "algo.hidden_sizes=[32,32]",
        "algo.critic_hidden_sizes=[32,32]",
    ],
}

register_configs()


def compose_config(overrides):
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        return compose("config", overrides=list(overrides))


@pytest.mark.parametrize("experiment", EXPERIMENTS)
def test_every_experiment_trains_for_two_updates(experiment, tmp_path, caplog):
    from footsteps.train import run_training

    base = [
        f"experiment={experiment}",
        "arch=simple",
        "logger=csv",
        f"env.num_envs={NUM_ENVS}",
        "env.num_threads=1",
        "torch_threads=1",
        f"algo.frames_per_batch={FRAMES_PER_BATCH}",
        f"algo.total_frames={2 * FRAMES_PER_BATCH}",
        "eval.every=0",
        "logger.video_every=0",
    ]
    learner = compose_config(base).algo.name
    cfg = OmegaConf.to_object(compose_config([*base, *TINY[learner]]))
    assert cfg.experiment == experiment
    with caplog.at_level("WARNING", logger="footsteps.train"):
        run_training(cfg, tmp_path / "run")
    unfaded = [r.message for r in caplog.records if "task.balance_assist fades to zero" in r.message]
    assert len(unfaded) == (experiment == "fast_assist")  # 128 frames end before its fade does
    with open(tmp_path / "run" / "metrics.csv", newline="") as f:
        steps = [int(row["step"]) for row in csv.DictReader(f) if row.get("step")]
    assert max(steps) == 2 * FRAMES_PER_BATCH
