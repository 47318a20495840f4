"""The env's published task state is a contract: a plain env.rollout is enough for every metric.

Checks the ("task", ...) entries against their specs and their meaning (the reward terms are
evaluated on exactly these tensors), rebuilds Table 8.1 and the Fig 8.3 series of the
evaluation pipeline from a plain `env.rollout` with code of its own, and records the env with
TorchRL's PixelRenderTransform and VideoRecorder unchanged.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch
from torchrl.envs import TransformedEnv
from torchrl.envs.utils import ExplorationType, check_env_specs, set_exploration_type

from footsteps.envs.config import EnvConfig, TerminationConfig
from footsteps.envs.footstep_env import FootstepEnv
from footsteps.envs.task_state import JOINTS_TORQUE, TASK_STATE
from footsteps.rewards import RewardTermSet
from footsteps.task.planner import PLAN_MODES


def random_policy(seed=0, scale=0.3):
    gen = torch.Generator().manual_seed(seed)

    def policy(td):
        return td.set("action", (torch.rand(td.batch_size + (56,), generator=gen) * 2 - 1) * scale)

    return policy


@pytest.fixture(scope="module")
def env():
    env = FootstepEnv(EnvConfig(num_envs=3, num_threads=1, termination=TerminationConfig(max_steps=25)), seed=5)
    yield env
    env.close()


def test_specs_hold_for_resets_and_steps(env):
    check_env_specs(env, seed=None)
    spec = env.observation_spec["task"]
    assert set(spec.keys()) == set(TASK_STATE)
    assert spec["plan"].shape == (3, env.task_cfg.planner.num_steps, 4)


def test_the_task_state_is_the_state_the_rewards_scored(env):
    rollout = env.rollout(40, random_policy(), break_when_any_done=False)
    nxt = rollout.get("next")
    task = nxt.get("task")
    for name, (_shape, dtype, _) in TASK_STATE.items():
        value = task.get(name)
        assert value.dtype == dtype, name
        assert value.shape[:2] == (3, 40), name
    # Terms that read only task keys, evaluated on the published tensors, are the published terms.
    params = {"height": {"goal": env.stand.root_height}}
    for name in ("grf", "spd", "step", "orient", "height", "upper"):
        term = RewardTermSet({name: {"weight": 1.0, "params": params.get(name, {})}})
        flat = task.reshape(-1).clone()
        flat.set("body_weight", torch.full((flat.shape[0],), env.hm.body_weight, dtype=torch.float32))
        expected = nxt.get(("reward_terms", name)).reshape(-1)
        torch.testing.assert_close(term(flat)[name], expected, rtol=0, atol=0, msg=name)
    # Meaning: targets are plan rows, the mode names the plan, contact is force above zero.
    index = task.get("target_index")
    plan = task.get("plan")
    t1 = torch.gather(plan, 2, index[..., None, None].expand(-1, -1, 1, 4)).squeeze(2)
    torch.testing.assert_close(task.get("target_1"), t1, rtol=0, atol=0)
    assert set(task.get("mode").unique().tolist()) <= set(range(len(PLAN_MODES)))
    contact = task.get("foot_contact")
    assert not (contact & (task.get("foot_force") <= 0)).any()
    assert nxt.get(JOINTS_TORQUE).shape == (3, 40, 56)
    # A reset row starts a new episode: phase and target index come from the new start.
    done = nxt.get("done").squeeze(-1)
    assert done.any(), "no episode ended: the check below would be empty"
    i, t = torch.nonzero(done[:, :-1], as_tuple=True)
    assert (rollout.get(("task", "target_index"))[i, t + 1] == 0).all()


# -- Table 8.1 and Fig 8.3 from a plain rollout ----------------------------------------------------


@pytest.fixture(scope="module")
def trained_run(tmp_path_factory):
    from footsteps.testing import smoke_run

    return smoke_run(tmp_path_factory.getbasetemp() / "eval_runs" / "simple", "simple")


def test_table_8_1_and_fig_8_3_from_a_plain_rollout_equal_the_pipelines(trained_run):
    from footsteps.evaluation.joints import TABLE_JOINTS, joint_extremes
    from footsteps.evaluation.policy_episodes import rollout_mode
    from footsteps.evaluation.runs import load_run
    from footsteps.learners.ppo.builders import make_models
    from footsteps.rollouts.env import make_env
    from footsteps.rollouts.modes import mode_config

    run = load_run(trained_run)
    episodes, max_steps = 2, 30
    traces, names, _ = rollout_mode(run, "forward", episodes, seed=0, max_steps=max_steps)
    table = joint_extremes(traces, names)

    # The same env and policy, and a plain TorchRL rollout: every first episode ends by max_steps.
    cfg, frames = mode_config(run.config, "forward", episodes, max_steps)
    env = make_env(cfg, seed=0)
    try:
        env.base_env.curriculum_frames = frames
        actor, _, _ = make_models(cfg, env)
        actor.load_state_dict(run.state["policy"])
        with set_exploration_type(ExplorationType.DETERMINISTIC), torch.no_grad():
            rollout = env.rollout(max_steps, actor, break_when_any_done=False)
        names_here = env.actuator_names
    finally:
        env.close()
    nxt = rollout.get("next")
    done = nxt.get("done").squeeze(-1).numpy()
    torques, speeds = [], []
    for i, trace in enumerate(traces):
        end = int(np.flatnonzero(done[i])[0]) + 1  # env i's first episode: steps 0 .. end - 1
        torques.append(nxt.get(JOINTS_TORQUE)[i, :end].numpy())
        speeds.append(nxt.get("joints_vel")[i, :end].numpy())
        # Fig 8.3a/b: the foot speeds and contact forces of the episode.
        np.testing.assert_array_equal(trace.foot_speed, nxt.get(("task", "foot_speed"))[i, :end].numpy())
        np.testing.assert_array_equal(trace.foot_force, nxt.get(("task", "foot_force"))[i, :end].numpy())
        np.testing.assert_array_equal(trace.foot_contact, nxt.get(("task", "foot_contact"))[i, :end].numpy())
        assert trace.length == end and trace.footsteps_reached == int(nxt.get("footsteps_reached")[i, end - 1])
    max_torque = np.abs(np.concatenate(torques)).max(axis=0)
    max_speed = np.abs(np.concatenate(speeds)).max(axis=0)
    for leg, side in (("Left", "l"), ("Right", "r")):
        for label, joint in TABLE_JOINTS:
            k = names_here.index(side + joint)
            assert table["torque"][leg][label] == float(max_torque[k]), (leg, label)
            assert table["speed"][leg][label] == float(max_speed[k]), (leg, label)


# -- rendering through TorchRL's video path ----------------------------------------------------------


def test_pixel_render_transform_and_video_recorder_record_the_env(tmp_path):
    from torchrl.record import PixelRenderTransform, VideoRecorder

    from footsteps.envs.render import RenderUnavailable
    from footsteps.rollouts.video import Mp4Sink

    base = FootstepEnv(EnvConfig(num_envs=2, num_threads=1), seed=1)
    try:
        try:
            base.render(width=64, height=48)
        except RenderUnavailable as err:
            pytest.skip(str(err))
        env = TransformedEnv(base, PixelRenderTransform(width=64, height=48))
        recorder = VideoRecorder(None, tag="walk", make_grid=False)
        env.append_transform(recorder)
        rollout = env.rollout(5, random_policy(1))
        frames = list(recorder.obs)
        assert len(frames) == 6  # the reset and five steps
        assert all(f.shape == (3, 48, 64) and f.dtype == torch.uint8 for f in frames)
        assert not torch.equal(frames[0], frames[-1])  # the walker moved
        now = torch.as_tensor(base.render(width=64, height=48)).permute(2, 0, 1)
        assert torch.equal(frames[-1], now)  # the last frame is the env's current render
        # Env 1's frame is its own episode (another spawn, plan, boxes and markers).
        assert not np.array_equal(base.render(1, width=64, height=48), base.render(0, width=64, height=48))
        assert rollout.get(("next", "pixels")) is not None
        recorder.logger = Mp4Sink(tmp_path / "walk.mp4", fps=1 / 0.03)
        recorder.dump()
        import imageio.v2 as imageio

        with imageio.get_reader(tmp_path / "walk.mp4") as reader:
            assert sum(1 for _ in reader) == 6
        # beside it the filmstrip: all 6 frames (fewer than 8) at half size, the first at the left
        strip = imageio.imread(tmp_path / "walk-filmstrip.png")
        assert strip.shape == (24, 6 * 32, 3)
        first = np.asarray(frames[0].permute(1, 2, 0), dtype=float)[::2, ::2]
        assert np.abs(strip[:, :32].astype(float) - first).mean() < 20
    finally:
        base.close()
