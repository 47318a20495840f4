"""Throughput of the footstep env against the physics-only limit and dm_control's composer env.

Everything is measured in one run, with random actions uniform in [-1, 1]: the humanoid falls
within a second or so, so every number includes resets. It prints

  (a) control steps/s of our env (the TransformedEnv from `make_env`, stepped through TorchRL's
      `step_and_maybe_reset`, the path a collector uses) for num_envs 1, 8 and 64;
  (b) the physics-only limit: raw `mujoco.mj_step(model, data, substeps)` on the same compiled
      model over a thread pool of the same size (chunks of MjData, as PhysicsBatch does), with
      random controls and fallen envs (root z < 0.6) reset to the standing pose, for 64 envs,
      plus 1 env on one thread as a reference;
  (c) the baseline a user would otherwise write: a composer.Environment with the same walker,
      floor, observables and timesteps, a minimal task that terminates when the root is below
      0.6 m (each reset recompiles the MJCF, composer's default), wrapped by TorchRL's
      DMControlWrapper, 1 env (and TorchRL's ParallelEnv of 2 of them unless --no-parallel);
  (d) the ratios ours@64 / physics@64 (target >= 0.75) and ours@64 / composer (target >= 5),
      and the peak RSS of a fresh process that builds and runs the 64-env env (and 1 env).

The contenders are measured in interleaved rounds (--repeats) of --seconds each, so that
background load on the machine affects them alike; the table gives the median, best and worst
round. The two headline ratios are also measured on their own as back-to-back window pairs in
alternating order (--pairs, --pair-seconds); the median over the pairs cancels most of the load
drift and is what the targets are checked on.

    python benchmarks/env_throughput.py            # ~2-3 min on a 2-core machine
    python benchmarks/env_throughput.py --quick    # ~20 s, rough numbers
    python benchmarks/env_throughput.py --profile  # also cProfile our env at 64 envs

--baseline DIR compares this checkout's env with the same env of another checkout (e.g. a
worktree of main) instead: each runs in a worker process (benchmarks/env_worker.py), and they
take turns, window by window, order alternating, so they never compete for the cores and load
drift hits both alike. It prints both rates and the ratio this / baseline per num_envs, of
wall-clock steps/s and of steps per CPU second (the process's CPU time, all its threads): on a
machine other processes keep busy, the second is the steadier measure of the code's own cost.

    python benchmarks/env_throughput.py --baseline /path/to/main --pairs 12
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import time
import warnings
from concurrent.futures import ThreadPoolExecutor

import numpy as np

warnings.filterwarnings("ignore", message=".*DISPLAY.*")  # glfw, imported by dm_control

from composer_baseline import (  # noqa: E402  (also puts the repository on sys.path)
    FALL_HEIGHT,
    ROOT,
    composer_worker,
    make_composer_torchrl,
    standing_state,
)

CORES = os.cpu_count() or 1


# ---------------------------------------------------------------------------------------------
# Contenders. Each has `run(seconds) -> (control_steps, elapsed_s, episodes_ended)`.
# ---------------------------------------------------------------------------------------------


class TorchRLLoop:
    """Random actions through `step_and_maybe_reset`, as a collector with a random policy."""

    def __init__(self, name: str, env, envs_per_step: int, warmup: int):
        self.name, self.env, self.envs_per_step = name, env, envs_per_step
        self.td = env.reset()
        for _ in range(warmup):
            self._step()

    def _step(self) -> int:
        self.td.set("action", self.env.action_spec.rand())
        out, self.td = self.env.step_and_maybe_reset(self.td)
        return int(out.get(("next", "done")).sum())

    def run(self, seconds: float) -> tuple[int, float, int]:
        steps = episodes = 0
        start = time.perf_counter()
        while True:
            episodes += self._step()
            steps += 1
            elapsed = time.perf_counter() - start
            if elapsed >= seconds:
                return steps * self.envs_per_step, elapsed, episodes

    def close(self) -> None:
        self.env.close()


def make_ours(num_envs: int, threads: int, seed: int = 0, self_collision: bool = True):
    from footsteps.envs.config import EnvConfig, TerminationConfig
    from footsteps.envs.factory import make_env

    cfg = EnvConfig(
        num_envs=num_envs, num_threads=threads, termination=TerminationConfig(self_collision=self_collision)
    )
    return make_env(cfg, seed=seed)


class PhysicsOnly:
    """Raw mj_step x substeps per control step over a thread pool; fallen envs are reset."""

    def __init__(self, name, hm, state, num_envs: int, threads: int, warmup: int, seed: int = 0):
        import mujoco

        self.mujoco = mujoco
        self.name, self.model, self.state = name, hm.model, state
        self.substeps = hm.control_substeps
        self.root_z = hm.root_qpos_adr + 2
        self.datas = [mujoco.MjData(self.model) for _ in range(num_envs)]
        for d in self.datas:
            self._reset(d)
        threads = max(1, min(threads, num_envs))
        bounds = np.linspace(0, num_envs, threads + 1).astype(int)
        self.chunks = [range(a, b) for a, b in zip(bounds[:-1], bounds[1:])]
        self.pool = ThreadPoolExecutor(threads) if threads > 1 else None
        self.rng = np.random.default_rng(seed)
        self.resets = np.zeros(num_envs, dtype=np.int64)
        self.ctrl = None
        for _ in range(warmup):
            self._step()

    def _reset(self, d) -> None:
        mj, s = self.mujoco, self.state
        mj.mj_resetData(self.model, d)
        d.qpos[:] = s["qpos"]
        d.act[:] = s["act"]
        d.ctrl[:] = s["act"]
        d.mocap_pos[:] = s["mocap_pos"]
        d.mocap_quat[:] = s["mocap_quat"]
        mj.mj_forward(self.model, d)

    def _chunk(self, chunk: range) -> None:
        mj_step, model, substeps, z = self.mujoco.mj_step, self.model, self.substeps, self.root_z
        for i in chunk:
            d = self.datas[i]
            d.ctrl[:] = self.ctrl[i]
            mj_step(model, d, substeps)
            if d.qpos[z] < FALL_HEIGHT:
                self._reset(d)
                self.resets[i] += 1

    def _step(self) -> None:
        self.ctrl = self.rng.uniform(-1.0, 1.0, (len(self.datas), self.model.nu))
        if self.pool is None:
            for c in self.chunks:
                self._chunk(c)
        else:
            for f in [self.pool.submit(self._chunk, c) for c in self.chunks]:
                f.result()

    def run(self, seconds: float) -> tuple[int, float, int]:
        steps, before = 0, int(self.resets.sum())
        start = time.perf_counter()
        while True:
            self._step()
            steps += 1
            elapsed = time.perf_counter() - start
            if elapsed >= seconds:
                return steps * len(self.datas), elapsed, int(self.resets.sum()) - before

    def close(self) -> None:
        if self.pool is not None:
            self.pool.shutdown()


# -- the composer baseline --------------------------------------------------------------------


def paired_ratio(a, b, pairs: int, seconds: float) -> list[float]:
    """rate(a) / rate(b) from back-to-back windows, order alternating (ab, ba, ab, ...), so that
    load drifting on the machine hits both sides of each pair alike."""
    ratios = []
    for k in range(pairs):
        order = (a, b) if k % 2 == 0 else (b, a)
        rates = {}
        for c in order:
            steps, elapsed, _ = c.run(seconds)
            rates[id(c)] = steps / elapsed
        ratios.append(rates[id(a)] / rates[id(b)])
    return ratios


def paired_checkouts(baseline: str, num_envs: list[int], threads: int, pairs: int, seconds: float) -> None:
    """This checkout's env against the baseline checkout's, in worker processes taking turns."""
    worker = os.path.join(ROOT, "benchmarks", "env_worker.py")
    checkouts = {"this": ROOT, "baseline": os.path.abspath(baseline)}
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(
        f"paired checkouts: this = {checkouts['this']}, baseline = {checkouts['baseline']}; "
        f"{CORES} cores, {threads} physics threads; {pairs} window pairs x {seconds:g} s, order "
        f"alternating; load average at start {load:.2f} (1 min)"
    )
    header = (
        f"{'num_envs':>8} {'this steps/s':>13} {'baseline':>9} {'this / baseline':>16} "
        f"{'[IQR]':>13} {'per CPU s: this / baseline':>27} {'[IQR]':>13}"
    )
    print(header)
    print("-" * len(header))
    for n in num_envs:
        procs = {}
        for name, path in checkouts.items():
            procs[name] = subprocess.Popen(
                [sys.executable, worker, str(n), str(threads)],
                cwd=path,
                text=True,
                stdin=subprocess.PIPE,
                stdout=subprocess.PIPE,
                env=dict(os.environ, PYTHONPATH=path),
            )
        for name, proc in procs.items():
            ready = proc.stdout.readline().split()
            if not ready or ready[0] != "ready":
                raise RuntimeError(f"the {name} env worker failed to start (num_envs={n})")
            if not ready[1].startswith(checkouts[name]):
                raise RuntimeError(f"the {name} worker imported {ready[1]}, not its checkout's footsteps")
        rates = {name: [] for name in procs}
        ratios, cpu_ratios = [], []
        for k in range(pairs):
            pair, per_cpu = {}, {}
            for name in ("this", "baseline") if k % 2 == 0 else ("baseline", "this"):
                procs[name].stdin.write(f"{seconds}\n")
                procs[name].stdin.flush()
                steps, elapsed, _, cpu = procs[name].stdout.readline().split()
                pair[name] = int(steps) / float(elapsed)
                per_cpu[name] = int(steps) / float(cpu)
                rates[name].append(pair[name])
            ratios.append(pair["this"] / pair["baseline"])
            cpu_ratios.append(per_cpu["this"] / per_cpu["baseline"])
        for proc in procs.values():
            proc.stdin.write("\n")
            proc.stdin.flush()
            proc.wait()
        q1, med, q3 = np.percentile(ratios, [25, 50, 75])
        c1, cmed, c3 = np.percentile(cpu_ratios, [25, 50, 75])
        print(
            f"{n:8d} {statistics.median(rates['this']):13,.0f} "
            f"{statistics.median(rates['baseline']):9,.0f} {med:16.3f} {f'[{q1:.3f}-{q3:.3f}]':>13} "
            f"{cmed:27.3f} {f'[{c1:.3f}-{c3:.3f}]':>13}",
            flush=True,
        )
    if hasattr(os, "getloadavg"):
        print(f"load average at the end {os.getloadavg()[0]:.2f} (1 min; the benchmark adds up to {threads})")


# ---------------------------------------------------------------------------------------------
# Memory (in a fresh process) and profile.
# ---------------------------------------------------------------------------------------------


def _vm(field: str) -> float:
    """VmRSS / VmHWM of this process in MiB (Linux), nan elsewhere."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith(field + ":"):
                    return int(line.split()[1]) / 1024
    except OSError:
        pass
    return float("nan")


def rss_child(num_envs: int, steps: int, threads: int) -> None:
    """Run in a subprocess: peak RSS after imports, after building, after stepping."""
    import torch  # noqa: F401
    import torchrl  # noqa: F401

    from footsteps.envs.factory import make_env  # noqa: F401

    after_imports = _vm("VmHWM")
    env = make_ours(num_envs, threads)
    after_build = _vm("VmHWM")
    loop = TorchRLLoop("", env, num_envs, warmup=0)
    for _ in range(steps):
        loop._step()
    rec = {
        "num_envs": num_envs,
        "steps": steps,
        "imports_hwm_mib": after_imports,
        "build_hwm_mib": after_build,
        "peak_hwm_mib": _vm("VmHWM"),
        "ru_maxrss_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
    }
    print("RSS_JSON " + json.dumps(rec))


def measure_rss(num_envs: int, steps: int, threads: int) -> dict:
    cmd = [
        sys.executable,
        os.path.abspath(__file__),
        "--rss-child",
        str(num_envs),
        "--rss-steps",
        str(steps),
        "--threads",
        str(threads),
    ]
    res = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT)
    for line in res.stdout.splitlines():
        if line.startswith("RSS_JSON "):
            return json.loads(line[len("RSS_JSON ") :])
    raise RuntimeError(f"RSS subprocess failed ({res.returncode}):\n{res.stderr[-2000:]}")


def profile_ours(num_envs: int, threads: int, steps: int, top: int) -> None:
    import cProfile
    import pstats

    loop = TorchRLLoop("", make_ours(num_envs, threads), num_envs, warmup=20)
    prof = cProfile.Profile()
    start = time.perf_counter()
    prof.enable()
    episodes = sum(loop._step() for _ in range(steps))
    prof.disable()
    elapsed = time.perf_counter() - start
    print(
        f"\ncProfile of our env, {num_envs} envs, {steps} steps under the profiler "
        f"({steps * num_envs / elapsed:,.0f} control steps/s profiled, {episodes} episodes)"
    )
    for key in ("cumulative", "tottime"):
        print(f"\n-- top {top} by {key} --")
        pstats.Stats(prof).sort_stats(key).print_stats(top)
    loop.close()


# ---------------------------------------------------------------------------------------------


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--quick", action="store_true", help="~20 s run (short windows, no ParallelEnv, no extra rows)")
    p.add_argument(
        "--seconds", type=float, default=None, help="timed seconds per contender per round (default 2.2, quick 0.4)"
    )
    p.add_argument("--repeats", type=int, default=None, help="interleaved rounds (default 4, quick 2)")
    p.add_argument(
        "--pairs", type=int, default=None, help="back-to-back window pairs per headline ratio (default 8, quick 3)"
    )
    p.add_argument(
        "--pair-seconds", type=float, default=None, help="seconds per window of a pair (default 1.0, quick 0.3)"
    )
    p.add_argument("--warmup", type=int, default=10, help="untimed steps per contender")
    p.add_argument("--threads", type=int, default=CORES, help="physics threads (default: all cores)")
    p.add_argument("--num-envs", type=int, nargs="+", default=[1, 8, 64])
    p.add_argument("--no-parallel", action="store_true", help="skip ParallelEnv(2) of composer envs")
    p.add_argument("--no-rss", action="store_true", help="skip the peak-RSS subprocess")
    p.add_argument(
        "--no-extra",
        action="store_true",
        help="skip the extra rows (ours without self-collision termination, composer without recompiling)",
    )
    p.add_argument("--profile", action="store_true", help="cProfile our env at the largest num_envs")
    p.add_argument("--profile-steps", type=int, default=300)
    p.add_argument(
        "--baseline",
        default=None,
        metavar="DIR",
        help="compare this checkout's env with the checkout DIR's (paired, see above)",
    )
    p.add_argument("--rss-child", type=int, default=None, help=argparse.SUPPRESS)
    p.add_argument("--profile-child", type=int, default=None, help=argparse.SUPPRESS)
    p.add_argument("--rss-steps", type=int, default=300, help=argparse.SUPPRESS)
    args = p.parse_args(argv)

    if args.rss_child is not None:
        rss_child(args.rss_child, args.rss_steps, args.threads)
        return
    if args.profile_child is not None:
        profile_ours(args.profile_child, args.threads, args.profile_steps, top=30)
        return

    if args.baseline is not None:
        pairs = args.pairs if args.pairs is not None else (3 if args.quick else 8)
        seconds = args.pair_seconds if args.pair_seconds is not None else (0.3 if args.quick else 1.0)
        paired_checkouts(args.baseline, args.num_envs, args.threads, pairs, seconds)
        return
    seconds = args.seconds if args.seconds is not None else (0.4 if args.quick else 2.2)
    repeats = args.repeats if args.repeats is not None else (2 if args.quick else 4)
    warmup = 3 if args.quick else args.warmup
    pairs = args.pairs if args.pairs is not None else (3 if args.quick else 8)
    pair_seconds = args.pair_seconds if args.pair_seconds is not None else (0.3 if args.quick else 1.0)
    if args.quick:
        args.no_parallel = args.no_extra = True
    big = max(args.num_envs)
    t_start = time.perf_counter()
    load = os.getloadavg() if hasattr(os, "getloadavg") else (float("nan"),) * 3

    # Peak RSS first, while this process is still small: Linux keeps ru_maxrss across
    # fork + exec, so a child started later would report this process's peak instead.
    rss = None
    if not args.no_rss:
        rss = [measure_rss(big, 50 if args.quick else 300, args.threads)]
        if not args.quick:
            rss.insert(0, measure_rss(1, 300, args.threads))

    import mujoco
    import torch
    import torchrl

    print(
        f"env throughput: {CORES} cores, {args.threads} physics threads, torch {torch.__version__} "
        f"({torch.get_num_threads()} intra-op threads), torchrl {torchrl.__version__}, "
        f"mujoco {mujoco.__version__}"
    )
    print(
        f"load average at start {load[0]:.2f} (1 min): other processes on the machine "
        "slow every row; compare rows of one run, not across runs"
    )
    print(
        f"{repeats} interleaved rounds x {seconds:g} s per contender, {warmup} warm-up steps, then "
        f"{pairs} window pairs x {pair_seconds:g} s per headline ratio; random actions in [-1, 1]"
    )

    hm, state = standing_state()
    contenders = []
    for n in args.num_envs:
        contenders.append(TorchRLLoop(f"ours  num_envs={n}", make_ours(n, args.threads), n, warmup))
    if not args.no_extra:
        contenders.append(
            TorchRLLoop(
                f"  ours num_envs={big}, no self-collision term.",
                make_ours(big, args.threads, self_collision=False),
                big,
                warmup,
            )
        )
    contenders.append(
        PhysicsOnly(f"physics-only  {big} envs, {args.threads} threads", hm, state, big, args.threads, warmup)
    )
    contenders.append(PhysicsOnly("physics-only  1 env, 1 thread", hm, state, 1, 1, warmup))
    contenders.append(TorchRLLoop("composer+DMControlWrapper  1 env", make_composer_torchrl(state), 1, warmup))
    if not args.no_extra:
        contenders.append(
            TorchRLLoop(
                "  same, recompile_mjcf_every_episode=False", make_composer_torchrl(state, recompile=False), 1, warmup
            )
        )

    results = {c.name: [] for c in contenders}
    for _ in range(repeats):
        for c in contenders:
            results[c.name].append(c.run(seconds))
    by_name = {c.name: c for c in contenders}
    ours_c = by_name[f"ours  num_envs={big}"]
    paired = {
        "physics": paired_ratio(
            ours_c, by_name[f"physics-only  {big} envs, {args.threads} threads"], pairs, pair_seconds
        ),
        "composer": paired_ratio(ours_c, by_name["composer+DMControlWrapper  1 env"], pairs, pair_seconds),
    }
    for c in contenders:
        c.close()

    if not args.no_parallel:
        from torchrl.envs import ParallelEnv

        name = "composer ParallelEnv(2)  2 envs"
        penv = ParallelEnv(2, composer_worker, create_env_kwargs={"state": state}, mp_start_method="spawn")
        loop = TorchRLLoop(name, penv, 2, warmup)
        results[name] = [loop.run(seconds) for _ in range(repeats)]
        loop.close()

    # -- table ----------------------------------------------------------------------------------
    def rate(name):
        """(median, best, worst) control steps/s over the rounds."""
        rates = [s / e for s, e, _ in results[name]]
        return statistics.median(rates), max(rates), min(rates)

    print()
    header = (
        f"{'contender':<46} {'median steps/s':>14} {'best':>7} {'worst':>7} {'steps':>7} {'episodes':>8} {'ep.len':>6}"
    )
    print(header)
    print("-" * len(header))
    for name, runs in results.items():
        med, best, worst = rate(name)
        steps = sum(s for s, _, _ in runs)
        eps = sum(e for _, _, e in runs)
        ep_len = f"{steps / eps:6.1f}" if eps else f"{'-':>6}"
        print(f"{name:<46} {med:14,.0f} {best:7,.0f} {worst:7,.0f} {steps:7d} {eps:8d} {ep_len}")
    print(
        "control steps/s over the rounds (median, best, worst); steps and episodes (dones = resets)"
        f"\nare totals over all timed windows; physics-only = physics steps/s / {hm.control_substeps} substeps"
    )

    ours = rate(f"ours  num_envs={big}")
    phys = rate(f"physics-only  {big} envs, {args.threads} threads")
    phys_one = rate("physics-only  1 env, 1 thread")
    comp = rate("composer+DMControlWrapper  1 env")
    ok = lambda r, t: "met" if r >= t else "NOT met"  # noqa: E731
    print(f"\n{'ratio':<40} {'paired':>7} {'[IQR]':>13} {'table':>7}  target (on the paired median)")
    for label, key, table, target in (
        (f"ours@{big} / physics-only@{big}", "physics", ours[0] / phys[0], 0.75),
        (f"ours@{big} / composer 1 env", "composer", ours[0] / comp[0], 5.0),
    ):
        q1, med, q3 = np.percentile(paired[key], [25, 50, 75])
        print(f"{label:<40} {med:7.2f} {f'[{q1:.2f}-{q3:.2f}]':>13} {table:7.2f}  >= {target:g}: {ok(med, target)}")
    pname = "composer ParallelEnv(2)  2 envs"
    if pname in results:
        print(f"{f'ours@{big} / composer ParallelEnv(2)':<40} {'':>7} {'':>13} {ours[0] / rate(pname)[0]:7.2f}")
    print(
        f"{f'physics-only@{big} / physics-only@1':<40} {'':>7} {'':>13} {phys[0] / phys_one[0]:7.2f}"
        f"  (thread scaling over {args.threads} threads)"
    )
    print(
        f"paired: median [quartiles] of {pairs} back-to-back {pair_seconds:g} s window pairs, order "
        "alternating; table: ratio of the table's medians"
    )
    if rss:
        print()
        for r in rss:  # VmHWM of a fresh process; ru_maxrss agrees when nothing leaked in
            print(
                f"peak RSS, fresh process, num_envs={r['num_envs']:<3} ({r['steps']} steps): "
                f"{r['peak_hwm_mib']:7.1f} MiB  (ru_maxrss {r['ru_maxrss_mib']:.1f} MiB; after imports "
                f"{r['imports_hwm_mib']:.1f}, after build {r['build_hwm_mib']:.1f})"
            )
    if hasattr(os, "getloadavg"):
        print(
            f"\nload average at the end {os.getloadavg()[0]:.2f} (1 min; this benchmark itself "
            f"adds up to {args.threads})"
        )
    print(f"total wall time {time.perf_counter() - t_start:.0f} s")

    if args.profile:  # in a fresh process: ParallelEnv changes torch's threads in this one
        sys.stdout.flush()
        subprocess.run(
            [
                sys.executable,
                os.path.abspath(__file__),
                "--profile-child",
                str(big),
                "--profile-steps",
                str(args.profile_steps),
                "--threads",
                str(args.threads),
            ],
            cwd=ROOT,
        )


if __name__ == "__main__":
    main()
