"""Train the high-level policy: `python -m footsteps.train arch=locomotion [algo=sac|crossq]`.

The entry point: Hydra composes the config, footsteps.training.jobs adds what sweeps need, and
footsteps.training.loop.Trainer runs the learner of `algo=` (footsteps/learners/: PPO, the
thesis's, or SAC and its CrossQ variant) over the env and a Collector. Metrics go under train/,
loss/ and time/ with step = collected frames. A checkpoint (weights, optimizer, normalization statistics,
frames, RNG states, resolved config) is written atomically every `checkpoint_every` updates, at
the end and on SIGTERM/SIGINT; running again in the same run folder continues from it.
"""

from __future__ import annotations

import logging
from pathlib import Path

import hydra
from omegaconf import DictConfig

from footsteps.conf_dir import conf_dir
from footsteps.config import Config, register_configs
from footsteps.training.job_folder import register_resolver
from footsteps.training.stop import StopRequest

log = logging.getLogger("footsteps.train")
register_configs()
register_resolver()


def run_training(cfg: Config, run_dir: Path) -> dict:
    """Train per `cfg` in `run_dir`; returns the final metrics. Importable for tests/sweeps."""
    from footsteps.config_checks import check_config
    from footsteps.config_notices import config_notices
    from footsteps.run_folder import claim_run_folder
    from footsteps.training.loop import Trainer

    check_config(cfg)  # before the folder is made
    for notice in config_notices(cfg):
        log.warning(notice)
    claim_run_folder(run_dir, cfg.resume)  # ours, or refused before anything is written there
    trainer = Trainer(cfg, run_dir)
    try:
        with StopRequest() as stop:
            return trainer.train(stop)
    finally:
        trainer.close()


@hydra.main(version_base="1.3", config_path=str(conf_dir()), config_name="config")
def main(dcfg: DictConfig) -> float:
    # One run, or one job of a multirun (status file, skip when done, a failed job does not
    # stop the sweep, per-job thread budget, wandb group): footsteps.training.jobs.
    from footsteps.training.jobs import run_job

    return run_job(dcfg)


if __name__ == "__main__":
    main()
