"""dm_control's CMU humanoid observables, computed for a whole batch from gathered MjData arrays.

Each function mirrors one walker observable of dm_control (legacy_base.WalkerObservables,
cmu_humanoid.CMUHumanoidObservables); tests check them against dm_control's own on the same
physics states. They take SimArrays of numpy arrays (the MuJoCo backend's host copies, tests) or
of torch tensors (views of those copies, or of MuJoCo Warp's arrays on its device) and return
the same kind (footsteps.array_namespace).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from footsteps.array_namespace import namespace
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
    def empty(cls, hm: HumanoidModel, n: int) -> SimArrays:
        m = hm.model
        z = lambda *shape: np.zeros((n, *shape))  # noqa: E731
        return cls(
            qpos=z(m.nq),
            qvel=z(m.nv),
            act=z(m.na),
            sensordata=z(m.nsensordata),
            xpos=z(m.nbody, 3),
            xmat=z(m.nbody, 9),
            cvel=z(m.nbody, 6),
            subtree_com=z(m.nbody, 3),
            actuator_force=z(m.nu),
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


class ModelIndex:
    """The model's index arrays that the observables gather with: numpy (device None), or long
    tensors on `device`, so that indexing a tensor there needs no host copy per step."""

    ARRAYS = (
        "joint_qpos_adr",
        "joint_dof_adr",
        "act_adr",
        "end_effector_adr",
        "gyro_adr",
        "velocimeter_adr",
        "accelerometer_adr",
        "torque_adr",
        "touch_adr",
        "foot_bodies",
        "foot_touch_adr",
        "appendage_bodies",
    )

    def __init__(self, hm: HumanoidModel, device=None):
        self.root_body, self.head_body = hm.root_body, hm.head_body
        self.touch_threshold, self.torque_scale = hm.touch_threshold, hm.torque_scale
        for name in self.ARRAYS:
            value = np.append(hm.end_effector_bodies, hm.head_body) if name == "appendage_bodies" else getattr(hm, name)
            if device is not None:
                import torch

                value = torch.as_tensor(np.asarray(value), dtype=torch.long, device=device)
            setattr(self, name, value)

    @classmethod
    def for_arrays(cls, hm: HumanoidModel, s: SimArrays) -> ModelIndex:
        return cls(hm, None if namespace(s.qpos) is np else s.qpos.device)


def walker_observations(hm: HumanoidModel, s: SimArrays, index: ModelIndex | None = None) -> dict:
    """All walker observables of thesis Table 5.1, keyed by dm_control's names.

    `index`: hm's ModelIndex beside the arrays of `s` (made here if not given).
    """
    ix = index or ModelIndex.for_arrays(hm, s)
    xp = namespace(s.qpos)
    sd, root = s.sensordata, ix.root_body
    root_xmat = s.xmat[:, root].reshape(-1, 3, 3)
    delta = s.xpos[:, ix.appendage_bodies] - s.xpos[:, root, None]
    # delta @ root_xmat per body, as a broadcast sum: torch's einsum would call a threaded BLAS.
    appendages = (delta[..., :, None] * root_xmat[:, None]).sum(axis=-2).reshape(len(delta), -1)
    touch = sd[:, ix.touch_adr] > ix.touch_threshold
    return {
        "joints_pos": s.qpos[:, ix.joint_qpos_adr],
        "joints_vel": s.qvel[:, ix.joint_dof_adr],
        "actuator_activation": s.act[:, ix.act_adr],
        "body_height": s.xpos[:, root, 2:3],
        "end_effectors_pos": sd[:, ix.end_effector_adr],
        "appendages_pos": appendages,
        "world_zaxis": s.xmat[:, root, 6:9],
        "orientation": s.xmat[:, root],
        "sensors_gyro": sd[:, ix.gyro_adr],
        "sensors_velocimeter": sd[:, ix.velocimeter_adr],
        "sensors_accelerometer": sd[:, ix.accelerometer_adr],
        "sensors_torque": xp.tanh(2.0 * sd[:, ix.torque_adr] / ix.torque_scale),
        "sensors_touch": touch.astype(sd.dtype) if xp is np else touch.to(sd.dtype),
    }


def body_linear_velocity(s: SimArrays, bodies, root_body: int):
    """World-frame linear velocity of body origins from MuJoCo's com-based cvel.

    cvel is expressed at the subtree centre of mass of the body's kinematic tree root
    (the walker's root here), so v(origin) = v_com + w x (origin - com).
    """
    ang = s.cvel[:, bodies, :3]
    lin = s.cvel[:, bodies, 3:]
    offset = s.xpos[:, bodies] - s.subtree_com[:, root_body, None]
    if namespace(s.cvel) is np:
        return lin + np.cross(ang, offset)
    import torch

    return lin + torch.linalg.cross(ang, offset, dim=-1)
