"""Deterministic rollouts of a policy in one walking mode, and their episodes.

Training (its videos) and evaluation both roll policies out this way; evaluation rebuilds a
run's env and policy from its config and checkpoint (footsteps.evaluation.policy_episodes). Actions
are the Gaussian's mean (ExplorationType.DETERMINISTIC). `episodes` episodes are spread over
`num_envs` simulations (env i runs episodes i, i + N, ...), each to termination or truncation;
ended simulations are reset in place. For a given (seed, num_envs) the episodes are the same
for every run, so runs are compared on the same spawns and plans.

An episode trace is read from the rollout tensordict alone (`episodes_of`), in the [num_envs, T]
layout `env.rollout(T, policy, break_when_any_done=False)` returns: the env's published task
state (footsteps.envs.task_state), its observations, rewards and done flags. Nothing is read
from the env's attributes, so the evaluation works on any backend that publishes these keys.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
import torch
from tensordict import TensorDictBase

from footsteps.envs.task_state import JOINTS_TORQUE

log = logging.getLogger(__name__)


@dataclass
class EpisodeTrace:
    """One episode, one row per env step (T steps)."""

    mode: str  # evaluation mode (standing, forward, ..., stairs)
    plan_mode: str  # the planner's concrete mode (e.g. lateral_left)
    episode: int
    env_index: int
    length: int
    terminated: bool
    truncated: bool
    footsteps_reached: int
    plan_length: int
    reward: np.ndarray  # [T]
    reward_terms: dict[str, np.ndarray]  # name -> [T], unweighted
    joint_torque: np.ndarray  # [T, nu] actuator (joint) torques, N m
    joint_speed: np.ndarray  # [T, nu] joint angular velocities, rad/s
    foot_speed: np.ndarray  # [T, 2] (left, right) linear speed of the foot bodies, m/s
    foot_force: np.ndarray  # [T, 2] foot + toes touch sensor force, N
    foot_contact: np.ndarray  # [T, 2] bool, touch sensors above threshold
    initial_contact: np.ndarray  # [2] bool, after the reset
    foot_xy: np.ndarray  # [T, 2, 2] foot positions (x, y)
    target_xy: np.ndarray  # [T, 2, 2] the current targets T1, T2 (x, y) during each step
    plan_xy: np.ndarray  # [S, 2] the plan's footsteps
    root_xy: np.ndarray  # [T, 2]


def _np(x) -> np.ndarray:
    return x.detach().cpu().numpy()


def episodes_of(rollout: TensorDictBase, mode: str = "", quota=None) -> list[EpisodeTrace]:
    """The finished episodes of a [num_envs, T] rollout, sorted by episode number.

    Env i's k-th episode is episode i + k * num_envs; with `quota`, only env i's first
    quota[i] are kept. A step's root entries are the state it started from (so its targets are
    the ones it aimed at), its "next" entries the state it led to. Episodes still running at
    the end of the rollout are left out.
    """
    from footsteps.task.planner import PLAN_MODES

    num_envs = rollout.shape[0]
    done = _np(rollout.get(("next", "done"))).reshape(num_envs, -1)
    traces = []
    for i in range(num_envs):
        ends = np.flatnonzero(done[i])
        starts = np.concatenate([[0], ends[:-1] + 1]).astype(int)
        keep = len(ends) if quota is None else min(len(ends), int(quota[i]))
        for k in range(keep):
            steps = rollout[i, starts[k] : ends[k] + 1]
            traces.append(_trace(steps, mode, i + k * num_envs, i, PLAN_MODES))
    traces.sort(key=lambda t: t.episode)
    return traces


def _trace(steps: TensorDictBase, mode: str, episode: int, env_index: int, plan_modes) -> EpisodeTrace:
    before, nxt = steps.get("task"), steps.get("next")
    after = nxt.get("task")
    f64 = lambda x: _np(x).astype(np.float64)  # noqa: E731
    last = lambda key: nxt.get(key)[-1].item()  # noqa: E731
    return EpisodeTrace(
        mode=mode,
        plan_mode=plan_modes[int(after.get("mode")[-1])],
        episode=int(episode),
        env_index=int(env_index),
        length=int(last("step_count")),
        terminated=bool(last("terminated")),
        truncated=bool(last("truncated")),
        footsteps_reached=int(last("footsteps_reached")),
        plan_length=int(before.get("plan").shape[-2]),
        reward=f64(nxt.get("reward")).reshape(-1),
        reward_terms={k: f64(v).reshape(-1) for k, v in nxt.get("reward_terms").items()},
        joint_torque=f64(nxt.get(JOINTS_TORQUE)),
        joint_speed=f64(nxt.get("joints_vel")),
        foot_speed=f64(after.get("foot_speed")),
        foot_force=f64(after.get("foot_force")),
        foot_contact=_np(after.get("foot_contact")),
        initial_contact=_np(before.get("foot_contact")[0]),
        foot_xy=f64(after.get("foot_pos"))[..., :2],
        target_xy=np.stack([f64(before.get("target_1"))[:, :2], f64(before.get("target_2"))[:, :2]], axis=1),
        plan_xy=f64(before.get("plan")[0])[:, :2],
        root_xy=f64(after.get("root_pos"))[:, :2],
    )


def roll_out(env, policy, quota: np.ndarray, limit: int, video=None) -> TensorDictBase:
    """Step `env` from a reset until env i has finished quota[i] episodes.

    Returns the [num_envs, T] rollout, as env.rollout(T, policy, break_when_any_done=False)
    would (the same steps: TorchRL's step_and_maybe_reset), without the video's "pixels".
    With `video` (an attached footsteps.rollouts.video.EpisodeVideo) frames are recorded until
    env 0's first episode ends.
    """
    num_envs = len(quota)
    td = env.reset()
    if video is not None:
        video.add(td, 0)
    done_count = np.zeros(num_envs, dtype=np.int64)
    steps = []
    for _ in range(limit):
        if (done_count >= quota).all():
            break
        step, td = env.step_and_maybe_reset(policy(td))
        nxt = step.get("next")
        done = _np(nxt.get("done")).reshape(num_envs)
        if video is not None and video.recording:
            video.add(nxt, int(nxt.get("step_count")[0]))
            if done[0]:
                video.stop()
        steps.append(step.exclude("pixels", ("next", "pixels")))
        done_count += done
    else:
        raise RuntimeError(f"episodes did not end within {limit} steps")
    return torch.stack(steps, dim=1)


def deterministic_episodes(env, policy, episodes: int, mode: str, max_steps: int, video=None) -> list[EpisodeTrace]:
    """`episodes` episodes of `policy`'s mean action on `env` (env i runs episodes i, i + N, ...;
    `max_steps`: the env's truncation), as traces sorted by episode."""
    from torchrl.envs.utils import ExplorationType, set_exploration_type

    num_envs = env.batch_size[0]
    quota = np.array([len(range(i, episodes, num_envs)) for i in range(num_envs)])
    limit = int(max_steps) * (int(quota.max()) + 1) + 10
    with set_exploration_type(ExplorationType.DETERMINISTIC), torch.no_grad():
        rollout = roll_out(env, policy, quota, limit, video)
    return episodes_of(rollout, mode, quota)
