"""Thesis Table 8.1: maximum |joint torque| [N m] and |joint speed| [rad/s] of the leg joints.

Each position actuator of the V2020 walker drives the hinge joint of the same name, so its
force (times its gear, 1) is that joint's torque. Maxima are taken over every step of the
given episodes (the thesis: forward walking), sampled at the control rate.
"""

from __future__ import annotations

import numpy as np

from footsteps.rollouts.rollout import EpisodeTrace

# (column label, joint name without the side letter), in the thesis's column order.
TABLE_JOINTS = (
    ("femur rx", "femurrx"),
    ("femur ry", "femurry"),
    ("femur rz", "femurrz"),
    ("tibia rx", "tibiarx"),
    ("foot rx", "footrx"),
    ("foot rz", "footrz"),
    ("toes rx", "toesrx"),
)
LEGS = (("Left", "l"), ("Right", "r"))
QUANTITIES = (("torque", "Max Joint Torques [Nm]"), ("speed", "Max Joint Velocities [rad/s]"))


def joint_extremes(traces: list[EpisodeTrace], actuator_names: list[str]) -> dict[str, dict[str, dict[str, float]]]:
    """{"torque"|"speed": {"Left"|"Right": {column label: max |value|}}}; the traces' joint
    columns are in `actuator_names` order (FootstepEnv.actuator_names)."""
    if not traces:
        raise ValueError("no episodes for Table 8.1")
    torque = np.abs(np.concatenate([t.joint_torque for t in traces])).max(axis=0)
    speed = np.abs(np.concatenate([t.joint_speed for t in traces])).max(axis=0)
    table: dict[str, dict[str, dict[str, float]]] = {}
    for quantity, values in (("torque", torque), ("speed", speed)):
        table[quantity] = {}
        for leg, prefix in LEGS:
            table[quantity][leg] = {}
            for label, joint in TABLE_JOINTS:
                name = prefix + joint
                if name not in actuator_names:
                    raise KeyError(f"the walker has no actuator {name} (actuators: {actuator_names})")
                table[quantity][leg][label] = float(values[actuator_names.index(name)])
    return table


def table_rows(table: dict, label: str | None = None) -> list[dict]:
    """Flat rows (quantity, [label,] leg, one column per joint) for CSV and wandb.Table."""
    rows = []
    for quantity, _title in QUANTITIES:
        for leg, _ in LEGS:
            row = {"quantity": quantity}
            if label is not None:
                row["low_level_policy"] = label
            row["leg"] = leg
            row.update(table[quantity][leg])
            rows.append(row)
    return rows
