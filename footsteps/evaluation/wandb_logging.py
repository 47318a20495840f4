"""Log an evaluation to Weights & Biases: plots as wandb.Image, tables as wandb.Table, videos
as wandb.Video, metrics as eval/<mode>/<name> (history and summary).

Each evaluation is a wandb run of its own (job_type=eval, in the output folder), in the training
run's group (footsteps.config.LoggerConfig.wandb_group), so the UI shows a run's training and
its evaluations together; its config names the training run and its wandb id. Offline unless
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
    """A new wandb run (job_type=eval) for this evaluation of `run` (LoadedRun)."""
    import wandb

    mode = mode or os.environ.get("WANDB_MODE") or "offline"
    logger = run.config.logger
    out_dir.mkdir(parents=True, exist_ok=True)
    config = {"run": str(run.run_dir), "train_run_id": run.wandb_run_id, "arch": run.arch, **run.config_dict}
    return wandb.init(
        project=logger.project,
        entity=logger.entity,
        group=logger.wandb_group(run.name),
        job_type="eval",
        name=f"eval-{run.name}",
        dir=str(out_dir),
        config=config,
        mode=mode,
        reinit="finish_previous",
        settings=wandb.Settings(quiet=True, console="off"),
    )


def log_evaluation(
    run,
    out_dir: Path,
    metrics: dict,
    plots: dict[str, Path],
    tables: dict[str, list[dict]],
    videos: dict[str, Path],
    mode: str | None = None,
) -> dict:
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
        # eval/frames, which the group's charts can share).
        frames = int(metrics.get("frames") or 0)
        wrun.define_metric("eval/*", step_metric="eval/frames")
        payload["eval/frames"] = frames
        wrun.log(payload, step=frames)
        wrun.summary.update({**scalars, "eval/frames": metrics.get("frames")})
        info = {"id": wrun.id, "dir": str(Path(wrun.dir).parent), "mode": wrun.settings.mode}
    finally:
        wrun.finish()
    log.info("logged the evaluation to wandb run %s (%s)", info["id"], info["dir"])
    return info
