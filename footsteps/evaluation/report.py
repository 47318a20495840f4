"""Self-contained HTML reports: tables and PNG figures embedded as base64.

Each figure is embedded (the file needs nothing beside it) and also linked by its relative
path, so the report names every plot file; videos, too large to embed, are referenced
relatively (<video src="videos/forward.mp4">) and play when the output folder is kept whole.
"""

from __future__ import annotations

import base64
import html
import math
import os
from pathlib import Path

from footsteps.evaluation.joints import LEGS, QUANTITIES, TABLE_JOINTS

# Table 8.1's row labels: the decoder each arch uses (arch=simple has none).
ARCH_LABELS = {"simple": "None", "locomotion": "Locomotion", "general": "General"}

CSS = """
body { font-family: system-ui, sans-serif; margin: 2em auto; max-width: 1150px; color: #222; }
h1 { font-size: 1.6em; } h2 { font-size: 1.25em; margin-top: 1.8em; border-bottom: 1px solid #ccc; }
table { border-collapse: collapse; margin: 0.6em 0; font-size: 0.86em; }
th, td { border: 1px solid #ccc; padding: 3px 8px; text-align: right; }
th { background: #f2f2f2; } td.l, th.l { text-align: left; }
figure { margin: 1em 0; } figcaption { font-size: 0.85em; color: #555; }
img { max-width: 100%; border: 1px solid #eee; } video { max-width: 100%; }
.note { color: #666; font-size: 0.9em; } code { background: #f4f4f4; padding: 0 3px; }
tr.ref td { color: #777; font-style: italic; background: #fafafa; }
"""

# Columns that hold counts: shown as integers (a mean over runs keeps its decimals).
COUNT_COLUMNS = {
    "runs",
    "seed",
    "eval seed",
    "frames",
    "episodes",
    "max_steps",
    "num_envs",
    "steps",
    "start_step",
    "end_step",
    "segments",
}


def esc(value) -> str:
    return html.escape(str(value))


def fmt(value, digits: int = 3) -> str:
    if value is None:
        return "n/a"
    if isinstance(value, bool):
        return str(value)
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if not math.isfinite(value):
            return "n/a"
        return f"{value:.{digits}f}"
    return esc(value)


def table(rows: list[dict], columns: list[str] | None = None, left: tuple[str, ...] = (), digits: int = 3) -> str:
    """An HTML table of dict rows; columns named in `left` are left-aligned text, counts
    (COUNT_COLUMNS) whole numbers."""
    if not rows:
        return '<p class="note">(no rows)</p>'
    columns = columns or list(rows[0])
    head = "".join(f'<th class="{"l" if c in left else ""}">{esc(c)}</th>' for c in columns)
    body = []
    for row in rows:
        cells = "".join(
            f'<td class="{"l" if c in left else ""}">'
            f"{fmt(_count(row.get(c)) if c in COUNT_COLUMNS else row.get(c), digits)}</td>"
            for c in columns
        )
        body.append(f"<tr>{cells}</tr>")
    return f"<table><thead><tr>{head}</tr></thead><tbody>{''.join(body)}</tbody></table>"


def _count(value):
    """A whole-numbered float (JSON and CSV make counts floats) as an int; others unchanged."""
    if isinstance(value, float) and math.isfinite(value) and value.is_integer():
        return int(value)
    return value


def table81(
    blocks: dict[str, dict],
    digits: int = 2,
    spreads: dict[str, dict] | None = None,
    runs: dict[str, int] | None = None,
    thesis: bool = True,
) -> str:
    """Thesis Table 8.1 layout: per quantity, one row per (low-level policy, leg).

    `spreads` ({name: block}): the std over runs, shown as mean ± std ("n runs" from `runs`);
    `thesis`: the thesis's own values follow each policy's rows (footsteps.evaluation.thesis_table).
    """
    from footsteps.evaluation.thesis_table import thesis_block

    cols = [label for label, _ in TABLE_JOINTS]
    parts = []
    for quantity, title in QUANTITIES:
        head = '<th class="l">Low-level policy</th><th class="l">Leg</th>' + "".join(f"<th>{esc(c)}</th>" for c in cols)
        rows = []
        for name, block in blocks.items():
            spread = (spreads or {}).get(name)
            count = (runs or {}).get(name)
            label = f"{name} (ours, {count} run{'s' if count != 1 else ''})" if count else f"{name} (ours)"
            for k, (leg, _) in enumerate(LEGS):
                first = f'<td class="l" rowspan="{len(LEGS)}">{esc(label)}</td>' if k == 0 else ""
                vals = "".join(
                    f"<td>{fmt(block[quantity][leg][c], digits)}"
                    + (f" ± {fmt(spread[quantity][leg][c], digits)}" if spread else "")
                    + "</td>"
                    for c in cols
                )
                rows.append(f'<tr>{first}<td class="l">{leg}</td>{vals}</tr>')
            reference = thesis_block(name) if thesis else None
            for k, (leg, _) in enumerate(LEGS if reference else ()):
                first = f'<td class="l" rowspan="{len(LEGS)}">{esc(name)} (thesis)</td>' if k == 0 else ""
                vals = "".join(f"<td>{fmt(reference[quantity][leg][c], digits)}</td>" for c in cols)
                rows.append(f'<tr class="ref">{first}<td class="l">{leg}</td>{vals}</tr>')
        parts.append(
            f"<h3>{esc(title)}</h3><table><thead><tr>{head}</tr></thead><tbody>{''.join(rows)}</tbody></table>"
        )
    return "".join(parts)


def figure(path: str | Path, base_dir: str | Path, caption: str = "") -> str:
    """An embedded PNG with a link to the file (relative to the report's folder)."""
    path = Path(path)
    rel = Path(os.path.relpath(path, base_dir)).as_posix()
    data = base64.b64encode(path.read_bytes()).decode("ascii")
    cap = f"{esc(caption)} " if caption else ""
    return (
        f'<figure><img src="data:image/png;base64,{data}" alt="{esc(rel)}" data-file="{esc(rel)}">'
        f'<figcaption>{cap}(<a href="{esc(rel)}">{esc(rel)}</a>)</figcaption></figure>'
    )


def video(path: str | Path, base_dir: str | Path, caption: str = "") -> str:
    rel = Path(os.path.relpath(Path(path), base_dir)).as_posix()
    return (
        f'<figure><video controls muted loop preload="metadata" src="{esc(rel)}"></video>'
        f'<figcaption>{esc(caption)} (<a href="{esc(rel)}">{esc(rel)}</a>)</figcaption></figure>'
    )


def page(title: str, sections: list[tuple[str, str]]) -> str:
    body = "".join(f"<h2>{esc(h)}</h2>{content}" if h else content for h, content in sections)
    return (
        f'<!DOCTYPE html><html><head><meta charset="utf-8"><title>{esc(title)}</title>'
        f"<style>{CSS}</style></head><body><h1>{esc(title)}</h1>{body}</body></html>\n"
    )


def write(path: str | Path, text: str) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text, encoding="utf-8")
    return path
