"""The env's published task state: the ("task", name) entries of every reset and step output.

This is the contract evaluation, rendering, training metrics and any other physics backend read
instead of the env's attributes: everything a metric of the thesis needs is in the tensordict,
so `env.rollout(...)` output alone is enough (tests/test_task_state.py rebuilds Table 8.1 and
Fig 8.3 from it). The reward terms are evaluated on these same tensors (plus the action and
torque history, which only they need), so a reward and the state it scored are published
together. In a rollout, the root entries hold the state the step started from and the
("next", "task", ...) entries the state after it.

All entries describe the state *after* the step (or the reset) that wrote them; world frame,
SI units, float32 unless noted; N is the batch (num_envs), S the plan length.
"""

from __future__ import annotations

import torch
from torchrl.data import Bounded, Categorical, Composite, Unbounded

from footsteps.task.planner import PLAN_MODES

# name -> (shape after [N], dtype, meaning)
TASK_STATE: dict[str, tuple[tuple[int, ...], torch.dtype, str]] = {
    "foot_force": ((2,), torch.float32, "(left, right) foot + toes touch sensor force, N"),
    "foot_speed": ((2,), torch.float32, "(left, right) linear speed of the foot bodies, m/s"),
    "foot_contact": ((2,), torch.bool, "(left, right) a touch sensor of the foot is above threshold"),
    "foot_pos": ((2, 3), torch.float32, "(left, right) sole points: foot body positions, z at the sole"),
    "phase": ((), torch.int64, "phase clock step, 0 .. period - 1"),
    "grf_indicator": ((2,), torch.float32, "phase indicator I(phi) in [-1, 1] for the foot force"),
    "spd_indicator": ((2,), torch.float32, "phase indicator I(phi) in [-1, 1] for the foot speed"),
    "target_1": ((4,), torch.float32, "current target T1 (x, y, z, yaw)"),
    "target_2": ((4,), torch.float32, "next target T2 (x, y, z, yaw); the last footstep repeats"),
    "target_index": ((), torch.int64, "index of T1 in the plan"),
    "plan": (("S", 4), torch.float32, "the episode's footsteps (x, y, z, yaw)"),
    "mode": ((), torch.int64, "the plan's mode, an index into footsteps.task.planner.PLAN_MODES"),
    "ground_z": ((), torch.float32, "height of the lowest foot-ground contact seen so far"),
    "root_pos": ((3,), torch.float32, "root body position"),
    "root_quat": ((4,), torch.float32, "root orientation relative to the upright stand pose (w, x, y, z)"),
    "head_pos": ((3,), torch.float32, "head body position"),
}
# Not task state but needed by Table 8.1: top-level beside dm_control's joints_pos / joints_vel.
JOINTS_TORQUE = "joints_torque"  # [N, 56] torque of each actuated joint (actuator order), N m


def task_state_spec(n: int, plan_length: int, period: int, device) -> Composite:
    specs = {}
    for name, (shape, dtype, _meaning) in TASK_STATE.items():
        shape = (n, *(plan_length if s == "S" else s for s in shape))
        if name == "mode":
            specs[name] = Categorical(len(PLAN_MODES), shape, dtype=dtype, device=device)
        elif name == "phase":
            specs[name] = Categorical(period, shape, dtype=dtype, device=device)
        elif dtype == torch.bool:
            specs[name] = Categorical(2, shape, dtype=dtype, device=device)
        elif name.endswith("indicator"):
            specs[name] = Bounded(-1.0, 1.0, shape, dtype=dtype, device=device)
        else:
            specs[name] = Unbounded(shape, dtype=dtype, device=device)
    return Composite(specs, shape=(n,), device=device)
