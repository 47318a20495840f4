"""Before a multirun starts: refuse a sweep in which two jobs would share one job folder.

Job folders are named by the job's overrides minus `hydra.job.config.override_dirname.exclude_keys`
(settings that do not change what a job computes: threads, logging, checkpoint_every). Sweeping
one of those (`torch_threads=1,2`) would send two live jobs into one folder; the run lock would
stop the second, but it is better not to start the sweep at all.
"""

from __future__ import annotations

import logging
from collections import defaultdict

from hydra.experimental.callback import Callback

from footsteps.training.job_folder import job_folder_name

log = logging.getLogger("footsteps.train")


class SweepFolderCollisionError(ValueError):
    """Two or more jobs of a sweep map to one folder."""


def job_folders(config) -> dict[str, list[list[str]]] | None:
    """Job folder name -> the jobs' override lists, as Hydra's basic sweeper will launch them.

    None when the folders are not named by the overrides, or another sweeper expands the sweep.
    """
    from hydra._internal.config_loader_impl import get_overrides_dirname
    from hydra._internal.core_plugins.basic_sweeper import BasicSweeper
    from hydra.core.override_parser.overrides_parser import OverridesParser

    hydra_cfg = config.hydra
    sweeper = str(hydra_cfg.sweeper.get("_target_", ""))
    subdir = hydra_cfg.sweep._get_node("subdir")._value()  # unresolved: ${hydra:job.override_dirname}
    if not sweeper.endswith("BasicSweeper") or "override_dirname" not in str(subdir):
        return None
    params = hydra_cfg.sweeper.get("params") or {}
    arguments = [f"{k}={v}" for k, v in params.items()] + list(hydra_cfg.overrides.task)
    parser = OverridesParser.create()
    batches = BasicSweeper.split_arguments(parser.parse_overrides(arguments), None)
    dirname_cfg = hydra_cfg.job.config.override_dirname
    folders: dict[str, list[list[str]]] = defaultdict(list)
    for batch in batches:
        for job in batch:
            name = get_overrides_dirname(
                parser.parse_overrides(job),
                exclude_keys=list(dirname_cfg.exclude_keys),
                item_sep=dirname_cfg.item_sep,
                kv_sep=dirname_cfg.kv_sep,
            )
            folders[job_folder_name(name)].append(job)
    return folders


def check_sweep_folders(config) -> None:
    folders = job_folders(config)
    if not folders:
        return
    shared = {name: jobs for name, jobs in folders.items() if len(jobs) > 1}
    if not shared:
        return
    name, jobs = next(iter(shared.items()))
    differing = sorted({o for job in jobs for o in job} - set.intersection(*(set(j) for j in jobs)))
    excluded = sorted({o.split("=", 1)[0] for o in differing})
    raise SweepFolderCollisionError(
        f"this sweep sends {len(jobs)} jobs into one folder ({name or '<no overrides>'}): they "
        f"differ only in {', '.join(differing)}, which job folder names leave out "
        f"(hydra.job.config.override_dirname.exclude_keys has {', '.join(excluded)}). Sweep a "
        "setting that changes what is computed, or run the variants as separate sweeps "
        f"({sum(len(j) for j in shared.values())} jobs in {len(shared)} shared folders)"
    )


class SweepFolderCheck(Callback):
    def on_multirun_start(self, config, **kwargs) -> None:
        try:
            check_sweep_folders(config)
        except SweepFolderCollisionError as err:
            # Hydra turns a callback's exception into a warning and goes on: exit instead.
            log.error("%s", err)
            raise SystemExit(2) from None
