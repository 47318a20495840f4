"""Collection frames/s: collector=multiprocess with 1 and 2 worker processes beside collector=single.

All contenders are built first and then measured in interleaved rounds in the same run (a shared
machine's background load then slows them alike), each round collecting --batches batches per
contender with a freshly initialized policy (smoke-sized MLP, observation normalization at its
initial statistics) - collection only, no PPO update. Rows:

  single  N envs          collector=single: one batched env of N simulations in this process,
                          MuJoCo on all cores (env.num_threads = cores)
  single  W*N envs        the same with as many simulations as the largest multiprocess row
  multiprocess W x N      collector=multiprocess, W worker processes (--workers, default 1,2)
                          with N simulations and cores // W MuJoCo threads each

frames/s = frames collected / wall time of the batches (median over rounds, with min and max).
Worker start-up (spawned processes import torch and build their env: seconds) is not in the
rate; it is printed apart.

    python benchmarks/collector_throughput.py                 # ~1.5 min on 2 cores
    python benchmarks/collector_throughput.py --workers 1,2,4,8 --num-envs 32   # a bigger node
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
import warnings

warnings.filterwarnings("ignore")

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if ROOT not in sys.path:
    sys.path.insert(0, ROOT)


def make_config(num_envs: int, workers: int, steps: int, collector: str, threads: int):
    from hydra import compose, initialize_config_dir
    from omegaconf import OmegaConf

    from footsteps.config import register_configs

    register_configs()
    overrides = [
        "experiment=smoke",
        "logger=none",
        f"collector={collector}",
        f"env.num_envs={num_envs}",
        f"env.num_threads={threads}",
        f"algo.frames_per_batch={num_envs * workers * steps}",
        f"algo.minibatch_size={num_envs * workers * steps}",
    ]
    if collector != "single":
        overrides.append(f"collector.num_workers={workers}")
    with initialize_config_dir(config_dir=os.path.join(ROOT, "conf"), version_base="1.3"):
        return OmegaConf.to_object(compose("config", overrides=overrides))


class Contender:
    def __init__(self, name: str, cfg):
        from footsteps.learners import make_policy
        from footsteps.rollouts.env import make_env
        from footsteps.training.collectors import make_collector

        self.name, self.cfg = name, cfg
        start = time.perf_counter()
        self.env = make_env(cfg, seed=0)
        self.actor = make_policy(cfg, self.env)
        self.collector = make_collector(cfg, self.env, self.actor, total_frames=-1)
        self.batches = iter(self.collector)
        next(self.batches)  # workers started, envs built, first batch (warm-up)
        self.startup_s = time.perf_counter() - start
        self.rates: list[float] = []

    def run(self, batches: int) -> None:
        frames, start = 0, time.perf_counter()
        for _ in range(batches):
            frames += next(self.batches).numel()
        self.rates.append(frames / (time.perf_counter() - start))

    def close(self) -> None:
        self.collector.shutdown()
        if not self.env.is_closed:
            self.env.close()


def main() -> None:
    import torch

    from footsteps.training.collectors import available_cores

    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--num-envs", type=int, default=16, help="simulations per env (per worker)")
    parser.add_argument("--steps", type=int, default=32, help="time steps per worker per batch")
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--batches", type=int, default=2, help="batches per contender per round")
    parser.add_argument("--workers", default="1,2", help="worker counts of the multiprocess rows")
    args = parser.parse_args()
    workers = sorted({int(w) for w in args.workers.split(",")})

    cores = available_cores()
    torch.set_num_threads(1)  # the policy is tiny; the cores go to the physics
    n, steps = args.num_envs, args.steps
    print(
        f"cores={cores} load={os.getloadavg()[0]:.2f} torch={torch.__version__} "
        f"num_envs/worker={n} steps/worker/batch={steps}",
        flush=True,
    )
    specs = [(f"single        {n} envs", make_config(n, 1, steps, "single", cores))]
    if max(workers) > 1:
        m = max(workers) * n
        specs.append((f"single        {m} envs", make_config(m, 1, steps, "single", cores)))
    specs += [(f"multiprocess  {w} x {n} envs", make_config(n, w, steps, "multiprocess", cores)) for w in workers]
    contenders = []
    try:
        for name, cfg in specs:
            contenders.append(Contender(name, cfg))
            print(f"  built {name.strip():28s} in {contenders[-1].startup_s:5.1f} s", flush=True)
        for r in range(args.rounds):
            for c in contenders if r % 2 == 0 else reversed(contenders):
                c.run(args.batches)
            print(f"  round {r + 1}/{args.rounds} done", flush=True)
    finally:
        for c in contenders:
            c.close()

    base = statistics.median(contenders[0].rates)
    print(f"\n{'collector':32s} {'frames/s':>10s} {'min':>8s} {'max':>8s} {'vs single N':>12s}")
    for c in contenders:
        med = statistics.median(c.rates)
        print(f"{c.name:32s} {med:10.0f} {min(c.rates):8.0f} {max(c.rates):8.0f} {med / base:11.2f}x")

    def short(name: str) -> str:
        return " ".join(name.split())

    mp = [c for c in contenders if c.name.startswith("multiprocess")]
    one = statistics.median(mp[0].rates)
    for c in mp[1:]:
        print(f"\n{short(c.name)} / {short(mp[0].name)}: {statistics.median(c.rates) / one:.2f}x", end="")
    print(f"\non {cores} cores (load average now {os.getloadavg()[0]:.2f})")
    print(
        "Expected scaling: in process, MuJoCo already steps the simulations on all cores (it\n"
        "releases the GIL), but the per-step Python work (task logic, rewards, observations,\n"
        "resets, the policy, TorchRL's bookkeeping) runs on one core. Worker processes run that\n"
        "part in parallel too, so frames/s grows about linearly with workers while each has a\n"
        "core of its own (W <= cores), less the per-batch transfer to the trainer; beyond the\n"
        "core count it flattens. On 2 cores the ceiling is 2x one worker; on a 32-core node\n"
        "with 8 workers x 4 threads expect several times the in-process rate."
    )


if __name__ == "__main__":
    main()
