"""Settings of the footstep env, as dataclasses (they double as Hydra's structured schemas).

The defaults are the thesis's and equal conf/env/default.yaml, conf/task/default.yaml and
conf/reward/thesis.yaml (tests/test_configs.py checks it), so FootstepEnv(EnvConfig()) is the
env that `python -m footsteps.train` builds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Optional

from footsteps.rewards import REWARD_TERMS, THESIS_WEIGHTS
from footsteps.sim.model import WALKER_OBSERVABLES
from footsteps.task.balance_assist import BalanceAssist
from footsteps.task.curriculum import ModeCurriculum, StairsCurriculum, StrideCurriculum
from footsteps.task.phase import PhaseConfig
from footsteps.task.planner import PlannerConfig
from footsteps.task.targets import TargetConfig

ACTION_BOUNDS_MODES = ("clip", "error")
PHYSICS_BACKENDS = ("mujoco", "warp")
# What the grf reward and the published foot_force read (footsteps/sim/batch.py): dm_control's
# foot and toe touch sensors (the thesis; their sites cover the forefoot only, so the heel's
# contacts, about a quarter of the body weight in double stance, are not counted), or the normal
# forces of every foot-ground contact (mj_contactForce), which add up to the body weight.
FOOT_FORCE_SOURCES = ("touch", "contact")
# The policy's `orientation` input: the root's rotation matrix in the world frame (dm_control's
# observable, carrying the spawn yaw), or relative to the episode's spawn heading (heading-free).
ORIENTATION_FRAMES = ("world", "spawn")
STAND_POSES = ("auto", "mocap", "solved")
# The enumerated settings' valid values, for footsteps.section_checks.env_problems.
ENV_CHOICES = {
    "backend": PHYSICS_BACKENDS,
    "action_bounds": ACTION_BOUNDS_MODES,
    "stand_pose": STAND_POSES,
    "foot_force": FOOT_FORCE_SOURCES,
    "orientation_frame": ORIENTATION_FRAMES,
}


@dataclass
class RandomizationConfig:
    """Thesis Table 5.3, all uniform."""

    spawn_xy: float = 2.5  # m, +- around the origin
    spawn_yaw: float = math.pi  # rad, +-
    joint_fraction: float = 0.02  # joint angles q0 * (1 +- fraction)
    initial_phase: list[float] = field(default_factory=lambda: [0.0, 0.5])  # cycle fractions
    # Domain randomization beyond the thesis (issue 18 item 7), all off by default:
    joint_offset: float = 0.0  # rad, +- added to every joint angle at reset (within its range)
    joint_velocity: float = 0.0  # rad/s, +- initial velocity of every joint
    # Random horizontal pushes on the root during episodes: a force of uniform magnitude up to
    # push_force (N) in a uniform direction, held push_duration seconds, one every
    # push_interval = [min, max] seconds (uniform). 0: no pushes.
    push_force: float = 0.0
    push_duration: float = 0.2
    push_interval: list[float] = field(default_factory=lambda: [2.0, 4.0])


@dataclass
class TerminationConfig:
    """When an episode ends. Thesis section 8.1: with `self_collision: false` only the root-to-feet
    height ends an episode (the variant the authors used to speed up early learning)."""

    min_root_height: float = 0.60  # root above the lowest foot-ground contact, m
    self_collision: bool = True
    # Self-collision ends episodes only once this many frames have been collected (a schedule:
    # height-only termination first, the thesis's full rule after).
    self_collision_after_frames: int = 0
    # Which walker body pairs count: those at least this many edges apart in the kinematic tree.
    # 1: every pair MuJoCo collides (the thesis). 4 leaves out the neighbours whose capsules
    # overlap at large joint angles without a fall (thigh-lower back, arm-thorax, neck-head:
    # measured by benchmarks/self_collision_pairs.py, docs/learning.md) and keeps limb-limb ones.
    self_collision_min_tree_distance: int = 1
    max_steps: int = 800  # truncation
    # The root (pelvis) tilted more than this from upright ends an episode (rad; null: never).
    # Not in the thesis: it ends a fall before the height term sees it (issue 18 item 6).
    max_tilt: Optional[float] = None


@dataclass
class EnvConfig:
    num_envs: int = 64
    backend: str = "mujoco"  # mujoco (CPU threads) | warp (MuJoCo Warp on the run's `device`)
    physics_timestep: float = 0.005
    control_timestep: float = 0.03  # MoCapAct's decoders were trained at 0.03 s
    num_threads: int = 0  # physics threads; 0: one per core
    action_bounds: str = "clip"  # an action outside [-1, 1]: clip it, or raise ("error")
    stand_pose: str = "auto"  # auto | mocap | solved (see footsteps.sim.stand_pose)
    foot_force: str = "touch"  # touch (the thesis) | contact (FOOT_FORCE_SOURCES)
    orientation_frame: str = "world"  # world (dm_control's) | spawn (heading-free)
    randomization: RandomizationConfig = field(default_factory=RandomizationConfig)
    termination: TerminationConfig = field(default_factory=TerminationConfig)
    # The policy's input: these entries concatenated in this order (ObservationAssembly).
    observation_keys: list[str] = field(default_factory=lambda: [*WALKER_OBSERVABLES, "clock", "footsteps"])

    def __post_init__(self):
        # The checks live in footsteps.section_checks.env_problems (add new ones there), which
        # footsteps.config_checks runs on a composed config (every problem at once), so
        # EnvConfig(...) built without Hydra is held to the same rules.
        from footsteps.section_checks import env_problems, raise_problems

        raise_problems(env_problems(self, ENV_CHOICES))


@dataclass
class TaskConfig:
    planner: PlannerConfig = field(default_factory=PlannerConfig)
    phase: PhaseConfig = field(default_factory=PhaseConfig)
    targets: TargetConfig = field(default_factory=TargetConfig)
    stairs_curriculum: StairsCurriculum = field(default_factory=StairsCurriculum)
    stride_curriculum: StrideCurriculum = field(default_factory=StrideCurriculum)
    mode_curriculum: ModeCurriculum = field(default_factory=ModeCurriculum)
    balance_assist: BalanceAssist = field(default_factory=BalanceAssist)


@dataclass
class RewardTermConfig:
    weight: float = 0.0
    params: dict[str, Any] = field(default_factory=dict)
    # > 0: the weight grows linearly from 0 to `weight` over this many collected frames (the
    # env's curriculum_frames, set by FootstepEnv.set_progress); 0: the full weight throughout.
    ramp_frames: int = 0


def _thesis_terms() -> dict[str, RewardTermConfig]:
    """The thesis's weights, and every other term at weight 0 (so `reward.terms.<name>.weight=`
    switches it on without a `+`)."""
    return {name: RewardTermConfig(weight=THESIS_WEIGHTS.get(name, 0.0)) for name in REWARD_TERMS}


@dataclass
class RewardConfig:
    """Term name -> weight and params. The height term's `goal`, when not given, is the stand
    pose's root height above its soles (FootstepEnv fills it in)."""

    terms: dict[str, RewardTermConfig] = field(default_factory=_thesis_terms)

    def as_mapping(self) -> dict[str, dict]:
        return {name: {"weight": float(t.weight), "params": dict(t.params)} for name, t in self.terms.items()}
