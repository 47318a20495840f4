"""Evaluate a trained run: `python -m footsteps.evaluate run=PATH [modes=[forward,lateral]]
[episodes=20] [seed=0] [num_envs=8] [max_steps=400] [video=false] [wandb=false] [out_dir=DIR]`.

Rolls the run's policy out deterministically in each walking mode and writes metrics.json,
CSVs, the thesis's plots (Table 8.1, Figs 8.2-8.4), videos and report.html to <run>/eval (see
footsteps.evaluation.pipeline); logs them to the run's wandb run when it used wandb.
"""

from __future__ import annotations

import logging
import sys

import hydra
from omegaconf import DictConfig, OmegaConf

from footsteps.conf_dir import conf_dir
from footsteps.evaluation.schema import register_configs

log = logging.getLogger("footsteps.evaluate")
register_configs()


@hydra.main(version_base="1.3", config_path=str(conf_dir()), config_name="evaluate")
def main(dcfg: DictConfig) -> None:
    from footsteps.evaluation.pipeline import evaluate_run
    from footsteps.evaluation.runs import input_errors

    if OmegaConf.is_missing(dcfg, "run"):
        log.error("no run given: pass run=PATH (a training run folder or a checkpoint file)")
        sys.exit(2)
    cfg = OmegaConf.to_object(dcfg)
    try:
        result = evaluate_run(cfg)
    except input_errors() as err:
        log.error("%s: %s", type(err).__name__, err)
        sys.exit(2)
    print(f"report: {result['out_dir']}/report.html")


if __name__ == "__main__":
    main()
