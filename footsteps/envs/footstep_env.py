"""The batched footstep-following env: dm_control's CMU humanoid on raw MuJoCo, as a TorchRL EnvBase.

One env object holds `num_envs` simulations (one MjData each, one compiled model) and steps them
together. Each simulation has its own footstep plan, stair boxes, target markers, phase clock and
random stream. Episodes that end are reset in place through TorchRL's partial reset ("_reset").
This class is the glue: physics (footsteps.sim), task logic and episode starts (footsteps.task)
and reward terms (footsteps.rewards) do the work. The step writes every walker observable
(dm_control names), the task's clock and footsteps, the published task state under
("task", name) (footsteps.envs.task_state), each reward term under ("reward_terms", name), and
terminated / truncated apart. The per-step task logic (targets, phase, reward state,
termination) is one code path on the physics' own arrays (footsteps.array_namespace): numpy on
the host for MuJoCo (float64, its fastest form there), torch on the physics' device for MuJoCo
Warp (float32 views, wp.to_torch; no host copy per step). Only the episode-start draws run on
the CPU, at resets, and are written as one batch. Concatenating the policy input and summing the reward are
transforms (footsteps.envs.transforms); render() draws one simulation (footsteps.envs.render).
"""

from __future__ import annotations

import logging

import mujoco
import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

from footsteps.array_namespace import constant, copy, namespace, norm
from footsteps.envs.config import (
    FOOT_FORCE_SOURCES,
    ORIENTATION_FRAMES,
    EnvConfig,
    RewardConfig,
    TaskConfig,
)
from footsteps.envs.render import FollowCamera, RenderOptions
from footsteps.envs.task_state import JOINTS_TORQUE, task_state_spec
from footsteps.envs.transforms import MEAN_ACTION_KEY
from footsteps.geometry import quat_conj, quat_mul, quat_yaw, to_root_frame, yaw_quat
from footsteps.rewards import RewardTermSet
from footsteps.sim.backend import make_physics_batch
from footsteps.sim.model import HumanoidModel, build_humanoid_model
from footsteps.sim.observations import ModelIndex, body_linear_velocity, walker_observations
from footsteps.sim.stand_hold import stand_hold_targets
from footsteps.sim.stand_pose import load_stand_pose
from footsteps.task.balance_assist import assist_force
from footsteps.task.episode_start import EpisodeStarts
from footsteps.task.episode_state import EpisodeState
from footsteps.task.phase import PhaseClock
from footsteps.task.planner import max_boxes
from footsteps.task.pushes import PushSchedule
from footsteps.task.targets import advance_targets, current_targets, seconds_to_steps
from footsteps.task.termination import TERMINATION_CAUSES, TerminationTerms

log = logging.getLogger(__name__)

# What ended an episode, published each step under ("termination", cause); more than one may
# hold. footsteps.task.termination: height, self_collision, diverged, tilt (terminated) and
# step_limit (truncated); a term that is off publishes False.
__all__ = ["TERMINATION_CAUSES", "FootstepEnv"]


def _owned_tensor(value) -> torch.Tensor:
    """`value` (numpy or torch) as a tensor with memory of its own, floats as float32: the
    physics' arrays change in place, and what the env has handed out must not. Integer and bool
    tensors are kept: they are episode tensors or fresh results, never changed in place."""
    if isinstance(value, np.ndarray):
        return torch.tensor(value, dtype=torch.float32 if value.dtype.kind == "f" else None)
    return value.to(torch.float32, copy=True) if value.is_floating_point() else value


class FootstepEnv(EnvBase):
    """`num_envs` CMU humanoids following footstep plans, stepped as one batch."""

    batch_locked = True

    def __init__(
        self,
        env: EnvConfig | None = None,
        task: TaskConfig | None = None,
        reward: RewardConfig | None = None,
        seed: int | None = None,
        device: str | torch.device = "cpu",
    ):
        self.cfg = env or EnvConfig()
        self.task_cfg = task or TaskConfig()
        self.reward_cfg = reward or RewardConfig()
        n = self.cfg.num_envs
        self._check_env_config()
        self.termination = TerminationTerms.from_config(self.cfg.termination)
        super().__init__(batch_size=torch.Size([n]), device=device)
        self._camera: FollowCamera | None = None  # made by the first render()
        self.hm: HumanoidModel = self._build_model()
        self.stand = load_stand_pose(self.hm, self.cfg.stand_pose)
        self.rewards = RewardTermSet(self._reward_mapping())  # validates before threads start
        self.clock = PhaseClock(self.task_cfg.phase, self.cfg.control_timestep)
        self.starts = EpisodeStarts(self.hm, self.stand, self.task_cfg, self.cfg.randomization, self.clock)
        self.dwell_steps = seconds_to_steps(self.task_cfg.targets.dwell_time, self.cfg.control_timestep)
        self.pushes = PushSchedule(self.cfg.randomization, n, self.cfg.control_timestep)
        self.physics = make_physics_batch(self.hm, self.cfg, self.device)
        self._bind_task_to_physics()
        self._init_progress()
        self._rngs = self._spawn_rngs(seed)
        self._make_specs()

    # -- construction -----------------------------------------------------------------------

    def _check_env_config(self) -> None:
        if self.cfg.foot_force not in FOOT_FORCE_SOURCES:
            raise ValueError(f"env.foot_force must be one of {FOOT_FORCE_SOURCES} (got {self.cfg.foot_force!r})")
        if self.cfg.orientation_frame not in ORIENTATION_FRAMES:
            raise ValueError(
                f"env.orientation_frame must be one of {ORIENTATION_FRAMES} (got {self.cfg.orientation_frame!r})"
            )

    def _build_model(self) -> HumanoidModel:
        """The compiled model, with stair boxes tall enough for the highest plan the curriculum makes."""
        planner = self.task_cfg.planner
        stair_top = planner.num_steps * self.task_cfg.stairs_curriculum.max_height + 0.3
        return build_humanoid_model(
            physics_timestep=self.cfg.physics_timestep,
            control_timestep=self.cfg.control_timestep,
            num_step_boxes=max_boxes(planner) - 1,
            step_box_size=(planner.stair_tread, planner.stair_width, stair_top),
            platform_size=(planner.platform_length, planner.stair_width, stair_top),
        )

    def _bind_task_to_physics(self) -> None:
        """The task's constants and episode state, in the physics' array namespace."""
        # The task code runs on the physics' arrays, in their namespace, device and float type.
        n, like = self.cfg.num_envs, self.physics.sim.qpos
        self._xp = namespace(like)
        dev = self._task_device = self.physics.torch_device
        self._index = ModelIndex(self.hm, None if self._xp is np else dev)
        self._upright_inv = constant(quat_conj(self.stand.root_quat), like)
        self._sole_offset = self._stand_sole_offset()
        self._gear = constant(self.hm.model.actuator_gear[:, 0], like)  # torque = gear * force
        self._body_weight = torch.full((n,), self.hm.body_weight, dtype=torch.float32, device=dev)
        self.episode = EpisodeState.empty(n, self.task_cfg.planner.num_steps, self.hm.num_actuators, like)

    def _init_progress(self) -> None:
        """Training progress and counters, before the first step."""
        # Collected frames, which set the stairs height of new plans; the trainer keeps it current.
        self.curriculum_frames = 0
        # task.balance_assist.schedule=success: the scale, set by the trainer after each update
        self.balance_assist_level = 1.0
        # > 0: count the frames here instead (collector workers, footsteps.training.collectors):
        # each step adds frame_scale * num_envs, frame_scale = number of workers.
        self.frame_scale = 0
        self._diverged_total = 0  # an int; on a GPU a tensor there, read only by diverged_count

    def _stand_sole_offset(self) -> float:
        """Height of the foot body origins above the sole when standing (foot -> sole point)."""
        data = self.physics.datas[0]
        data.qpos[:] = self.starts.pose_qpos(self.stand.joints, np.zeros(2), 0.0, ground=0.0)
        mujoco.mj_kinematics(self.hm.model, data)
        return float(data.xpos[self.hm.foot_bodies, 2].mean())

    def _reward_mapping(self) -> dict:
        mapping = self.reward_cfg.as_mapping()
        height = mapping.get("height")
        if height is not None and "goal" not in height["params"]:
            height["params"]["goal"] = self.stand.root_height
        return mapping

    def _spawn_rngs(self, seed: int | None) -> list[np.random.Generator]:
        # One stream per simulation: env i's episodes do not depend on when the others reset.
        children = np.random.SeedSequence(seed).spawn(self.cfg.num_envs)
        return [np.random.default_rng(s) for s in children]

    def _make_specs(self) -> None:
        n, obs = self.cfg.num_envs, {}
        sample = walker_observations(self.hm, self.physics.sim, self._index)
        for key, value in sample.items():
            obs[key] = Unbounded((n, value.shape[-1]), dtype=torch.float32, device=self.device)
        obs["clock"] = Bounded(-1.0, 1.0, (n, 2), dtype=torch.float32, device=self.device)
        obs["footsteps"] = Unbounded((n, 8), dtype=torch.float32, device=self.device)
        obs["step_count"] = Unbounded((n, 1), dtype=torch.int64, device=self.device)
        obs["footsteps_reached"] = Unbounded((n, 1), dtype=torch.int64, device=self.device)
        cause = lambda: Categorical(2, (n, 1), dtype=torch.bool, device=self.device)  # noqa: E731
        obs["termination"] = Composite({name: cause() for name in TERMINATION_CAUSES}, shape=(n,), device=self.device)
        obs[JOINTS_TORQUE] = Unbounded((n, self.hm.num_actuators), dtype=torch.float32, device=self.device)
        obs["task"] = task_state_spec(n, self.task_cfg.planner.num_steps, self.clock.period, self.device)
        self.observation_spec = Composite(obs, shape=(n,), device=self.device)
        self.action_spec = Bounded(-1.0, 1.0, (n, self.hm.num_actuators), dtype=torch.float32, device=self.device)
        terms = {name: Unbounded((n, 1), dtype=torch.float32, device=self.device) for name in self.rewards.names}
        self.reward_spec = Composite(
            reward_terms=Composite(terms, shape=(n,), device=self.device),
            shape=(n,),
            device=self.device,
        )
        flag = lambda: Categorical(2, (n, 1), dtype=torch.bool, device=self.device)  # noqa: E731
        self.done_spec = Composite(done=flag(), terminated=flag(), truncated=flag(), shape=(n,), device=self.device)

    # -- TorchRL API ------------------------------------------------------------------------

    def _set_seed(self, seed: int | None) -> None:
        self._rngs = self._spawn_rngs(seed)

    def rng_state(self) -> list[dict]:
        """The per-simulation random streams, for checkpoints."""
        return [rng.bit_generator.state for rng in self._rngs]

    def load_rng_state(self, states: list[dict]) -> None:
        if len(states) != len(self._rngs):
            raise ValueError(
                f"checkpoint holds {len(states)} env random streams, this env has "
                f"{len(self._rngs)} (env.num_envs changed); resume with the same env.num_envs"
            )
        for rng, state in zip(self._rngs, states):
            rng.bit_generator.state = state

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        n = self.cfg.num_envs
        mask = None if tensordict is None else tensordict.get("_reset", None)
        rows = np.ones(n, dtype=bool) if mask is None else mask.reshape(n).cpu().numpy()
        ids = np.flatnonzero(rows)
        # Episode starts are drawn on the CPU, one random stream per env, then written as one batch.
        starts = [self.starts.sample(self._rngs[i], self.curriculum_frames) for i in ids]
        self.episode.begin(ids, starts)
        if self.pushes.enabled:
            self.pushes.begin(ids, self._rngs)
        states = [start.state for start in starts]
        self.physics.reset_envs(ids, states)
        if len(ids):
            ep = self.episode
            ep.set_rows("prev_action", ids, np.stack([s.act for s in states]))  # = the ctrl set
            ep.set_rows("prev_action_mean", ids, np.stack([s.act for s in states]))
            sensors = self.physics.sim.sensordata
            at = ids if self._xp is np else torch.as_tensor(ids, device=self._task_device)
            ep.set_rows("prev_torque", ids, sensors[at][:, self._index.torque_adr])
        self._move_markers(rows)
        obs, task = self._observe()
        return self._output(obs, task, terms=None, terminated=None, truncated=None)

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        action = self._checked_action(tensordict.get("action"))
        mean = tensordict.get(MEAN_ACTION_KEY, None)
        # The policy's mean joint targets (reward.terms.action.params.mean_action); where no
        # policy mean came with the action (random actions), the action itself.
        mean = action if mean is None else self._checked_action(mean)
        self._apply_root_forces()
        self.physics.step(action)
        self._advance_clocks()
        self._track_ground()
        feet = self._sole_points()
        targets = self._advance_targets(feet)
        obs, task = self._observe(feet, targets)
        terms = self.rewards(self._reward_state(task, action, mean))
        self._keep_for_next_step(action, mean)
        causes, terminated, truncated = self._check_termination()
        return self._output(obs, task, terms, terminated, truncated, causes)

    def set_progress(self, frames: int | None = None, assist_level: float | None = None) -> None:
        """The one way in for training progress: the frames collected so far (the stairs
        curriculum, self-collision onset and every frame-scheduled setting read it) and the
        balance assist's success-schedule level. The trainer calls it at batch boundaries, the
        evaluation and the videos once (footsteps.rollouts.modes.mode_config: past the stairs
        curriculum for mode stairs, else at frame 0)."""
        if frames is not None:
            self.curriculum_frames = int(frames)
        if assist_level is not None:
            self.balance_assist_level = float(assist_level)

    @property
    def self_collision_terminates(self) -> bool:
        term = self.cfg.termination
        return term.self_collision and self.curriculum_frames >= term.self_collision_after_frames

    @property
    def balance_assist_scale(self) -> float:
        """The balance assist's strength now, in [0, 1] (task.balance_assist; 0: off)."""
        return self.task_cfg.balance_assist.scale(self.curriculum_frames, self.balance_assist_level)

    @property
    def diverged_count(self) -> int:
        """Simulations that diverged so far (each ended its episode as terminated)."""
        return int(self._diverged_total)

    def stand_targets(self) -> np.ndarray:
        """The normalized joint targets [56] that hold the stand pose against gravity
        (arch.action_offset=stand; footsteps/sim/stand_hold.py)."""
        qpos = self.starts.pose_qpos(self.stand.joints, np.zeros(2), 0.0, ground=0.0)
        return stand_hold_targets(self.hm, qpos)

    # -- the steps of a step ----------------------------------------------------------------

    def _advance_clocks(self) -> None:
        """Count the step (episode steps, curriculum frames) and advance the phase clock."""
        ep = self.episode
        ep.step_count = ep.step_count + 1
        if self.frame_scale:
            self.curriculum_frames += self.frame_scale * self.cfg.num_envs
        ep.phase = self.clock.advance(ep.phase)

    def _track_ground(self) -> None:
        """The ground height under each walker: its lowest foot-ground contact, the last one
        while no foot touches."""
        xp, ground_z = self._xp, self.physics.contacts.ground_z
        ep = self.episode
        ep.ground_z = xp.where(xp.isfinite(ground_z), ground_z, ep.ground_z)

    def _advance_targets(self, feet):
        """Advance the plans whose target T1 a sole has stood on for the dwell time; move their
        markers. Returns the current targets (T1, T2) after the step."""
        ep, xp = self.episode, self._xp
        t1, _ = current_targets(ep.footsteps, ep.index)
        new_index, ep.dwell, reached = advance_targets(
            feet,
            t1[:, :3],
            ep.index,
            ep.dwell,
            ep.footsteps.shape[1],
            self.task_cfg.targets.radius,
            self.dwell_steps,
        )
        # Reaching footstep k makes k + 1 reached; the last one keeps "reaching" while stood on.
        ep.reached = xp.maximum(ep.reached, xp.where(reached, ep.index + 1, 0))
        moved = new_index != ep.index
        ep.index = new_index
        targets = current_targets(ep.footsteps, ep.index)
        self._move_markers(moved, targets)
        return targets

    def _keep_for_next_step(self, action, mean) -> None:
        """The action, its mean and the joint torques, which the next step's reward compares with."""
        ep = self.episode
        ep.prev_action = action
        ep.prev_action_mean = mean
        ep.prev_torque = self.physics.sim.sensordata[:, self._index.torque_adr]

    def _check_termination(self):
        """(causes, terminated, truncated) of the state the step ended in; counts diverged simulations."""
        ep, sim, contacts = self.episode, self.physics.sim, self.physics.contacts
        diverged = copy(self.physics.diverged)  # MuJoCo's is rewritten in place
        state = {
            "root_height": sim.xpos[:, self.hm.root_body, 2] - ep.ground_z,
            "root_quat": self._heading_quat(),
            "self_collision": contacts.self_collision & self.self_collision_terminates,
            "diverged": diverged,
            "step_count": ep.step_count,
        }
        causes, terminated, truncated = self.termination(state, self._xp.zeros_like(diverged))
        self._count_diverged(diverged)
        return causes, terminated, truncated

    # -- helpers ----------------------------------------------------------------------------

    def _on_host(self) -> bool:
        return self._task_device.type == "cpu"

    def _apply_root_forces(self) -> None:
        """Set the root force for this control step: the balance assist's pelvis spring, from
        the state it starts from (footsteps/task/balance_assist.py), plus a random push
        (footsteps/task/pushes.py). None when neither acts (the batches then skip the write)."""
        force = self._balance_assist_force()
        if self.pushes.enabled:
            push = self.pushes.step(self._rngs)
            if push is not None:
                push = constant(push, self.physics.sim.qpos)
                force = push if force is None else force + push
        self.physics.set_root_force(force)

    def _balance_assist_force(self):
        assist, scale = self.task_cfg.balance_assist, self.balance_assist_scale
        if scale == 0.0:
            return None
        com = self.physics.sim.subtree_com[:, self.hm.root_body]
        return assist_force(
            com, self._sole_points(), self._root_velocity(), scale * assist.stiffness, scale * assist.damping
        )

    def _root_velocity(self):
        """[N, 3] the root's linear velocity: a free joint's first three dofs, in the world frame."""
        adr = self.hm.root_dof_adr
        return self.physics.sim.qvel[:, adr : adr + 3]

    def _count_diverged(self, diverged) -> None:
        if not self._on_host():  # no host read per step: counted there, read by diverged_count
            self._diverged_total = self._diverged_total + diverged.sum()
            return
        count = int(diverged.sum())
        if count:
            self._diverged_total += count
            log.warning(
                "%d simulation(s) diverged (MuJoCo warning or non-finite state); ending their "
                "episodes as terminated (%d so far)",
                count,
                self._diverged_total,
            )

    def _checked_action(self, action: torch.Tensor):
        """The action as the physics takes it (numpy float64 for MuJoCo, a float32 tensor on the
        physics' device for MuJoCo Warp), a copy (kept as the next step's previous action),
        checked and clipped.

        On a GPU, env.action_bounds=clip checks nothing on the host: a NaN action makes its
        world diverge, which ends and counts its episode.
        """
        expected = (self.cfg.num_envs, self.hm.num_actuators)
        if action is None or tuple(action.shape) != expected:
            shape = None if action is None else tuple(action.shape)
            raise ValueError(
                f"action must have shape {expected} (num_envs, joint targets), got {shape}; "
                "an arch with a decoder needs its LowLevelDecoder transform on the env"
            )
        clip = self.cfg.action_bounds != "error"
        if self._xp is np:
            action = host = action.detach().cpu().numpy().astype(np.float64)
        else:
            action = action.detach().to(self._task_device, torch.float32, copy=True)
            if clip and not self._on_host():
                return action.clamp_(-1.0, 1.0)
            host = action.cpu().numpy()
        if not np.isfinite(host).all():
            bad = np.flatnonzero(~np.isfinite(host).all(axis=1))
            raise ValueError(
                f"action has NaN or inf values in env(s) {bad.tolist()}: the policy has diverged "
                "(check the learning rate and observation normalization)"
            )
        peak = float(np.abs(host).max())
        if peak > 1.0:
            if not clip:
                raise ValueError(
                    f"action outside [-1, 1] (max |a| = {peak:.3f}); set env.action_bounds=clip to clip it instead"
                )
            action = action.clip(-1.0, 1.0)
        return action

    def _move_markers(self, rows, targets=None) -> None:
        """Put the target markers of the envs where the bool mask `rows` [N] holds on T1, T2
        (`targets`: current_targets of the episode state, if already at hand)."""
        ep, hm = self.episode, self.hm
        t1, t2 = targets or current_targets(ep.footsteps, ep.index)
        xp = self._xp
        pos = xp.stack([t1[:, :3], t2[:, :3]], axis=1)
        quat = yaw_quat(xp.stack([t1[:, 3], t2[:, 3]], axis=1))
        self.physics.set_mocap(rows, hm.marker_mocap, pos, quat)

    def _sole_points(self):
        feet = self.physics.sim.xpos[:, self._index.foot_bodies]  # indexing copies
        feet[..., 2] -= self._sole_offset
        return feet

    def _heading_quat(self):
        """Root orientation relative to the upright pose: pure yaw when standing upright."""
        adr = self.hm.root_qpos_adr
        return quat_mul(self.physics.sim.qpos[:, adr + 3 : adr + 7], self._upright_inv)

    def _task_state(self, feet=None, targets=None) -> dict:
        """The published task state (footsteps.envs.task_state.TASK_STATE), in the physics' dtype
        (`feet`, `targets`: the sole points and current targets, if already at hand)."""
        hm, ix, ep, sim = self.hm, self._index, self.episode, self.physics.sim
        grf_ind, spd_ind = self.clock.indicators(ep.phase, ep.standing)
        t1, t2 = targets or current_targets(ep.footsteps, ep.index)
        foot_vel = body_linear_velocity(sim, ix.foot_bodies, hm.root_body)
        if self.cfg.foot_force == "contact":  # every foot-ground contact's normal force
            force = self.physics.contacts.foot_force
            contact = force > hm.touch_threshold
        else:  # the thesis: the foot and toe touch sensors (forefoot sites)
            touch = sim.sensordata[:, ix.foot_touch_adr]  # [N, foot, foot|toes]
            force = touch.sum(axis=-1)
            contact = (touch > hm.touch_threshold).any(axis=-1)
        return {
            "foot_force": force,
            "foot_speed": norm(foot_vel),
            "foot_contact": contact,
            "foot_pos": self._sole_points() if feet is None else feet,
            "phase": ep.phase,
            "grf_indicator": grf_ind,
            "spd_indicator": spd_ind,
            "target_1": t1,
            "target_2": t2,
            "target_index": ep.index,
            "plan": ep.footsteps,
            "mode": ep.mode,
            "ground_z": ep.ground_z,
            "root_pos": sim.xpos[:, hm.root_body],
            "root_quat": self._heading_quat(),
            "head_pos": sim.xpos[:, hm.head_body],
        }

    def _reward_state(self, task: TensorDict, action, mean=None) -> TensorDict:
        """The published task state plus what only the reward terms read (footsteps.rewards)."""
        ep, sim = self.episode, self.physics.sim
        extra = {
            "action": action,
            "prev_action": ep.prev_action,
            "action_mean": action if mean is None else mean,
            "prev_action_mean": ep.prev_action_mean,
            "torque": sim.sensordata[:, self._index.torque_adr],
            "prev_torque": ep.prev_torque,
            "com_pos": sim.subtree_com[:, self.hm.root_body],
            "root_vel": self._root_velocity(),
        }
        state = task.copy()  # shallow: the same tensors
        state.set("body_weight", self._body_weight)
        for key, value in extra.items():
            state.set(key, torch.as_tensor(value, dtype=torch.float32))
        return state

    def _task_observations(self, task: dict) -> dict:
        """The policy's view of the task: the phase clock, and T1, T2 in the root's heading frame."""
        yaw = quat_yaw(task["root_quat"])
        targets = self._xp.stack([task["target_1"], task["target_2"]], axis=1)
        local = to_root_frame(targets, task["root_pos"], yaw)
        return {"clock": self.clock.clock(task["phase"]), "footsteps": local.reshape(len(local), 8)}

    def _heading_free_orientation(self, xmat):
        """The root's rotation matrix [N, 9] relative to the spawn heading: Rz(-yaw0) R."""
        xp, yaw = self._xp, self.episode.spawn_yaw
        c, s = xp.cos(yaw)[:, None], xp.sin(yaw)[:, None]
        rows = xmat.reshape(len(xmat), 3, 3)
        return xp.concatenate([c * rows[:, 0] + s * rows[:, 1], c * rows[:, 1] - s * rows[:, 0], rows[:, 2]], axis=-1)

    def _observe(self, feet=None, targets=None) -> tuple[dict, TensorDict]:
        """The walker's and the task's observations (arrays of the physics' namespace, possibly
        views of its arrays), and the task state (float32 tensors on the physics' device)."""
        task = self._task_state(feet, targets)
        obs = walker_observations(self.hm, self.physics.sim, self._index)
        if self.cfg.orientation_frame == "spawn":
            obs["orientation"] = self._heading_free_orientation(obs["orientation"])
        obs.update(self._task_observations(task))
        obs[JOINTS_TORQUE] = self.physics.sim.actuator_force * self._gear
        tensors = {k: _owned_tensor(v) for k, v in task.items()}
        return obs, TensorDict(tensors, batch_size=[self.cfg.num_envs])

    def _output(self, obs, task: TensorDict, terms, terminated, truncated, causes=None) -> TensorDict:
        n, dev = self.cfg.num_envs, self.device
        out = {k: _owned_tensor(v).to(dev) for k, v in obs.items()}
        ep = self.episode
        out["step_count"] = _owned_tensor(ep.step_count).reshape(n, 1).to(dev)
        out["footsteps_reached"] = _owned_tensor(ep.reached).reshape(n, 1).to(dev)
        out["task"] = task.to(dev)
        if terminated is None:
            terminated = truncated = torch.zeros(n, dtype=torch.bool, device=dev)
        flags = {
            "terminated": _owned_tensor(terminated).reshape(n, 1).to(dev),
            "truncated": _owned_tensor(truncated).reshape(n, 1).to(dev),
        }
        flags["done"] = flags["terminated"] | flags["truncated"]
        out.update(flags)
        no_cause = torch.zeros(n, 1, dtype=torch.bool, device=dev)
        out["termination"] = TensorDict(
            {
                name: no_cause if causes is None else _owned_tensor(causes[name]).reshape(n, 1).to(dev)
                for name in TERMINATION_CAUSES
            },
            batch_size=[n],
            device=dev,
        )
        if terms is not None:
            out["reward_terms"] = TensorDict(
                {k: v.reshape(n, 1).to(dev) for k, v in terms.items()}, batch_size=[n], device=dev
            )
        return TensorDict(out, batch_size=[n], device=dev)

    # -- rendering --------------------------------------------------------------------------

    @property
    def actuator_names(self) -> list[str]:
        """dm_control's actuator names (e.g. lfemurrx), in action and joints_torque order."""
        return [self.hm.model.actuator(i).name.split("/")[-1] for i in range(self.hm.model.nu)]

    def render(self, env_index: int = 0, **options) -> np.ndarray:
        """[H, W, 3] uint8 frame of simulation `env_index` with its target markers and stair
        boxes, from a camera following its root; `options` are footsteps.envs.render.RenderOptions.

        TorchRL's PixelRenderTransform calls this (one image for the batch, as a non-tensor
        "pixels" entry), so its VideoRecorder records the env as is. Raises RenderUnavailable
        without an OpenGL backend.
        """
        opts = RenderOptions(**options)
        if self._camera is None or self._camera.options != opts:
            self._close_camera()
            self._camera = FollowCamera(self.hm.model, opts)
        data = self.physics.datas[env_index]
        heading = float(self.episode.footsteps[env_index, 0, 3])  # footstep 0: the spawn heading
        plan = torch.as_tensor(self.episode.footsteps[env_index]).cpu().numpy()  # the whole plan
        return self._camera.frame(
            data, data.xpos[self.hm.root_body], heading, plan, int(self.episode.reached[env_index])
        )

    def _close_camera(self) -> None:
        camera, self._camera = self._camera, None
        if camera is not None:
            camera.close()

    def close(self, *, raise_if_closed: bool = True) -> None:
        self._close_camera()
        self.physics.close()
        super().close(raise_if_closed=raise_if_closed)
