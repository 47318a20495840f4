"""Per-mode metrics of evaluation episodes.

Per episode: footsteps reached, fraction of the plan completed, touchdowns and the horizontal
distance from the touching-down foot to the nearer of the current targets T1 and T2, length, whether
it fell (terminated) or ran out of time (truncated), mean reward per step, return, and the
mean of each (unweighted) reward term per step. Per mode: means over episodes, except
touchdown_distance, the mean over all touchdowns of the mode (None when there were none).
"""

from __future__ import annotations

import math

import numpy as np

from footsteps.evaluation.gait import gait_symmetry, touchdowns
from footsteps.rollouts.rollout import EpisodeTrace

# name -> (unit, description); reward_terms/<name> are added per run.
METRICS = {
    "episodes": ("", "episodes evaluated"),
    "footsteps_reached": ("", "footsteps reached per episode"),
    "plan_fraction": ("", "fraction of the plan's footsteps reached"),
    "plan_completed": ("", "fraction of episodes that reached the whole plan"),
    "touchdowns": ("", "foot touchdowns (contact onsets) per episode"),
    "touchdown_distance": ("m", "mean horizontal distance at touchdown from the foot to the nearer of T1, T2"),
    "episode_length": ("steps", "mean episode length"),
    "fall_rate": ("", "fraction of episodes terminated (fall or self-collision)"),
    "truncation_rate": ("", "fraction of episodes truncated at max_steps"),
    "reward": ("", "mean reward per step"),
    "episode_reward": ("", "mean return (sum of rewards) per episode"),
    "stance_symmetry": ("%", "symmetry index of the left and right mean stance durations (0: symmetric)"),
    "step_length_symmetry": ("%", "symmetry index of the left and right mean step lengths (0: symmetric)"),
}
# undefined (None) when a mode had no touchdowns, or no whole stance phase of a foot
NULLABLE = ("touchdown_distance", "stance_symmetry", "step_length_symmetry")


def touchdown_distances(trace: EpisodeTrace) -> np.ndarray:
    """Horizontal distances [m] from each touching-down foot to the nearer of T1 and T2.

    A foot lands on T1 when the target advanced during its swing, else on T2 (T1 may still be
    the footstep under the other foot), so the nearer of the two is the placement error.
    """
    onsets = touchdowns(trace.foot_contact, trace.initial_contact)  # [T, 2]
    t, foot = np.nonzero(onsets)
    if len(t) == 0:
        return np.zeros(0)
    offsets = trace.foot_xy[t, foot][:, None, :] - trace.target_xy[t]  # [K, 2 targets, 2]
    return np.linalg.norm(offsets, axis=-1).min(axis=-1)


def episode_metrics(trace: EpisodeTrace) -> dict[str, float]:
    distances = touchdown_distances(trace)
    row = {
        "mode": trace.mode,
        "plan_mode": trace.plan_mode,
        "episode": trace.episode,
        "footsteps_reached": float(trace.footsteps_reached),
        "plan_fraction": trace.footsteps_reached / max(trace.plan_length, 1),
        "plan_completed": float(trace.footsteps_reached >= trace.plan_length),
        "touchdowns": float(len(distances)),
        "touchdown_distance": float(distances.mean()) if len(distances) else None,
        "episode_length": float(trace.length),
        "fell": float(trace.terminated),
        "truncated": float(trace.truncated),
        "reward": float(trace.reward.mean()) if len(trace.reward) else 0.0,
        "episode_reward": float(trace.reward.sum()),
    }
    for name, values in trace.reward_terms.items():
        row[f"reward_terms/{name}"] = float(values.mean()) if len(values) else 0.0
        row[f"episode_reward_terms/{name}"] = float(values.sum())  # unweighted, as in training
    return row


def mode_metrics(traces: list[EpisodeTrace]) -> dict[str, float | None]:
    """Aggregate one mode's episodes (see METRICS)."""
    if not traces:
        raise ValueError("no episodes to aggregate")
    rows = [episode_metrics(t) for t in traces]
    mean = lambda key: float(np.mean([r[key] for r in rows]))  # noqa: E731
    all_distances = np.concatenate([touchdown_distances(t) for t in traces])
    out: dict[str, float | None] = {
        "episodes": float(len(rows)),
        "footsteps_reached": mean("footsteps_reached"),
        "plan_fraction": mean("plan_fraction"),
        "plan_completed": mean("plan_completed"),
        "touchdowns": mean("touchdowns"),
        "touchdown_distance": float(all_distances.mean()) if len(all_distances) else None,
        "episode_length": mean("episode_length"),
        "fall_rate": mean("fell"),
        "truncation_rate": mean("truncated"),
        # per step over all steps of the mode, so long episodes weigh as they should
        "reward": float(np.concatenate([t.reward for t in traces]).mean()),
        "episode_reward": mean("episode_reward"),
        **gait_symmetry(
            [t.foot_contact for t in traces], [t.initial_contact for t in traces], [t.foot_xy for t in traces]
        ),
    }
    for name in traces[0].reward_terms:
        out[f"reward_terms/{name}"] = float(np.concatenate([t.reward_terms[name] for t in traces]).mean())
        out[f"episode_reward_terms/{name}"] = mean(f"episode_reward_terms/{name}")
    return out


def is_finite_metric(name: str, value) -> bool:
    """A metric value is valid when finite, or None for a nullable metric."""
    if value is None:
        return name in NULLABLE
    return isinstance(value, (int, float)) and math.isfinite(value)
