"""Curricula over training progress: the stair height (thesis section 5.6), the stride and the
walking modes.

Flat plans first, so the policy learns to balance; then the stair height ramps up linearly.
Stateless: the trainer owns the frame counter (environment steps so far) and passes it in.
"""

from dataclasses import dataclass, field

import numpy as np


def ramp_progress(frames: float, start: float, end: float) -> float:
    """0 before `start`, rising linearly to 1 at `end` (and after); a step at start == end."""
    if frames < start:
        return 0.0
    if frames >= end:
        return 1.0
    return (frames - start) / (end - start)


@dataclass
class StairsCurriculum:
    """Height 0 before start_frames, rising linearly to max_height [m] at end_frames."""

    start_frames: float = 30e6
    end_frames: float = 80e6
    max_height: float = 0.1

    def __post_init__(self):  # the checks live in footsteps.section_checks, run by config_checks with every other
        from footsteps.section_checks import raise_problems, stairs_problems

        raise_problems(stairs_problems(self))

    def height(self, frames: float) -> float:
        """Unsigned stair height after `frames` environment steps.

        The thesis prints k * 0.1 * (step - 30e6 / 80e6), a typo: read as the linear ramp
        (frames - start) / (end - start), which meets 0 at start and 1 at end.
        """
        if frames >= self.end_frames:
            return self.max_height  # exactly, not max_height * 1.0 rounded
        return self.max_height * ramp_progress(frames, self.start_frames, self.end_frames)

    def sample_stair_height(self, rng: np.random.Generator, frames: float) -> float:
        """Signed height k * height(frames), k uniform in {-1, +1}: ascending or descending.

        k is drawn even while the height is 0, so the random stream does not depend on frames.
        """
        k = 2.0 * rng.integers(2) - 1.0  # Generator.choice costs 5x more per reset
        height = self.height(frames)
        return float(k * height) if height > 0 else 0.0


@dataclass
class StrideCurriculum:
    """Short strides first (beyond the thesis): every flat plan's step lengths (forward,
    backward, lateral, curved) scaled by start_scale until start_frames, then linearly up to the
    planner's own at end_frames. start_scale 1: off, the default.

    Why: a forward footstep is 0.3 m on from the last and counts within 0.2 m, so the first step
    a standing policy must find is a 0.1 m reach, the next a full stride; at a third of the
    stride the next target is always a short shuffle away. Stairs plans keep the full stride, as
    their treads are laid under it (footsteps.task.planner.sample_plan applies the scale). The
    evaluation plans the full stride
    (footsteps.rollouts.modes.mode_config), as it turns the balance assist off.
    """

    start_scale: float = 1.0
    start_frames: float = 0
    end_frames: float = 0

    def __post_init__(self):
        from footsteps.section_checks import raise_problems, stride_problems

        raise_problems(stride_problems(self))

    def scale(self, frames: float) -> float:
        """The factor on the planner's step lengths after `frames` environment steps (exactly 1
        once the ramp is done, so plans are then the planner's own)."""
        if self.start_scale >= 1.0 or frames >= self.end_frames:
            return 1.0
        return self.start_scale + (1.0 - self.start_scale) * ramp_progress(frames, self.start_frames, self.end_frames)


@dataclass
class ModeStage:
    """From `frames` collected frames on, new plans draw their walking mode from `mode_probs`."""

    frames: int = 0
    mode_probs: dict[str, float] = field(default_factory=dict)


@dataclass
class ModeCurriculum:
    """A schedule of the planner's mode probabilities over training, e.g. standing and forward
    first, then every mode. No stages: task.planner.mode_probs throughout. Before the first
    stage's frames, task.planner.mode_probs holds too."""

    stages: list[ModeStage] = field(default_factory=list)

    def __post_init__(self):
        from footsteps.section_checks import mode_curriculum_problems, raise_problems
        from footsteps.task.planner import MODES, PlannerConfig

        stages = [s if isinstance(s, ModeStage) else ModeStage(**s) for s in self.stages]
        raise_problems(mode_curriculum_problems({"stages": stages}, MODES))
        for s in stages:
            s.mode_probs = PlannerConfig(mode_probs=dict(s.mode_probs)).mode_probs  # validated
        self.stages = stages

    def stage_index(self, frames: float) -> int:
        """The stage in force after `frames` frames; -1 before the first (the planner's own)."""
        index = -1
        for i, stage in enumerate(self.stages):
            if frames >= stage.frames:
                index = i
        return index
