import numpy as np
import pytest

from footsteps.geometry import place_in_world, to_root_frame, wrap_angle
from footsteps.task.planner import (
    LEFT,
    MODES,
    RIGHT,
    PlannerConfig,
    max_boxes,
    sample_mode,
    sample_plan,
)

CFG = PlannerConfig()


def plan(mode, stair_height=0.0, seed=0, cfg=CFG, **kwargs):
    return sample_plan(np.random.default_rng(seed), cfg, stair_height, mode, **kwargs)


def assert_feet_alternate(p):
    assert set(np.unique(p.foot)) == {LEFT, RIGHT}
    np.testing.assert_array_equal(p.foot[1:], 1 - p.foot[:-1])


def side(p):
    return np.where(p.foot == LEFT, 1.0, -1.0)


@pytest.mark.parametrize("mode", ["standing", "forward", "backward", "lateral_left", "lateral_right", "curved"])
def test_every_mode_has_num_steps_alternating_flat_footsteps(mode):
    p = plan(mode)
    assert p.mode == mode
    assert p.footsteps.shape == (CFG.num_steps, 4)
    assert_feet_alternate(p)
    np.testing.assert_array_equal(p.footsteps[:, 2], 0.0)
    assert p.boxes.shape == (0, 4) and p.start_height == 0.0
    # Footstep 0 is where its foot stands at spawn.
    np.testing.assert_allclose(p.footsteps[0], [0, side(p)[0] * CFG.step_width / 2, 0, 0])


def test_standing_keeps_both_feet_at_their_standing_spots():
    p = plan("standing")
    np.testing.assert_allclose(p.footsteps[:, 0], 0.0)
    np.testing.assert_allclose(p.footsteps[:, 1], side(p) * CFG.step_width / 2)
    np.testing.assert_allclose(p.footsteps[:, 3], 0.0)


@pytest.mark.parametrize("mode, advance", [("forward", CFG.step_length), ("backward", -CFG.backward_step_length)])
def test_straight_plans_advance_one_step_length_per_footstep_facing_forward(mode, advance):
    p = plan(mode)
    np.testing.assert_allclose(np.diff(p.footsteps[:, 0]), advance)
    np.testing.assert_allclose(p.footsteps[:, 1], side(p) * CFG.step_width / 2)
    np.testing.assert_allclose(p.footsteps[:, 3], 0.0)  # walking backward still faces +x


@pytest.mark.parametrize("mode, direction", [("lateral_left", 1.0), ("lateral_right", -1.0)])
def test_lateral_plans_step_sideways_leading_foot_first(mode, direction):
    p = plan(mode)
    leading = LEFT if direction > 0 else RIGHT
    assert p.foot[1] == leading
    np.testing.assert_allclose(p.footsteps[:, [0, 3]], 0.0)
    for foot in (LEFT, RIGHT):
        y = p.footsteps[p.foot == foot, 1]
        # Every step of a foot moves it lateral_step_length towards the walking side.
        np.testing.assert_allclose(np.diff(y), direction * CFG.lateral_step_length)
    gap = np.abs(np.diff(p.footsteps[:, 1]))
    np.testing.assert_allclose(gap[::2], CFG.step_width + CFG.lateral_step_length)
    np.testing.assert_allclose(gap[1::2], CFG.step_width)


def test_lateral_plan_starting_on_the_leading_foot_takes_an_in_place_step_first():
    p = plan("lateral_left", first_foot=LEFT)
    np.testing.assert_allclose(p.footsteps[1, :2], [0, -CFG.step_width / 2])
    np.testing.assert_allclose(p.footsteps[2, :2], [0, CFG.step_width / 2 + CFG.lateral_step_length])


def test_first_foot_is_honoured_and_sampled_lateral_picks_both_sides():
    assert plan("forward", first_foot=RIGHT).foot[0] == RIGHT
    assert plan("curved", first_foot=LEFT).foot[0] == LEFT
    sides = {plan("lateral", seed=s).mode for s in range(20)}
    assert sides == {"lateral_left", "lateral_right"}


def test_curved_plans_turn_smoothly_within_the_bound():
    turns = []
    for seed in range(50):
        p = plan("curved", seed=seed)
        heading = p.footsteps[:, 3]
        turn = heading[-1] - heading[0]
        assert heading[0] == 0.0 and abs(turn) <= CFG.curve_max_turn
        np.testing.assert_allclose(np.diff(heading), turn / (CFG.num_steps - 1))
        # Feet sit step_width/2 either side of a centre line advancing curve_step_length.
        normal = np.stack([-np.sin(heading), np.cos(heading)], -1)
        centre = p.footsteps[:, :2] - side(p)[:, None] * CFG.step_width / 2 * normal
        spacing = np.linalg.norm(np.diff(centre, axis=0), axis=-1)
        np.testing.assert_allclose(spacing, CFG.curve_step_length, rtol=1e-3)
        turns.append(turn)
    assert min(turns) < -CFG.curve_max_turn / 2 and max(turns) > CFG.curve_max_turn / 2


@pytest.mark.parametrize("height", [0.05, 0.1])
def test_ascending_stairs_rise_one_tread_per_step_on_boxes(height):
    p = plan("forward", stair_height=height)
    assert p.mode == "stairs" and p.start_height == 0.0
    np.testing.assert_allclose(p.footsteps[:, 2], height * np.arange(CFG.num_steps))
    np.testing.assert_allclose(np.diff(p.footsteps[:, 0]), CFG.step_length)
    # One box under every footstep above the floor, its top at the footstep's height.
    assert len(p.boxes) == CFG.num_steps - 1 <= max_boxes(CFG)
    np.testing.assert_allclose(p.boxes[:, [0, 2]], p.footsteps[1:, [0, 2]])
    np.testing.assert_allclose(p.boxes[:, [1, 3]], 0.0)
    np.testing.assert_allclose(p.box_size, [[CFG.stair_tread, CFG.stair_width]] * len(p.boxes))
    assert np.all(np.abs(p.footsteps[:, 1]) < CFG.stair_width / 2)


def test_descending_stairs_start_on_a_platform_and_end_on_the_floor():
    height = 0.1
    p = plan("stairs", stair_height=-height)
    assert p.mode == "stairs"
    assert p.start_height == pytest.approx(height * (CFG.num_steps - 1))
    np.testing.assert_allclose(np.diff(p.footsteps[:, 2]), -height)
    assert p.footsteps[0, 2] == pytest.approx(p.start_height) and p.footsteps[-1, 2] == 0.0
    assert len(p.boxes) == CFG.num_steps - 1 <= max_boxes(CFG)
    platform, platform_size = p.boxes[0], p.box_size[0]
    assert platform[2] == pytest.approx(p.start_height)
    back, front = platform[0] - platform_size[0] / 2, platform[0] + platform_size[0] / 2
    assert back < -0.5 and front == pytest.approx(CFG.stair_tread / 2)  # room behind the spawn
    np.testing.assert_allclose(p.boxes[1:, [0, 2]], p.footsteps[1:-1, [0, 2]])


def test_stair_height_only_applies_to_forward_plans():
    assert plan("forward").mode == "forward"
    assert plan("backward", stair_height=0.1).footsteps[:, 2].max() == 0.0
    with pytest.raises(ValueError, match="stair_height"):
        plan("stairs", stair_height=0.0)


def test_same_seed_gives_the_same_plan():
    for seed in range(5):
        a, b = plan(None, 0.05, seed=seed), plan(None, 0.05, seed=seed)
        assert a.mode == b.mode
        np.testing.assert_array_equal(a.footsteps, b.footsteps)
        np.testing.assert_array_equal(a.foot, b.foot)
        np.testing.assert_array_equal(a.boxes, b.boxes)


def test_plan_arrays_are_read_only():
    with pytest.raises(ValueError):
        plan("forward").footsteps[0, 0] = 1.0


def test_mode_frequencies_follow_the_configured_probabilities():
    rng = np.random.default_rng(123)
    n = 20000
    counts = {mode: 0 for mode in MODES}
    for _ in range(n):
        counts[sample_mode(rng, CFG)] += 1
    expected = {"standing": 0.05, "forward": 0.3, "backward": 0.2, "lateral": 0.3, "curved": 0.15}
    for mode, p in expected.items():
        assert counts[mode] / n == pytest.approx(p, abs=4 * np.sqrt(p * (1 - p) / n))


def test_sampled_plans_cover_the_concrete_modes():
    modes = {plan(None, stair_height=0.1, seed=s).mode for s in range(200)}
    assert modes == {"standing", "stairs", "backward", "lateral_left", "lateral_right", "curved"}


def test_mode_probs_are_normalized_and_may_omit_modes():
    cfg = PlannerConfig(mode_probs={"forward": 2.0, "curved": 2.0})
    assert cfg.mode_probs["forward"] == 0.5 and cfg.mode_probs["standing"] == 0.0
    assert {plan(None, seed=s, cfg=cfg).mode for s in range(30)} == {"forward", "curved"}


@pytest.mark.parametrize(
    "kwargs, field",
    [
        ({"mode_probs": {"forward": -0.1, "curved": 1.0}}, "mode_probs"),
        ({"mode_probs": {"stairs": 1.0}}, "mode_probs"),
        ({"mode_probs": {"forward": 0.0}}, "mode_probs"),
        ({"step_length": 0.0}, "step_length"),
        ({"stair_width": -1.0}, "stair_width"),
        ({"num_steps": 1}, "num_steps"),
        ({"platform_length": 0.1}, "platform_length"),
    ],
)
def test_invalid_config_is_rejected_naming_the_field(kwargs, field):
    with pytest.raises(ValueError, match=field):
        PlannerConfig(**kwargs)


def test_stair_tread_defaults_to_the_step_length():
    assert PlannerConfig(step_length=0.25).stair_tread == 0.25
    assert PlannerConfig(stair_tread=0.2).stair_tread == 0.2


def test_unknown_mode_is_rejected():
    with pytest.raises(ValueError, match="unknown mode"):
        plan("jumping")


def test_wrap_angle_maps_to_half_open_interval():
    np.testing.assert_allclose(
        wrap_angle(np.array([np.pi, -np.pi, 3 * np.pi / 2, 0.5])), [-np.pi, -np.pi, -np.pi / 2, 0.5]
    )
    angles = np.linspace(-10, 10, 101)
    wrapped = wrap_angle(angles)
    assert np.all((wrapped >= -np.pi) & (wrapped < np.pi))
    np.testing.assert_allclose(np.cos(wrapped), np.cos(angles), atol=1e-12)


def test_place_in_world_rotates_translates_and_wraps_yaw():
    local = np.array([[1.0, 0.0, 0.2, 0.0], [0.0, 1.0, 0.0, 3.0]])
    world = place_in_world(local, [2.0, -1.0], np.pi / 2)
    np.testing.assert_allclose(world[0], [2.0, 0.0, 0.2, np.pi / 2], atol=1e-12)
    np.testing.assert_allclose(world[1], [1.0, -1.0, 0.0, 3.0 + np.pi / 2 - 2 * np.pi], atol=1e-12)


def test_world_placement_round_trips_through_the_root_frame():
    rng = np.random.default_rng(7)
    n = 6
    local = np.stack([plan(None, 0.1, seed=s).footsteps for s in range(n)])
    spawn_xy = rng.uniform(-2.5, 2.5, (n, 2))
    spawn_yaw = rng.uniform(-np.pi, np.pi, n)
    world = place_in_world(local, spawn_xy, spawn_yaw)
    assert world.shape == local.shape
    assert np.all(np.abs(world[..., 3]) <= np.pi)
    np.testing.assert_allclose(world[..., 2], local[..., 2])
    # Batched placement matches one plan at a time.
    np.testing.assert_allclose(world[3], place_in_world(local[3], spawn_xy[3], spawn_yaw[3]))
    root_pos = np.concatenate([spawn_xy, np.zeros((n, 1))], axis=1)
    back = to_root_frame(world, root_pos, spawn_yaw)
    np.testing.assert_allclose(back[..., :3], local[..., :3], atol=1e-12)
    np.testing.assert_allclose(wrap_angle(back[..., 3] - local[..., 3]), 0.0, atol=1e-12)


def test_root_frame_is_relative_to_root_height_and_heading():
    target = np.array([[[1.0, 1.0, 0.3, np.pi - 0.1]]])
    seen = to_root_frame(target, np.array([[1.0, 0.0, 0.9]]), np.array([-np.pi / 2]))
    # The target is 1 m to +y of the root; facing -y, that is straight behind.
    np.testing.assert_allclose(seen[0, 0], [-1.0, 0.0, -0.6, -np.pi / 2 - 0.1], atol=1e-12)
