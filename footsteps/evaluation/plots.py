"""PNG figures of an evaluation (matplotlib, Agg backend): thesis Figs 8.2, 8.3 and 8.4.

Every function writes one file and returns its path; none keeps figures open.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg", force=True)
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from footsteps.evaluation.gait import PHASE_NAMES, PHASES, PhaseSegment, touchdowns  # noqa: E402
from footsteps.evaluation.learning_curves import CURVES, smooth  # noqa: E402

FOOT_COLORS = ("tab:blue", "tab:orange")  # left, right
FOOT_LABELS = ("left foot", "right foot")
PHASE_COLORS = {"DS": "tab:green", "LSS": "tab:blue", "RSS": "tab:orange", "flight": "tab:gray"}
DPI = 100


def _save(fig, path: str | Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=DPI, facecolor="white")
    plt.close(fig)
    return path


def _empty(ax, text: str) -> None:
    ax.text(0.5, 0.5, text, ha="center", va="center", transform=ax.transAxes, color="0.3")


def plot_learning_curves(runs: dict[str, dict], path, colors: dict[str, str] | None = None,
                         window: int = 1, title: str | None = None) -> Path:
    """Fig 8.2: mean episode length (left) and mean episode reward (right) vs env steps.

    runs: {label: read_curves(...)}; one line per run in each panel.
    """
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    for ax, (column, ylabel) in zip(axes, CURVES.items()):
        drawn = 0
        for label, curves in runs.items():
            steps, values = curves.get(column, (np.zeros(0), np.zeros(0)))
            if len(steps) == 0:
                continue
            color = (colors or {}).get(label)
            style = "-" if len(steps) > 1 else "o"
            ax.plot(steps, smooth(values, window), style, label=label, color=color, lw=1.5)
            drawn += 1
        if not drawn:
            _empty(ax, f"no {column} logged")
        ax.set_xlabel("environment steps")
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3)
        if drawn:
            ax.legend(fontsize=8)
    fig.suptitle(title or "Fig 8.2: training curves")
    fig.tight_layout()
    return _save(fig, path)


def _plot_per_foot(values: np.ndarray, ylabel: str, title: str, path) -> Path:
    """One line per foot ([T, 2] values) against env steps."""
    fig, ax = plt.subplots(figsize=(10, 3.5))
    steps = np.arange(1, len(values) + 1)
    for k in range(2):
        ax.plot(steps, values[:, k], color=FOOT_COLORS[k], label=FOOT_LABELS[k])
    ax.set_xlabel("environment steps")
    ax.set_ylabel(ylabel)
    ax.legend()
    ax.grid(alpha=0.3)
    ax.set_title(title)
    fig.tight_layout()
    return _save(fig, path)


def plot_foot_speeds(trace, path, title: str | None = None) -> Path:
    """Fig 8.3a: speed of each foot vs env steps during one episode."""
    title = title or f"Fig 8.3a: foot speeds ({trace.mode}, episode {trace.episode})"
    return _plot_per_foot(trace.foot_speed[: trace.length], "foot speed [m/s]", title, path)


def plot_foot_forces(trace, path, title: str | None = None) -> Path:
    """Fig 8.3b: contact force on each foot (foot + toes touch sensors) vs env steps."""
    title = title or f"Fig 8.3b: foot contact forces ({trace.mode}, episode {trace.episode})"
    return _plot_per_foot(trace.foot_force[: trace.length], "contact force [N]", title, path)


def plot_phase_timeline(trace, segments: list[PhaseSegment], path, title: str | None = None) -> Path:
    """Fig 8.4: the foot phase of every step as coloured bands, over the two contact traces."""
    fig, (ax_phase, ax_contact) = plt.subplots(
        2, 1, figsize=(10, 3.8), sharex=True, gridspec_kw={"height_ratios": [1, 1.4]}
    )
    for seg in segments:
        # step t (1-based) covers [t - 0.5, t + 0.5): segments are 0-based step rows
        ax_phase.broken_barh([(seg.start + 0.5, seg.length)], (0, 1), color=PHASE_COLORS[seg.phase])
        if seg.length >= max(2, trace.length // 40):
            ax_phase.text(seg.start + 0.5 + seg.length / 2, 0.5, seg.phase, ha="center", va="center",
                          fontsize=7, color="white")
    handles = [plt.Rectangle((0, 0), 1, 1, color=PHASE_COLORS[p]) for p in PHASES]
    ax_phase.legend(handles, [f"{p} ({PHASE_NAMES[p]})" for p in PHASES], fontsize=7, ncol=4,
                    loc="upper center", bbox_to_anchor=(0.5, 1.45), frameon=False)
    ax_phase.set_yticks([])
    ax_phase.set_ylim(0, 1)
    steps = np.arange(1, trace.length + 1)
    for k in range(2):
        offset = 1.2 * (1 - k)
        ax_contact.step(steps, trace.foot_contact[:, k].astype(float) + offset, where="mid",
                        color=FOOT_COLORS[k], label=FOOT_LABELS[k])
    ax_contact.set_yticks([0, 1, 1.2, 2.2], ["off", "on", "off", "on"], fontsize=7)
    ax_contact.set_ylabel("contact\nright | left", fontsize=8)
    ax_contact.set_xlabel("environment steps")
    ax_contact.set_xlim(0.5, max(trace.length, 1) + 0.5)
    ax_contact.legend(fontsize=7, loc="right")
    fig.suptitle(title or f"Fig 8.4: foot phases ({trace.mode}, episode {trace.episode})", y=0.99)
    fig.tight_layout()
    return _save(fig, path)


def plot_mode_summary(metrics: dict[str, dict], path, title: str | None = None) -> Path:
    """Per mode: fraction of the plan completed and fall rate, as grouped bars."""
    modes = list(metrics)
    x = np.arange(len(modes))
    fig, ax = plt.subplots(figsize=(max(5, 1.3 * len(modes) + 2), 3.5))
    plan = [metrics[m]["plan_fraction"] for m in modes]
    fall = [metrics[m]["fall_rate"] for m in modes]
    ax.bar(x - 0.2, plan, 0.4, label="plan completed (fraction)", color="tab:green")
    ax.bar(x + 0.2, fall, 0.4, label="fall rate", color="tab:red")
    ax.set_xticks(x, modes)
    ax.set_ylim(0, 1.05)
    ax.legend(fontsize=8)
    ax.grid(axis="y", alpha=0.3)
    ax.set_title(title or "success per walking mode")
    fig.tight_layout()
    return _save(fig, path)


def plot_footstep_paths(traces_by_mode: dict[str, object], path, title: str | None = None) -> Path:
    """Top view per mode: the plan's footsteps, both feet's paths and their touchdowns."""
    modes = list(traces_by_mode)
    cols = min(3, len(modes))
    rows = int(np.ceil(len(modes) / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 4 * rows), squeeze=False)
    for ax in axes.ravel()[len(modes):]:
        ax.axis("off")
    for ax, mode in zip(axes.ravel(), modes):
        trace = traces_by_mode[mode]
        plan = trace.plan_xy
        ax.plot(plan[:, 0], plan[:, 1], "s", mfc="none", color="0.4", ms=7, label="plan")
        ax.plot(plan[0, 0], plan[0, 1], "s", color="0.4", ms=7)
        onsets = touchdowns(trace.foot_contact, trace.initial_contact)
        for k in range(2):
            xy = trace.foot_xy[:, k]
            ax.plot(xy[:, 0], xy[:, 1], "-", color=FOOT_COLORS[k], lw=1, label=FOOT_LABELS[k])
            hit = xy[onsets[:, k]]
            ax.plot(hit[:, 0], hit[:, 1], "x", color=FOOT_COLORS[k], ms=6)
        ax.plot(trace.root_xy[:, 0], trace.root_xy[:, 1], ":", color="k", lw=1, label="root")
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_title(f"{mode} ({trace.plan_mode}), {trace.length} steps", fontsize=9)
        ax.grid(alpha=0.3)
        ax.tick_params(labelsize=7)
    axes.ravel()[0].legend(fontsize=7, loc="best")
    fig.suptitle(title or "footstep plans and foot paths (x: touchdowns), first episode per mode")
    fig.tight_layout()
    return _save(fig, path)
