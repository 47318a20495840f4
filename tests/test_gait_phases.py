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
    phase_fractions,
    phase_labels,
    phase_sequence,
    segment_phases,
    touchdowns,
)


def contacts(spec: str):
    """'B' both feet, 'L' left only, 'R' right only, '-' neither; one letter per step."""
    left = np.array([c in "BL" for c in spec])
    right = np.array([c in "BR" for c in spec])
    return left, right


def test_walking_cycle_reads_ds_lss_ds_rss_ds():
    left, right = contacts("BBB" "LLLL" "BB" "RRRR" "BBB")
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
    left, right = contacts("BBBB" "LLRLLL" "BBBB" "RRRRBRR" "BBBB")
    assert phase_sequence(segment_phases(left, right)) == [DS, LSS, RSS, LSS, DS, RSS, DS, RSS, DS]
    cleaned = segment_phases(left, right, min_steps=2)
    assert phase_sequence(cleaned) == [DS, LSS, DS, RSS, DS]
    assert cleaned[1] == PhaseSegment(LSS, 4, 10)  # the blip at step 6 joined the LSS before it
    # A short first segment joins the one after it.
    first = segment_phases(*contacts("L" "BBBB" "RRRR"), min_steps=2)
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
    left, right = contacts("BBLL" "BBRR" "BB")
    contact = np.stack([left, right], axis=1)
    onsets = touchdowns(contact, initial=[True, True])
    # Right lifts at step 2 and lands at step 4; left lifts at step 6 and lands at step 8.
    assert np.flatnonzero(onsets[:, 0]).tolist() == [8]
    assert np.flatnonzero(onsets[:, 1]).tolist() == [4]
    # Without an initial state, feet in contact at step 0 count as touching down.
    assert touchdowns(contact)[0].tolist() == [True, True]
    with pytest.raises(ValueError, match="initial contact"):
        touchdowns(contact, initial=[True])
