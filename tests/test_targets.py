import numpy as np
import pytest

from footsteps.task.targets import (
    TargetConfig,
    advance_targets,
    current_targets,
    seconds_to_steps,
)

RADIUS = 0.2
DWELL = 4


def feet_at(left_xy, right_xy, z=0.05):
    """foot_pos [N,2,3] from per-env left and right foot xy [N,2]."""
    feet = np.stack([left_xy, right_xy], axis=1)
    return np.concatenate([feet, np.full(feet.shape[:2] + (1,), z)], axis=-1)


def run(foot_pos, target_xyz, steps, index=None, num_steps=20):
    n = len(foot_pos)
    index = np.zeros(n, dtype=int) if index is None else index
    dwell = np.zeros(n, dtype=int)
    reached_log = []
    for _ in range(steps):
        index, dwell, reached = advance_targets(foot_pos, target_xyz, index, dwell, num_steps, RADIUS, DWELL)
        reached_log.append(reached)
    return index, dwell, np.array(reached_log)


def test_target_advances_after_exactly_dwell_steps_inside_the_radius():
    target = np.array([[1.0, 0.0, 0.0]])
    on_target = feet_at([[1.1, 0.0]], [[0.0, -0.5]])
    index, dwell, reached = run(on_target, target, DWELL - 1)
    assert index[0] == 0 and dwell[0] == DWELL - 1 and not reached.any()
    index, dwell, reached = advance_targets(on_target, target, index, dwell, 20, RADIUS, DWELL)
    assert index[0] == 1 and dwell[0] == 0 and reached[0]


def test_either_foot_counts_and_distance_is_horizontal():
    target = np.array([[1.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
    feet = feet_at([[0.0, 0.5], [1.0, 0.19]], [[1.0, -0.19], [0.0, -0.5]], z=0.5)
    index, _, reached = run(feet, target, DWELL)
    np.testing.assert_array_equal(index, [1, 1])
    assert reached[-1].all()


def test_leaving_the_radius_resets_the_dwell():
    target = np.array([[0.0, 0.0, 0.0]])
    inside = feet_at([[0.1, 0.0]], [[3.0, 3.0]])
    outside = feet_at([[0.25, 0.0]], [[3.0, 3.0]])
    index, dwell, _ = run(inside, target, DWELL - 1)
    index, dwell, reached = advance_targets(outside, target, index, dwell, 20, RADIUS, DWELL)
    assert dwell[0] == 0 and index[0] == 0 and not reached[0]
    index, dwell, reached = advance_targets(inside, target, index, dwell, 20, RADIUS, DWELL)
    assert dwell[0] == 1 and index[0] == 0


def test_envs_advance_independently():
    target = np.zeros((3, 3))
    feet = feet_at([[0.0, 0.0], [1.0, 1.0], [0.1, 0.1]], [[2.0, 2.0]] * 3)
    index, dwell, _ = run(feet, target, DWELL, index=np.array([0, 5, 7]))
    np.testing.assert_array_equal(index, [1, 5, 8])
    np.testing.assert_array_equal(dwell, [0, 0, 0])


def test_index_saturates_at_the_last_footstep():
    target = np.zeros((2, 3))
    feet = feet_at([[0.0, 0.0]] * 2, [[0.0, 0.0]] * 2)
    num_steps = np.array([20, 6])
    index, _, reached = run(feet, target, 3 * DWELL, index=np.array([18, 4]), num_steps=num_steps)
    np.testing.assert_array_equal(index, [19, 5])
    assert reached[DWELL - 1 :: DWELL].all()  # the dwell keeps completing on the last footstep


def test_current_targets_are_index_and_next_clamped_to_the_plan():
    plans = np.arange(2 * 5 * 4, dtype=float).reshape(2, 5, 4)
    t1, t2 = current_targets(plans, np.array([1, 4]))
    np.testing.assert_array_equal(t1, [plans[0, 1], plans[1, 4]])
    np.testing.assert_array_equal(t2, [plans[0, 2], plans[1, 4]])
    t1, t2 = current_targets(plans, np.array([9, 0]))
    np.testing.assert_array_equal(t1[0], plans[0, 4])
    np.testing.assert_array_equal(t2[0], plans[0, 4])


def test_seconds_to_steps_rounds_and_is_at_least_one():
    assert seconds_to_steps(0.75, 0.03) == 25
    assert seconds_to_steps(0.35, 0.03) == 12
    assert seconds_to_steps(0.001, 0.03) == 1


def test_zero_dwell_steps_is_rejected():
    with pytest.raises(ValueError, match="dwell_steps"):
        advance_targets(np.zeros((1, 2, 3)), np.ones((1, 3)), np.zeros(1, int), np.zeros(1, int), 20, RADIUS, 0)


def test_target_config_defaults_and_validation():
    cfg = TargetConfig()
    assert cfg.radius == 0.2 and seconds_to_steps(cfg.dwell_time, 0.03) == 25
    with pytest.raises(ValueError, match="dwell_time"):
        TargetConfig(dwell_time=0.0)
    with pytest.raises(ValueError, match="radius"):
        TargetConfig(radius=-1.0)
