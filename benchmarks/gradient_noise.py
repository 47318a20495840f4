"""How much of a PPO batch's policy gradient is signal: the gradient noise scale of a checkpoint.

PPO steps the policy by a fixed trust region per batch (experiment=fast: KL ~0.02-0.03 nats per
4,096 frames). If the batch's gradient is mostly sampling noise, that step is mostly a random
walk, and a policy can stall where the walk's loss balances the signal's gain (every run of
experiment=fast stops at ~100 steps of standing; docs/learning.md). This measures it on the
checkpoint's own policy and critic, with the run's settings:

- `cos`: the cosine between the policy gradients of two consecutive, independent batches of
  `frames_per_batch` frames (1: the same direction every batch; ~0: noise).
- `noise_scale`: McCandlish et al.'s simple noise scale B_noise = tr(Sigma) / |G|^2 (2018, "An
  Empirical Model of Large-Batch Training"), in frames: the batch size at which the gradient's
  noise equals its signal, and beyond which a larger batch stops paying. Two estimates:
  - from the cosine (the steadier one): a batch's gradient is G plus noise of covariance
    Sigma / B, so two independent batches' cosine is about |G|^2 / (|G|^2 + tr(Sigma) / B), and
    B_noise = B (1 / cos - 1) (infinite where the mean cosine is not positive);
  - per batch, from the per-env gradients (one env's `frames_per_batch / num_envs` consecutive
    frames each, episodes of different envs being independent) against the whole batch's, with
    the unbiased pair of McCandlish et al.'s Appendix A; it scatters by up to 10x between
    batches, and is infinite where a batch's signal estimate is not positive.

The gradient is the one PPO's first minibatch step follows over the whole batch: the clipped
objective at ratio 1, -mean(A log pi(a|s)) over the policy's parameters (mean network and
log-std), with the run's GAE and its return scaling, advantages normalized over the batch.

    python benchmarks/gradient_noise.py runs/learning/<time>/fast-s0/checkpoints/checkpoint.pt --batches 4
    python benchmarks/gradient_noise.py <the same> --envs 1024   # batches of 1,024 envs' 64 steps
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import torch

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))


def per_env_gradients(learner, batch) -> torch.Tensor:
    """[num_envs, params]: each env's share of the batch's policy gradient, scaled so that their
    mean is the whole batch's gradient (advantages normalized over the whole batch)."""
    learner._advantages(batch)  # the run's return scaling and GAE, with its critic
    advantage = batch.get("advantage").squeeze(-1)
    advantage = (advantage - advantage.mean()) / advantage.std().clamp_min(1e-8)
    params = [p for p in learner.policy.parameters() if p.requires_grad]
    grads = []
    for env in range(batch.shape[0]):
        part = batch[env]
        log_prob = learner.policy.get_dist(part.select("observation")).log_prob(part.get("action"))
        loss = -(advantage[env] * log_prob).mean()
        grads.append(torch.cat([g.reshape(-1) for g in torch.autograd.grad(loss, params)]))
    return torch.stack(grads)


def cosines_by_param(policy, grad: torch.Tensor, other: torch.Tensor) -> dict[str, float]:
    """The cosine of two flat policy gradients per parameter tensor (its name: value), so that a
    consistent part (the log-std, the output layer) shows beside a noisy one."""
    out, start = {}, 0
    for name, p in policy.named_parameters():
        if not p.requires_grad:
            continue
        a, b = grad[start : start + p.numel()], other[start : start + p.numel()]
        out[name] = float(torch.nn.functional.cosine_similarity(a, b, dim=0))
        start += p.numel()
    return out


def noise_scale_from_cosine(cos: float, batch: int) -> float:
    """B (1/cos - 1): the noise scale at which two independent batches of `batch` frames would
    have this expected cosine (infinite for a cosine <= 0: no signal measurable)."""
    return batch * (1.0 / cos - 1.0) if cos > 0 else float("inf")


def noise_scale(env_grads: torch.Tensor, frames_per_env: int) -> dict[str, float]:
    """McCandlish et al.'s unbiased |G|^2 and tr(Sigma) from gradients at two batch sizes: the
    per-env ones (b frames each) and their mean (B = num_envs * b frames)."""
    n = env_grads.shape[0]
    small, big = frames_per_env, n * frames_per_env
    g_small = float(env_grads.square().sum(-1).mean())
    g_big = float(env_grads.mean(0).square().sum())
    signal = (big * g_big - small * g_small) / (big - small)
    trace = (g_small - g_big) / (1.0 / small - 1.0 / big)
    return {"signal": signal, "trace": trace, "noise_scale": trace / signal if signal > 0 else float("inf")}


def measure(checkpoint: str, batches: int, seed: int, envs: int | None = None, gae_lambda: float | None = None) -> dict:
    from torchrl.envs.utils import ExplorationType, set_exploration_type

    from footsteps.checkpoint import load_checkpoint
    from footsteps.evaluation.runs import config_from_dict
    from footsteps.learners import make_learner
    from footsteps.rollouts.env import make_env
    from footsteps.training.init_from import apply_init_state

    state = load_checkpoint(checkpoint)
    cfg = config_from_dict(state["config"], checkpoint)
    if cfg.algo.name != "ppo":
        raise SystemExit(f"{checkpoint}: a {cfg.algo.name} run; the gradient noise scale here is PPO's")
    steps = cfg.algo.frames_per_batch // cfg.env.num_envs  # each env's steps per batch, as the run's
    if envs is not None:  # a larger (or smaller) batch of the same rollout length
        cfg.env.num_envs = envs
    if gae_lambda is not None:  # GAE's bias-variance trade, on the same policy and critic
        cfg.algo.gae_lambda = gae_lambda
    torch.manual_seed(seed)
    env = make_env(cfg, seed=seed)
    try:
        env.base_env.set_progress(frames=int(state["frames"]))
        learner = make_learner(cfg, env)
        apply_init_state(learner.policy, learner, state, checkpoint)
        with set_exploration_type(ExplorationType.RANDOM), torch.no_grad():
            rollout = env.rollout(steps * (batches + 1), learner.policy, break_when_any_done=False)
    finally:
        env.close()
    # the first batch's worth of steps only brings the episodes off their synchronized start
    chunks = [rollout[:, steps * (i + 1) : steps * (i + 2)] for i in range(batches)]
    rows, previous = [], None
    for i, chunk in enumerate(chunks):
        grads = per_env_gradients(learner, chunk.clone())
        batch_grad = grads.mean(0)
        row = {"batch": i, **noise_scale(grads, steps)}
        if previous is not None:
            row["cos"] = float(torch.nn.functional.cosine_similarity(batch_grad, previous, dim=0))
            row["cos_by_param"] = cosines_by_param(learner.policy, batch_grad, previous)
        previous = batch_grad
        rows.append(row)
        cos = f"  cos to the batch before {row['cos']:+.3f}" if "cos" in row else ""
        print(f"batch {i}: noise scale {row['noise_scale']:10.0f} frames{cos}", flush=True)
    scales = sorted(r["noise_scale"] for r in rows)
    coses = [r["cos"] for r in rows if "cos" in r]
    cos_mean = sum(coses) / len(coses)
    summary = {
        "checkpoint": str(checkpoint),
        "frames": int(state["frames"]) + int(state.get("frames_before", 0)),
        "frames_per_batch": steps * cfg.env.num_envs,
        "gae_lambda": cfg.algo.gae_lambda,
        "noise_scale_from_cos": noise_scale_from_cosine(cos_mean, steps * cfg.env.num_envs),
        "noise_scale_median": scales[len(scales) // 2],
        "cos_mean": cos_mean,
        "cos_by_param_mean": {
            name: sum(r["cos_by_param"][name] for r in rows[1:]) / (len(rows) - 1) for name in rows[1]["cos_by_param"]
        },
        "batches": rows,
    }
    print(
        f"{checkpoint} ({summary['frames']:,} frames, lambda {cfg.algo.gae_lambda}), batches of "
        f"{summary['frames_per_batch']:,} frames: consecutive batches' cos {cos_mean:+.3f}, noise scale "
        f"{summary['noise_scale_from_cos']:,.0f} frames from it (per-env estimates' median "
        f"{summary['noise_scale_median']:,.0f})",
        flush=True,
    )
    for name, cos in summary["cos_by_param_mean"].items():
        print(f"  {name:60s} cos {cos:+.3f}", flush=True)
    return summary


def main(argv=None) -> list[dict]:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("checkpoints", nargs="+")
    parser.add_argument("--batches", type=int, default=4, help="batches of the run's size to measure on")
    parser.add_argument("--seed", type=int, default=10_000)
    parser.add_argument("--gae-lambda", type=float, help="GAE's lambda instead of the run's")
    parser.add_argument(
        "--envs", type=int, help="measure on batches of this many envs (the run's steps each) instead of the run's"
    )
    parser.add_argument("--out", type=Path, help="write the measurements here as JSON")
    args = parser.parse_args(argv)
    if args.batches < 2:
        parser.error("--batches takes 2 or more (the cosine needs a pair)")
    if args.envs is not None and args.envs < 2:
        parser.error("--envs takes 2 or more (the noise scale needs per-env gradients)")
    if args.gae_lambda is not None and not 0.0 <= args.gae_lambda <= 1.0:
        parser.error("--gae-lambda takes a value in [0, 1]")
    results = [measure(path, args.batches, args.seed, args.envs, args.gae_lambda) for path in args.checkpoints]
    if args.out:
        args.out.write_text(json.dumps(results, indent=1))
    return results


if __name__ == "__main__":
    main()
