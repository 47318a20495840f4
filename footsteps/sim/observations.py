"""dm_control's CMU humanoid observables, computed for a whole batch from gathered MjData arrays.

Each function mirrors one walker observable of dm_control (legacy_base.WalkerObservables,
cmu_humanoid.CMUHumanoidObservables); tests check them against dm_control's own on the same
physics states.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from footsteps.sim.model import HumanoidModel


@dataclass
class SimArrays:
    """Per-env copies of the MjData fields the env reads, stacked over the batch."""

    qpos: np.ndarray  # [N, nq]
    qvel: np.ndarray  # [N, nv]
    act: np.ndarray  # [N, na]
    sensordata: np.ndarray  # [N, nsensordata]
    xpos: np.ndarray  # [N, nbody, 3]
    xmat: np.ndarray  # [N, nbody, 9]
    cvel: np.ndarray  # [N, nbody, 6] com-based (angular, linear) velocities
    subtree_com: np.ndarray  # [N, nbody, 3]
    actuator_force: np.ndarray  # [N, nu]

    @classmethod
    def empty(cls, hm: HumanoidModel, n: int) -> "SimArrays":
        m = hm.model
        z = lambda *shape: np.zeros((n, *shape))  # noqa: E731
        return cls(
            qpos=z(m.nq), qvel=z(m.nv), act=z(m.na), sensordata=z(m.nsensordata),
            xpos=z(m.nbody, 3), xmat=z(m.nbody, 9), cvel=z(m.nbody, 6),
            subtree_com=z(m.nbody, 3), actuator_force=z(m.nu),
        )

    def gather(self, i: int, data) -> None:
        self.qpos[i] = data.qpos
        self.qvel[i] = data.qvel
        self.act[i] = data.act
        self.sensordata[i] = data.sensordata
        self.xpos[i] = data.xpos
        self.xmat[i] = data.xmat
        self.cvel[i] = data.cvel
        self.subtree_com[i] = data.subtree_com
        self.actuator_force[i] = data.actuator_force


def root_xmat(hm: HumanoidModel, s: SimArrays) -> np.ndarray:
    return s.xmat[:, hm.root_body].reshape(-1, 3, 3)


def appendages_pos(hm: HumanoidModel, s: SimArrays) -> np.ndarray:
    """End effectors and head relative to the root, in the root frame."""
    bodies = np.append(hm.end_effector_bodies, hm.head_body)
    delta = s.xpos[:, bodies] - s.xpos[:, hm.root_body, None]
    return np.einsum("nbi,nij->nbj", delta, root_xmat(hm, s)).reshape(len(delta), -1)


def walker_observations(hm: HumanoidModel, s: SimArrays) -> dict[str, np.ndarray]:
    """All walker observables of thesis Table 5.1, keyed by dm_control's names."""
    sd = s.sensordata
    root = hm.root_body
    return {
        "joints_pos": s.qpos[:, hm.joint_qpos_adr],
        "joints_vel": s.qvel[:, hm.joint_dof_adr],
        "actuator_activation": s.act[:, hm.act_adr],
        "body_height": s.xpos[:, root, 2:3],
        "end_effectors_pos": sd[:, hm.end_effector_adr],
        "appendages_pos": appendages_pos(hm, s),
        "world_zaxis": s.xmat[:, root, 6:9],
        "orientation": s.xmat[:, root],
        "sensors_gyro": sd[:, hm.gyro_adr],
        "sensors_velocimeter": sd[:, hm.velocimeter_adr],
        "sensors_accelerometer": sd[:, hm.accelerometer_adr],
        "sensors_torque": np.tanh(2.0 * sd[:, hm.torque_adr] / hm.torque_scale),
        "sensors_touch": (sd[:, hm.touch_adr] > hm.touch_threshold).astype(np.float64),
    }


def body_linear_velocity(s: SimArrays, bodies: np.ndarray, root_body: int) -> np.ndarray:
    """World-frame linear velocity of body origins from MuJoCo's com-based cvel.

    cvel is expressed at the subtree centre of mass of the body's kinematic tree root
    (the walker's root here), so v(origin) = v_com + w x (origin - com).
    """
    ang = s.cvel[:, bodies, :3]
    lin = s.cvel[:, bodies, 3:]
    offset = s.xpos[:, bodies] - s.subtree_com[:, root_body, None]
    return lin + np.cross(ang, offset)

