"""SAC gradient steps/s of footsteps.learners.sac under each speed option, beside the plain-PyTorch
floor (benchmarks/sac_floor.py), in interleaved rounds so that drifting load hits all alike.

Each contender is a SACLearner built by make_learner over the real env (make_env, arch=simple:
observation 243, action 56) at the given overrides, its buffer filled with random transitions;
one timed step = its share of a batch draw (SACLearner.update draws SAMPLE_CHUNK batches at
once) + SACLearner.gradient_step. The floor's step includes no sampling (its batch is fixed),
so the ratio is slightly conservative. `--previous` adds the sac.yaml defaults as they were
before critic_loop.py: TorchRL's own pseudo-vmap loop and one draw per step.

    python benchmarks/sac_update_options.py                     # ~2 min on 2 cores
    python benchmarks/sac_update_options.py --options "sac.yaml (loop, fused)" --previous --rounds 8
    python benchmarks/sac_update_options.py --threads 1 2 --steps 20 --rounds 5
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
import warnings
from pathlib import Path

warnings.filterwarnings("ignore")
ROOT = Path(__file__).resolve().parents[1]
for p in (ROOT, ROOT / "benchmarks"):
    if str(p) not in sys.path:
        sys.path.insert(0, str(p))

import torch  # noqa: E402
from sac_floor import PlainSAC, random_batch  # noqa: E402

OPTIONS = {  # each beside conf/algo/sac.yaml's other values
    "sac.yaml (loop, fused)": [],
    "torch.vmap critics": ["algo.critic_vmap=true"],
    "plain Adam": ["algo.fused_adam=false"],
    "compile": ["algo.compile=true"],
    "policy_delay 2": ["algo.policy_delay=2"],
    "mlp critic": ["algo.critic_type=mlp"],
}


def sac_config(overrides: list[str]):
    from hydra import compose, initialize_config_dir
    from omegaconf import OmegaConf

    from footsteps.config import register_configs

    register_configs()
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
        return OmegaConf.to_object(
            compose(
                "config",
                overrides=[
                    "algo=sac",
                    "experiment=paper",
                    "logger=none",
                    "env.num_envs=1",
                    "algo.buffer_size=100000",
                    *overrides,
                ],
            )
        )


def fill(learner, n: int) -> None:
    from tensordict import TensorDict

    obs = learner.obs_norm.stats.mean.shape[0]
    act = learner.actor_params[-1].shape[0] // 2
    b = random_batch(n, obs, act)
    learner.replay.extend(
        TensorDict(
            {
                "observation": b["observation"],
                "action": b["action"],
                ("next", "observation"): b["next_observation"],
                ("next", "reward"): b["reward"][:, None],
                ("next", "terminated"): b["terminated"][:, None],
                ("next", "done"): b["terminated"][:, None],
            },
            batch_size=[n],
        )
    )


class LearnerStep:
    """One SACLearner gradient step on a batch from its buffer, drawn as SACLearner.update draws
    them (SAMPLE_CHUNK batches at a time); `previous=True`: as before this session's changes,
    TorchRL's own pseudo-vmap loop over the critics and one draw per step."""

    def __init__(self, name, overrides, env_cache, previous: bool = False):
        from footsteps.learners import make_learner
        from footsteps.learners.sac.learner import SAMPLE_CHUNK
        from footsteps.rollouts.env import make_env

        self.name = name
        cfg = sac_config(overrides)
        if "env" not in env_cache:
            env_cache["env"] = make_env(cfg)
        self.learner = make_learner(cfg, env_cache["env"])
        fill(self.learner, 10_000)
        self.sizes = (cfg.algo.batch_size, cfg.algo.hidden_sizes, cfg.algo.critic_hidden_sizes, cfg.algo.num_critics)
        self.layernorm = cfg.algo.critic_type == "layernorm"
        self.chunk, self.batches = (1 if previous else SAMPLE_CHUNK), []
        if previous and self.learner.loss.deactivate_vmap:
            from torchrl.objectives import CrossQLoss, SACLoss

            torchrl_loss = CrossQLoss if isinstance(self.learner.loss, CrossQLoss) else SACLoss
            torchrl_loss._make_vmap(self.learner.loss)  # TorchRL's own pseudo-vmap loop

    def __call__(self):
        if not self.batches:
            self.batches = self.learner.replay.sample_batches(self.chunk)
        self.learner.gradient_step(self.batches.pop())


class FloorStep:
    def __init__(self, sizes, obs=243, act=56, fused=False, layernorm=False):
        batch, hidden, critic_hidden, num = sizes
        self.name = "plain PyTorch floor" + (" LN" if layernorm else "") + (" (fused)" if fused else "")
        self.sac = PlainSAC(obs, act, hidden, critic_hidden, num, fused=fused, layernorm=layernorm)
        self.batch = random_batch(batch, obs, act)

    def __call__(self):
        self.sac.step(self.batch)


def time_steps(fn, steps: int) -> float:
    start = time.perf_counter()
    for _ in range(steps):
        fn()
    return (time.perf_counter() - start) / steps


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--options", nargs="+", default=list(OPTIONS), choices=list(OPTIONS))
    p.add_argument("--threads", nargs="+", type=int, default=[1])
    p.add_argument("--steps", type=int, default=20, help="timed steps per contender per round")
    p.add_argument("--rounds", type=int, default=5)
    p.add_argument("--batch-size", type=int, nargs="+", default=[256])
    p.add_argument(
        "--previous",
        action="store_true",
        help="also time the sac.yaml defaults with TorchRL's pseudo-vmap loop and one draw per step",
    )
    args = p.parse_args(argv)
    print(f"load average at start {os.getloadavg()[0]:.2f}; torch {torch.__version__}")
    env_cache = {}
    for threads in args.threads:
        torch.set_num_threads(threads)
        for bs in args.batch_size:
            contenders = [LearnerStep(n, [*OPTIONS[n], f"algo.batch_size={bs}"], env_cache) for n in args.options]
            if args.previous:
                contenders.append(
                    LearnerStep("previous loop + draws", [f"algo.batch_size={bs}"], env_cache, previous=True)
                )
            contenders += [
                FloorStep(contenders[0].sizes),
                FloorStep(contenders[0].sizes, fused=True),
                FloorStep(contenders[0].sizes, layernorm=True),
                FloorStep(contenders[0].sizes, fused=True, layernorm=True),
            ]
            for c in contenders:  # warm-up (and compilation)
                t = time.perf_counter()
                for _ in range(3):
                    c()
                c.warmup_s = time.perf_counter() - t
            times = {c.name: [] for c in contenders}
            for _ in range(args.rounds):
                for c in contenders:
                    times[c.name].append(time_steps(c, args.steps))
            # the floor of the same critic type (train_throughput.py's: plain Adam, LayerNorm
            # when the critics have it)
            floor_name = "plain PyTorch floor" + (" LN" if contenders[0].layernorm else "")
            floor = statistics.median(times[floor_name])
            print(
                f"\n{threads} thread(s), batch {bs}, actor {contenders[0].sizes[1]}, critics "
                f"{contenders[0].sizes[3]} x {contenders[0].sizes[2]}"
            )
            print(f"ratios against: {floor_name}")
            print(f"{'contender':<24} {'ms/step':>8} {'steps/s':>8} {'floor/ours':>10} {'warm-up s':>9}")
            for c in contenders:
                ms = statistics.median(times[c.name]) * 1e3
                print(f"{c.name:<24} {ms:8.1f} {1e3 / ms:8.1f} {floor * 1e3 / ms:10.2f} {c.warmup_s:9.1f}")
    print(f"\nload average at the end {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
