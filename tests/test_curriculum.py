import numpy as np
import pytest

from footsteps.task.curriculum import StairsCurriculum

CURRICULUM = StairsCurriculum()


@pytest.mark.parametrize(
    "frames, height",
    [
        (0, 0.0),
        (29_999_999, 0.0),
        (30e6, 0.0),
        (40e6, 0.02),
        (55e6, 0.05),
        (79e6, 0.098),
        (80e6, 0.1),
        (100e6, 0.1),
    ],
)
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


@pytest.mark.parametrize(
    "kwargs, field",
    [
        ({"start_frames": 2.0, "end_frames": 1.0}, "start_frames"),
        ({"max_height": -0.1}, "max_height"),
    ],
)
def test_invalid_curriculum_is_rejected(kwargs, field):
    with pytest.raises(ValueError, match=field):
        StairsCurriculum(**kwargs)


def test_mode_curriculum_switches_the_walking_modes_of_new_episodes():
    from footsteps.envs.config import EnvConfig, TaskConfig
    from footsteps.envs.footstep_env import FootstepEnv
    from footsteps.task.curriculum import ModeCurriculum
    from footsteps.task.planner import PLAN_MODES

    schedule = ModeCurriculum(
        stages=[{"frames": 100, "mode_probs": {"standing": 1.0}}, {"frames": 1000, "mode_probs": {"forward": 1.0}}]
    )
    task = TaskConfig(mode_curriculum=schedule)
    task.planner.mode_probs = {"backward": 1.0, **{m: 0.0 for m in ("standing", "forward", "lateral", "curved")}}
    env = FootstepEnv(EnvConfig(num_envs=4, num_threads=1), task=task, seed=0)
    try:
        seen = {}
        for frames in (0, 100, 999, 1000, 10**9):
            env.curriculum_frames = frames
            env.reset()
            seen[frames] = {PLAN_MODES[m] for m in env.episode.mode}
        assert seen[0] == {"backward"}  # before the first stage: the planner's own
        assert seen[100] == seen[999] == {"standing"}
        assert seen[1000] == {"forward"} and seen[10**9] <= {"forward", "stairs"}  # stairs by then
    finally:
        env.close()


def test_mode_curriculum_errors():
    from footsteps.task.curriculum import ModeCurriculum

    with pytest.raises(ValueError, match="increasing frames"):
        ModeCurriculum(
            stages=[{"frames": 10, "mode_probs": {"standing": 1}}, {"frames": 5, "mode_probs": {"forward": 1}}]
        )
    with pytest.raises(ValueError, match="unknown modes"):
        ModeCurriculum(stages=[{"frames": 0, "mode_probs": {"jumping": 1}}])


def test_stride_curriculum_ramps_from_start_scale_to_the_full_stride():
    from footsteps.task.curriculum import StrideCurriculum

    stride = StrideCurriculum(start_scale=0.25, start_frames=100, end_frames=500)
    assert [stride.scale(f) for f in (0, 100, 300, 499, 500, 10**9)] == pytest.approx(
        [0.25, 0.25, 0.625, 0.998125, 1.0, 1.0]
    )
    assert StrideCurriculum().scale(0) == 1.0  # off by default


def test_stride_scale_shortens_every_flat_plan_and_leaves_stairs_alone():
    """sample_plan(stride_scale=0.25): forward 0.075 m, backward 0.025, lateral 0.1 and curved
    0.0625 per step; stairs keep the 0.3 m their treads are laid under."""
    from footsteps.task.planner import PlannerConfig, sample_plan

    planner = PlannerConfig()

    def plan(mode, scale, stair_height=0.0):
        rng = np.random.default_rng(0)
        return sample_plan(rng, planner, stair_height, mode, first_foot=0, stride_scale=scale).footsteps

    def one_foot_steps(mode, scale, stair_height=0.0):  # footsteps alternate feet: one foot's moves
        return np.linalg.norm(np.diff(plan(mode, scale, stair_height)[::2, :2], axis=0), axis=-1)

    np.testing.assert_allclose(np.diff(plan("forward", 0.25)[:, 0]), 0.075)
    np.testing.assert_allclose(np.diff(plan("backward", 0.25)[:, 0]), -0.025)
    assert np.max(np.abs(np.diff(plan("lateral_left", 0.25)[::2, 1]))) == pytest.approx(0.1)
    np.testing.assert_allclose(one_foot_steps("curved", 0.25), 0.25 * one_foot_steps("curved", 1.0), rtol=0.05)
    np.testing.assert_allclose(plan("stairs", 0.25, 0.1), plan("stairs", 1.0, 0.1))
    with pytest.raises(ValueError, match="stride_scale"):
        sample_plan(np.random.default_rng(0), planner, stride_scale=0.0)


@pytest.mark.parametrize(
    "kwargs, field",
    [
        ({"start_scale": 0.0}, "start_scale"),
        ({"start_scale": 1.5}, "start_scale"),
        ({"start_frames": 5, "end_frames": 1}, "start_frames"),
        ({"start_scale": 0.5}, "needs end_frames > 0"),  # else it would be off, silently
    ],
)
def test_invalid_stride_curriculum_is_rejected(kwargs, field):
    from footsteps.task.curriculum import StrideCurriculum

    with pytest.raises(ValueError, match=field):
        StrideCurriculum(**kwargs)


def test_stride_curriculum_shortens_training_plans_and_the_evaluation_plans_the_full_stride():
    """Forward plans at frame 0 of a half-stride curriculum: footsteps 0.15 m apart, on the same
    random stream as without it; past end_frames, and in the evaluation's config, 0.3 m."""
    from footsteps.envs.config import EnvConfig, TaskConfig
    from footsteps.envs.footstep_env import FootstepEnv
    from footsteps.rollouts.modes import mode_config
    from footsteps.task.curriculum import StrideCurriculum
    from footsteps.testing import compose_train_config

    def forward_spacing(stride: StrideCurriculum, frames: int) -> tuple[np.ndarray, np.ndarray]:
        task = TaskConfig(stride_curriculum=stride)
        task.planner.mode_probs = {"forward": 1.0, **{m: 0.0 for m in ("standing", "backward", "lateral", "curved")}}
        env = FootstepEnv(EnvConfig(num_envs=2, num_threads=1), task=task, seed=0)
        try:
            env.curriculum_frames = frames
            env.reset()
            footsteps = np.array(env.episode.footsteps)
            return np.linalg.norm(np.diff(footsteps[:, ::2, :2], axis=1), axis=-1), env.episode.phase.copy()
        finally:
            env.close()

    stride = StrideCurriculum(start_scale=0.5, start_frames=0, end_frames=1000)
    half, phase_half = forward_spacing(stride, 0)
    full, phase_full = forward_spacing(StrideCurriculum(), 0)
    np.testing.assert_allclose(half, 0.3, atol=1e-9)  # every other footstep (one foot): two strides
    np.testing.assert_allclose(full, 0.6, atol=1e-9)
    np.testing.assert_array_equal(phase_half, phase_full)  # the draws are the same
    np.testing.assert_allclose(forward_spacing(stride, 1000)[0], 0.6, atol=1e-9)

    cfg = compose_train_config(["task.stride_curriculum.start_scale=0.5", "task.stride_curriculum.end_frames=1000"])
    assert cfg.task.stride_curriculum.scale(0) == 0.5
    eval_cfg, _ = mode_config(cfg, "forward", 2)
    assert eval_cfg.task.stride_curriculum.scale(0) == 1.0
    assert cfg.task.stride_curriculum.scale(0) == 0.5  # the run's own config is left alone
