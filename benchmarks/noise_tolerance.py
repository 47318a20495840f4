"""How much exploration noise a checkpoint's policy stands: its mean action plus white Gaussian
noise of each given std (in the policy's action units, clipped to the action box as the env
clips PPO's samples), per walking mode, on the evaluation's spawns and plans.

It asks whether a learner's training noise leaves room for the task at all: PPO's
`experiment=fast` explores with a fixed std of 0.15 in every one of the 56 action dimensions,
and a policy that balances only without that noise cannot be found by maximizing the return of
the noisy one (docs/learning.md, twelfth session).

    python benchmarks/noise_tolerance.py docs/learning/session11/sac-forward-s0-1.5m-checkpoint.pt \
        --noise 0 0.05 0.1 0.15 --modes standing --episodes 16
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


class NoisyMean(torch.nn.Module):
    """The policy's mean action plus N(0, std^2) per dimension, clipped to [low, high]."""

    def __init__(self, policy, std: float, low: torch.Tensor, high: torch.Tensor, seed: int):
        super().__init__()
        self.policy, self.std, self.low, self.high = policy, float(std), low, high
        self.generator = torch.Generator().manual_seed(seed)

    def forward(self, td):
        td = self.policy(td)
        action = td.get("action")
        noise = torch.randn(action.shape, generator=self.generator, dtype=action.dtype) * self.std
        td.set("action", torch.maximum(torch.minimum(action + noise, self.high), self.low))
        return td


def tolerance(checkpoint: str, mode: str, stds: list[float], episodes: int, seed: int) -> list[dict]:
    from footsteps.checkpoint import load_checkpoint
    from footsteps.evaluation.runs import config_from_dict
    from footsteps.learners import make_policy
    from footsteps.rollouts.env import make_env
    from footsteps.rollouts.modes import mode_config
    from footsteps.rollouts.rollout import deterministic_episodes

    state = load_checkpoint(checkpoint)
    cfg, frames = mode_config(config_from_dict(state["config"], checkpoint), mode, episodes, None)
    rows = []
    for std in stds:
        env = make_env(cfg, seed=seed)  # the same spawns and plans for every std
        try:
            env.base_env.set_progress(frames=frames)
            policy = make_policy(cfg, env)
            policy.load_state_dict(state["policy"])
            policy.eval()
            spec = env.action_spec
            noisy = NoisyMean(policy, std, spec.space.low, spec.space.high, seed)
            traces = deterministic_episodes(env, noisy, episodes, mode, cfg.env.termination.max_steps)
        finally:
            env.close()
        lengths = np.array([t.length for t in traces], dtype=float)
        falls = np.array([t.terminated for t in traces], dtype=float)
        rows.append(
            {
                "mode": mode,
                "std": std,
                "episode_length": float(lengths.mean()),
                "min": float(lengths.min()),
                "max": float(lengths.max()),
                "fall_rate": float(falls.mean()),
                "footsteps_reached": float(np.mean([t.footsteps_reached for t in traces])),
            }
        )
        row = rows[-1]
        print(
            f"{mode:9s} std {std:5.3f}: length {row['episode_length']:6.1f} ({row['min']:.0f}-{row['max']:.0f}), "
            f"falls {row['fall_rate']:.2f}, footsteps {row['footsteps_reached']:.2f}",
            flush=True,
        )
    return rows


def main(argv=None) -> list[dict]:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("checkpoint")
    parser.add_argument("--noise", type=float, nargs="+", default=[0.0, 0.05, 0.1, 0.15])
    parser.add_argument("--modes", nargs="+", default=["standing"])
    parser.add_argument("--episodes", type=int, default=16)
    parser.add_argument("--seed", type=int, default=10_000)
    args = parser.parse_args(argv)
    if any(s < 0 for s in args.noise):
        parser.error("--noise takes stds >= 0")
    rows = []
    for mode in args.modes:
        rows += tolerance(args.checkpoint, mode, args.noise, args.episodes, args.seed)
    return rows


if __name__ == "__main__":
    main()
