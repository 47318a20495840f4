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

from footsteps.run_folder import metrics_file, wandb_id_file

BACKENDS = ("wandb", "csv", "none")


class CsvWriter:
    def __init__(self, path: Path):
        self.path = path
        self.columns: list[str] = []
        if path.exists():
            with open(path, newline="") as f:
                self.columns = next(csv.reader(f), [])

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
        tmp = self.path.with_suffix(".tmp")
        with open(tmp, "w", newline="") as f:
            writer = csv.DictWriter(f, columns)
            writer.writeheader()
            writer.writerows(rows)
        os.replace(tmp, self.path)
        self.columns = columns


class MetricsLogger:
    def __init__(self, cfg, run_dir: Path, config: dict, name: str):
        if cfg.backend not in BACKENDS:
            raise ValueError(f"logger.backend must be one of {BACKENDS}, got {cfg.backend!r}")
        self.run_dir = Path(run_dir)
        self.csv = CsvWriter(metrics_file(self.run_dir)) if cfg.backend != "none" else None
        self.wandb = self._init_wandb(cfg, config, name) if cfg.backend == "wandb" else None

    def _init_wandb(self, cfg, config: dict, name: str):
        import wandb

        id_file = wandb_id_file(self.run_dir)
        run_id = id_file.read_text().strip() if id_file.exists() else uuid.uuid4().hex[:8]
        id_file.write_text(run_id)
        mode = cfg.mode or os.environ.get("WANDB_MODE") or "offline"
        return wandb.init(
            project=cfg.project,
            entity=cfg.entity,
            group=cfg.group,
            name=name,
            tags=list(cfg.tags) or None,
            config=config,
            dir=str(self.run_dir),
            id=run_id,
            resume="allow",
            mode=mode,
            reinit="finish_previous",
        )

    def log(self, metrics: Mapping[str, float], step: int) -> None:
        if self.csv is not None:
            self.csv.write({"step": step, **metrics})
        if self.wandb is not None:
            self.wandb.log(dict(metrics), step=step)

    def finish(self) -> None:
        if self.wandb is not None:
            self.wandb.finish()
            self.wandb = None
