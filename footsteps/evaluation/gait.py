"""Foot phases from the feet's contact states (thesis Fig 8.4), and touchdown detection.

Pure functions over boolean contact sequences, so they can be tested on constructed input.
Each step is one of: double support (both feet in contact), left / right single support (only
that foot in contact) or flight (neither). A walking cycle reads DS, LSS, DS, RSS, DS.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

DS, LSS, RSS, FLIGHT = "DS", "LSS", "RSS", "flight"
PHASES = (DS, LSS, RSS, FLIGHT)
PHASE_NAMES = {
    DS: "double support",
    LSS: "left single support",
    RSS: "right single support",
    FLIGHT: "flight",
}


@dataclass(frozen=True)
class PhaseSegment:
    """Steps [start, end) spent in one phase."""

    phase: str
    start: int
    end: int

    @property
    def length(self) -> int:
        return self.end - self.start


def _as_contacts(left, right) -> tuple[np.ndarray, np.ndarray]:
    left = np.asarray(left, dtype=bool).reshape(-1)
    right = np.asarray(right, dtype=bool).reshape(-1)
    if left.shape != right.shape:
        raise ValueError(f"left and right contact sequences differ in length ({len(left)} vs {len(right)})")
    return left, right


def phase_labels(left, right) -> np.ndarray:
    """Per-step phase names ([T] array of str) from the two feet's contact flags."""
    left, right = _as_contacts(left, right)
    labels = np.full(left.shape, FLIGHT, dtype=object)
    labels[left & right] = DS
    labels[left & ~right] = LSS
    labels[~left & right] = RSS
    return labels


def _runs(labels: np.ndarray) -> list[PhaseSegment]:
    segments: list[PhaseSegment] = []
    start = 0
    for t in range(1, len(labels) + 1):
        if t == len(labels) or labels[t] != labels[start]:
            segments.append(PhaseSegment(str(labels[start]), start, t))
            start = t
    return segments


def _merge_equal_neighbours(segments: list[PhaseSegment]) -> list[PhaseSegment]:
    merged: list[PhaseSegment] = []
    for seg in segments:
        if merged and merged[-1].phase == seg.phase:
            merged[-1] = PhaseSegment(seg.phase, merged[-1].start, seg.end)
        else:
            merged.append(seg)
    return merged


def segment_phases(left, right, min_steps: int = 1) -> list[PhaseSegment]:
    """Contiguous phase segments covering every step, in time order.

    min_steps > 1 removes contact chatter: a segment shorter than min_steps is absorbed into
    the segment before it (the first one into the one after it), then equal neighbours merge.
    Segments still cover [0, T) without gaps.
    """
    if min_steps < 1:
        raise ValueError(f"min_steps must be >= 1 (got {min_steps})")
    segments = _runs(phase_labels(left, right))
    if min_steps == 1 or len(segments) < 2:
        return segments
    changed = True
    while changed and len(segments) > 1:
        changed = False
        for k, seg in enumerate(segments):
            if seg.length >= min_steps:
                continue
            if k == 0:
                nxt = segments[1]
                segments[0:2] = [PhaseSegment(nxt.phase, seg.start, nxt.end)]
            else:
                prev = segments[k - 1]
                segments[k - 1 : k + 1] = [PhaseSegment(prev.phase, prev.start, seg.end)]
            segments = _merge_equal_neighbours(segments)
            changed = True
            break
    return segments


def phase_sequence(segments: list[PhaseSegment]) -> list[str]:
    """The order of phases visited, e.g. ['DS', 'LSS', 'DS', 'RSS', 'DS']."""
    return [seg.phase for seg in segments]


def phase_fractions(left, right) -> dict[str, float]:
    """Fraction of steps spent in each phase (all of PHASES, summing to 1; 0 for no steps)."""
    labels = phase_labels(left, right)
    n = max(len(labels), 1)
    return {phase: float(np.sum(labels == phase)) / n for phase in PHASES}


def touchdowns(contact, initial=None) -> np.ndarray:
    """Contact onsets: [T, F] bool, True where a foot touches down after a step without contact.

    contact: [T, F] contact flags after each step; initial: [F] flags before the first step
    (the reset state; None: no contact, so a foot in contact at step 0 counts as touching down).
    """
    contact = np.asarray(contact, dtype=bool)
    if contact.ndim == 1:
        contact = contact[:, None]
    before = np.zeros(contact.shape[1:], dtype=bool) if initial is None else np.asarray(initial, dtype=bool)
    if before.shape != contact.shape[1:]:
        raise ValueError(f"initial contact shape {before.shape} does not match {contact.shape[1:]}")
    previous = np.concatenate([before[None], contact[:-1]], axis=0)
    return contact & ~previous


def stance_durations(contact, initial=False) -> np.ndarray:
    """Lengths [steps] of one foot's complete stance phases: contact runs that begin with a
    touchdown and end with a lift-off inside the sequence (the stance at the reset and the one
    cut by the episode's end are not whole, so they are left out)."""
    contact = np.asarray(contact, dtype=bool).reshape(-1)
    padded = np.concatenate([[bool(initial)], contact, [True]]).astype(np.int8)
    change = np.diff(padded)
    starts = np.flatnonzero(change == 1)  # touchdown at step s
    ends = np.flatnonzero(change == -1)  # lift-off after step e - 1
    return np.array([e - s for s in starts for e in ends[ends > s][:1]], dtype=float)


def step_lengths(foot_xy, contact, initial=None) -> tuple[np.ndarray, np.ndarray]:
    """Per foot, the horizontal distance [m] to the other foot at each of its touchdowns.

    foot_xy: [T, 2, 2] (left, right) x (x, y); contact: [T, 2]. Returns (left, right) arrays."""
    foot_xy = np.asarray(foot_xy, dtype=float)
    onsets = touchdowns(contact, initial)
    gap = np.linalg.norm(foot_xy[:, 0] - foot_xy[:, 1], axis=-1)  # [T]
    return gap[onsets[:, 0]], gap[onsets[:, 1]]


def symmetry_index(left: float | None, right: float | None) -> float | None:
    """Robinson et al. 1987's symmetry index, 100 * |L - R| / ((L + R) / 2) in percent: 0 for a
    symmetric gait. None where a side has no value or both are 0."""
    if left is None or right is None or not np.isfinite(left + right) or left + right <= 0:
        return None
    return float(200.0 * abs(left - right) / (left + right))


def gait_symmetry(contacts, initials, foot_xys) -> dict[str, float | None]:
    """Stance-duration and step-length symmetry indices over episodes (each [T, 2] contact,
    [2] initial contact, [T, 2, 2] foot positions), pooling each foot's phases and steps."""
    stance = [[], []]
    steps = [[], []]
    for contact, initial, foot_xy in zip(contacts, initials, foot_xys):
        contact = np.asarray(contact, dtype=bool)
        for foot in (0, 1):
            stance[foot].append(stance_durations(contact[:, foot], bool(np.asarray(initial)[foot])))
        left, right = step_lengths(foot_xy, contact, initial)
        steps[0].append(left)
        steps[1].append(right)
    mean = lambda parts: float(np.concatenate(parts).mean()) if sum(map(len, parts)) else None  # noqa: E731
    return {
        "stance_symmetry": symmetry_index(mean(stance[0]), mean(stance[1])),
        "step_length_symmetry": symmetry_index(mean(steps[0]), mean(steps[1])),
    }
