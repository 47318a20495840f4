"""How far a SAC checkpoint's critics are from the returns its policy earns.

Rolls the checkpoint's policy out (sampled and deterministic) from fresh episode starts of the
run's own config and compares the critics' Q(s0, a0) with the discounted return each episode
actually got from s0 (Monte Carlo, gamma of the run), and prints the mean reward terms of the
rollout. A ratio well above 1 is value overestimation: the critics believe in a future the
policy does not reach (the fifth session found 68.6 against 19-24, docs/learning.md).

    python benchmarks/sac_value_check.py runs/.../checkpoints/checkpoint.pt [--envs 16] [--steps 400]
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

import torch  # noqa: E402


def discounted_first_episode(reward: torch.Tensor, done: torch.Tensor, gamma: float) -> torch.Tensor:
    """[envs] discounted return of each env's first episode of a [envs, T] rollout."""
    total = torch.zeros(reward.shape[0])
    discount = torch.ones(reward.shape[0])
    alive = torch.ones(reward.shape[0], dtype=torch.bool)
    for t in range(reward.shape[1]):
        total += alive * discount * reward[:, t]
        discount *= gamma
        alive &= ~done[:, t]
    return total


def first_episode_length(done: torch.Tensor) -> torch.Tensor:
    """[envs] length of each env's first episode of a [envs, T] rollout (T where none ended)."""
    ended = done.any(dim=1)
    first = done.float().argmax(dim=1) + 1
    return torch.where(ended, first, torch.full_like(first, done.shape[1]))


def critic_values(learner, td) -> list[float]:
    """Q(s, a) of each critic of the learner's loss, averaged over `td`."""
    loss = learner.loss
    values = []
    for i in range(learner.algo.num_critics):
        with loss.qvalue_network_params[i].to_module(loss.qvalue_network):
            values.append(float(loss.qvalue_network(td.clone())["state_action_value"].mean()))
    return values


def main(argv=None) -> list[dict]:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("checkpoint", type=Path)
    parser.add_argument("--envs", type=int, default=16)
    parser.add_argument("--steps", type=int, default=400, help="rollout length (the first episode's return)")
    parser.add_argument("--seed", type=int, default=7)
    args = parser.parse_args(argv)

    from torchrl.envs.utils import ExplorationType, set_exploration_type

    from footsteps.checkpoint import checkpoint_entry, load_checkpoint
    from footsteps.evaluation.runs import config_from_dict
    from footsteps.learners import make_learner
    from footsteps.rollouts.env import make_env

    torch.set_num_threads(1)
    state = load_checkpoint(args.checkpoint)
    cfg = config_from_dict(state["config"], args.checkpoint)
    if cfg.algo.name != "sac":
        raise SystemExit(f"{args.checkpoint} is a checkpoint of algo={cfg.algo.name}, not sac")
    cfg.env = dataclasses.replace(cfg.env, num_envs=args.envs, num_threads=1)
    env = make_env(cfg, seed=args.seed)
    rows = []
    try:
        learner = make_learner(cfg, env)
        learner.policy.load_state_dict(state["policy"])
        learner.loss.load_state_dict(checkpoint_entry(state, args.checkpoint, "learner", "loss", kind=dict))
        print(f"{args.checkpoint}: {state['frames']:,} frames, gamma {cfg.algo.gamma}")
        for mode in (ExplorationType.RANDOM, ExplorationType.DETERMINISTIC):
            env.set_seed(args.seed)
            with set_exploration_type(mode), torch.no_grad():
                rollout = env.rollout(args.steps, learner.policy, break_when_any_done=False)
                reward, done = rollout["next", "reward"][..., 0], rollout["next", "done"][..., 0]
                returns = discounted_first_episode(reward, done, cfg.algo.gamma)
                q = critic_values(learner, rollout[:, 0].select("observation", "action"))
            terms = {k: round(float(v.mean()), 3) for k, v in rollout["next", "reward_terms"].items()}
            row = {
                "mode": mode.name.lower(),
                "return": float(returns.mean()),
                "q": q,
                "ratio": sum(q) / len(q) / max(float(returns.mean()), 1e-9),
                "terms": terms,
                "action_abs": float(rollout["action"].abs().mean()),
                "length": float(first_episode_length(done).float().mean()),
                "fell": float((rollout["next", "terminated"][..., 0].cumsum(1) > 0)[:, -1].float().mean()),
            }
            rows.append(row)
            print(
                f"  {row['mode']:13s} return from s0 {row['return']:7.2f}  Q(s0, a0) "
                f"{', '.join(f'{v:.2f}' for v in q)}  ratio {row['ratio']:.2f}  |action| "
                f"{row['action_abs']:.2f}  first episode: length {row['length']:.1f}, fell "
                f"{row['fell']:.2f}\n  {'':13s} reward terms {terms}"
            )
    finally:
        env.close()
    return rows


if __name__ == "__main__":
    main()
