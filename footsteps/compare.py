"""Compare runs: `python -m footsteps.compare runs=[RUN_A,RUN_B,...]` or `sweep=MULTIRUN_DIR`.

Runs without <run>/eval/metrics.json are evaluated first (settings under `evaluate.`, e.g.
evaluate.episodes=10). Writes compare.html, CSVs and PNGs to out_dir (default <sweep>/compare
or ./compare); see footsteps.evaluation.comparison.
"""

from __future__ import annotations

import logging
import sys

import hydra
from omegaconf import DictConfig, OmegaConf

from footsteps.conf_dir import conf_dir
from footsteps.evaluation.schema import register_configs

log = logging.getLogger("footsteps.compare")
register_configs()


@hydra.main(version_base="1.3", config_path=str(conf_dir()), config_name="compare")
def main(dcfg: DictConfig) -> None:
    from footsteps.evaluation.comparison import compare_runs
    from footsteps.evaluation.runs import input_errors

    cfg = OmegaConf.to_object(dcfg)
    try:
        summary = compare_runs(cfg)
    except input_errors() as err:
        log.error("%s: %s", type(err).__name__, err)
        sys.exit(2)
    print(f"report: {summary['out_dir']}/compare.html")


if __name__ == "__main__":
    main()
