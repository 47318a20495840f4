"""One table of final metrics per job of a sweep: `python -m footsteps.sweep_summary DIR`.

DIR is a multirun folder (hydra.sweep.dir). Every job folder under it (one holding status.json,
metrics.csv or a checkpoint) gives a row: the job's overrides, its state (done | stopped |
failed | running, from status.json; "unknown" without one), frames, attempts, the last logged
value of each metric in metrics.csv and, for a failed job, its error. Written as
DIR/summary.csv and DIR/summary.md and printed. It runs by itself at the end of every multirun
(the `sweep_summary` Hydra callback in conf/config.yaml).

Options: --metrics a,b,c (the metric columns, default a few headline ones; "all" for every
numeric column of metrics.csv), --out FOLDER (default DIR), --quiet, --check (exit 1 unless every
job is done: for scripts). A multirun in which a job failed exits with status 1 after the summary.
"""

from __future__ import annotations

import argparse
import csv
import json
import logging
import math
import sys
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from footsteps.run_folder import (
    CHECKPOINT_FILE,
    EVAL_DIR,
    METRICS_FILE,
    STATUS_FILE,
    metrics_file,
    run_dir_of_checkpoint,
)

log = logging.getLogger(__name__)

DEFAULT_METRICS = (
    "train/episode_reward",
    "train/episode_length",
    "train/footsteps_reached",
    "train/fall_rate",
    "train/reward",
    "train/stair_height",
    "time/fps",
)


def find_jobs(sweep_dir: Path) -> list[Path]:
    """Job folders under `sweep_dir`: those with a status file, metrics or a checkpoint."""
    sweep_dir = Path(sweep_dir)
    found = set()
    for marker in (STATUS_FILE, METRICS_FILE, CHECKPOINT_FILE):
        for path in sweep_dir.rglob(marker):
            job = run_dir_of_checkpoint(path) if marker == CHECKPOINT_FILE else path.parent
            inside = job.relative_to(sweep_dir).parts
            # an evaluation (<job>/eval/metrics.csv), submitit's and wandb's files are not jobs
            if not {".submitit", "wandb", EVAL_DIR} & set(inside):
                found.add(job)
    return sorted(found)


def last_metrics(path: Path) -> dict[str, float]:
    """The last logged value of every numeric column of a metrics.csv (blank cells skipped)."""
    if not path.exists():
        return {}
    last: dict[str, float] = {}
    with open(path, newline="") as f:
        for row in csv.DictReader(f):
            for key, value in row.items():
                if key is None or value in (None, ""):
                    continue
                try:
                    last[key] = float(value)
                except ValueError:
                    pass
    return last


def _overrides(job: Path, status: dict) -> str:
    overrides = (status.get("job") or {}).get("overrides")
    hydra_file = job / ".hydra" / "overrides.yaml"
    if not overrides and hydra_file.exists():
        overrides = [
            line[2:].strip() for line in hydra_file.read_text().splitlines() if line.startswith("- ")
        ]
    return " ".join(overrides or [])


def job_row(job: Path, sweep_dir: Path, metrics: Iterable[str] | None) -> dict[str, Any]:
    try:
        status = json.loads((job / STATUS_FILE).read_text())
    except (OSError, ValueError):
        status = {}
    values = last_metrics(metrics_file(job))
    frames = status.get("frames", values.get("step"))
    row: dict[str, Any] = {
        "job": str(job.relative_to(sweep_dir)) if job != sweep_dir else ".",
        "overrides": _overrides(job, status),
        "state": status.get("state", "unknown"),
        "frames": int(frames) if frames is not None else "",
        "total_frames": status.get("total_frames", ""),
        "attempts": status.get("attempts", ""),
    }
    keys = sorted(k for k in values if k != "step") if metrics is None else list(metrics)
    for key in keys:
        value = values.get(key, (status.get("metrics") or {}).get(key))
        row[key] = value if value is not None else ""
    error = status.get("error") if row["state"] == "failed" else None
    row["error"] = (error or "").splitlines()[0][:200] if error else ""
    return row


def summarize(sweep_dir: str | Path, metrics: Iterable[str] | None = DEFAULT_METRICS, out_dir=None) -> list[dict]:
    """Rows for every job under `sweep_dir`; writes summary.csv and summary.md to `out_dir`."""
    sweep_dir = Path(sweep_dir)
    if not sweep_dir.is_dir():
        raise FileNotFoundError(f"no sweep folder at {sweep_dir}")
    rows = [job_row(job, sweep_dir, metrics) for job in find_jobs(sweep_dir)]
    out_dir = Path(out_dir or sweep_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    columns: list[str] = []
    for row in rows:
        columns += [k for k in row if k not in columns]
    with open(out_dir / "summary.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, columns)
        writer.writeheader()
        writer.writerows(rows)
    (out_dir / "summary.md").write_text(markdown(rows, columns))
    return rows


def _fmt(value: Any) -> str:
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        return f"{value:.4g}"
    return str(value).replace("|", "\\|")


def markdown(rows: list[dict], columns: list[str] | None = None) -> str:
    """A markdown table; the overrides column is left out (the job folder is named by them)."""
    if not rows:
        return "(no jobs found)\n"
    columns = [c for c in (columns or list(rows[0])) if c != "overrides"]
    lines = [
        "| " + " | ".join(columns) + " |",
        "|" + "|".join("---" for _ in columns) + "|",
    ]
    lines += ["| " + " | ".join(_fmt(row.get(c, "")) for c in columns) + " |" for row in rows]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m footsteps.sweep_summary", description=__doc__.split("\n")[0])
    parser.add_argument("sweep_dir", type=Path, help="the multirun folder (hydra.sweep.dir)")
    parser.add_argument("--metrics", default=",".join(DEFAULT_METRICS), help='comma-separated, or "all"')
    parser.add_argument("--out", type=Path, default=None, help="where summary.csv/.md go (default: sweep_dir)")
    parser.add_argument("--quiet", action="store_true")
    parser.add_argument("--check", action="store_true", help="exit 1 unless every job is done")
    args = parser.parse_args(argv)
    metrics = None if args.metrics == "all" else [m for m in args.metrics.split(",") if m]
    try:
        rows = summarize(args.sweep_dir, metrics, args.out)
    except FileNotFoundError as err:
        print(err, file=sys.stderr)
        return 2
    if not args.quiet:
        print((args.out or args.sweep_dir) / "summary.md")
        print(markdown(rows))
    if args.check and any(row["state"] != "done" for row in rows):
        return 1
    return 0


try:  # the Hydra callback (conf/config.yaml: hydra.callbacks.sweep_summary)
    from hydra.experimental.callback import Callback as _Callback
except ImportError:  # pragma: no cover
    _Callback = object


class SweepSummaryCallback(_Callback):
    """At the end of a multirun: write the summary and log it, naming the failed jobs."""

    def __init__(self, metrics: list[str] | None = None):
        self.metrics = list(metrics) if metrics else list(DEFAULT_METRICS)

    def on_multirun_end(self, config, **kwargs) -> None:
        sweep_dir = Path(str(config.hydra.sweep.dir))
        try:
            rows = summarize(sweep_dir, self.metrics)
        except Exception as err:  # noqa: BLE001 - a summary must not fail a finished sweep
            log.warning("sweep summary of %s failed: %s", sweep_dir, err)
            return
        log.info("sweep summary (%s):\n%s", sweep_dir / "summary.md", markdown(rows))
        failed = [r["job"] for r in rows if r["state"] == "failed"]
        if failed:
            log.warning("%d of %d jobs failed: %s (see their status.json)", len(failed), len(rows), ", ".join(failed))
            # Hydra turns a callback's exception into a warning; an exit status reaches scripts.
            raise SystemExit(1)


if __name__ == "__main__":
    sys.exit(main())
