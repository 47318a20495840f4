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
# Fig 8.4's legend: "DS (double support)", ..., and "flight" once (its name is its code).
PHASE_LEGEND = [p if PHASE_NAMES[p] == p else f"{p} ({PHASE_NAMES[p]})" for p in PHASES]


def _save(fig, path: str | Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=DPI, facecolor="white")
    plt.close(fig)
    return path


def _empty(ax, text: str) -> None:
    ax.text(0.5, 0.5, text, ha="center", va="center", transform=ax.transAxes, color="0.3")


SEED_STYLES = ("-", "--", ":", "-.", (0, (5, 1, 1, 1)), (0, (1, 3)))  # one per seed in per-seed mode


def figure_legend(fig, ax_with_data) -> None:
    """One legend for the figure, under the panels (never over the data)."""
    handles, labels = ax_with_data.get_legend_handles_labels()
    if not handles:
        fig.tight_layout()
        return
    ncol = min(len(handles), 4)
    lines = int(np.ceil(len(handles) / ncol))
    fig.legend(handles, labels, loc="lower center", ncol=ncol, fontsize=8, frameon=False)
    fig.tight_layout(rect=(0, 0.035 + 0.045 * lines, 1, 1))


def mean_band(curves: list[tuple[np.ndarray, np.ndarray]], window: int):
    """Mean and std over runs of their smoothed curves, on the steps they all cover."""
    curves = [(s, smooth(v, window)) for s, v in curves if len(s)]
    if not curves:
        return None
    lo, hi = max(s[0] for s, _ in curves), min(s[-1] for s, _ in curves)
    grid = np.unique(np.concatenate([s for s, _ in curves]))
    grid = grid[(grid >= lo) & (grid <= hi)]
    if len(grid) == 0:  # the runs share no steps: the longest alone
        steps, values = max(curves, key=lambda c: len(c[0]))
        return steps, values, np.zeros_like(values), 1
    stack = np.stack([np.interp(grid, s, v) for s, v in curves])
    return grid, stack.mean(axis=0), stack.std(axis=0), len(curves)


def plot_learning_curves(
    runs: dict[str, dict],
    path,
    colors: dict[str, str] | None = None,
    window: int = 1,
    title: str | None = None,
    groups: dict[str, list[str]] | None = None,
    styles: dict[str, object] | None = None,
) -> Path:
    """Fig 8.2: mean episode length (left) and mean episode reward (right) vs env steps.

    runs: {label: read_curves(...)}, each smoothed by a trailing moving average of `window`
    logged points. Without `groups`, one line per run (`styles`: a line style per label, e.g.
    per seed). With `groups` ({group: [run labels]}, e.g. per architecture): the mean over the
    group's runs with a band of ± one std, on the steps all of them cover; `colors` are per run
    label, or per group label with `groups`.
    """
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.4))
    colors = colors or {}
    for ax, (column, ylabel) in zip(axes, CURVES.items()):
        drawn = 0
        if groups:
            for group, labels in groups.items():
                band = mean_band([runs[label].get(column, (np.zeros(0), np.zeros(0))) for label in labels], window)
                if band is None:
                    continue
                steps, mean, std, n = band
                color = colors.get(group)
                name = f"{group}: mean ± std over {n} runs" if n > 1 else f"{group} (1 run)"
                (line,) = ax.plot(steps, mean, "-" if len(steps) > 1 else "o", color=color, lw=1.6, label=name)
                ax.fill_between(steps, mean - std, mean + std, color=line.get_color(), alpha=0.2, lw=0)
                drawn += 1
        else:
            for label, curves in runs.items():
                steps, values = curves.get(column, (np.zeros(0), np.zeros(0)))
                if len(steps) == 0:
                    continue
                style = (styles or {}).get(label, "-") if len(steps) > 1 else "o"
                ax.plot(
                    steps,
                    smooth(values, window),
                    linestyle=style if len(steps) > 1 else "none",
                    marker=None if len(steps) > 1 else "o",
                    label=label,
                    color=colors.get(label),
                    lw=1.4,
                )
                drawn += 1
        if not drawn:
            _empty(ax, f"no {column} logged")
        ax.set_xlabel("environment steps")
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3)
    smoothing = f" (moving average over {window} updates)" if window > 1 else ""
    fig.suptitle((title or "Fig 8.2: training curves") + smoothing, fontsize=11)
    figure_legend(fig, next((ax for ax in axes if ax.lines), axes[0]))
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
            ax_phase.text(
                seg.start + 0.5 + seg.length / 2, 0.5, seg.phase, ha="center", va="center", fontsize=7, color="white"
            )
    handles = [plt.Rectangle((0, 0), 1, 1, color=PHASE_COLORS[p]) for p in PHASES]
    ax_phase.legend(
        handles, PHASE_LEGEND, fontsize=7, ncol=4, loc="upper center", bbox_to_anchor=(0.5, 1.45), frameon=False
    )
    ax_phase.set_yticks([])
    ax_phase.set_ylabel("phase", fontsize=8)
    ax_phase.set_ylim(0, 1)
    steps = np.arange(1, trace.length + 1)
    for k in range(2):  # left above right; the tick labels name the foot, so no legend
        offset = 1.5 * (1 - k)
        ax_contact.step(steps, trace.foot_contact[:, k].astype(float) + offset, where="mid", color=FOOT_COLORS[k])
    ax_contact.set_yticks([0, 1, 1.5, 2.5], ["right off", "right on", "left off", "left on"], fontsize=7)
    for tick, k in zip(ax_contact.get_yticklabels(), (1, 1, 0, 0)):
        tick.set_color(FOOT_COLORS[k])
    ax_contact.set_ylabel("foot contact", fontsize=8)
    ax_contact.set_xlabel("environment steps")
    ax_contact.set_xlim(0.5, max(trace.length, 1) + 0.5)
    fig.suptitle(title or f"Fig 8.4: foot phases ({trace.mode}, episode {trace.episode})", y=0.99)
    fig.tight_layout()
    return _save(fig, path)


def label_bars(ax, bars, values) -> None:
    """Each bar's value above it, so that a zero bar is seen (as a 0.00 on the axis)."""
    for bar, value in zip(bars, values):
        if value is None or not np.isfinite(value):
            continue
        ax.annotate(
            f"{value:.2f}",
            (bar.get_x() + bar.get_width() / 2, value),
            xytext=(0, 2),
            textcoords="offset points",
            ha="center",
            va="bottom",
            fontsize=7,
        )


def plot_mode_summary(metrics: dict[str, dict], path, title: str | None = None) -> Path:
    """Per mode: fraction of the plan completed and fall rate, as grouped bars (values on top)."""
    modes = list(metrics)
    x = np.arange(len(modes))
    fig, ax = plt.subplots(figsize=(max(5, 1.3 * len(modes) + 2), 3.8))
    plan = [metrics[m]["plan_fraction"] for m in modes]
    fall = [metrics[m]["fall_rate"] for m in modes]
    label_bars(ax, ax.bar(x - 0.2, plan, 0.4, label="plan completed", color="tab:green"), plan)
    label_bars(ax, ax.bar(x + 0.2, fall, 0.4, label="fall rate", color="tab:red"), fall)
    ax.axhline(0, color="0.3", lw=0.8)
    ax.set_xticks(x, modes)
    ax.set_ylim(0, 1.15)
    ax.set_ylabel("fraction of episodes / of the plan")
    ax.grid(axis="y", alpha=0.3)
    ax.set_title(title or "success per walking mode")
    figure_legend(fig, ax)
    return _save(fig, path)


def plot_footstep_paths(traces_by_mode: dict[str, object], path, title: str | None = None) -> Path:
    """Top view per mode: the plan's footsteps (reached or missed), both feet's paths and their
    touchdowns, in metres."""
    modes = list(traces_by_mode)
    cols = min(3, len(modes))
    rows = int(np.ceil(len(modes) / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 4 * rows + 0.6), squeeze=False)
    for ax in axes.ravel()[len(modes) :]:
        ax.axis("off")
    for ax, mode in zip(axes.ravel(), modes):
        trace = traces_by_mode[mode]
        plan = trace.plan_xy
        reached = min(int(trace.footsteps_reached), len(plan))  # footsteps are reached in plan order
        ax.plot(plan[:reached, 0], plan[:reached, 1], "s", color="tab:green", ms=7, alpha=0.8, label="target reached")
        ax.plot(plan[reached:, 0], plan[reached:, 1], "s", mfc="none", color="0.45", ms=7, label="target missed")
        onsets = touchdowns(trace.foot_contact, trace.initial_contact)
        for k in range(2):
            xy = trace.foot_xy[:, k]
            ax.plot(xy[:, 0], xy[:, 1], "-", color=FOOT_COLORS[k], lw=1, label=f"{FOOT_LABELS[k]} path")
            hit = xy[onsets[:, k]]
            ax.plot(hit[:, 0], hit[:, 1], "x", color=FOOT_COLORS[k], ms=6, label=f"{FOOT_LABELS[k]} touchdown")
        ax.plot(trace.root_xy[:, 0], trace.root_xy[:, 1], ":", color="k", lw=1, label="root path")
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_title(f"{mode} ({trace.plan_mode}): {reached}/{len(plan)} reached, {trace.length} steps", fontsize=9)
        ax.set_xlabel("x [m]", fontsize=8)
        ax.set_ylabel("y [m]", fontsize=8)
        ax.grid(alpha=0.3)
        ax.tick_params(labelsize=7)
    fig.suptitle(title or "footstep plans and foot paths, first episode per mode")
    figure_legend(fig, axes.ravel()[0])
    return _save(fig, path)
