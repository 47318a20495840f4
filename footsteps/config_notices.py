"""Settings that are valid but most likely not what was meant: logged as warnings at start.

config_checks refuses what cannot run; these run, and say what the run will then do, so that a
researcher reading the log before the curves knows why they look as they do.
"""

from __future__ import annotations

import math
from typing import Any


def config_notices(cfg: Any) -> list[str]:
    """Warnings for `cfg` (a typed Config), each naming the keys and the fix."""
    return _assist_notices(cfg)


def _assist_notices(cfg: Any) -> list[str]:
    assist, total = cfg.task.balance_assist, cfg.algo.total_frames
    # frames schedule only: a success schedule's pace is the policy's, and end_frames=inf is "never"
    fading = assist.enabled and assist.schedule == "frames" and math.isfinite(assist.end_frames)
    if not fading or assist.end_frames <= total:
        return []
    scale = assist.scale(total)
    return [
        f"task.balance_assist fades to zero at end_frames={assist.end_frames:,.0f}, after "
        f"algo.total_frames={total:,}: the run ends with the assist at {scale:.2f} of its strength, "
        "and evaluations (always without it) will show a policy that has not yet stood alone. "
        "Raise algo.total_frames past end_frames (experiment=fast_assist: 3000000), or lower "
        "task.balance_assist.end_frames."
    ]
