import numpy as np
import pytest

from footsteps.task.curriculum import StairsCurriculum

CURRICULUM = StairsCurriculum()


@pytest.mark.parametrize("frames, height", [
    (0, 0.0), (29_999_999, 0.0), (30e6, 0.0), (40e6, 0.02), (55e6, 0.05), (79e6, 0.098),
    (80e6, 0.1), (100e6, 0.1),
])
def test_height_ramps_linearly_between_start_and_end(frames, height):
    assert CURRICULUM.height(frames) == pytest.approx(height)


def test_instant_ramp_when_start_equals_end():
    curriculum = StairsCurriculum(start_frames=10.0, end_frames=10.0, max_height=0.2)
    assert curriculum.height(9.0) == 0.0
    assert curriculum.height(10.0) == 0.2


def test_sampled_height_is_plus_or_minus_the_ramp_with_equal_odds():
    rng = np.random.default_rng(0)
    heights = np.array([CURRICULUM.sample_stair_height(rng, 55e6) for _ in range(2000)])
    np.testing.assert_allclose(np.abs(heights), 0.05)
    assert 900 < (heights > 0).sum() < 1100


def test_sampled_height_is_zero_before_the_ramp_and_keeps_the_random_stream():
    rng_a, rng_b = np.random.default_rng(3), np.random.default_rng(3)
    assert CURRICULUM.sample_stair_height(rng_a, 0) == 0.0
    CURRICULUM.sample_stair_height(rng_b, 90e6)
    assert rng_a.random() == rng_b.random()


@pytest.mark.parametrize("kwargs, field", [
    ({"start_frames": 2.0, "end_frames": 1.0}, "start_frames"),
    ({"max_height": -0.1}, "max_height"),
])
def test_invalid_curriculum_is_rejected(kwargs, field):
    with pytest.raises(ValueError, match=field):
        StairsCurriculum(**kwargs)
