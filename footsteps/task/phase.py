"""Gait phase clock and the phase indicators that shape the grf and spd rewards.

After Singh et al. 2022 (rohanpsingh/LearningHumanoidWalking; FACTS.md section 4). An integer
phase phi advances by one per control step and wraps at the period P. A gait cycle is four
intervals in this order: right swing, double stance, left swing, double stance. The foot force
indicator of a foot is -1 while it swings (force is penalized) and +1 otherwise (rewarded);
the speed indicator is its negative. The step changes are smoothed with a PCHIP spline so the
rewards change gradually at the interval boundaries.

The clock works on numpy arrays and on torch tensors alike (footsteps.array_namespace): its
lookup tables follow the phases to their device.
"""

import math
from dataclasses import dataclass

import numpy as np
from scipy.interpolate import PchipInterpolator

from footsteps.array_namespace import asarray, namespace
from footsteps.task.planner import LEFT, RIGHT


@dataclass
class PhaseConfig:
    """Durations [s] of one swing and of one double stance; shrink: fraction of each interval
    cut at both of its ends before smoothing, where the spline makes the transition."""

    swing_duration: float = 0.75
    stance_duration: float = 0.35
    shrink: float = 0.1

    def __post_init__(self):  # the checks live in footsteps.section_checks, run by config_checks with every other
        from footsteps.section_checks import phase_problems, raise_problems

        raise_problems(phase_problems(self))


def period_steps(cfg: PhaseConfig, control_dt: float) -> int:
    """P = floor(2 * (swing + stance) / control_dt): control steps in one full cycle.

    A cycle holds two swings and two double stances (one of each per foot); e.g. 73 steps for
    the defaults at 0.03 s. The small epsilon keeps exact multiples from flooring one short.
    """
    return math.floor(2 * (cfg.swing_duration + cfg.stance_duration) / control_dt + 1e-9)


def _interval_bounds(cfg: PhaseConfig, period: int) -> np.ndarray:
    """Phases [5] where right swing, double stance, left swing, double stance begin and end.

    The durations are scaled to fill exactly P steps, so the tables are periodic in P (Singh
    et al. keep the unscaled times, a cycle of 73.3 steps that wraps at 73 for 0.03 s).
    """
    half = cfg.swing_duration + cfg.stance_duration
    swing = period * cfg.swing_duration / (2 * half)
    return np.array([0.0, swing, period / 2, period / 2 + swing, period])


def _indicator_table(interval_values: np.ndarray, bounds: np.ndarray, shrink: float, period: int) -> np.ndarray:
    """Smoothed piecewise-constant indicator sampled at phases 0..P-1.

    Each interval contributes two knots with its value, shrink * length inside its ends. The
    spline runs over three copies of the cycle and only the middle one is sampled, so the
    values and slopes match where the phase wraps. PCHIP does not overshoot, so values stay in
    [-1, 1].
    """
    starts, ends = bounds[:-1], bounds[1:]
    margin = shrink * (ends - starts)
    knot_phase = np.stack([starts + margin, ends - margin], axis=-1).ravel()
    knot_value = np.repeat(interval_values, 2)
    cycle_offsets = period * np.arange(-1, 2)[:, None]
    spline = PchipInterpolator((knot_phase + cycle_offsets).ravel(), np.tile(knot_value, 3))
    return spline(np.arange(period))


class PhaseClock:
    """Phase bookkeeping and lookup tables for batches of integer phases phi [N].

    Feet are ordered (left, right) in every [N,2] output.
    """

    # Force indicator value per interval (right swing, double stance, left swing, double stance).
    _FORCE_VALUES = {LEFT: np.array([1.0, 1.0, -1.0, 1.0]), RIGHT: np.array([-1.0, 1.0, 1.0, 1.0])}

    def __init__(self, cfg: PhaseConfig, control_dt: float):
        self.period = period_steps(cfg, control_dt)
        self._bounds = _interval_bounds(cfg, self.period)
        self._grf_table = np.stack(
            [
                _indicator_table(self._FORCE_VALUES[foot], self._bounds, cfg.shrink, self.period)
                for foot in (LEFT, RIGHT)
            ],
            axis=-1,
        )
        self._swing_start = self._bounds[[2, 0]]  # left swing, right swing
        self._swing_end = self._bounds[[3, 1]]
        self._tensor_tables = {}

    def _table(self, name: str, like):
        """The table self.<name> (numpy, float64) as an array beside `like`: numpy, or a tensor
        on like's device (made once per device)."""
        table = getattr(self, name)
        if namespace(like) is np:
            return table
        key = (name, like.device)
        if key not in self._tensor_tables:
            import torch

            self._tensor_tables[key] = torch.as_tensor(table, device=like.device)
        return self._tensor_tables[key]

    def _index(self, phi):
        phi = asarray(phi, namespace(phi))
        return (phi if namespace(phi) is not np else phi.astype(np.int64)) % self.period

    def clock(self, phi):
        """[N,2] = [sin(2 pi phi / P), cos(2 pi phi / P)]: the clock observation (float64)."""
        xp = namespace(phi)
        phi = asarray(phi, xp)
        phi = phi.astype(float) if xp is np else phi.double()
        angle = 2 * np.pi * phi / self.period
        return xp.stack([xp.sin(angle), xp.cos(angle)], axis=-1)

    def grf_indicator(self, phi):
        """[N,2] foot force indicator in [-1, 1]: -1 in the foot's swing, +1 in its stance."""
        return self._table("_grf_table", phi)[self._index(phi)]

    def spd_indicator(self, phi):
        """[N,2] foot speed indicator: the negative of the force indicator."""
        return -self.grf_indicator(phi)

    def indicators(self, phi, standing):
        """(grf [N,2], spd [N,2]); standing envs [N] get force 1 and speed -1 on both feet."""
        xp = namespace(phi, standing)
        grf = xp.where(asarray(standing, xp)[:, None], 1.0, self.grf_indicator(phi))
        return grf, -grf

    def advance(self, phi):
        """The phase one control step later, wrapped to 0..P-1."""
        return (asarray(phi, namespace(phi)) + 1) % self.period

    def initial_phase(self, rng: np.random.Generator, n: int, choices: tuple[float, ...] = (0.0, 0.5)) -> np.ndarray:
        """[n] integer phases, each a uniformly chosen fraction of the cycle (thesis Table 5.3).

        Phase 0 starts the right swing; half a cycle (floored) starts the left swing.
        """
        fractions = np.asarray(choices, dtype=float)[rng.integers(len(choices), size=n)]
        return np.floor(fractions * self.period).astype(np.int64) % self.period

    def swing(self, phi):
        """[N,2] bool: whether each foot is in its (unshrunk) swing interval."""
        phase = self._index(phi)[..., None]
        swing_start = self._table("_swing_start", phi)
        swing_end = self._table("_swing_end", phi)
        return (phase >= swing_start) & (phase < swing_end)

    def double_support(self, phi):
        """[N] bool: neither foot is scheduled to swing."""
        return ~self.swing(phi).any(axis=-1)
