"""The compiled MuJoCo model: dm_control's CMU humanoid V2020 on a floor with stair boxes.

The MJCF is assembled and compiled once through dm_control's composer/mjcf, so the model is
exactly dm_control's (actuators, joint ranges, sensors); afterwards the env steps raw MuJoCo
on one `MjData` per simulation. Everything the batched code needs is resolved here once, as
index arrays, so the hot path does no name look-ups.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
from dm_control import mjcf
from dm_control.locomotion.arenas import floors
from dm_control.locomotion.walkers import cmu_humanoid

from footsteps import quiet_library_warnings

quiet_library_warnings()  # dm_control's import re-enabled every DeprecationWarning

# Observable names of dm_control's CMU humanoid, in the order of thesis Table 5.1.
WALKER_OBSERVABLES = (
    "joints_pos",
    "joints_vel",
    "actuator_activation",
    "body_height",
    "end_effectors_pos",
    "appendages_pos",
    "world_zaxis",
    "orientation",
    "sensors_gyro",
    "sensors_velocimeter",
    "sensors_accelerometer",
    "sensors_torque",
    "sensors_touch",
)

MARKER_RGBA = ((0.9, 0.3, 0.1, 0.6), (0.9, 0.8, 0.1, 0.4))  # T1, T2
BOX_RGBA = (0.55, 0.55, 0.6, 1.0)
HIDDEN_Z = -20.0  # where unused boxes and markers wait


@dataclass(frozen=True)
class HumanoidModel:
    """A compiled model plus the indices the batched env reads from each MjData."""

    model: mujoco.MjModel
    physics: mjcf.Physics  # dm_control's physics of the same model (parity tests, rendering)
    walker: cmu_humanoid.CMUHumanoidPositionControlledV2020
    control_substeps: int
    # State addresses, in dm_control's observable order.
    joint_qpos_adr: np.ndarray  # [56] joints in actuator order
    joint_dof_adr: np.ndarray  # [56]
    joint_range: np.ndarray  # [56, 2]
    root_qpos_adr: int  # free joint: xyz then quaternion wxyz
    root_dof_adr: int
    act_adr: np.ndarray  # [56]
    # Bodies.
    root_body: int
    head_body: int
    end_effector_bodies: np.ndarray  # [4] rradius, lradius, rfoot, lfoot (dm_control order)
    foot_bodies: np.ndarray  # [2] left, right
    # Sensor addresses into sensordata.
    gyro_adr: np.ndarray
    velocimeter_adr: np.ndarray
    accelerometer_adr: np.ndarray
    torque_adr: np.ndarray  # [6]
    touch_adr: np.ndarray  # [10]
    end_effector_adr: np.ndarray  # [12] framepos sensors relative to the root
    foot_touch_adr: np.ndarray  # [2, 2] (left, right) x (foot, toes) touch sensors
    # Geoms.
    walker_geom: np.ndarray  # [ngeom] bool
    foot_geom_side: np.ndarray  # [ngeom] int: 0 left foot, 1 right foot, -1 other
    ground_geom: np.ndarray  # [ngeom] bool: floor and stair boxes
    # Mocap bodies (per-env stair boxes and target markers).
    box_mocap: np.ndarray  # [1 + num_step_boxes]: the platform, then the treads
    marker_mocap: np.ndarray  # [2] T1, T2
    box_half_size: np.ndarray  # [1 + num_step_boxes, 3]
    body_weight: float  # m * g of the walker, N
    touch_threshold: float = 1e-3
    torque_scale: float = 60.0

    @property
    def num_actuators(self) -> int:
        return self.model.nu

    @property
    def num_boxes(self) -> int:
        return len(self.box_mocap)


def _add_mocap_body(worldbody, name: str, **geom):
    body = worldbody.add("body", name=name, mocap=True, pos=(0.0, 0.0, HIDDEN_Z))
    body.add("geom", name=name, **geom)
    return body


def build_humanoid_model(
    physics_timestep: float = 0.005,
    control_timestep: float = 0.03,
    num_step_boxes: int = 20,
    step_box_size: tuple[float, float, float] = (0.3, 1.0, 2.5),
    platform_size: tuple[float, float, float] = (1.0, 1.0, 2.5),
    floor_size: tuple[float, float] = (20.0, 20.0),
    marker_radius: float = 0.1,
) -> HumanoidModel:
    """Compile the walker, floor, stair boxes and target markers once.

    Stairs are mocap boxes, so each env places its own: `num_step_boxes` treads of full size
    `step_box_size` (depth, width, height) and one start platform of `platform_size` for
    descending plans (box 0). A box is placed with its top at the footstep height and the rest
    sunk below the floor (static bodies do not collide with the floor), so one height serves
    every stair height up to it.

    Args:
        physics_timestep: MuJoCo's timestep (option.timestep), s.
        control_timestep: one env step, s; a whole multiple of physics_timestep (control_substeps
            = their ratio).
        num_step_boxes: stair treads (mocap boxes) after the platform; 0: only the platform.
        step_box_size: full (depth, width, height) of each tread, m.
        platform_size: full (depth, width, height) of the start platform (box 0), m.
        floor_size: dm_control Floor's size argument (its half-extents in x, y), m.
        marker_radius: radius of the two target-marker cylinders (T1, T2; visual, no contacts), m.

    Returns:
        A frozen HumanoidModel: the compiled MjModel and dm_control's Physics of it, the
        CMUHumanoidPositionControlledV2020 walker, control_substeps, and the index arrays the
        batched env reads (joint / actuator / sensor addresses, bodies, geom masks, mocap ids of
        the 1 + num_step_boxes boxes and 2 markers, box half-sizes, body weight in N). The
        mocap bodies start hidden at z = HIDDEN_Z.

    Raises:
        ValueError: physics_timestep <= 0, or control_timestep is not a positive whole multiple
            of physics_timestep.
    """
    substeps = control_timestep / physics_timestep if physics_timestep > 0 else 0.0
    if physics_timestep <= 0 or abs(substeps - round(substeps)) > 1e-6 or round(substeps) < 1:
        raise ValueError(
            f"env.control_timestep ({control_timestep}) must be a positive whole multiple of "
            f"env.physics_timestep ({physics_timestep}); e.g. 0.03 and 0.005."
        )
    walker = cmu_humanoid.CMUHumanoidPositionControlledV2020()
    arena = floors.Floor(size=floor_size)
    arena.add_free_entity(walker)
    _ = walker.observables  # building them adds the end-effector framepos sensors
    root = arena.mjcf_model
    root.option.timestep = physics_timestep
    sizes = [platform_size] + [step_box_size] * num_step_boxes
    for i, size in enumerate(sizes):
        half = np.asarray(size, dtype=float) / 2
        _add_mocap_body(root.worldbody, f"stair_box_{i}", type="box", size=half, rgba=BOX_RGBA)
    for i, rgba in enumerate(MARKER_RGBA):
        _add_mocap_body(
            root.worldbody,
            f"target_marker_{i}",
            type="cylinder",
            size=(marker_radius, 0.005),
            rgba=rgba,
            contype=0,
            conaffinity=0,
        )
    physics = mjcf.Physics.from_mjcf_model(root)
    return _index(physics, walker, arena, int(round(substeps)), np.asarray(sizes, dtype=float) / 2)


def _ids(physics, elements) -> np.ndarray:
    return np.atleast_1d(physics.bind(elements).element_id).astype(np.int64)


def _sensor_adr(physics, sensors) -> np.ndarray:
    model = physics.model.ptr
    ids = _ids(physics, sensors)
    return np.concatenate([model.sensor_adr[i] + np.arange(model.sensor_dim[i]) for i in ids])


def _walker_body(physics, walker, name: str) -> int:
    return int(_ids(physics, walker.mjcf_model.find("body", name))[0])


def _foot_touch_adr(physics, sensors) -> np.ndarray:
    """[2, 2] sensordata addresses of the (left, right) x (foot, toes) touch sensors."""
    touch_by_name = {s.name: s for s in sensors.touch}
    foot_touch = [[touch_by_name[f"sensor_touch_{p}{part}"] for part in ("foot", "toes")] for p in "lr"]
    return np.array([_sensor_adr(physics, pair) for pair in foot_touch])


def _geom_masks(physics, walker, arena, box_bodies) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per geom: whether it is the walker's, which foot it belongs to (0 left, 1 right, -1 none),
    and whether it is ground (the floor and the stair boxes)."""
    model = physics.model.ptr
    walker_bodies = _ids(physics, walker.mjcf_model.find_all("body"))
    walker_geom = np.isin(model.geom_bodyid, walker_bodies)
    foot_geom_side = np.full(model.ngeom, -1, dtype=np.int64)
    for side, names in enumerate((("lfoot", "ltoes"), ("rfoot", "rtoes"))):
        for name in names:
            foot_geom_side[np.isin(model.geom_bodyid, [_walker_body(physics, walker, name)])] = side
    ground_geom = np.isin(model.geom_bodyid, box_bodies)
    ground_geom[_ids(physics, arena.ground_geoms)] = True
    return walker_geom, foot_geom_side, ground_geom


def _index(physics, walker, arena, substeps, box_half) -> HumanoidModel:
    model = physics.model.ptr
    joints = walker.observable_joints
    joint_ids = _ids(physics, joints)
    root_joint = mjcf.get_attachment_frame(walker.mjcf_model).freejoint
    root_joint_id = int(_ids(physics, root_joint)[0])
    sensors = walker.mjcf_model.sensor

    body = lambda name: _walker_body(physics, walker, name)  # noqa: E731
    box_bodies = [model.body(f"stair_box_{i}").id for i in range(len(box_half))]
    marker_bodies = [model.body(f"target_marker_{i}").id for i in range(len(MARKER_RGBA))]
    walker_geom, foot_geom_side, ground_geom = _geom_masks(physics, walker, arena, box_bodies)
    mass = float(model.body_subtreemass[body("root")])

    return HumanoidModel(
        model=model,
        physics=physics,
        walker=walker,
        control_substeps=substeps,
        joint_qpos_adr=model.jnt_qposadr[joint_ids].astype(np.int64),
        joint_dof_adr=model.jnt_dofadr[joint_ids].astype(np.int64),
        joint_range=model.jnt_range[joint_ids].copy(),
        root_qpos_adr=int(model.jnt_qposadr[root_joint_id]),
        root_dof_adr=int(model.jnt_dofadr[root_joint_id]),
        act_adr=model.actuator_actadr[_ids(physics, walker.actuators)].astype(np.int64),
        root_body=body("root"),
        head_body=body("head"),
        end_effector_bodies=_ids(physics, walker.end_effectors),
        foot_bodies=np.array([body("lfoot"), body("rfoot")]),
        gyro_adr=_sensor_adr(physics, sensors.gyro),
        velocimeter_adr=_sensor_adr(physics, sensors.velocimeter),
        accelerometer_adr=_sensor_adr(physics, sensors.accelerometer),
        torque_adr=_sensor_adr(physics, sensors.torque),
        touch_adr=_sensor_adr(physics, sensors.touch),
        end_effector_adr=_sensor_adr(physics, walker.end_effectors_pos_sensors),
        foot_touch_adr=_foot_touch_adr(physics, sensors),
        walker_geom=walker_geom,
        foot_geom_side=foot_geom_side,
        ground_geom=ground_geom,
        box_mocap=model.body_mocapid[box_bodies].astype(np.int64),
        marker_mocap=model.body_mocapid[marker_bodies].astype(np.int64),
        box_half_size=box_half,
        body_weight=mass * float(np.linalg.norm(model.opt.gravity)),
    )


def tree_distance(model: mujoco.MjModel, body_a: int, body_b: int) -> int:
    """Edges between two bodies in the kinematic tree (1: parent and child, 2: adjacent but one)."""

    def ancestors(b):
        chain = [b]
        while b != 0:
            b = int(model.body_parentid[b])
            chain.append(b)
        return chain

    up_a, up_b = ancestors(body_a), ancestors(body_b)
    common = next(b for b in up_a if b in up_b)
    return up_a.index(common) + up_b.index(common)
