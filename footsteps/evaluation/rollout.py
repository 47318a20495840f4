"""Deterministic rollouts of a trained policy in one walking mode, recorded step by step.

The run's own env and policy are rebuilt from its config (footsteps.training.builders) and the
checkpoint's policy weights, which include the observation normalization statistics. Actions
are the Gaussian's mean (ExplorationType.DETERMINISTIC). `episodes` episodes are spread over
`num_envs` simulations (env i runs episodes i, i + N, ...), each to termination or truncation;
ended simulations are reset in place. For a given (seed, num_envs) the episodes are the same
for every run, so runs are compared on the same spawns and plans.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from typing import Callable

import numpy as np
import torch

from footsteps.evaluation.modes import mode_config
from footsteps.evaluation.runs import RunError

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
    foot_xy: np.ndarray  # [T, 2, 2] foot body positions (x, y)
    target_xy: np.ndarray  # [T, 2, 2] the current targets T1, T2 (x, y) during each step
    plan_xy: np.ndarray  # [S, 2] the plan's footsteps
    root_xy: np.ndarray  # [T, 2]


@dataclass
class JointIndex:
    """Actuator names (dm_control's, e.g. lfemurrx) and where their joint lives."""

    names: list[str]
    dof_adr: np.ndarray  # [nu] qvel address of the joint each actuator drives
    gear: np.ndarray  # [nu] joint torque = gear * actuator_force

    @classmethod
    def from_model(cls, model) -> "JointIndex":
        import mujoco

        names, dofs = [], []
        for i in range(model.nu):
            names.append(model.actuator(i).name.split("/")[-1])
            if model.actuator_trntype[i] != mujoco.mjtTrn.mjTRN_JOINT:
                raise ValueError(f"actuator {names[-1]} does not drive a joint")
            dofs.append(model.jnt_dofadr[model.actuator_trnid[i, 0]])
        return cls(names, np.asarray(dofs, dtype=np.int64), model.actuator_gear[:, 0].copy())


@dataclass
class _Recorder:
    """Per-env lists of step records, turned into an EpisodeTrace when the episode ends."""

    steps: list[dict] = field(default_factory=list)
    initial_contact: np.ndarray | None = None


def _contact(base) -> np.ndarray:
    hm = base.hm
    touch = base.physics.arrays.sensordata[:, hm.foot_touch_adr]  # [N, 2, 2]
    return (touch > hm.touch_threshold).any(axis=-1)


def _targets_xy(footsteps: np.ndarray, index: np.ndarray) -> np.ndarray:
    """[N, 2, 2]: (x, y) of T1 = footstep index and T2 = the next one (the last repeats)."""
    rows = np.arange(len(index))
    last = footsteps.shape[1] - 1
    t1 = footsteps[rows, np.minimum(index, last), :2]
    t2 = footsteps[rows, np.minimum(index + 1, last), :2]
    return np.stack([t1, t2], axis=1)


def _step_record(base, joints: JointIndex, index_before: np.ndarray, nxt, term_names) -> dict:
    from footsteps.sim.observations import body_linear_velocity

    hm, arrays, ep = base.hm, base.physics.arrays, base.episode
    n = arrays.qpos.shape[0]
    foot_vel = body_linear_velocity(arrays, hm.foot_bodies, hm.root_body)
    terms = nxt.get("reward_terms")
    return {
        "reward": nxt.get("reward").reshape(n).numpy().astype(np.float64),
        "terms": {k: terms.get(k).reshape(n).numpy().astype(np.float64) for k in term_names},
        "torque": arrays.actuator_force * joints.gear,
        "speed": arrays.qvel[:, joints.dof_adr].copy(),
        "foot_speed": np.linalg.norm(foot_vel, axis=-1),
        "foot_force": arrays.sensordata[:, hm.foot_touch_adr].sum(axis=-1),
        "contact": _contact(base),
        "foot_xy": arrays.xpos[:, hm.foot_bodies, :2].copy(),
        "target_xy": _targets_xy(ep.footsteps, index_before),
        "root_xy": arrays.xpos[:, hm.root_body, :2].copy(),
    }


def _finish(rec: _Recorder, i: int, mode: str, plan_mode: str, episode: int, nxt, base) -> EpisodeTrace:
    steps = rec.steps
    col = lambda key: np.stack([s[key][i] for s in steps])  # noqa: E731
    term_names = list(steps[0]["terms"]) if steps else []
    return EpisodeTrace(
        mode=mode,
        plan_mode=plan_mode,
        episode=episode,
        env_index=i,
        length=int(nxt.get("step_count")[i].item()),
        terminated=bool(nxt.get("terminated")[i].item()),
        truncated=bool(nxt.get("truncated")[i].item()),
        footsteps_reached=int(nxt.get("footsteps_reached")[i].item()),
        plan_length=int(base.episode.footsteps.shape[1]),
        reward=col("reward"),
        reward_terms={k: np.array([s["terms"][k][i] for s in steps]) for k in term_names},
        joint_torque=col("torque"),
        joint_speed=col("speed"),
        foot_speed=col("foot_speed"),
        foot_force=col("foot_force"),
        foot_contact=col("contact"),
        initial_contact=rec.initial_contact,
        foot_xy=col("foot_xy"),
        target_xy=col("target_xy"),
        plan_xy=base.episode.footsteps[i, :, :2].copy(),
        root_xy=col("root_xy"),
    )


# Called with the base env after the reset (step 0) and after every step of env 0's first
# episode; it may read base.physics.datas[0] (video frames).
FrameHook = Callable[[object, int], None]


def rollout_mode(
    run,
    mode: str,
    episodes: int,
    seed: int,
    num_envs: int | None = None,
    max_steps: int | None = None,
    frame_hook: FrameHook | None = None,
) -> tuple[list[EpisodeTrace], JointIndex, dict]:
    """Roll out `episodes` deterministic episodes of `mode` for a LoadedRun.

    Returns the traces (sorted by episode), the joint index and facts about the env
    (control_timestep, max_steps, num_envs, plan_length, reward term weights).
    """
    from torchrl.envs.utils import ExplorationType, set_exploration_type

    from footsteps.task.planner import PLAN_MODES
    from footsteps.training.builders import make_env, make_models

    if episodes < 1:
        raise ValueError(f"episodes must be >= 1 (got {episodes})")
    num_envs = int(num_envs or min(episodes, run.config.env.num_envs))
    num_envs = max(1, min(num_envs, episodes))
    cfg, curriculum_frames = mode_config(run.config, mode, num_envs, max_steps)
    env = make_env(cfg, seed=seed)
    try:
        base = env.base_env
        base.curriculum_frames = curriculum_frames
        actor, _critic, _norm = make_models(cfg, env)
        try:
            actor.load_state_dict(run.state["policy"])
        except RuntimeError as err:
            raise RunError(
                f"{run.files.checkpoint}: the policy weights do not fit the policy built from "
                f"the run's config (arch={cfg.arch.name}): {err}"
            ) from err
        actor.eval()
        joints = JointIndex.from_model(base.hm.model)
        term_names = list(base.rewards.names)
        quota = np.array([len(range(i, episodes, num_envs)) for i in range(num_envs)])
        done_count = np.zeros(num_envs, dtype=np.int64)
        recorders = [_Recorder() for _ in range(num_envs)]
        traces: list[EpisodeTrace] = []
        limit = int(cfg.env.termination.max_steps) * (int(quota.max()) + 1) + 10

        td = env.reset()
        contact = _contact(base)
        for i in range(num_envs):
            recorders[i].initial_contact = contact[i].copy()
        if frame_hook is not None:
            frame_hook(base, 0)
        video_on = frame_hook is not None
        with set_exploration_type(ExplorationType.DETERMINISTIC), torch.no_grad():
            for _ in range(limit):
                if (done_count >= quota).all():
                    break
                index_before = base.episode.index.copy()
                td = actor(td)
                td = env.step(td)
                nxt = td.get("next")
                step = _step_record(base, joints, index_before, nxt, term_names)
                for i in range(num_envs):
                    if done_count[i] < quota[i]:
                        recorders[i].steps.append(step)
                if video_on:
                    frame_hook(base, int(base.episode.step_count[0]))
                done = nxt.get("done").reshape(num_envs).numpy()
                for i in np.flatnonzero(done):
                    if done_count[i] >= quota[i]:
                        continue
                    plan_mode = PLAN_MODES[int(base.episode.mode[i])]
                    episode = int(i + done_count[i] * num_envs)
                    traces.append(_finish(recorders[i], i, mode, plan_mode, episode, nxt, base))
                    done_count[i] += 1
                    recorders[i] = _Recorder()
                    if i == 0:
                        video_on = False
                td = env.step_mdp(td)
                if done.any():
                    td = env.maybe_reset(td)
                    contact = _contact(base)
                    for i in np.flatnonzero(done):
                        recorders[i].initial_contact = contact[i].copy()
            else:
                raise RuntimeError(f"mode {mode}: episodes did not end within {limit} steps")
        facts = {
            "control_timestep": float(cfg.env.control_timestep),
            "max_steps": int(cfg.env.termination.max_steps),
            "num_envs": num_envs,
            "plan_length": int(cfg.task.planner.num_steps),
            "reward_weights": {k: float(v.weight) for k, v in cfg.reward.terms.items()},
        }
    finally:
        env.close()
    traces.sort(key=lambda t: t.episode)
    return traces, joints, facts
