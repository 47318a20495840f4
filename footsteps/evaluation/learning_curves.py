"""Training curves from a run's metrics.csv (thesis Fig 8.2).

metrics.csv has one row per PPO update: step (collected env steps) and the train/ metrics of
that batch. Episode metrics are empty in batches where no episode ended; those rows are skipped
per column.
"""

from __future__ import annotations

import logging
import math
from pathlib import Path

import numpy as np

from footsteps.safe_files import read_csv_table

log = logging.getLogger("footsteps.evaluate")

# column -> axis label
CURVES = {
    "train/episode_length": "mean episode length [steps]",
    "train/episode_reward": "mean episode reward",
}


def read_curves(path: str | Path, columns=tuple(CURVES)) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """{column: (steps, values)} for every requested column present in the file.

    A missing file gives {} (a run logged with logger=none); a column never filled gives
    empty arrays.
    """
    path = Path(path)
    if not path.is_file():
        return {}
    header, rows, problems = read_csv_table(path)  # complete rows only: a damaged line is left out
    if problems:
        log.warning("%s: left out damaged lines: %s", path, "; ".join(problems[:3]))
    curves = {}
    for column in columns:
        if column not in header:
            continue
        steps, values = [], []
        for row in rows:
            value, step = row.get(column, ""), row.get("step", "")
            try:
                v, s = float(value), float(step)
            except (TypeError, ValueError):
                continue
            if math.isfinite(v) and math.isfinite(s):
                steps.append(s)
                values.append(v)
        curves[column] = (np.asarray(steps), np.asarray(values))
    return curves


def smooth(values: np.ndarray, window: int) -> np.ndarray:
    """Trailing moving average over up to `window` points (the first points use fewer)."""
    values = np.asarray(values, dtype=float)
    if window <= 1 or len(values) == 0:
        return values
    csum = np.cumsum(np.insert(values, 0, 0.0))
    idx = np.arange(1, len(values) + 1)
    lo = np.maximum(idx - window, 0)
    return (csum[idx] - csum[lo]) / (idx - lo)
