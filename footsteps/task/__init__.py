"""Pure task logic: footstep plans, target advancement, gait phase clock, stairs curriculum."""

from footsteps.task.curriculum import StairsCurriculum
from footsteps.task.phase import PhaseClock, PhaseConfig, period_steps
from footsteps.task.planner import (
    LEFT,
    MODES,
    PLAN_MODES,
    RIGHT,
    FootstepPlan,
    PlannerConfig,
    max_boxes,
    sample_mode,
    sample_plan,
)
from footsteps.task.targets import TargetConfig, advance_targets, current_targets, seconds_to_steps

__all__ = [
    "LEFT",
    "RIGHT",
    "MODES",
    "PLAN_MODES",
    "FootstepPlan",
    "PlannerConfig",
    "max_boxes",
    "sample_mode",
    "sample_plan",
    "TargetConfig",
    "advance_targets",
    "current_targets",
    "seconds_to_steps",
    "PhaseClock",
    "PhaseConfig",
    "period_steps",
    "StairsCurriculum",
]
