"""task.balance_assist: the schedule, the force on hand values, and what it does in the env."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import torch

from footsteps.envs.config import EnvConfig, TaskConfig
from footsteps.envs.factory import make_env
from footsteps.task.balance_assist import BalanceAssist, assist_force
from footsteps.task.planner import PlannerConfig
from footsteps.training.assist_level import AssistLevel
from footsteps.training.episode_stats import EpisodeCounts

ROOT = Path(__file__).resolve().parents[1]

STANDING = {"standing": 1.0}
ALWAYS = math.inf


def test_scale_holds_then_fades_linearly_to_zero():
    assist = BalanceAssist(stiffness=1000, damping=200, hold_frames=100, end_frames=300)
    assert [assist.scale(f) for f in (0, 99, 100, 150, 200, 299, 300, 10_000)] == [
        1.0,
        1.0,
        1.0,
        0.75,
        0.5,
        0.005,
        0.0,
        0.0,
    ]
    assert BalanceAssist().scale(0) == 0.0  # the default is off
    assert not BalanceAssist(hold_frames=5, end_frames=9).enabled
    assert BalanceAssist(stiffness=1, hold_frames=ALWAYS, end_frames=ALWAYS).scale(1e12) == 1.0


def test_bad_assist_settings_are_clear_errors():
    with pytest.raises(ValueError, match="stiffness and damping must be >= 0"):
        BalanceAssist(stiffness=-1)
    with pytest.raises(ValueError, match="hold_frames .* must be <= end_frames"):
        BalanceAssist(stiffness=1, hold_frames=10, end_frames=5)


@pytest.mark.parametrize("xp", [np, torch])
def test_force_pulls_the_com_back_over_the_feet_and_damps_horizontally(xp):
    def arr(x):
        return xp.asarray(x, dtype=xp.float64) if xp is np else torch.tensor(x, dtype=torch.float64)

    com = arr([[0.10, -0.02, 0.9], [0.0, 0.0, 0.8]])
    feet = arr([[[0.0, 0.1, 0.0], [0.04, -0.1, 0.0]], [[0.0, 0.0, 0.0], [0.0, 0.0, 0.0]]])
    velocity = arr([[0.5, 0.0, -1.0], [0.0, -0.2, 3.0]])
    force = assist_force(com, feet, velocity, 1000.0, 200.0)
    # lean = com - feet midpoint = (0.08, -0.02) and (0, 0); z is never pushed
    expected = [[-1000 * 0.08 - 200 * 0.5, 1000 * 0.02, 0.0], [0.0, 200 * 0.2, 0.0]]
    np.testing.assert_allclose(np.asarray(force), expected, rtol=1e-12)


def _stand(assist: BalanceAssist, steps: int, num_envs=4, seed=0):
    """Zero actions (the stand targets) on standing plans: the steps each env stayed up, the
    largest applied pelvis force per step, and the env (closed)."""
    task = TaskConfig(planner=PlannerConfig(mode_probs=STANDING), balance_assist=assist)
    env = make_env(
        EnvConfig(num_envs=num_envs, num_threads=1), task, seed=seed, action_offset="stand", action_scale=0.5
    )
    try:
        env.set_seed(seed)
        td = env.reset()
        up = torch.full((num_envs,), steps)
        forces = []
        for t in range(steps):
            td["action"] = torch.zeros(num_envs, 56)
            td = env.step(td)["next"]
            forces.append(max(np.abs(d.xfrc_applied).max() for d in env.base_env.physics.datas))
            up[td["done"].squeeze(-1) & (up == steps)] = t + 1
        return up, forces, env
    finally:
        env.close()


def test_the_assist_keeps_the_stand_pose_up():
    steps = 150
    unassisted, forces, _ = _stand(BalanceAssist(), steps)
    assert max(forces) == 0.0
    assisted, forces, env = _stand(BalanceAssist(1000, 200, hold_frames=ALWAYS, end_frames=ALWAYS), steps)
    assert env.base_env.balance_assist_scale == 1.0 and max(forces) > 1.0  # a real pelvis force
    # Measured (8 envs): the stand targets alone fall after 76 steps on average; with 1000/200
    # every env stood 800 steps.
    assert bool((unassisted < steps).all()), unassisted
    assert bool((assisted == steps).all()), assisted


def test_a_faded_assist_applies_no_force():
    task = TaskConfig(
        planner=PlannerConfig(mode_probs=STANDING),
        balance_assist=BalanceAssist(1000, 200, hold_frames=10, end_frames=20),
    )
    env = make_env(EnvConfig(num_envs=2, num_threads=1), task, seed=1, action_offset="stand")
    try:
        base = env.base_env
        td = env.reset()
        for frames, pushed in ((0, True), (15, True), (20, False), (0, True)):
            base.curriculum_frames = frames
            td["action"] = torch.zeros(2, 56)
            td = env.step(td)["next"]
            applied = max(np.abs(d.xfrc_applied).max() for d in base.physics.datas)
            assert (applied > 0) == pushed, (frames, applied)
    finally:
        env.close()


def test_evaluation_runs_without_the_assist():
    from footsteps.config import Config
    from footsteps.rollouts.modes import mode_config

    cfg = Config()
    cfg.task.balance_assist = BalanceAssist(1000, 200, hold_frames=ALWAYS, end_frames=ALWAYS)
    evaluated, _ = mode_config(cfg, "forward", num_envs=2)
    assert not evaluated.task.balance_assist.enabled
    assert cfg.task.balance_assist.enabled  # the run's own config is untouched


def _counts(frames, ended, steps_each):
    return EpisodeCounts(frames=frames, ended=ended, finished_steps=ended * steps_each, truncated=ended)


def test_success_schedule_lowers_the_scale_only_after_enough_long_episodes():
    assist = BalanceAssist(
        1000, 200, hold_frames=100, end_frames=10_000, schedule="success", success_length=600, step=0.25, min_episodes=4
    )
    level = AssistLevel(assist)
    assert level.observe(_counts(3200, 4, 800), frames=50, max_steps=800) == 1.0  # still holding
    assert level.observe(_counts(3200, 3, 800), frames=200, max_steps=800) == 1.0  # 3 < 4 episodes
    assert level.observe(_counts(1600, 2, 800), frames=300, max_steps=800) == 0.75  # 5 merged
    assert level.observe(_counts(3200, 40, 80), frames=400, max_steps=800) == 0.75  # 80 < 600 steps
    assert level.observe(_counts(1600, 2, 800), frames=450, max_steps=800) == 0.75  # 42 merged: 114
    # the latest 4 episodes are long: the short ones before them no longer count
    assert level.observe(_counts(1600, 2, 800), frames=500, max_steps=800) == 0.5
    for expected in (0.25, 0.0, 0.0):
        assert level.observe(_counts(3200, 4, 800), frames=600, max_steps=800) == expected
    assert assist.scale(600, level=0.5) == 0.5 and assist.scale(10_000, level=0.5) == 0.0
    with pytest.raises(ValueError, match="schedule must be one of frames, success"):
        BalanceAssist(schedule="adaptive")


def _composed(overrides):
    """The typed Config of conf/ with these overrides, as `python -m footsteps.train` builds it."""
    from hydra import compose, initialize_config_dir
    from omegaconf import OmegaConf

    from footsteps.config import register_configs

    register_configs()
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
        return OmegaConf.to_object(compose("config", overrides=list(overrides)))


def _trainer_config(run_dir, extra=()):
    args = [
        "arch=simple",
        "experiment=smoke",
        "logger=none",
        f"run_dir={run_dir}",
        "env.num_envs=4",
        "algo.frames_per_batch=64",
        "algo.minibatch_size=64",
        "algo.total_frames=128",
        "torch_threads=1",
        "env.termination.max_steps=8",
        "task.balance_assist.stiffness=1000",
        "task.balance_assist.damping=200",
        "task.balance_assist.schedule=success",
        "task.balance_assist.end_frames=1e9",
        "task.balance_assist.success_length=4",
        "task.balance_assist.min_episodes=2",
        "task.balance_assist.step=0.25",
        *extra,
    ]
    return _composed(args)


def test_the_trainer_lowers_the_level_and_a_resumed_run_keeps_it(tmp_path):
    from footsteps.training.loop import Trainer
    from footsteps.training.stop import StopRequest

    run_dir = tmp_path / "run"
    trainer = Trainer(_trainer_config(run_dir), run_dir)
    try:
        with StopRequest() as stop:
            trainer.train(stop)
        # 2 batches of 4 envs x 16 steps, episodes of 8 steps (truncated): 2 successes
        assert trainer.assist_level.value == 0.5
        assert trainer.base_env.balance_assist_level == 0.5
    finally:
        trainer.close()
    resumed = Trainer(_trainer_config(run_dir, ["algo.total_frames=192"]), run_dir)
    try:
        assert resumed.assist_level.value == 0.5
        with StopRequest() as stop:
            metrics = resumed.train(stop)
        assert metrics["train/balance_assist"] == 0.5  # the scale the third batch was collected at
        assert resumed.assist_level.value == 0.25
    finally:
        resumed.close()


def test_success_schedule_with_worker_collectors_is_a_clear_error():
    from footsteps.config_checks import ConfigError, check_config

    with pytest.raises(ConfigError, match="schedule=success needs collector=single"):
        check_config(_trainer_config("unused", ["collector=multiprocess"]))


def test_a_fade_that_outlasts_the_run_is_a_notice_naming_the_fix():
    from footsteps.config_notices import config_notices

    def notices(*overrides):
        return config_notices(_composed(overrides))

    (short,) = notices("experiment=fast_assist", "algo.total_frames=1000000")
    assert "end_frames=2,200,000" in short and "algo.total_frames=1,000,000" in short
    assert "at 0.60 of its strength" in short and "Raise algo.total_frames" in short
    assert notices("experiment=fast_assist", "algo.total_frames=3000000") == []
    assert notices("experiment=fast", "algo.total_frames=1000000") == []  # no assist
    success = ("task.balance_assist.schedule=success", "task.balance_assist.end_frames=1e12")
    assert notices("experiment=fast_assist", "algo.total_frames=1000000", *success) == []
