"""Foot phase segmentation (thesis Fig 8.4) and touchdown detection on constructed contacts."""

import numpy as np
import pytest

from footsteps.evaluation.gait import (
    DS,
    FLIGHT,
    LSS,
    PHASES,
    RSS,
    PhaseSegment,
    gait_symmetry,
    phase_fractions,
    phase_labels,
    phase_sequence,
    segment_phases,
    stance_durations,
    touchdowns,
)


def contacts(spec: str):
    """'B' both feet, 'L' left only, 'R' right only, '-' neither; one letter per step."""
    left = np.array([c in "BL" for c in spec])
    right = np.array([c in "BR" for c in spec])
    return left, right


def test_walking_cycle_reads_ds_lss_ds_rss_ds():
    left, right = contacts("BBBLLLLBBRRRRBBB")
    segments = segment_phases(left, right)
    assert phase_sequence(segments) == [DS, LSS, DS, RSS, DS]
    assert segments == [
        PhaseSegment(DS, 0, 3),
        PhaseSegment(LSS, 3, 7),
        PhaseSegment(DS, 7, 9),
        PhaseSegment(RSS, 9, 13),
        PhaseSegment(DS, 13, 16),
    ]
    assert [s.length for s in segments] == [3, 4, 2, 4, 3]


def test_segments_cover_every_step_without_gaps():
    rng = np.random.default_rng(0)
    left, right = rng.random(200) < 0.6, rng.random(200) < 0.6
    for min_steps in (1, 2, 5):
        segments = segment_phases(left, right, min_steps=min_steps)
        assert segments[0].start == 0 and segments[-1].end == 200
        assert all(a.end == b.start for a, b in zip(segments, segments[1:]))
        assert all(a.phase != b.phase for a, b in zip(segments, segments[1:]))
        if min_steps > 1 and len(segments) > 1:
            assert all(s.length >= min_steps for s in segments)


def test_flight_and_labels():
    left, right = contacts("L-R-B")
    assert list(phase_labels(left, right)) == [LSS, FLIGHT, RSS, FLIGHT, DS]
    assert phase_sequence(segment_phases(left, right)) == [LSS, FLIGHT, RSS, FLIGHT, DS]


def test_min_steps_absorbs_contact_chatter():
    # One-step contact blips inside single support (the foot bouncing) are noise.
    left, right = contacts("BBBBLLRLLLBBBBRRRRBRRBBBB")
    assert phase_sequence(segment_phases(left, right)) == [DS, LSS, RSS, LSS, DS, RSS, DS, RSS, DS]
    cleaned = segment_phases(left, right, min_steps=2)
    assert phase_sequence(cleaned) == [DS, LSS, DS, RSS, DS]
    assert cleaned[1] == PhaseSegment(LSS, 4, 10)  # the blip at step 6 joined the LSS before it
    # A short first segment joins the one after it.
    first = segment_phases(*contacts("LBBBBRRRR"), min_steps=2)
    assert first == [PhaseSegment(DS, 0, 5), PhaseSegment(RSS, 5, 9)]


def test_phase_fractions_and_edge_cases():
    left, right = contacts("BBLLRR--")
    fractions = phase_fractions(left, right)
    assert set(fractions) == set(PHASES)
    assert fractions == {DS: 0.25, LSS: 0.25, RSS: 0.25, FLIGHT: 0.25}
    assert segment_phases([], []) == []
    assert phase_fractions([], []) == {p: 0.0 for p in PHASES}
    assert segment_phases([True], [True], min_steps=3) == [PhaseSegment(DS, 0, 1)]
    with pytest.raises(ValueError, match="differ in length"):
        segment_phases([True, False], [True])
    with pytest.raises(ValueError, match="min_steps"):
        segment_phases([True], [True], min_steps=0)


def test_touchdowns_are_contact_onsets():
    left, right = contacts("BBLLBBRRBB")
    contact = np.stack([left, right], axis=1)
    onsets = touchdowns(contact, initial=[True, True])
    # Right lifts at step 2 and lands at step 4; left lifts at step 6 and lands at step 8.
    assert np.flatnonzero(onsets[:, 0]).tolist() == [8]
    assert np.flatnonzero(onsets[:, 1]).tolist() == [4]
    # Without an initial state, feet in contact at step 0 count as touching down.
    assert touchdowns(contact)[0].tolist() == [True, True]
    with pytest.raises(ValueError, match="initial contact"):
        touchdowns(contact, initial=[True])


def _walk(left_stance: int, right_stance: int, cycles: int, left_step: float, right_step: float):
    """Alternating single stances (no double support), feet `*_step` apart at each touchdown."""
    contact, foot_xy = [], []
    x = [0.0, 0.0]
    for _ in range(cycles):
        for foot, stance, step in ((0, left_stance, left_step), (1, right_stance, right_step)):
            x[foot] = x[1 - foot] + step  # lands `step` ahead of the other foot
            for _ in range(stance):
                contact.append([foot == 0, foot == 1])
                foot_xy.append([[x[0], 0.1], [x[1], -0.1]])
    return np.array(contact), np.array(foot_xy)


def test_stance_durations_keep_only_whole_stances():
    c = np.array([1, 1, 0, 1, 1, 1, 0, 0, 1, 1], dtype=bool)
    # the first run started before the episode (initial contact), the last one is cut off
    np.testing.assert_array_equal(stance_durations(c, initial=True), [3])
    np.testing.assert_array_equal(stance_durations(c, initial=False), [2, 3])


def test_gait_symmetry_index_on_an_asymmetric_walk():
    contact, foot_xy = _walk(left_stance=10, right_stance=6, cycles=4, left_step=0.5, right_step=0.3)
    # the left foot never left the ground before its first stance: initial contact False
    result = gait_symmetry([contact], [np.array([False, False])], [foot_xy])
    # stance 10 vs 6: 200 * 4 / 16 = 50 %; step sqrt(0.5^2 + 0.2^2) vs sqrt(0.3^2 + 0.2^2)
    assert result["stance_symmetry"] == pytest.approx(50.0)
    left, right = np.hypot(0.5, 0.2), np.hypot(0.3, 0.2)
    assert result["step_length_symmetry"] == pytest.approx(200 * (left - right) / (left + right))
    # swapping the feet gives the same index; a symmetric walk gives 0
    swapped = gait_symmetry([contact[:, ::-1]], [np.array([False, False])], [foot_xy[:, ::-1]])
    assert swapped["stance_symmetry"] == pytest.approx(50.0)
    even, even_xy = _walk(8, 8, 4, 0.4, 0.4)
    sym = gait_symmetry([even], [np.array([False, False])], [even_xy])
    assert sym["stance_symmetry"] == pytest.approx(0.0) and sym["step_length_symmetry"] == pytest.approx(0.0)
    # standing: no touchdowns, no whole stance -> undefined, not 0
    still = gait_symmetry([np.ones((50, 2), bool)], [np.array([True, True])], [np.zeros((50, 2, 2))])
    assert still == {"stance_symmetry": None, "step_length_symmetry": None}
