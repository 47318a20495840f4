"""Footstep plans: one walking mode per episode, laid out as footsteps in the spawn frame.

A plan is a list of footsteps (x, y, z, yaw) in the LOCAL spawn frame: the walker spawns at the
origin facing +x with its left side at +y. Footsteps alternate between the feet. Footstep 0 is
where the first foot already stands at spawn, so the episode starts with T1 under a stance foot
while the other foot takes the first real step towards T2 (Singh et al. 2022 start their plans
the same way). The yaw of a footstep is the root heading wanted there (thesis 5.5).

Modes and defaults follow FACTS.md section 4. Stairs are not a mode of their own: a forward plan
whose footsteps climb or descend one tread per step, as the thesis curriculum does (section 5.6).
"""

from dataclasses import dataclass, field

import numpy as np

LEFT, RIGHT = 0, 1
MODES = ("standing", "forward", "backward", "lateral", "curved")
# Concrete modes a plan can have; sample_plan also accepts these by name.
PLAN_MODES = ("standing", "forward", "backward", "lateral_left", "lateral_right", "curved", "stairs")


def _default_mode_probs() -> dict[str, float]:
    return {"standing": 0.05, "forward": 0.3, "backward": 0.2, "lateral": 0.3, "curved": 0.15}


@dataclass
class PlannerConfig:
    """How plans are sampled. Lengths in metres, angles in radians.

    step_width is the distance between the left and right foot lines (each foot at +-width/2).
    lateral_step_length is how far each foot moves sideways on its step in a lateral plan.
    curve_max_turn bounds the total heading change of a curved plan; the turn is uniform in
    [-curve_max_turn, curve_max_turn]. stair_tread is the depth of a stair box along the walking
    direction (None: step_length, so the treads touch); platform_length (>= stair_tread) is the
    depth of the platform a descending plan starts on. mode_probs may leave modes out
    (probability 0); it is normalized to sum to 1.
    """

    mode_probs: dict[str, float] = field(default_factory=_default_mode_probs)
    step_length: float = 0.3
    backward_step_length: float = 0.1
    lateral_step_length: float = 0.4
    step_width: float = 0.15
    num_steps: int = 20
    curve_max_turn: float = np.pi / 2
    curve_step_length: float = 0.25
    stair_tread: float | None = None
    stair_width: float = 1.0
    platform_length: float = 1.0

    def __post_init__(self):
        if self.stair_tread is None:
            self.stair_tread = self.step_length
        # the checks live in footsteps.section_checks, run by config_checks with every other
        from footsteps.section_checks import planner_problems, raise_problems

        raise_problems(planner_problems(self, MODES))
        self.mode_probs = _normalized_mode_probs(self.mode_probs)


def _normalized_mode_probs(mode_probs: dict[str, float]) -> dict[str, float]:
    from footsteps.section_checks import mode_probs_problems, raise_problems

    raise_problems(mode_probs_problems(mode_probs, MODES))
    total = sum(mode_probs.values())
    return {mode: mode_probs.get(mode, 0.0) / total for mode in MODES}


def max_boxes(cfg: PlannerConfig) -> int:
    """Box geoms the env allocates: a bound on len(plan.boxes) for every plan of cfg.

    Room for a box under every footstep plus a platform; plans use at most num_steps - 1,
    as treads at floor level are left out and a descending plan's first tread is its platform.
    """
    return cfg.num_steps + 1


@dataclass(frozen=True)
class FootstepPlan:
    """A sampled plan in the local spawn frame; its arrays are read-only.

    footsteps [S,4]: (x, y, z, yaw) per footstep; foot [S]: LEFT or RIGHT, alternating.
    boxes [B,4]: stair boxes as (x, y of the centre, z of the top surface, yaw); each box
    reaches from the floor (z = 0) up to its top. box_size [B,2]: (depth along the box yaw,
    width across it). start_height: height of the ground under the spawn.
    """

    mode: str
    footsteps: np.ndarray
    foot: np.ndarray
    boxes: np.ndarray
    box_size: np.ndarray
    start_height: float = 0.0

    def __post_init__(self):
        for array in (self.footsteps, self.foot, self.boxes, self.box_size):
            array.setflags(write=False)


def sample_mode(rng: np.random.Generator, cfg: PlannerConfig) -> str:
    """Draw one of MODES with the configured probabilities."""
    # Inverse-CDF draw: Generator.choice re-validates p on every call, 40x slower per reset.
    cumulative = np.cumsum([cfg.mode_probs[mode] for mode in MODES])
    index = int(np.searchsorted(cumulative, rng.random() * cumulative[-1], side="right"))
    return MODES[min(index, len(MODES) - 1)]


def sample_plan(
    rng: np.random.Generator,
    cfg: PlannerConfig,
    stair_height: float = 0.0,
    mode: str | None = None,
    first_foot: int | None = None,
    stride_scale: float = 1.0,
) -> FootstepPlan:
    """Sample a plan of cfg.num_steps footsteps in the spawn frame.

    mode None draws from cfg.mode_probs; any of MODES or PLAN_MODES may be named. stair_height
    (signed: > 0 ascending, < 0 descending) turns a forward plan into stairs and is ignored by
    the other modes; mode "stairs" requires it to be non-zero. first_foot fixes which foot
    footstep 0 is for (the foot that stands still while the other makes the first step), e.g.
    to match the initial gait phase; None picks the natural one: the trailing foot of a lateral
    plan, a random foot otherwise. stride_scale (> 0; task.stride_curriculum) multiplies the step
    lengths of flat plans; stairs keep theirs, as their treads are laid under them.
    """
    if not stride_scale > 0:
        raise ValueError(f"stride_scale must be > 0 (got {stride_scale})")
    mode = _concrete_mode(rng, mode if mode is not None else sample_mode(rng, cfg), stair_height)
    if first_foot is None:
        first_foot = _natural_first_foot(rng, mode)
    if first_foot not in (LEFT, RIGHT):
        raise ValueError(f"first_foot must be LEFT (0), RIGHT (1) or None (got {first_foot})")
    foot = (first_foot + np.arange(cfg.num_steps)) % 2
    footsteps = _footsteps(rng, cfg, mode, foot, 1.0 if mode == "stairs" else stride_scale)
    if mode != "stairs":
        return FootstepPlan(mode, footsteps, foot, np.zeros((0, 4)), np.zeros((0, 2)))
    return _stairs_plan(cfg, footsteps, foot, stair_height)


def _concrete_mode(rng: np.random.Generator, mode: str, stair_height: float) -> str:
    if mode == "lateral":
        return ("lateral_left", "lateral_right")[rng.integers(2)]
    if mode == "forward" and stair_height != 0:
        return "stairs"
    if mode == "stairs" and stair_height == 0:
        raise ValueError("mode 'stairs' needs a non-zero stair_height (> 0 up, < 0 down)")
    if mode not in PLAN_MODES:
        known = ", ".join(sorted(set(MODES + PLAN_MODES)))
        raise ValueError(f"unknown mode {mode!r}; use one of {known}")
    return mode


def _natural_first_foot(rng: np.random.Generator, mode: str) -> int:
    # Stepping sideways, the leading foot moves first so the feet never cross.
    if mode == "lateral_left":
        return RIGHT
    if mode == "lateral_right":
        return LEFT
    return int(rng.integers(2))


def _side(foot: np.ndarray) -> np.ndarray:
    """+1 for the left foot, -1 for the right: the sign of its offset from the centre line."""
    return np.where(foot == LEFT, 1.0, -1.0)


def _layout(x: np.ndarray | float, y: np.ndarray | float, yaw: np.ndarray | float = 0.0) -> np.ndarray:
    # Column writes broadcast the scalars: cheaper than broadcast_arrays + stack per reset.
    n = max(np.size(x), np.size(y), np.size(yaw))
    out = np.zeros((n, 4))
    out[:, 0], out[:, 1], out[:, 3] = x, y, yaw
    return out


def _footsteps(rng: np.random.Generator, cfg: PlannerConfig, mode: str, foot: np.ndarray, scale: float) -> np.ndarray:
    if mode == "curved":
        turn = rng.uniform(-cfg.curve_max_turn, cfg.curve_max_turn)
        return _curved_layout(cfg, foot, turn, scale * cfg.curve_step_length)
    if mode == "lateral_left":
        return _lateral_layout(cfg, foot, direction=1.0, step=scale * cfg.lateral_step_length)
    if mode == "lateral_right":
        return _lateral_layout(cfg, foot, direction=-1.0, step=scale * cfg.lateral_step_length)
    advance = {
        "standing": 0.0,
        "forward": cfg.step_length,
        "stairs": cfg.step_length,
        "backward": -cfg.backward_step_length,
    }[mode]
    return _straight_layout(cfg, foot, scale * advance)


def _straight_layout(cfg: PlannerConfig, foot: np.ndarray, advance: float) -> np.ndarray:
    """Feet on their lines, footstep i at x = i * advance, facing +x (standing: advance 0)."""
    return _layout(advance * np.arange(len(foot)), _side(foot) * cfg.step_width / 2)


def _lateral_layout(cfg: PlannerConfig, foot: np.ndarray, direction: float, step: float) -> np.ndarray:
    """Sideways steps towards +y (direction 1) or -y (-1), still facing +x.

    Each foot moves `step` (lateral_step_length, scaled) on its step, so the stance alternates between wide and
    narrow. Footstep 0 stays put; if it is for the leading foot, the trailing foot's first step
    is in place.
    """
    leading_foot = LEFT if direction > 0 else RIGHT
    leading_moves = (foot == leading_foot) & (np.arange(len(foot)) > 0)
    shift = direction * step * np.cumsum(leading_moves)
    return _layout(0.0, _side(foot) * cfg.step_width / 2 + shift)


def _curved_layout(cfg: PlannerConfig, foot: np.ndarray, turn: float, step: float) -> np.ndarray:
    """A constant-curvature arc: the heading turns by turn / (S - 1) at every step.

    The centre line advances `step` (curve_step_length, scaled) per step along the mean heading of the step;
    each foot sits step_width/2 to its side of the centre line, perpendicular to the heading.
    """
    heading = np.linspace(0.0, turn, len(foot))
    mid_heading = (heading[1:] + heading[:-1]) / 2
    moves = step * np.stack([np.cos(mid_heading), np.sin(mid_heading)], -1)
    centre = np.concatenate([np.zeros((1, 2)), np.cumsum(moves, axis=0)])
    left_normal = np.stack([-np.sin(heading), np.cos(heading)], axis=-1)
    xy = centre + (_side(foot) * cfg.step_width / 2)[:, None] * left_normal
    return _layout(xy[:, 0], xy[:, 1], heading)


def _stairs_plan(cfg: PlannerConfig, footsteps: np.ndarray, foot: np.ndarray, stair_height: float) -> FootstepPlan:
    """Lift a forward plan onto stairs: each footstep one tread of |stair_height| up or down.

    Every footstep above the floor gets a box (tread) centred under it on the centre line;
    treads at floor level are left out, as they would be zero-height boxes. Footstep 0 stands
    on the spawn ground. A descending plan starts on a platform high enough that its last
    footstep lands on the floor, so z never goes below the floor (z = 0).
    """
    rise = np.arange(len(foot)) * abs(stair_height)
    start_height = float(rise[-1]) if stair_height < 0 else 0.0
    footsteps = footsteps.copy()
    footsteps[:, 2] = start_height + np.sign(stair_height) * rise
    centre_x = footsteps[:, 0].copy()
    depth = np.full(len(foot), cfg.stair_tread)
    if stair_height < 0:
        # Footstep 0's tread is the platform: flush with the tread's front edge, it reaches
        # back behind the spawn so the walker has room to sway before it steps down.
        depth[0] = cfg.platform_length
        centre_x[0] = (cfg.stair_tread - cfg.platform_length) / 2
    above_floor = footsteps[:, 2] > 0
    n_boxes = int(above_floor.sum())
    boxes = np.stack([centre_x[above_floor], np.zeros(n_boxes), footsteps[above_floor, 2], np.zeros(n_boxes)], axis=-1)
    box_size = np.stack([depth[above_floor], np.full(n_boxes, cfg.stair_width)], axis=-1)
    return FootstepPlan("stairs", footsteps, foot, boxes, box_size, start_height)
