"""Episode starts (thesis Table 5.3): where the walker spawns, in which pose, on which plan.

`EpisodeStarts.sample(rng, curriculum_frames)` draws one start from one env's random stream:
the phase, a footstep plan (its first foot from the phase, its stair height, stride and mode
from the curricula), a spawn position and heading, and joint angles around the stand pose. It returns
what a reset writes into the simulation (qpos, activation, the stair boxes' mocap poses) and
the plan placed in the world. The draws, and their order, are the random stream's contract:
changing them changes every seeded episode.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from footsteps.geometry import place_in_world, yaw_quat, yaw_times
from footsteps.sim.batch import InitialState
from footsteps.sim.model import HIDDEN_Z, HumanoidModel
from footsteps.sim.stand_pose import StandPose
from footsteps.task.phase import PhaseClock
from footsteps.task.planner import LEFT, RIGHT, FootstepPlan, sample_plan


@dataclass
class EpisodeStart:
    """One sampled episode start: the physics state and the task's plan in the world."""

    state: InitialState
    footsteps: np.ndarray  # [S, 4]
    phase: int
    mode: str
    start_height: float
    spawn_yaw: float = 0.0  # the spawn heading (env.orientation_frame=spawn)


class EpisodeStarts:
    """Draws episode starts for one model, stand pose and task config (`task`: TaskConfig,
    `randomization`: RandomizationConfig of footsteps.envs.config)."""

    def __init__(self, hm: HumanoidModel, stand: StandPose, task, randomization, clock: PhaseClock):
        self.hm, self.stand, self.task, self.rand, self.clock = hm, stand, task, randomization, clock
        # The planner of each mode-curriculum stage, built once; the last is the planner's own
        # (stage index -1: before the first stage).
        self._stage_planners = [
            dataclasses.replace(task.planner, mode_probs=stage.mode_probs) for stage in task.mode_curriculum.stages
        ] + [task.planner]

    def sample(self, rng: np.random.Generator, curriculum_frames: float) -> EpisodeStart:
        rand = self.rand
        phase = self.clock.initial_phase(rng, 1, tuple(rand.initial_phase))[0]
        # Phase 0 starts the right swing, so the left foot holds footstep 0.
        first_foot = LEFT if phase < self.clock.period // 2 else RIGHT
        stair_height = float(self.task.stairs_curriculum.sample_stair_height(rng, curriculum_frames))
        planner = self._stage_planners[self.task.mode_curriculum.stage_index(curriculum_frames)]
        stride_scale = self.task.stride_curriculum.scale(curriculum_frames)
        plan = sample_plan(rng, planner, stair_height=stair_height, first_foot=first_foot, stride_scale=stride_scale)
        spawn_xy = rng.uniform(-rand.spawn_xy, rand.spawn_xy, size=2)
        spawn_yaw = rng.uniform(-rand.spawn_yaw, rand.spawn_yaw)
        joints = self.stand.joints * (
            1 + rng.uniform(-rand.joint_fraction, rand.joint_fraction, self.stand.joints.shape)
        )
        # Beyond the thesis (off by default, so the draws above stay the random stream's
        # contract): additive joint offsets and joint velocities.
        if rand.joint_offset > 0:
            joints = joints + rng.uniform(-rand.joint_offset, rand.joint_offset, joints.shape)
        low, high = self.hm.joint_range.T
        joints = np.clip(joints, low, high)
        qvel = None
        if rand.joint_velocity > 0:
            qvel = np.zeros(self.hm.model.nv)
            qvel[self.hm.joint_dof_adr] = rng.uniform(
                -rand.joint_velocity, rand.joint_velocity, len(self.hm.joint_dof_adr)
            )

        mocap_pos, mocap_quat = self.box_poses(plan, spawn_xy, spawn_yaw)
        state = InitialState(
            qpos=self.pose_qpos(joints, spawn_xy, spawn_yaw, plan.start_height),
            act=self.initial_activation(joints),
            mocap_pos=mocap_pos,
            mocap_quat=mocap_quat,
            qvel=qvel,
        )
        footsteps = place_in_world(plan.footsteps, spawn_xy, spawn_yaw)
        return EpisodeStart(state, footsteps, int(phase), plan.mode, plan.start_height, float(spawn_yaw))

    def pose_qpos(self, joints, root_xy, root_yaw: float, ground: float) -> np.ndarray:
        """qpos of the stand pose turned by root_yaw, at root_xy, standing on `ground`."""
        hm = self.hm
        adr = hm.root_qpos_adr
        qpos = hm.model.qpos0.copy()
        qpos[adr : adr + 2] = root_xy[:2]
        qpos[adr + 2] = ground + self.stand.root_height
        qpos[adr + 3 : adr + 7] = yaw_times(root_yaw, self.stand.root_quat)
        qpos[hm.joint_qpos_adr] = joints
        return qpos

    def initial_activation(self, joints: np.ndarray) -> np.ndarray:
        """Position targets that hold the pose: the actuators' normalized joint angles."""
        low, high = self.hm.joint_range.T
        act = np.zeros(self.hm.model.na)
        act[self.hm.act_adr] = np.clip((2 * joints - (high + low)) / (high - low), -1.0, 1.0)
        return act

    def box_poses(self, plan: FootstepPlan, spawn_xy, spawn_yaw) -> tuple[np.ndarray, np.ndarray]:
        """Mocap poses of every mocap body for this plan: boxes placed, the rest hidden."""
        hm = self.hm
        pos = np.zeros((hm.model.nmocap, 3))
        pos[:, 2] = HIDDEN_Z
        quat = np.tile([1.0, 0.0, 0.0, 0.0], (hm.model.nmocap, 1))
        if len(plan.boxes):
            boxes = place_in_world(plan.boxes, spawn_xy, spawn_yaw)
            # Box 0 of the model is the start platform, used only by descending plans.
            slots = hm.box_mocap[: len(boxes)] if plan.start_height > 0 else hm.box_mocap[1 : len(boxes) + 1]
            half_height = hm.box_half_size[0, 2]
            pos[slots] = np.column_stack([boxes[:, :2], boxes[:, 2] - half_height])
            quat[slots] = yaw_quat(boxes[:, 3])
        return pos, quat
