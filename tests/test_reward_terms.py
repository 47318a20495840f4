"""Reward terms of thesis Table 5.2 against values worked out by hand."""

import functools
import math

import pytest
import torch
from tensordict import TensorDict

from footsteps.envs.transforms import WeightedRewardSum
from footsteps.rewards import (
    REWARD_TERMS,
    THESIS_WEIGHTS,
    RewardTermSet,
    action,
    balance,
    clearance,
    grf,
    height,
    orient,
    spd,
    step,
    torque,
    upper,
)

WEIGHT = 700.0  # body weight m*g in N; half of it, 350 N, is a fully loaded foot
NUM_ACTIONS = 56
TOL = 1e-5
ROOT_HEIGHT = 1.1  # the height goal of these states (the env uses its stand pose's)
# Params a term has no default for: the env supplies them (the height goal); and the clearance
# the ideal state's swing foot, 5 cm up, fully earns.
REQUIRED = {"height": {"goal": ROOT_HEIGHT}, "clearance": {"height": 0.05}}


def bound_terms():
    """Every term with the params the env would supply: name -> f(state)."""
    return {name: functools.partial(f, **REQUIRED.get(name, {})) for name, f in REWARD_TERMS.items()}


def ideal_state(**overrides) -> TensorDict:
    """One environment in which every term scores exactly 1; ``overrides`` replace entries.

    Left foot in stance exactly on T1 carrying half the body weight; right foot swinging at the
    speed cap with no contact; root at the T1-T2 midpoint, upright, at the default height.
    """
    values = {
        "foot_force": [[0.5 * WEIGHT, 0.0]],
        "foot_speed": [[0.0, 0.2]],
        "grf_indicator": [[1.0, -1.0]],
        "spd_indicator": [[-1.0, 1.0]],
        "foot_pos": [[[0.0, 0.1, 0.0], [0.3, -0.1, 0.05]]],
        "root_pos": [[0.15, 0.0, 1.1]],
        "root_quat": [[1.0, 0.0, 0.0, 0.0]],
        "head_pos": [[0.15, 0.0, 1.6]],
        "target_1": [[0.0, 0.1, 0.0, 0.0]],
        "target_2": [[0.3, -0.1, 0.0, 0.0]],
        "ground_z": [0.0],
        "body_weight": [WEIGHT],
        "action": [[0.0] * NUM_ACTIONS],
        "prev_action": [[0.0] * NUM_ACTIONS],
        "torque": [[0.0] * 6],
        "prev_torque": [[0.0] * 6],
        # Still, with the centre of mass right over the soles' midpoint (0.15, 0, 0.025).
        "com_pos": [[0.15, 0.0, 1.0]],
        "root_vel": [[0.0, 0.0, 0.0]],
    }
    values.update(overrides)
    return TensorDict({k: torch.tensor(v, dtype=torch.float32) for k, v in values.items()}, batch_size=[1])


def thesis_cfg() -> dict:
    return {name: {"weight": w, "params": REQUIRED.get(name, {})} for name, w in THESIS_WEIGHTS.items()}


def weighted(terms: dict[str, torch.Tensor], weights: dict[str, float]) -> torch.Tensor:
    """The env's reward of these terms: the WeightedRewardSum transform on a step's output."""
    n = next(iter(terms.values())).shape[0]
    td = TensorDict(
        {"reward_terms": TensorDict({k: v.reshape(n, 1) for k, v in terms.items()}, batch_size=[n])}, batch_size=[n]
    )
    return WeightedRewardSum(weights)._call(td)["reward"].reshape(n)


def assert_value(reward: torch.Tensor, expected: float) -> None:
    assert reward.shape == (1,)
    assert reward.item() == pytest.approx(expected, abs=TOL)


def test_every_term_scores_one_in_the_ideal_state():
    state = ideal_state()
    for term in bound_terms().values():
        assert_value(term(state), 1.0)


# --- grf / spd ------------------------------------------------------------------------------


def test_grf_full_load_in_stance_and_no_load_in_swing_score_one_per_foot():
    # left: F = 0.5 W, I = +1 -> n = +1, tan(pi/4) = 1
    # right: F = 0,     I = -1 -> n = -1, tan(pi/4 * (-1) * (-1)) = 1
    assert_value(grf(ideal_state()), 0.5 * (1.0 + 1.0))


def test_grf_partial_load_and_load_in_swing():
    # left: F = W/8 = a quarter of full load, I = +1 -> n = 2 * 0.25 - 1 = -0.5
    # right: F = 10 W saturates at n = +1 while I = -1 asks for no load -> tan(-pi/4) = -1
    state = ideal_state(foot_force=[[WEIGHT / 8, 10 * WEIGHT]])
    expected = 0.5 * (math.tan(math.pi / 4 * -0.5) + math.tan(-math.pi / 4))
    assert_value(grf(state), expected)


def test_grf_max_force_fraction_sets_the_full_load():
    # full load 0.25 W = 175 N; F = 175 N on the stance foot -> n = +1; swing foot as ideal
    state = ideal_state(foot_force=[[0.25 * WEIGHT, 0.0]])
    assert_value(grf(state, max_force_fraction=0.25), 1.0)


def test_grf_smoothed_indicator_scales_the_score():
    # I = 0.5 on a fully loaded foot: tan(pi/8); I = 0 gives tan(0) = 0
    state = ideal_state(grf_indicator=[[0.5, 0.0]])
    assert_value(grf(state), 0.5 * (math.tan(math.pi / 8) + 0.0))


def test_spd_partial_speed_in_stance_and_saturated_speed():
    # left: 0.05 m/s = a quarter of 0.2 -> n = -0.5, I = -1 -> tan(pi/8)
    # right: 1 m/s saturates at n = +1, and with I = -1 -> tan(-pi/4) = -1
    state = ideal_state(foot_speed=[[0.05, 1.0]], spd_indicator=[[-1.0, -1.0]])
    expected = 0.5 * (math.tan(math.pi / 4 * 0.5) + math.tan(-math.pi / 4))
    assert_value(spd(state), expected)


def test_spd_max_speed_parameter():
    # max_speed 0.4: left 0.1 -> n = -0.5 with I = -1; right 0.4 -> n = +1 with I = +1
    state = ideal_state(foot_speed=[[0.1, 0.4]])
    expected = 0.5 * (math.tan(math.pi / 8) + math.tan(math.pi / 4))
    assert_value(spd(state, max_speed=0.4), expected)


# --- step -----------------------------------------------------------------------------------


def test_step_foot_at_distance_from_target_and_root_off_the_midpoint():
    # left foot 0.1 from T1 (0.06, 0.08 horizontally); root 0.5 from the midpoint (0.15, 0)
    state = ideal_state(foot_pos=[[[0.06, 0.18, 0.0], [0.3, -0.1, 0.05]]], root_pos=[[0.45, 0.4, 1.1]])
    expected = 0.8 * math.exp(-0.1 / 0.25) + 0.2 * math.exp(-0.5 / 2.0)
    assert_value(step(state), expected)


def test_step_uses_the_nearer_foot():
    # left foot 1 m away, right foot 0.05 m from T1
    state = ideal_state(foot_pos=[[[1.0, 0.1, 0.0], [0.0, 0.05, 0.0]]])
    expected = 0.8 * math.exp(-0.05 / 0.25) + 0.2 * 1.0
    assert_value(step(state), expected)


def test_step_distance_is_three_dimensional():
    # foot right above T1 but 0.15 m higher (e.g. short of a stair top)
    state = ideal_state(foot_pos=[[[0.0, 0.1, 0.15], [0.3, -0.1, 0.05]]])
    expected = 0.8 * math.exp(-0.15 / 0.25) + 0.2 * 1.0
    assert_value(step(state), expected)


def test_step_no_hit_outside_the_target_radius():
    # nearer foot 0.25 m from T1 (> 0.2): only progress counts; root 1 m from the midpoint
    state = ideal_state(foot_pos=[[[0.0, 0.35, 0.0], [0.3, -0.1, 0.05]]], root_pos=[[1.15, 0.0, 1.1]])
    assert_value(step(state), 0.2 * math.exp(-1.0 / 2.0))


def test_step_parameters():
    # radius 0.5 admits the foot at 0.25; hit_weight 0.5, hit_scale 0.5, progress_scale 1
    state = ideal_state(foot_pos=[[[0.0, 0.35, 0.0], [0.3, -0.1, 0.05]]], root_pos=[[1.15, 0.0, 1.1]])
    reward = step(state, hit_weight=0.5, hit_scale=0.5, target_radius=0.5, progress_scale=1.0)
    assert_value(reward, 0.5 * math.exp(-0.25 / 0.5) + 0.5 * math.exp(-1.0 / 1.0))


# --- orient ---------------------------------------------------------------------------------


def test_orient_yaw_error_of_90_degrees():
    # q_ref = (cos 45deg, 0, 0, sin 45deg), root identity: <q_ref, q> = cos(pi/4)
    state = ideal_state(target_1=[[0.0, 0.1, 0.0, math.pi / 2]])
    assert_value(orient(state), math.exp(-10 * (1 - math.cos(math.pi / 4) ** 2)))


def test_orient_yaw_error_of_180_degrees_is_the_worst():
    state = ideal_state(target_1=[[0.0, 0.1, 0.0, math.pi]])
    assert_value(orient(state), math.exp(-10 * (1 - 0.0)))


def test_orient_matching_yaw_with_roll():
    # root rolled 60 degrees about x: q = (cos 30deg, sin 30deg, 0, 0); target yaw 0
    roll = math.pi / 3
    state = ideal_state(root_quat=[[math.cos(roll / 2), math.sin(roll / 2), 0.0, 0.0]])
    assert_value(orient(state), math.exp(-10 * (1 - math.cos(roll / 2) ** 2)))


def test_orient_q_and_minus_q_score_the_same():
    yaw, root_yaw = 0.3, 1.0
    q = [math.cos(root_yaw / 2), 0.0, 0.0, math.sin(root_yaw / 2)]
    target = [[0.0, 0.1, 0.0, yaw]]
    plus = orient(ideal_state(root_quat=[q], target_1=target))
    minus = orient(ideal_state(root_quat=[[-c for c in q]], target_1=target))
    # <q_ref, q> = cos((root_yaw - yaw) / 2) for two yaw rotations
    expected = math.exp(-10 * (1 - math.cos((root_yaw - yaw) / 2) ** 2))
    assert_value(plus, expected)
    assert_value(minus, expected)


# --- height, upper --------------------------------------------------------------------------


def test_height_outside_the_deadzone():
    # 1.15 above ground: error 0.05, minus the 0.02 deadzone -> 0.03
    state = ideal_state(root_pos=[[0.15, 0.0, 1.15]])
    assert_value(height(state, goal=ROOT_HEIGHT), math.exp(-40 * 0.03**2))


def test_height_inside_the_deadzone_is_free():
    state = ideal_state(root_pos=[[0.15, 0.0, 1.085]])
    assert_value(height(state, goal=ROOT_HEIGHT), 1.0)


def test_height_is_measured_from_the_ground_contact():
    # standing on a 0.1 m stair box: root at 1.2 is 1.1 above the contact
    state = ideal_state(root_pos=[[0.15, 0.0, 1.2]], ground_z=[0.1])
    assert_value(height(state, goal=ROOT_HEIGHT), 1.0)


def test_height_parameters():
    # goal 1.143, root 1.1: error 0.043 - 0.01 deadzone = 0.033, scale 20
    state = ideal_state()
    reward = height(state, goal=1.143, scale=20.0, deadzone=0.01)
    assert_value(reward, math.exp(-20 * 0.033**2))


def test_upper_horizontal_lean_of_the_head():
    # head offset (0.3, -0.4) from the root -> |.|^2 = 0.25; the vertical offset is ignored
    state = ideal_state(head_pos=[[0.45, -0.4, 1.3]])
    assert_value(upper(state), math.exp(-10 * 0.25))


# --- balance ---------------------------------------------------------------------------------


def test_balance_scores_the_capture_point_against_the_soles_midpoint():
    # Soles' midpoint (0.15, 0); centre of mass 0.1 m ahead of it, 1.0 m above the ground, moving
    # (-0.1, 0.2, 0.5) m/s: capture point = com_xy + v_xy * sqrt(1.0 / 9.81); v_z plays no part.
    t = math.sqrt(1.0 / 9.81)
    state = ideal_state(com_pos=[[0.25, 0.0, 1.0]], root_vel=[[-0.1, 0.2, 0.5]])
    dx, dy = 0.1 - 0.1 * t, 0.2 * t
    assert_value(balance(state), math.exp(-100 * (dx * dx + dy * dy)))
    assert_value(balance(state, scale=10.0), math.exp(-10 * (dx * dx + dy * dy)))


def test_balance_forgives_a_lean_the_velocity_is_bringing_back():
    # 5 cm ahead and moving back at exactly the speed that brings the capture point home.
    back = -0.05 / math.sqrt(1.0 / 9.81)
    assert_value(balance(ideal_state(com_pos=[[0.20, 0.0, 1.0]], root_vel=[[back, 0.0, 0.0]])), 1.0)
    assert_value(balance(ideal_state(com_pos=[[0.20, 0.0, 1.0]])), math.exp(-100 * 0.05**2))


def test_balance_measures_the_pendulum_from_the_ground_contact():
    # On a 0.3 m step the same body (com 1.0 m above its contact) scores the same.
    flat = ideal_state(com_pos=[[0.2, 0.0, 1.0]], root_vel=[[0.3, 0.0, 0.0]])
    raised = ideal_state(com_pos=[[0.2, 0.0, 1.3]], root_vel=[[0.3, 0.0, 0.0]], ground_z=[0.3])
    assert balance(raised).item() == pytest.approx(balance(flat).item(), abs=TOL)


def test_clearance_scores_the_swing_foot_lift_as_a_fraction_of_the_height():
    # The right foot swings 0.05 m above the lowest contact; the left, in stance, is not scored.
    assert_value(clearance(ideal_state()), 0.5)
    assert_value(clearance(ideal_state(), height=0.04), 1.0)  # capped
    assert_value(clearance(ideal_state(foot_pos=[[[0.0, 0.1, 0.3], [0.3, -0.1, 0.02]]])), 0.2)
    # Measured from the lowest foot contact, as on a stair tread 0.1 m up.
    assert_value(clearance(ideal_state(foot_pos=[[[0.0, 0.1, 0.1], [0.3, -0.1, 0.17]]], ground_z=[0.1])), 0.7)


def test_clearance_is_zero_with_no_foot_in_swing():
    stance = {"grf_indicator": [[1.0, 1.0]], "spd_indicator": [[-1.0, -1.0]]}
    assert_value(clearance(ideal_state(**stance)), 0.0)
    # A smoothed indicator weights each swinging foot by how far into swing it is.
    half = ideal_state(spd_indicator=[[0.25, 0.75]], foot_pos=[[[0.0, 0.1, 0.1], [0.3, -0.1, 0.02]]])
    assert_value(clearance(half), (0.25 * 1.0 + 0.75 * 0.2) / 1.0)


# --- action, torque -------------------------------------------------------------------------


def test_action_mean_absolute_change():
    # half the 56 targets change by +-0.1: mean |a - a_prev| = 28 * 0.1 / 56 = 0.05
    half = NUM_ACTIONS // 2
    state = ideal_state(
        action=[[0.1] * (half // 2) + [-0.1] * (half // 2) + [0.0] * half], prev_action=[[0.0] * NUM_ACTIONS]
    )
    assert_value(action(state), math.exp(-5 * 0.05))


def test_torque_mean_absolute_change():
    # |diff| = (4 + 4) / 6 on average; scale 0.25
    state = ideal_state(torque=[[3.0, -2.0, 0.0, 1.0, 1.0, 1.0]], prev_torque=[[-1.0, 2.0, 0.0, 1.0, 1.0, 1.0]])
    assert_value(torque(state), math.exp(-0.25 * 8 / 6))
    assert_value(torque(state, scale=1.5), math.exp(-1.5 * 8 / 6))


# --- batching and degenerate inputs ---------------------------------------------------------


def test_terms_are_batched_row_by_row():
    rows = [
        ideal_state(),
        ideal_state(
            foot_force=[[WEIGHT / 8, 10 * WEIGHT]],
            foot_speed=[[0.05, 1.0]],
            target_1=[[0.0, 0.1, 0.0, math.pi / 2]],
            root_pos=[[0.45, 0.4, 1.15]],
        ),
        ideal_state(
            foot_pos=[[[0.06, 0.18, 0.0], [0.3, -0.1, 0.05]]],
            head_pos=[[0.45, -0.4, 1.3]],
            torque=[[3.0, -2.0, 0.0, 1.0, 1.0, 1.0]],
            action=[[0.2] * NUM_ACTIONS],
        ),
    ]
    batch = torch.cat(rows)
    assert batch.batch_size == torch.Size([3])
    for name, term in bound_terms().items():
        batched = term(batch)
        assert batched.shape == (3,), name
        per_row = torch.cat([term(row) for row in rows])
        torch.testing.assert_close(batched, per_row, rtol=0, atol=TOL, msg=name)
    # the rows really differ, so the comparison above checks more than broadcasting
    assert len(set(weighted(RewardTermSet(thesis_cfg())(batch), THESIS_WEIGHTS).tolist())) == 3


def test_terms_are_finite_for_zero_distances_forces_and_speeds():
    zeros = ideal_state(
        foot_force=[[0.0, 0.0]],
        foot_speed=[[0.0, 0.0]],
        foot_pos=[[[0.0, 0.0, 0.0], [0.0, 0.0, 0.0]]],
        root_pos=[[0.0, 0.0, 0.0]],
        head_pos=[[0.0, 0.0, 0.0]],
        target_1=[[0.0, 0.0, 0.0, 0.0]],
        target_2=[[0.0, 0.0, 0.0, 0.0]],
    )
    for name, term in bound_terms().items():
        assert torch.isfinite(term(zeros)).all(), name


# --- configured evaluation ------------------------------------------------------------------


def test_thesis_weights_cover_every_thesis_term_and_sum_to_one():
    assert set(REWARD_TERMS) - set(THESIS_WEIGHTS) == {"balance", "clearance"}  # ours, not the thesis's
    assert sum(THESIS_WEIGHTS.values()) == pytest.approx(1.0)


def test_weighted_sum_of_the_thesis_reward_in_the_ideal_state_is_one():
    terms = RewardTermSet(thesis_cfg())(ideal_state())
    assert set(terms) == set(THESIS_WEIGHTS)
    assert_value(weighted(terms, THESIS_WEIGHTS), 1.0)


def test_weighted_sum_arithmetic():
    terms = {"step": torch.tensor([1.0, 0.5]), "upper": torch.tensor([0.2, 0.0])}
    weights = {"step": 0.45, "upper": -2.0, "torque": 0.0}  # zero weights are skipped
    expected = [0.45 * 1.0 - 2.0 * 0.2, 0.45 * 0.5 - 2.0 * 0.0]
    torch.testing.assert_close(weighted(terms, weights), torch.tensor(expected), rtol=0, atol=TOL)


def test_zero_weight_terms_are_not_computed():
    # the torque keys are missing from the state: computing that term would raise KeyError
    state = ideal_state()
    del state["torque"], state["prev_torque"]
    cfg = {"upper": {"weight": 0.5}, "torque": {"weight": 0.0, "params": {"scale": 1.0}}}
    term_set = RewardTermSet(cfg)
    assert term_set.names == ("upper",)
    assert set(term_set(state)) == {"upper"}
    assert_value(term_set(state)["upper"], 1.0)


def test_params_from_the_config_reach_the_term():
    # height with goal 1.143 at root height 1.1: error 0.043 - 0.02 = 0.023
    terms = RewardTermSet({"height": {"weight": 1.0, "params": {"goal": 1.143}}})(ideal_state())
    assert_value(terms["height"], math.exp(-40 * 0.023**2))


def test_unknown_term_is_rejected_with_the_valid_names():
    with pytest.raises(ValueError, match="'stride'") as error:
        RewardTermSet({"stride": {"weight": 1.0}})
    for name in REWARD_TERMS:
        assert name in str(error.value)


def test_unknown_param_is_rejected_with_the_valid_params():
    with pytest.raises(ValueError, match="'step'.*'radius'") as error:
        RewardTermSet({"step": {"weight": 1.0, "params": {"radius": 0.3}}})
    for param in ("hit_weight", "hit_scale", "target_radius", "progress_scale"):
        assert param in str(error.value)


def test_unknown_param_of_a_zero_weight_term_is_still_rejected():
    with pytest.raises(ValueError, match="'orient'"):
        RewardTermSet({"upper": {"weight": 1.0}, "orient": {"weight": 0.0, "params": {"k": 1}}})


@pytest.mark.parametrize("entry", [0.45, {"params": {}}, {"weight": 1.0, "scale": 2.0}])
def test_malformed_entries_are_rejected(entry):
    with pytest.raises(ValueError, match="'step'"):
        RewardTermSet({"step": entry})


def test_config_without_active_terms_is_rejected():
    with pytest.raises(ValueError, match="non-zero"):
        RewardTermSet({"upper": {"weight": 0.0}})
