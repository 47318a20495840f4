"""Many MuJoCo simulations of one model, stepped together on a thread pool.

MuJoCo releases the GIL inside mj_step, so a few threads each stepping a contiguous chunk of
MjData use all cores. The step follows dm_control's Euler-integrator convention
(`Physics.step` with legacy_step): finish the pending step with mj_step2, run whole steps, then
mj_step1 so that positions, velocities, position/velocity sensors and contacts describe the new
state. dm_control's locomotion tasks (corridors, go_to_target, reference_pose tracking, which
MoCapAct's data comes from) set the action through `walker.apply_action`, a binding write that
marks the mjcf.Physics dirty, so the first observable read after the control step runs
`physics.forward()`: their acceleration-stage sensors (touch, torque, accelerometer) describe the
new state too. The acceleration stage is therefore recomputed once after mj_step1 (mj_forwardSkip
from the velocity stage, the same values as mj_forward); it does not change the dynamics.
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor

import mujoco
import numpy as np

from footsteps.sim.model import HumanoidModel
from footsteps.sim.observations import SimArrays

_BAD_WARNINGS = (
    mujoco.mjtWarning.mjWARN_BADQACC,
    mujoco.mjtWarning.mjWARN_BADQPOS,
    mujoco.mjtWarning.mjWARN_BADQVEL,
)


class ContactSummary:
    """Per-env contact facts the task needs, refreshed after every control step."""

    def __init__(self, n: int):
        self.ground_z = np.full(n, np.nan)  # lowest foot-ground contact z (nan: no contact)
        self.self_collision = np.zeros(n, dtype=bool)


class PhysicsBatch:
    def __init__(self, hm: HumanoidModel, num_envs: int, num_threads: int | None = None):
        self.hm = hm
        self.model = hm.model
        self.datas = [mujoco.MjData(hm.model) for _ in range(num_envs)]
        self.arrays = SimArrays.empty(hm, num_envs)
        self.contacts = ContactSummary(num_envs)
        self.diverged = np.zeros(num_envs, dtype=bool)
        threads = num_threads or os.cpu_count() or 1
        threads = max(1, min(threads, num_envs))
        bounds = np.linspace(0, num_envs, threads + 1).astype(int)
        self._chunks = [range(a, b) for a, b in zip(bounds[:-1], bounds[1:])]
        self._pool = ThreadPoolExecutor(threads) if threads > 1 else None
        self._ctrl: np.ndarray | None = None

    @property
    def num_envs(self) -> int:
        return len(self.datas)

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=False)
            self._pool = None

    def _map(self, fn) -> None:
        if self._pool is None:
            for chunk in self._chunks:
                fn(chunk)
        else:
            for future in [self._pool.submit(fn, c) for c in self._chunks]:
                future.result()

    # -- stepping ---------------------------------------------------------------------------

    def step(self, ctrl: np.ndarray) -> None:
        """Advance every env by one control step with joint targets `ctrl` [N, nu]."""
        self._ctrl = ctrl
        self._map(self._step_chunk)

    def _step_chunk(self, chunk: range) -> None:
        model, substeps = self.model, self.hm.control_substeps
        for i in chunk:
            data = self.datas[i]
            data.ctrl[:] = self._ctrl[i]
            mujoco.mj_step2(model, data)
            if substeps > 1:
                mujoco.mj_step(model, data, substeps - 1)
            mujoco.mj_step1(model, data)
            mujoco.mj_forwardSkip(model, data, mujoco.mjtStage.mjSTAGE_VEL, 0)
            self._after_change(i)

    def _after_change(self, i: int) -> None:
        data = self.datas[i]
        self.diverged[i] = any(data.warning[w].number > 0 for w in _BAD_WARNINGS) or not (
            np.isfinite(data.qpos).all() and np.isfinite(data.qvel).all()
        )
        self.arrays.gather(i, data)
        self._summarize_contacts(i, data)

    def _summarize_contacts(self, i: int, data) -> None:
        hm = self.hm
        ground_z, self_collision = np.nan, False
        if data.ncon:
            geom = data.contact.geom
            g1, g2 = geom[:, 0], geom[:, 1]
            self_collision = bool((hm.walker_geom[g1] & hm.walker_geom[g2]).any())
            foot_ground = ((hm.foot_geom_side[g1] >= 0) & hm.ground_geom[g2]) | (
                (hm.foot_geom_side[g2] >= 0) & hm.ground_geom[g1]
            )
            if foot_ground.any():
                ground_z = float(data.contact.pos[foot_ground, 2].min())
        self.contacts.ground_z[i] = ground_z
        self.contacts.self_collision[i] = self_collision

    # -- resets -----------------------------------------------------------------------------

    def reset_env(
        self,
        i: int,
        qpos: np.ndarray,
        act: np.ndarray,
        mocap_pos: np.ndarray,
        mocap_quat: np.ndarray,
    ) -> None:
        """Restore env i to a new initial state (zero velocity) without recompiling."""
        data = self.datas[i]
        mujoco.mj_resetData(self.model, data)
        data.qpos[:] = qpos
        data.act[:] = act
        data.ctrl[:] = act
        data.mocap_pos[:] = mocap_pos
        data.mocap_quat[:] = mocap_quat
        mujoco.mj_forward(self.model, data)
        self._after_change(i)

    def set_markers(self, mocap_ids: np.ndarray, pos: np.ndarray, quat: np.ndarray) -> None:
        """Move mocap bodies (target markers) of every env: pos [N, k, 3], quat [N, k, 4]."""
        for data, p, q in zip(self.datas, pos, quat):
            data.mocap_pos[mocap_ids] = p
            data.mocap_quat[mocap_ids] = q
