"""Joint targets that hold the stand pose against gravity (arch.action_offset=stand).

The position actuators are PD servos, force = kp * (target - q) (plus the joints' passive
springs), so targets equal to the pose's own angles only hold it where no load acts: under
gravity the spine sags (0.36 rad at lowerbackrx within 0.7 s), the centre of mass moves forward
and the walker falls after about 84 control steps. The targets here add the static torque each
joint must carry, tau / kp, so the stand pose is an equilibrium: the torque follows from the
rigid-body statics with both feet on the floor sharing the body weight.

The equilibrium is not stable by itself: the ankles' stiffness (kp 120 N m/rad plus a 10 N m/rad
spring each, 260 for both) is below m g h (about 650 N m/rad for 70 kg at 0.95 m), so the walker
is an inverted pendulum that tips without feedback. Balance is the policy's job; these targets
only remove the steady sag it would otherwise have to learn to undo first.
"""

from __future__ import annotations

import mujoco
import numpy as np

from footsteps.sim.model import HumanoidModel

# Foot torques are weighted up against forces: the weight goes through the soles as forces, and
# the feet take only the moment two vertical forces cannot (pitch, with both feet side by side).
_TORQUE_WEIGHT = 100.0


def static_joint_torques(hm: HumanoidModel, qpos: np.ndarray) -> np.ndarray:
    """Actuator-order joint torques [56] that make `qpos` a static equilibrium on both feet."""
    model = hm.model
    data = mujoco.MjData(model)
    data.qpos[:] = qpos
    mujoco.mj_forward(model, data)
    # At rest (qvel = 0) the bias force is gravity alone; passive springs push towards qpos_spring.
    need = data.qfrc_bias - data.qfrc_passive

    jacobians = []
    for side in "lr":
        body = model.body(f"walker/{side}foot").id
        point = data.xpos[body].copy()
        point[2] = 0.0  # the sole, on the floor
        jacp, jacr = np.zeros((3, model.nv)), np.zeros((3, model.nv))
        mujoco.mj_jac(model, data, jacp, jacr, point, body)
        jacobians += [jacp, jacr]
    contact = np.vstack(jacobians)  # [12, nv]: (force, torque) of each foot, world frame

    # The unactuated free joint fixes the wrenches: contact^T f = need on the root's 6 dofs.
    root = slice(hm.root_dof_adr, hm.root_dof_adr + 6)
    scale = np.tile(np.r_[np.ones(3), np.full(3, 1.0 / np.sqrt(_TORQUE_WEIGHT))], 2)
    a = contact[:, root].T * scale  # least norm in the weighted variables
    wrench = scale * (np.linalg.pinv(a) @ need[root])
    torque = need - contact.T @ wrench
    return torque[hm.joint_dof_adr]


def stand_hold_targets(hm: HumanoidModel, qpos: np.ndarray) -> np.ndarray:
    """Normalized targets [56] in [-1, 1] whose servo torque at `qpos` is the static torque."""
    model = hm.model
    actuators = np.array([_actuator_of_joint(model, adr) for adr in hm.joint_qpos_adr])
    gain = model.actuator_gainprm[actuators, 0]
    bias0, bias1 = model.actuator_biasprm[actuators, 0], model.actuator_biasprm[actuators, 1]
    # force = gain * act + bias0 + bias1 * q at rest, with act -> ctrl (first-order filter).
    q = qpos[hm.joint_qpos_adr]
    targets = (static_joint_torques(hm, qpos) - bias0 - bias1 * q) / gain
    return np.clip(targets, -1.0, 1.0)


def _actuator_of_joint(model: mujoco.MjModel, qpos_adr: int) -> int:
    joint = int(np.flatnonzero(model.jnt_qposadr == qpos_adr)[0])
    return int(np.flatnonzero(model.actuator_trnid[:, 0] == joint)[0])
