"""Writing metrics.json and CSV files: NaN/inf become null/empty, keys keep their order, and a
CSV cell never starts a spreadsheet formula (names come from run folders: footsteps.safe_files)."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

from footsteps.safe_files import spreadsheet_safe


def clean(value):
    """A JSON-safe copy: non-finite floats -> None, numpy scalars -> Python, paths -> str."""
    if isinstance(value, dict):
        return {str(k): clean(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [clean(v) for v in value]
    if isinstance(value, Path):
        return str(value)
    if hasattr(value, "item") and not isinstance(value, (str, bytes)):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def write_json(path: str | Path, data: dict) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(clean(data), indent=2, allow_nan=False) + "\n")
    return path


def write_csv(path: str | Path, rows: list[dict]) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    columns: list[str] = []
    for row in rows:
        columns += [c for c in row if c not in columns]
    with open(path, "w", newline="") as f:
        writer = csv.DictWriter(f, columns)
        writer.writerow({c: spreadsheet_safe(c) for c in columns})
        for row in rows:
            writer.writerow(
                {c: "" if clean(row.get(c)) is None else spreadsheet_safe(clean(row.get(c))) for c in columns}
            )
    return path
