"""How a checkpoint's deterministic policy ends its episodes, per walking mode.

Rolls the policy out as the evaluation does (footsteps.rollouts.deterministic_episodes: the
Gaussian's or TanhNormal's mean, no balance assist, the run's own config) and prints per episode:
its length and footsteps reached, how far the root moved along the plan's direction (the mean
step of a foot) by the end, the largest foot displacement along it, the fraction of steps with a
foot off the ground, and the mean of each reward term. It tells a policy that lifts its feet but
falls back (root moving backward) from one that leans onto its targets (root far ahead, feet
still); docs/learning.md, seventh session.

    python benchmarks/fall_diagnosis.py runs/.../checkpoints/checkpoint.pt --modes forward standing
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))


def along_plan(trace) -> tuple[float, float]:
    """(root displacement, largest foot displacement) along the plan's direction, m: the mean
    step of each foot from one of its footsteps to its next (footsteps alternate feet)."""
    direction = (trace.plan_xy[2:] - trace.plan_xy[:-2]).mean(axis=0)
    norm = float(np.linalg.norm(direction))
    if norm < 1e-3:  # a standing plan goes nowhere
        return float("nan"), float("nan")
    direction = direction / norm
    root = float((trace.root_xy[-1] - trace.root_xy[0]) @ direction)
    feet = float(np.max(np.abs((trace.foot_xy[-1] - trace.foot_xy[0]) @ direction)))
    return root, feet


def diagnose(checkpoint: str, mode: str, episodes: int, seed: int) -> dict:
    from footsteps.checkpoint import load_checkpoint
    from footsteps.evaluation.runs import config_from_dict
    from footsteps.learners import make_policy
    from footsteps.rollouts.env import make_env
    from footsteps.rollouts.modes import mode_config
    from footsteps.rollouts.rollout import deterministic_episodes

    state = load_checkpoint(checkpoint)
    cfg, frames = mode_config(config_from_dict(state["config"], checkpoint), mode, episodes, None)
    env = make_env(cfg, seed=seed)
    try:
        env.base_env.set_progress(frames=frames)
        policy = make_policy(cfg, env)
        policy.load_state_dict(state["policy"])
        policy.eval()
        traces = deterministic_episodes(env, policy, episodes, mode, cfg.env.termination.max_steps)
    finally:
        env.close()
    moved = [along_plan(t) for t in traces]
    row = {
        "mode": mode,
        "length": [t.length for t in traces],
        "footsteps_reached": [t.footsteps_reached for t in traces],
        "root_along_plan": [round(m[0], 3) for m in moved],
        "max_foot_along_plan": [round(m[1], 3) for m in moved],
        "foot_off_ground": [round(float((~t.foot_contact).any(axis=1).mean()), 3) for t in traces],
        "terms": {
            k: round(float(np.mean([t.reward_terms[k].mean() for t in traces])), 3) for k in traces[0].reward_terms
        },
    }
    print(f"{mode}: {episodes} episodes of {checkpoint} ({state['frames']} frames)")
    for key in ("length", "footsteps_reached", "root_along_plan", "max_foot_along_plan", "foot_off_ground", "terms"):
        print(f"  {key:20s} {row[key]}")
    return row


def main(argv=None) -> list[dict]:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("checkpoint")
    p.add_argument("--modes", nargs="+", default=["forward"])
    p.add_argument("--episodes", type=int, default=8)
    p.add_argument("--seed", type=int, default=123)
    args = p.parse_args(argv)
    torch.set_num_threads(1)
    return [diagnose(args.checkpoint, mode, args.episodes, args.seed) for mode in args.modes]


if __name__ == "__main__":
    main()
