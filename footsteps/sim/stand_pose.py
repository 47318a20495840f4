"""The standing pose q0 that episodes start from (thesis Table 5.3, MoCapAct's StandInitializer).

MoCapAct starts the walker at the first frame of clip CMU_040_12 of dm_control's CMU 2020 mocap
file. That file (about 480 MB, needs h5py) is used where dm_control keeps it. Otherwise we solve
a neutral standing pose on the model itself (dm_control's zero pose is a T-pose with the legs
spread): least squares over the leg and arm joints, within their ranges, putting the feet flat
under the hips and the arms hanging at the sides.
"""

from __future__ import annotations

import logging
import os
from dataclasses import dataclass

import mujoco
import numpy as np
from scipy.optimize import least_squares

from footsteps.sim.model import HumanoidModel

log = logging.getLogger(__name__)

STAND_CLIP = "CMU_040_12"
LEG_JOINTS = ("femurrz", "femurry", "femurrx", "tibiarx", "footrz", "footrx", "toesrx")
ARM_JOINTS = ("humerusrz", "humerusry", "humerusrx", "radiusrx")
FOOT_LATERAL = 0.12  # m from the centre line: under the hip joints


@dataclass(frozen=True)
class StandPose:
    joints: np.ndarray  # [56] joint angles in the walker's actuator order
    root_height: float  # root z with the lowest foot point on the ground, m
    root_quat: np.ndarray  # [4] upright root orientation, facing +x
    source: str  # "mocap:<clip>" or "solved"


_FALLBACK_SAID = False


def load_stand_pose(hm: HumanoidModel, source: str = "auto") -> StandPose:
    """`source`: "auto" (the mocap clip when available, else solved), "mocap" or "solved"."""
    if source not in ("auto", "mocap", "solved"):
        raise ValueError(f"env.stand_pose must be auto, mocap or solved, got {source!r}")
    if source != "solved":
        try:
            return _from_mocap(hm)
        except (FileNotFoundError, ImportError, KeyError) as err:
            if source == "mocap":
                raise RuntimeError(
                    f"env.stand_pose=mocap needs clip {STAND_CLIP} of dm_control's CMU 2020 mocap "
                    f'file and h5py ({err}). Run `python -c "from dm_control.locomotion.mocap '
                    "import cmu_mocap_data; cmu_mocap_data.get_path_for_cmu('2020')\"` online "
                    "once, or use env.stand_pose=solved."
                ) from err
            global _FALLBACK_SAID
            if not _FALLBACK_SAID:  # once per process, not once per env built (compare builds many)
                log.info("stand pose: %s; solving a standing pose instead", err)
                _FALLBACK_SAID = True
    return _solved(hm)


def _upright_quat(hm: HumanoidModel) -> np.ndarray:
    quat = np.asarray(hm.walker.upright_pose.xquat, dtype=float)
    return quat / np.linalg.norm(quat)


def _from_mocap(hm: HumanoidModel) -> StandPose:
    from dm_control.locomotion.mocap import cmu_mocap_data, loader

    paths = [os.path.expanduser(p) for p in cmu_mocap_data.H5_PATHS["2020"]]
    path = next((p for p in paths if os.path.exists(p)), None)
    if path is None:
        raise FileNotFoundError("dm_control's CMU 2020 mocap file is not downloaded")
    features = loader.HDF5TrajectoryLoader(path).get_trajectory(STAND_CLIP).as_dict()
    physics = hm.physics
    physics.bind(hm.walker.mocap_joints).qpos = features["walker/joints"][0]
    joints = physics.data.qpos[hm.joint_qpos_adr].copy()
    height = float(features["walker/position"][0][2])
    return StandPose(joints, height, _upright_quat(hm), f"mocap:{STAND_CLIP}")


def _lowest_point(model, data, geoms) -> float:
    """Lowest z over capsule, sphere, box and ellipsoid geoms."""
    low = np.inf
    for g in geoms:
        rot_z = data.geom_xmat[g].reshape(3, 3)[2]
        size = model.geom_size[g]
        kind = model.geom_type[g]
        if kind == mujoco.mjtGeom.mjGEOM_CAPSULE:
            reach = size[0] + size[1] * abs(rot_z[2])
        elif kind == mujoco.mjtGeom.mjGEOM_SPHERE:
            reach = size[0]
        elif kind == mujoco.mjtGeom.mjGEOM_BOX:
            reach = np.abs(rot_z) @ size
        else:
            reach = np.sqrt((rot_z**2) @ (size**2))
        low = min(low, data.geom_xpos[g][2] - reach)
    return float(low)


def _solved(hm: HumanoidModel) -> StandPose:
    model = hm.model
    data = mujoco.MjData(model)
    quat = _upright_quat(hm)
    body = lambda name: model.body(f"walker/{name}").id  # noqa: E731
    qpos = data.qpos.copy()
    qpos[hm.root_qpos_adr : hm.root_qpos_adr + 3] = hm.walker.upright_pose.xpos
    qpos[hm.root_qpos_adr + 3 : hm.root_qpos_adr + 7] = quat

    for side, lateral in (("l", 1.0), ("r", -1.0)):
        joint_ids = [model.joint(f"walker/{side}{j}").id for j in LEG_JOINTS + ARM_JOINTS]
        adr = model.jnt_qposadr[joint_ids]
        low, high = model.jnt_range[joint_ids].T
        foot_geoms = np.flatnonzero(np.isin(model.geom_bodyid, [body(side + "foot"), body(side + "toes")]))

        # bound per side: least_squares calls it within this iteration only
        def residual(x, adr=adr, side=side, foot_geoms=foot_geoms, lateral=lateral):
            data.qpos[:] = qpos
            data.qpos[adr] = x
            mujoco.mj_kinematics(model, data)
            hip, foot, toes = (data.xpos[body(side + b)] for b in ("femur", "foot", "toes"))
            shoulder, hand = data.xpos[body(side + "humerus")], data.xpos[body(side + "hand")]
            sole = np.array([_lowest_point(model, data, [g]) for g in foot_geoms])
            arm = hand - shoulder
            arm_goal = np.array([0.0, 0.1 * lateral, -1.0]) * np.linalg.norm(arm) / np.sqrt(1.01)
            return np.concatenate(
                [
                    3 * (foot[:2] - [hip[0], FOOT_LATERAL * lateral]),  # foot under the hip
                    5 * (sole - sole.mean()),  # sole flat
                    [2 * (toes[1] - foot[1])],  # toes straight ahead
                    2 * (arm - arm_goal),  # arm hanging
                    0.03 * x,  # otherwise stay near zero
                ]
            )

        x0 = np.clip(0.0, low + 1e-6, high - 1e-6)
        qpos[adr] = least_squares(residual, x0, bounds=(low, high)).x

    data.qpos[:] = qpos
    mujoco.mj_kinematics(model, data)
    feet = np.flatnonzero(hm.foot_geom_side >= 0)
    height = float(qpos[hm.root_qpos_adr + 2] - _lowest_point(model, data, feet))
    return StandPose(qpos[hm.joint_qpos_adr].copy(), height, quat, "solved")
