"""One table of final metrics per job of a sweep: `python -m footsteps.sweep_summary DIR`.

DIR is a multirun folder (hydra.sweep.dir). Every job folder under it (one holding status.json,
metrics.csv or a checkpoint) gives a row: the job's overrides, its state (done | stopped |
failed | running, from status.json; "unknown" without one), frames, attempts, the last logged
value of each metric in metrics.csv and, for a failed job, its error. Written as
DIR/summary.csv and DIR/summary.md and printed. It runs by itself at the end of every multirun
(the `sweep_summary` Hydra callback in conf/config.yaml).

Options: --metrics a,b,c (the metric columns, default a few headline ones; "all" for every
numeric column of metrics.csv), --out FOLDER (default DIR), --quiet, --check (exit 1 unless every
job is done, and there is at least one: for scripts). A multirun in which a job failed exits with
status 1 after the summary.

The job folders' files are read as untrusted: a malformed status.json or metrics.csv row is
left out (the row says "unknown"), and a summary.csv cell that would start a spreadsheet formula
(a metric named =HYPERLINK(...), say) is escaped.
"""

from __future__ import annotations

import argparse
import contextlib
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
from footsteps.safe_files import read_csv_table, spreadsheet_safe

MAX_STATUS_BYTES = 4_000_000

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
    try:
        rows = read_csv_table(path)[1]  # complete rows only: torn or overlong lines are left out
    except OSError:
        return {}
    for row in rows:
        for key, value in row.items():
            if value in (None, ""):
                continue
            with contextlib.suppress(ValueError):
                last[key] = float(value)
    return last


def read_job_status(job: Path) -> dict:
    """A job's status.json as a dict; {} when missing, unreadable, or not an object."""
    try:
        with open(job / STATUS_FILE, "rb") as f:
            data = f.read(MAX_STATUS_BYTES + 1)
        status = json.loads(data) if len(data) <= MAX_STATUS_BYTES else {}
    except (OSError, ValueError):
        return {}
    return status if isinstance(status, dict) else {}


def _whole(value: Any) -> int | str:
    """A count for the table: a whole number >= 0, else blank."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return ""
    if isinstance(value, float) and not (math.isfinite(value) and value.is_integer()):
        return ""
    return int(value) if value >= 0 else ""


def _overrides(job: Path, status: dict) -> str:
    job_info = status.get("job") if isinstance(status.get("job"), dict) else {}
    overrides = job_info.get("overrides")
    if not (isinstance(overrides, list) and all(isinstance(o, str) for o in overrides)):
        overrides = None
    hydra_file = job / ".hydra" / "overrides.yaml"
    if not overrides and hydra_file.is_file():
        try:
            with open(hydra_file, errors="replace") as f:
                text = f.read(1_000_000)
        except OSError:
            text = ""
        overrides = [line[2:].strip() for line in text.splitlines() if line.startswith("- ")]
    return " ".join(overrides or [])


def job_row(job: Path, sweep_dir: Path, metrics: Iterable[str] | None) -> dict[str, Any]:
    status = read_job_status(job)
    values = last_metrics(metrics_file(job))
    frames = _whole(status.get("frames", values.get("step")))
    state = status.get("state")
    row: dict[str, Any] = {
        "job": str(job.relative_to(sweep_dir)) if job != sweep_dir else ".",
        "overrides": _overrides(job, status),
        "state": state if state in ("running", "done", "stopped", "failed") else "unknown",
        "frames": frames,
        "total_frames": _whole(status.get("total_frames")),
        "attempts": _whole(status.get("attempts")),
    }
    keys = sorted(k for k in values if k != "step") if metrics is None else list(metrics)
    saved = status.get("metrics") if isinstance(status.get("metrics"), dict) else {}
    for key in keys:
        value = values.get(key, saved.get(key))
        row[key] = value if isinstance(value, (int, float)) and not isinstance(value, bool) else ""
    error = status.get("error") if row["state"] == "failed" else None
    row["error"] = error.splitlines()[0][:200] if isinstance(error, str) and error.strip() else ""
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
        writer = csv.writer(f)  # every cell through spreadsheet_safe: headers come from the jobs' files
        writer.writerow([spreadsheet_safe(c) for c in columns])
        writer.writerows([spreadsheet_safe(row.get(c, "")) for c in columns] for row in rows)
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
    if args.check and not rows:
        print(
            f"--check: no jobs under {args.sweep_dir} (no folder holds a {STATUS_FILE}, {METRICS_FILE} or "
            f"{CHECKPOINT_FILE}): is it the sweep's folder (hydra.sweep.dir)?",
            file=sys.stderr,
        )
        return 1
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
