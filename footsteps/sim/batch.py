"""Many MuJoCo simulations of one model, stepped together on a thread pool.

MuJoCo releases the GIL inside mj_step, so a few threads each stepping a contiguous chunk of
MjData use all cores; the per-env Python (copying results out) runs after the pool, serially.

The step follows dm_control's Euler-integrator convention (`Physics.step` with legacy_step):
finish the pending step with mj_step2, run whole steps, then mj_step1 so that positions,
velocities, position/velocity sensors and contacts describe the new state. dm_control's
locomotion tasks (corridors, go_to_target, reference_pose tracking, which MoCapAct's data comes
from) set the action through `walker.apply_action`, a binding write that marks the mjcf.Physics
dirty, so the first observable read after the control step runs `physics.forward()`: their
acceleration-stage sensors (touch, torque, accelerometer) describe the new state too. The
acceleration stage is therefore recomputed once after mj_step1 (mj_forwardSkip from the velocity
stage, the same values as mj_forward); it does not change the dynamics, and the next control step
reuses it instead of solving the same constraints again in mj_step2 (bit-identical states, ~6 %
less physics).
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import mujoco
import numpy as np
import torch

from footsteps.sim.model import HumanoidModel, tree_distance
from footsteps.sim.observations import SimArrays

_BAD_WARNINGS = np.array(
    [
        mujoco.mjtWarning.mjWARN_BADQACC,
        mujoco.mjtWarning.mjWARN_BADQPOS,
        mujoco.mjtWarning.mjWARN_BADQVEL,
    ],
    dtype=np.int64,
)


def ctrl_only_sets_act_dot(model: mujoco.MjModel) -> bool:
    """Whether a new ctrl leaves the acceleration stage unchanged except act_dot.

    True for the CMU humanoid's position actuators: their force reads the activation (filter
    dynamics, not actearly), so qacc and the constraint forces do not depend on ctrl.
    """
    return bool(
        model.opt.integrator == mujoco.mjtIntegrator.mjINT_EULER
        and model.nu > 0
        and (model.actuator_dyntype != mujoco.mjtDyn.mjDYN_NONE).all()
        and not model.actuator_actearly.any()
    )


@dataclass
class InitialState:
    """What a reset writes into an env's MjData (velocities zero unless qvel is given)."""

    qpos: np.ndarray
    act: np.ndarray
    mocap_pos: np.ndarray
    mocap_quat: np.ndarray
    qvel: np.ndarray | None = None


class ContactSummary:
    """Per-env contact facts the task needs, refreshed after every control step."""

    def __init__(self, n: int):
        self.ground_z = np.full(n, np.nan)  # lowest foot-ground contact z (nan: no contact)
        self.self_collision = np.zeros(n, dtype=bool)
        # (left, right) sum of the normal forces of the foot and toe geoms' contacts with the
        # ground, N (mj_contactForce; only with foot_forces=True, else zeros)
        self.foot_force = np.zeros((n, 2))


def self_collision_pairs(hm: HumanoidModel, min_tree_distance: int = 1) -> np.ndarray:
    """[ngeom, ngeom] bool: walker geom pairs whose contact is a self-collision, those whose
    bodies are at least `min_tree_distance` edges apart in the kinematic tree (1: every pair
    MuJoCo collides, as it never collides a parent with its child)."""
    pairs = np.outer(hm.walker_geom, hm.walker_geom)
    if min_tree_distance > 1:
        body = hm.model.geom_bodyid
        bodies = np.unique(body[hm.walker_geom])
        dist = np.zeros((hm.model.nbody, hm.model.nbody), dtype=np.int64)
        for a in bodies:
            for b in bodies:
                dist[a, b] = tree_distance(hm.model, a, b)
        pairs &= dist[body[:, None], body[None, :]] >= min_tree_distance
    return pairs


class PhysicsBatch:
    def __init__(
        self,
        hm: HumanoidModel,
        num_envs: int,
        num_threads: int | None = None,
        self_collision_min_tree_distance: int = 1,
        foot_forces: bool = False,
    ):
        self.hm = hm
        self.model = hm.model
        self.datas = [mujoco.MjData(hm.model) for _ in range(num_envs)]
        self.arrays = SimArrays.empty(hm, num_envs)
        self.sim = self.arrays  # what the env's task code reads (WarpPhysicsBatch: tensors)
        self.torch_device = torch.device("cpu")
        self.contacts = ContactSummary(num_envs)
        self.diverged = np.zeros(num_envs, dtype=bool)
        # Contact pairs as [ngeom, ngeom] tables, so a step's contacts are classified by indexing.
        foot = hm.foot_geom_side >= 0
        self._self_pair = self_collision_pairs(hm, self_collision_min_tree_distance)
        self._foot_ground_pair = np.outer(foot, hm.ground_geom) | np.outer(hm.ground_geom, foot)
        self._foot_forces = bool(foot_forces)
        self._force6 = np.zeros(6)
        threads = num_threads or os.cpu_count() or 1
        threads = max(1, min(threads, num_envs))
        bounds = np.linspace(0, num_envs, threads + 1).astype(int)
        self._chunks = [range(a, b) for a, b in zip(bounds[:-1], bounds[1:])]
        self._pool = ThreadPoolExecutor(threads) if threads > 1 else None
        self._ctrl: np.ndarray | None = None
        self._reuse_acceleration = ctrl_only_sets_act_dot(hm.model)
        # [N, 3] world force on the root held over the next control step (balance assist).
        self._root_force: np.ndarray | None = None
        self._force_changed = False

    @property
    def num_envs(self) -> int:
        return len(self.datas)

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=False)
            self._pool = None

    # -- stepping ---------------------------------------------------------------------------

    def set_root_force(self, force) -> None:
        """Apply the world-frame force `force` [N, 3] at the root body's centre of mass over the
        next control steps (xfrc_applied), or none (None)."""
        if force is None and self._root_force is None:
            return
        self._root_force = None if force is None else np.asarray(force, dtype=np.float64)
        self._force_changed = True

    def step(self, ctrl) -> None:
        """Advance every env by one control step with joint targets `ctrl` [N, nu] (numpy, or a
        CPU tensor: read in place).

        Neither this thread nor the workers run Python beside MuJoCo: it would hold the GIL
        that the physics threads take back between MuJoCo calls (measured 19 % slower).
        """
        self._ctrl = np.asarray(ctrl)
        if self._pool is None:
            for chunk in self._chunks:
                self._step_chunk(chunk)
        else:
            for future in [self._pool.submit(self._step_chunk, c) for c in self._chunks]:
                future.result()
        self._force_changed = False
        self._after_change(range(self.num_envs))

    def _step_chunk(self, chunk: range) -> None:
        model, substeps = self.model, self.hm.control_substeps
        # A new applied force changes the acceleration stage computed after the last step.
        reuse = self._reuse_acceleration and not self._force_changed
        force, root = self._root_force, self.hm.root_body
        for i in chunk:
            data = self.datas[i]
            data.ctrl[:] = self._ctrl[i]
            if self._force_changed:
                data.xfrc_applied[root, :3] = 0.0 if force is None else force[i]
            if reuse:
                # = mj_step2: the acceleration stage of this state was computed after the last
                # step (or by the reset's mj_forward) and only act_dot depends on ctrl.
                mujoco.mj_fwdActuation(model, data)
                mujoco.mj_checkAcc(model, data)
                mujoco.mj_Euler(model, data)
            else:
                mujoco.mj_step2(model, data)
            if substeps > 1:
                mujoco.mj_step(model, data, substeps - 1)
            mujoco.mj_step1(model, data)
            mujoco.mj_forwardSkip(model, data, mujoco.mjtStage.mjSTAGE_VEL, 0)

    def _after_change(self, ids) -> None:
        """Copy out what the env reads, once the pool is done (~10 us per env, serial)."""
        for i in ids:
            data = self.datas[i]
            self.diverged[i] = data.warning.number[_BAD_WARNINGS].any()
            self.arrays.gather(i, data)
            self._summarize_contacts(i, data)
        rows = list(ids)
        finite = np.isfinite(self.arrays.qpos[rows]).all(1) & np.isfinite(self.arrays.qvel[rows]).all(1)
        self.diverged[rows] |= ~finite

    def _summarize_contacts(self, i: int, data) -> None:
        ground_z, self_collision = np.nan, False
        forces = self.contacts.foot_force[i]
        forces[:] = 0.0
        if data.ncon:
            contact = data.contact
            g1, g2 = contact.geom.T
            self_collision = self._self_pair[g1, g2].any()
            foot_ground = self._foot_ground_pair[g1, g2]
            if foot_ground.any():
                ground_z = contact.pos[foot_ground, 2].min()
                if self._foot_forces:
                    self._add_foot_forces(data, np.flatnonzero(foot_ground), g1, g2, forces)
        self.contacts.ground_z[i] = ground_z
        self.contacts.self_collision[i] = self_collision

    def _add_foot_forces(self, data, contacts: np.ndarray, g1, g2, out: np.ndarray) -> None:
        """Add each foot-ground contact's normal force (contact frame, N) to its foot's row."""
        side = np.maximum(self.hm.foot_geom_side[g1[contacts]], self.hm.foot_geom_side[g2[contacts]])
        f6 = self._force6
        for c, s in zip(contacts.tolist(), side.tolist()):
            mujoco.mj_contactForce(self.model, data, c, f6)
            out[s] += f6[0]

    # -- resets -----------------------------------------------------------------------------

    def reset_envs(self, ids: np.ndarray, states: list[InitialState]) -> None:
        """Restore envs `ids` to new initial states without recompiling, on the thread pool."""
        self._pending_resets = dict(zip(ids.tolist(), states))
        bounds = np.linspace(0, len(ids), len(self._chunks) + 1).astype(int)
        chunks = [ids[a:b] for a, b in zip(bounds[:-1], bounds[1:]) if b > a]
        if self._pool is None or len(chunks) < 2:
            for chunk in chunks:
                self._reset_chunk(chunk)
        else:
            for future in [self._pool.submit(self._reset_chunk, c) for c in chunks]:
                future.result()
        self._after_change(ids)

    def _reset_chunk(self, ids: np.ndarray) -> None:
        for i in ids:
            state, data = self._pending_resets[int(i)], self.datas[i]
            mujoco.mj_resetData(self.model, data)
            data.qpos[:] = state.qpos
            if state.qvel is not None:
                data.qvel[:] = state.qvel
            data.act[:] = state.act
            data.ctrl[:] = state.act
            data.mocap_pos[:] = state.mocap_pos
            data.mocap_quat[:] = state.mocap_quat
            mujoco.mj_forward(self.model, data)

    def set_mocap(self, rows, mocap_ids: np.ndarray, pos, quat) -> None:
        """Move mocap bodies `mocap_ids` of the envs where the bool mask `rows` [N] holds, to
        pos [N, k, 3], quat [N, k, 4] (rows of the other envs are ignored)."""
        if rows.dtype not in (bool, np.bool_, torch.bool):
            raise TypeError(f"set_mocap takes a bool mask over the envs, got {rows.dtype} rows")
        ids = np.flatnonzero(np.asarray(rows))
        if len(ids) == 0:
            return
        pos, quat = np.asarray(pos), np.asarray(quat)
        for i in ids:
            self.datas[i].mocap_pos[mocap_ids] = pos[i]
            self.datas[i].mocap_quat[mocap_ids] = quat[i]
