"""How long does a constant stand-pose target keep the humanoid up? (docs/learning.md)

Holds, on standing plans with the default spawn randomization, either the gravity-compensated
stand targets (what a zero action means under arch.action_offset=stand) or the stand pose's own
joint angles as targets, and prints the steps up per episode and the largest joint drift from
the pose after 20 control steps. --ankle-feedback KP KD also adds KP * lean + KD * lean rate
to both ankles' (footrx) normalized compensated targets, lean being how far the centre of mass is
ahead of the feet's midpoint [m] in the walker's heading frame: how far a simple balance reflex
gets (docs/learning.md). --assist K D holds the compensated targets with the balance assist at
full strength (task.balance_assist, footsteps/task/balance_assist.py): K N/m, D N s/m.

    python benchmarks/stand_hold.py --envs 16 --steps 300
    python benchmarks/stand_hold.py --ankle-feedback 20 5
    python benchmarks/stand_hold.py --assist 1000 200
"""

from __future__ import annotations

import argparse

import numpy as np
import torch

from footsteps.envs.config import EnvConfig, TaskConfig
from footsteps.envs.factory import make_env
from footsteps.task.balance_assist import BalanceAssist
from footsteps.task.planner import PlannerConfig


def own_angle_targets(base) -> np.ndarray:
    low, high = base.hm.joint_range.T
    angles = np.clip(base.stand.joints, low, high)
    return (2 * angles - (high + low)) / (high - low)


def forward_lean(base) -> np.ndarray:
    """[N] centre of mass ahead of the feet's midpoint, m. The CMU root's z axis points forward."""
    model, lean = base.hm.model, []
    root = model.body("walker/root").id
    feet = [model.body(f"walker/{side}foot").id for side in "lr"]
    for data in base.physics.datas:
        heading = data.xmat[root].reshape(3, 3)[:2, 2]
        offset = data.subtree_com[root][:2] - data.xpos[feet, :2].mean(axis=0)
        lean.append(offset @ heading / np.linalg.norm(heading))
    return np.array(lean)


def hold(
    num_envs: int, steps: int, targets: str, seed: int, feedback=None, assist=(0.0, 0.0)
) -> tuple[list[int], float]:
    always = float("inf")
    task = TaskConfig(
        planner=PlannerConfig(mode_probs={"standing": 1.0}),
        balance_assist=BalanceAssist(*assist, hold_frames=always, end_frames=always),
    )
    env = make_env(EnvConfig(num_envs=num_envs, num_threads=1), task, seed=seed)
    try:
        base = env.base_env
        action = base.stand_targets() if targets == "compensated" else own_angle_targets(base)
        action = np.tile(action, (num_envs, 1))
        model = base.hm.model
        ankles = [
            int(np.flatnonzero(base.hm.joint_qpos_adr == model.joint(f"walker/{s}footrx").qposadr[0])[0]) for s in "lr"
        ]
        td = env.reset()
        previous = forward_lean(base)
        start = np.array([d.qpos[base.hm.joint_qpos_adr] for d in base.physics.datas])
        running, ended, drift = np.zeros(num_envs, int), [], float("nan")
        for t in range(steps):
            command = action.copy()
            if feedback is not None:
                lean = forward_lean(base)
                reflex = feedback[0] * lean + feedback[1] * (lean - previous) / base.cfg.control_timestep
                previous = lean
                command[:, ankles] += reflex[:, None]
            td["action"] = torch.as_tensor(np.clip(command, -1, 1), dtype=torch.float32)
            out, td = env.step_and_maybe_reset(td)
            if t == 19:
                now = np.array([d.qpos[base.hm.joint_qpos_adr] for d in base.physics.datas])
                drift = float(np.abs(now - start).max(axis=1).mean())
            done = out["next", "done"].squeeze(-1).numpy()
            running += 1
            ended += running[done].tolist()
            running[done] = 0
            if feedback is not None and done.any():
                previous[done] = forward_lean(base)[done]
        return ended, drift
    finally:
        env.close()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--envs", type=int, default=16)
    parser.add_argument("--steps", type=int, default=300)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--ankle-feedback", nargs=2, type=float, metavar=("KP", "KD"))
    parser.add_argument("--assist", nargs=2, type=float, metavar=("K", "D"))
    args = parser.parse_args()
    runs = [("own-angles", None, None), ("compensated", None, None)]
    if args.ankle_feedback:
        runs = [("compensated", None, None), ("compensated", tuple(args.ankle_feedback), None)]
    if args.assist:
        runs = [("compensated", None, None), ("compensated", None, tuple(args.assist))]
    for targets, feedback, assist in runs:
        ended, drift = hold(args.envs, args.steps, targets, args.seed, feedback, assist or (0.0, 0.0))
        if feedback is not None:
            targets = f"+ankle {feedback[0]:g}/{feedback[1]:g}"
        if assist is not None:
            targets = f"+assist {assist[0]:g}/{assist[1]:g}"
        ended = ended or [args.steps]
        print(
            f"{targets:12s} episodes {len(ended):4d}  steps up mean {np.mean(ended):6.1f} "
            f"(min {min(ended)}, max {max(ended)})  largest joint drift after 20 steps {drift:.3f} rad"
        )


if __name__ == "__main__":
    main()
