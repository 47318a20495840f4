"""One logger for training metrics: a local CSV always, plus wandb when configured.

The CSV (metrics.csv in the run folder) is what evaluation reads for the learning curves, so it
is written whichever backend is chosen (except none). wandb runs offline unless WANDB_MODE or
logger.mode says otherwise; its run id is kept in the run folder so a resumed run continues it.
"""

from __future__ import annotations

import csv
import os
import uuid
from pathlib import Path
from typing import Any, Mapping

from footsteps.run_folder import metrics_file, wandb_id_file, wandb_last_step_file

BACKENDS = ("wandb", "csv", "none")


def wandb_group(cfg, run_name: str) -> str:
    """The wandb group of a run: logger.group (a sweep's name in a multirun), else the run's own
    name, so that its evaluation runs (job_type=eval) join it."""
    return cfg.group or run_name


class CsvWriter:
    def __init__(self, path: Path):
        self.path = path
        self.columns: list[str] = []
        if path.exists():
            with open(path, newline="") as f:
                self.columns = next(csv.reader(f), [])

    def truncate(self, max_step: int) -> int:
        """Drop the rows logged after `max_step` (atomically); returns how many were dropped."""
        if not self.path.exists():
            return 0
        with open(self.path, newline="") as f:
            rows = list(csv.DictReader(f))
        kept = [r for r in rows if _step(r) <= max_step]
        if len(kept) < len(rows):
            self._rewrite(self.columns, kept)
        return len(rows) - len(kept)

    def write(self, row: Mapping[str, Any]) -> None:
        new = [k for k in row if k not in self.columns]
        if new:
            self._widen(self.columns + new)
        with open(self.path, "a", newline="") as f:
            csv.DictWriter(f, self.columns).writerow({k: row.get(k, "") for k in self.columns})

    def _widen(self, columns: list[str]) -> None:
        rows = []
        if self.path.exists():
            with open(self.path, newline="") as f:
                rows = list(csv.DictReader(f))
        self._rewrite(columns, rows)

    def _rewrite(self, columns: list[str], rows: list[dict]) -> None:
        tmp = self.path.with_name(f".{self.path.name}.tmp-{os.getpid()}")
        with open(tmp, "w", newline="") as f:
            writer = csv.DictWriter(f, columns)
            writer.writeheader()
            writer.writerows(rows)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, self.path)
        self.columns = columns


def _step(row: Mapping[str, str]) -> float:
    try:
        return float(row.get("step") or 0)
    except ValueError:
        return float("inf")  # a torn last line from a kill: dropped with the rows after the checkpoint


class MetricsLogger:
    """`resume_step`: the checkpoint's frame count; rows logged after it by a killed attempt are
    cut from metrics.csv, and wandb (same run id) only receives steps above what it already
    holds, so every curve's steps only go up. `fresh`: a restart from scratch (resume=false): the
    CSV is emptied and wandb gets a new run."""

    def __init__(self, cfg, run_dir: Path, config: dict, name: str, resume_step: int = 0,
                 fresh: bool = False):
        if cfg.backend not in BACKENDS:
            raise ValueError(f"logger.backend must be one of {BACKENDS}, got {cfg.backend!r}")
        self.run_dir = Path(run_dir)
        self.csv = CsvWriter(metrics_file(self.run_dir)) if cfg.backend != "none" else None
        if self.csv is not None:
            self.csv.truncate(resume_step)
        self._wandb_step_file = wandb_last_step_file(self.run_dir)
        self._wandb_floor = -1
        self.wandb = self._init_wandb(cfg, config, name, fresh) if cfg.backend == "wandb" else None

    def _init_wandb(self, cfg, config: dict, name: str, fresh: bool):
        import wandb

        id_file = wandb_id_file(self.run_dir)
        if fresh or not id_file.exists():
            run_id = uuid.uuid4().hex[:8]
            self._wandb_step_file.unlink(missing_ok=True)
        else:
            run_id = id_file.read_text().strip()
        id_file.write_text(run_id)
        try:
            self._wandb_floor = int(self._wandb_step_file.read_text())
        except (FileNotFoundError, ValueError):
            self._wandb_floor = -1
        mode = cfg.mode or os.environ.get("WANDB_MODE") or "offline"
        run = wandb.init(
            project=cfg.project,
            entity=cfg.entity,
            group=wandb_group(cfg, name),
            job_type="train",
            name=name,
            tags=list(cfg.tags) or None,
            config=config,
            dir=str(self.run_dir),
            id=run_id,
            resume="allow",
            mode=mode,
            reinit="finish_previous",
        )
        if run.step > 0:  # online resume: the server knows the last step
            self._wandb_floor = max(self._wandb_floor, run.step - 1)
        return run

    def log(self, metrics: Mapping[str, float], step: int, videos: Mapping[str, Path] | None = None) -> None:
        """`videos`: MP4 files logged to wandb with the metrics (the CSV holds numbers only)."""
        if self.csv is not None:
            self.csv.write({"step": step, **metrics})
        if self.wandb is not None and step > self._wandb_floor:
            payload = dict(metrics)
            if videos:
                import wandb

                payload.update({k: wandb.Video(str(p), format="mp4") for k, p in videos.items()})
            self.wandb.log(payload, step=step)
            self._wandb_floor = step
            self._wandb_step_file.write_text(str(step))

    def finish(self) -> None:
        if self.wandb is not None:
            self.wandb.finish()
            self.wandb = None
