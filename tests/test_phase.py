import numpy as np
import pytest

from footsteps.task.phase import PhaseClock, PhaseConfig, period_steps

CFG = PhaseConfig()
DT = 0.03
CLOCK = PhaseClock(CFG, DT)
ALL = np.arange(CLOCK.period)
LEFT, RIGHT = 0, 1


def phase_at(seconds):
    """Integer phase `seconds` into the cycle, scaled like the clock's intervals."""
    cycle = 2 * (CFG.swing_duration + CFG.stance_duration)
    return np.array([round(seconds / cycle * CLOCK.period)])


def test_period_is_floor_of_two_cycles_over_dt():
    assert period_steps(CFG, 0.03) == 73
    assert period_steps(CFG, 0.02) == 110  # 2.2 / 0.02 must not floor to 109
    assert period_steps(PhaseConfig(0.5, 0.25), 0.025) == 60
    assert CLOCK.period == 73


def test_right_force_indicator_is_minus_one_mid_right_swing_and_one_mid_double_stance():
    swing, stance = CFG.swing_duration, CFG.stance_duration
    grf = CLOCK.grf_indicator
    assert grf(phase_at(swing / 2))[0, RIGHT] == pytest.approx(-1.0)
    assert grf(phase_at(swing / 2))[0, LEFT] == pytest.approx(1.0)
    assert grf(phase_at(swing + stance / 2))[0].tolist() == pytest.approx([1.0, 1.0])
    assert grf(phase_at(1.5 * swing + stance))[0].tolist() == pytest.approx([-1.0, 1.0])
    assert grf(phase_at(2 * swing + 1.5 * stance))[0].tolist() == pytest.approx([1.0, 1.0])


def test_speed_indicator_is_the_negative_force_indicator():
    np.testing.assert_allclose(CLOCK.spd_indicator(ALL), -CLOCK.grf_indicator(ALL))


def test_indicators_are_smooth_bounded_and_wrap_without_a_jump():
    grf = CLOCK.grf_indicator(ALL)
    assert grf.min() >= -1.0 and grf.max() <= 1.0
    assert grf.min() == pytest.approx(-1.0) and grf.max() == pytest.approx(1.0)
    # A -1 -> +1 transition spans the shrunk margins (several steps), never a single step.
    steps = np.abs(np.diff(grf, axis=0, append=grf[:1]))
    assert steps.max() < 1.0
    assert np.abs(grf[0] - grf[-1]).max() < 1.0


def test_left_is_right_shifted_by_half_a_period():
    clock = PhaseClock(CFG, 0.02)  # even period, so half a period is a whole number of steps
    grf = clock.grf_indicator(np.arange(clock.period))
    np.testing.assert_allclose(grf[:, LEFT], np.roll(grf[:, RIGHT], clock.period // 2), atol=1e-12)


def test_standing_envs_get_full_force_and_no_speed():
    phi = np.array([phase_at(0.3)[0]] * 2)
    grf, spd = CLOCK.indicators(phi, np.array([True, False]))
    np.testing.assert_array_equal(grf[0], [1.0, 1.0])
    np.testing.assert_array_equal(spd[0], [-1.0, -1.0])
    np.testing.assert_allclose(grf[1], CLOCK.grf_indicator(phi[1:])[0])
    np.testing.assert_allclose(spd[1], -grf[1])


def test_clock_is_on_the_unit_circle_and_starts_at_sin0_cos1():
    c = CLOCK.clock(ALL)
    assert c.shape == (CLOCK.period, 2)
    np.testing.assert_allclose(np.linalg.norm(c, axis=-1), 1.0)
    np.testing.assert_allclose(c[0], [0.0, 1.0])
    np.testing.assert_allclose(CLOCK.clock(np.array([CLOCK.period])), [[0.0, 1.0]], atol=1e-12)


def test_advance_wraps_at_the_period():
    np.testing.assert_array_equal(CLOCK.advance(np.array([0, 71, 72])), [1, 72, 0])


def test_initial_phase_is_zero_or_half_a_cycle():
    phases = CLOCK.initial_phase(np.random.default_rng(0), 1000)
    assert phases.dtype.kind == "i"
    assert set(phases.tolist()) == {0, 36}
    assert 400 < (phases == 0).sum() < 600


def test_swing_and_double_support_masks_follow_the_gait_sequence():
    swing = CLOCK.swing(ALL)
    double = CLOCK.double_support(ALL)
    assert not (swing[:, LEFT] & swing[:, RIGHT]).any()
    np.testing.assert_array_equal(double, ~swing.any(axis=-1))
    # Order within a cycle: right swing, double stance, left swing, double stance.
    labels = np.where(swing[:, RIGHT], "R", np.where(swing[:, LEFT], "L", "D"))
    runs = [labels[0]] + [b for a, b in zip(labels[:-1], labels[1:]) if a != b]
    assert runs == ["R", "D", "L", "D"]
    assert swing[:, RIGHT].sum() == pytest.approx(CLOCK.period * 0.75 / 2.2, abs=1)


@pytest.mark.parametrize(
    "kwargs, field",
    [
        ({"swing_duration": 0.0}, "swing_duration"),
        ({"stance_duration": -1.0}, "stance_duration"),
        ({"shrink": 0.5}, "shrink"),
        ({"shrink": 0.0}, "shrink"),
    ],
)
def test_invalid_phase_config_is_rejected(kwargs, field):
    with pytest.raises(ValueError, match=field):
        PhaseConfig(**kwargs)
