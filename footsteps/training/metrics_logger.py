"""One logger for training metrics: a local CSV always, plus wandb when configured.

The CSV (metrics.csv in the run folder) is what evaluation reads for the learning curves, so it
is written whichever backend is chosen (except none). wandb runs offline unless WANDB_MODE or
logger.mode says otherwise; its run id is kept in the run folder so a resumed run continues it.

The files it finds in the run folder are checked before they are continued: metrics.csv keeps
only complete rows (a torn last line, a damaged row or an overlong field is dropped, with the
reason logged; a file that is not a metrics table at all is moved aside), and a wandb_run_id that
is not a plain id is replaced by a new one.
"""

from __future__ import annotations

import csv
import logging
import math
import os
import re
import time
import uuid
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from footsteps.run_folder import metrics_file, wandb_id_file, wandb_last_step_file
from footsteps.safe_files import read_csv_table

log = logging.getLogger("footsteps.train")
_RUN_ID = re.compile(r"[A-Za-z0-9_-]{1,64}")

BACKENDS = ("wandb", "csv", "none")


class CsvWriter:
    def __init__(self, path: Path):
        self.path = path
        self.columns: list[str] = []
        self._rows: list[dict] | None = None  # the complete rows, while not yet rewritten
        self._damaged = False
        if path.exists():
            self._read()

    def _read(self) -> None:
        header, rows, problems = read_csv_table(self.path)
        if not header or header[0] != "step" or len(set(header)) != len(header):
            aside = self.path.with_name(f"{self.path.name}.damaged-{time.strftime('%Y%m%d-%H%M%S')}")
            os.replace(self.path, aside)
            log.warning(
                "%s is not a footsteps metrics table (its header is %s); moved it to %s and started a new one",
                self.path,
                "missing" if not header else "damaged",
                aside,
            )
            self.columns, self._rows = [], None
            return
        good = [r for r in rows if math.isfinite(_step(r))]
        if len(good) < len(rows):
            problems.append(f"{len(rows) - len(good)} row(s) with a step that is not a number")
        if problems:
            log.warning(
                "%s: kept %d complete rows, dropped what a crash or an edit damaged: %s",
                self.path,
                len(good),
                "; ".join(problems[:5]),
            )
        self.columns, self._rows, self._damaged = header, good, bool(problems)

    def truncate(self, max_step: int) -> int:
        """Drop the rows logged after `max_step`, and any damaged line (atomically); returns how
        many complete rows were dropped."""
        if not self.path.exists() or self._rows is None:
            return 0
        rows = self._rows
        kept = [r for r in rows if _step(r) <= max_step]
        if len(kept) < len(rows) or self._damaged:
            self._rewrite(self.columns, kept)
        self._rows, self._damaged = None, False
        return len(rows) - len(kept)

    def write(self, row: Mapping[str, Any]) -> None:
        new = [k for k in row if k not in self.columns]
        if new:
            self._widen(self.columns + new)
        with open(self.path, "a", newline="") as f:
            csv.DictWriter(f, self.columns).writerow({k: row.get(k, "") for k in self.columns})

    def _widen(self, columns: list[str]) -> None:
        rows = read_csv_table(self.path)[1] if self.path.exists() else []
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
        step = float(row.get("step") or 0)
    except ValueError:
        return float("inf")  # not a number: dropped
    return step if math.isfinite(step) else float("inf")


class MetricsLogger:
    """`resume_step`: the checkpoint's frame count; rows logged after it by a killed attempt are
    cut from metrics.csv, and wandb (same run id) only receives steps above what it already
    holds, so every curve's steps only go up. `fresh`: a restart from scratch (resume=false): the
    CSV is emptied and wandb gets a new run."""

    def __init__(self, cfg, run_dir: Path, config: dict, name: str, resume_step: int = 0, fresh: bool = False):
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
            run_id = id_file.read_text(errors="replace")[:200].strip()
            if not _RUN_ID.fullmatch(run_id):
                log.warning(
                    "%s does not hold a wandb run id (letters, digits, _ and -); starting a new wandb run", id_file
                )
                run_id = uuid.uuid4().hex[:8]
                self._wandb_step_file.unlink(missing_ok=True)
        id_file.write_text(run_id)
        try:
            self._wandb_floor = int(self._wandb_step_file.read_text()[:40])
        except (OSError, ValueError):
            self._wandb_floor = -1
        mode = cfg.mode or os.environ.get("WANDB_MODE") or "offline"
        run = wandb.init(
            project=cfg.project,
            entity=cfg.entity,
            group=cfg.wandb_group(name),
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
