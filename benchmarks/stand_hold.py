"""How long does a constant stand-pose target keep the humanoid up? (docs/learning.md)

Holds, on standing plans with the default spawn randomization, either the gravity-compensated
stand targets (what a zero action means under arch.action_offset=stand) or the stand pose's own
joint angles as targets, and prints the steps up per episode and the largest joint drift from
the pose after 20 control steps.

    python benchmarks/stand_hold.py --envs 16 --steps 300
"""

from __future__ import annotations

import argparse

import numpy as np
import torch

from footsteps.envs.config import EnvConfig, TaskConfig
from footsteps.envs.factory import make_env
from footsteps.task.planner import PlannerConfig


def own_angle_targets(base) -> np.ndarray:
    low, high = base.hm.joint_range.T
    angles = np.clip(base.stand.joints, low, high)
    return (2 * angles - (high + low)) / (high - low)


def hold(num_envs: int, steps: int, targets: str, seed: int) -> tuple[list[int], float]:
    task = TaskConfig(planner=PlannerConfig(mode_probs={"standing": 1.0}))
    env = make_env(EnvConfig(num_envs=num_envs, num_threads=1), task, seed=seed)
    try:
        base = env.base_env
        action = base.stand_targets() if targets == "compensated" else own_angle_targets(base)
        action = torch.as_tensor(np.tile(action, (num_envs, 1)), dtype=torch.float32)
        td = env.reset()
        start = np.array([d.qpos[base.hm.joint_qpos_adr] for d in base.physics.datas])
        running, ended, drift = np.zeros(num_envs, int), [], float("nan")
        for t in range(steps):
            td["action"] = action
            out, td = env.step_and_maybe_reset(td)
            if t == 19:
                now = np.array([d.qpos[base.hm.joint_qpos_adr] for d in base.physics.datas])
                drift = float(np.abs(now - start).max(axis=1).mean())
            done = out["next", "done"].squeeze(-1).numpy()
            running += 1
            ended += running[done].tolist()
            running[done] = 0
        return ended, drift
    finally:
        env.close()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--envs", type=int, default=16)
    parser.add_argument("--steps", type=int, default=300)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    for targets in ("compensated", "own-angles"):
        ended, drift = hold(args.envs, args.steps, targets, args.seed)
        print(f"{targets:12s} episodes {len(ended):4d}  steps up mean {np.mean(ended):6.1f} "
              f"(min {min(ended)}, max {max(ended)})  largest joint drift after 20 steps {drift:.3f} rad")


if __name__ == "__main__":
    main()
