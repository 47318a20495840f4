"""Log an evaluation to Weights & Biases: plots as wandb.Image, tables as wandb.Table, videos
as wandb.Video, metrics as eval/<mode>/<name> (history and summary).

The run's own wandb run is resumed by the id in <run>/wandb_run_id (in <run>/wandb, where
training wrote it); without one, a new run is made in the output folder. Offline unless
wandb_mode or $WANDB_MODE says otherwise (`wandb sync` uploads offline runs later).
"""

from __future__ import annotations

import logging
import os
from pathlib import Path

log = logging.getLogger(__name__)


def _table(rows: list[dict]):
    import wandb

    columns = list(rows[0]) if rows else []
    for row in rows[1:]:
        columns += [c for c in row if c not in columns]
    return wandb.Table(columns=columns, data=[[row.get(c) for c in columns] for row in rows])


def open_run(run, out_dir: Path, mode: str | None = None):
    """Resume `run`'s wandb run (LoadedRun) or start one for this evaluation."""
    import wandb

    mode = mode or os.environ.get("WANDB_MODE") or "offline"
    logger = run.config.logger
    common = dict(project=logger.project, entity=logger.entity, group=logger.group, mode=mode,
                  reinit="finish_previous", settings=wandb.Settings(quiet=True, console="off"))
    run_id = run.wandb_run_id
    if run_id:
        return wandb.init(id=run_id, resume="allow", dir=str(run.run_dir), name=run.name, **common)
    out_dir.mkdir(parents=True, exist_ok=True)
    return wandb.init(dir=str(out_dir), name=f"eval-{run.name}", job_type="eval",
                      config={"run": str(run.run_dir), "arch": run.arch, **run.config_dict}, **common)


def log_evaluation(run, out_dir: Path, metrics: dict, plots: dict[str, Path],
                   tables: dict[str, list[dict]], videos: dict[str, Path],
                   mode: str | None = None) -> dict:
    """Log everything in one wandb.log call; returns {"id", "dir", "mode"} of the wandb run."""
    import wandb

    wrun = open_run(run, Path(out_dir), mode)
    try:
        payload = {}
        for name, path in plots.items():
            payload[f"eval/plots/{name}"] = wandb.Image(str(path), caption=name)
        for name, rows in tables.items():
            payload[f"eval/tables/{name}"] = _table(rows)
        for name, path in videos.items():
            payload[f"eval/videos/{name}"] = wandb.Video(str(path), format="mp4", caption=name)
        scalars = {
            f"eval/{m}/{key}": value
            for m, values in metrics["modes"].items()
            for key, value in values.items()
            if value is not None
        }
        payload.update(scalars)
        # At the run's frame count, the x axis of its training curves (eval/* also plot against
        # eval/frames, for a resumed online run whose last step is already past it).
        frames = int(metrics.get("frames") or 0)
        wrun.define_metric("eval/*", step_metric="eval/frames")
        payload["eval/frames"] = frames
        if wrun.step <= frames:
            wrun.log(payload, step=frames)
        else:
            wrun.log(payload)
        wrun.summary.update({**scalars, "eval/frames": metrics.get("frames")})
        info = {"id": wrun.id, "dir": str(Path(wrun.dir).parent), "mode": wrun.settings.mode}
    finally:
        wrun.finish()
    log.info("logged the evaluation to wandb run %s (%s)", info["id"], info["dir"])
    return info
