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
      and the peak RSS of a fresh process that builds and runs the 64-env env.

The contenders are measured in interleaved rounds (--repeats) so that background load on the
machine affects them alike; each cell is the median over the rounds, [min-max] beside it.

    python benchmarks/env_throughput.py            # ~2-3 min on a 2-core machine
    python benchmarks/env_throughput.py --quick    # ~20 s, rough numbers
    python benchmarks/env_throughput.py --profile  # also cProfile our env at 64 envs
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

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if ROOT not in sys.path:
    sys.path.insert(0, ROOT)

FALL_HEIGHT = 0.6  # root z (m) below which the physics-only and composer runs reset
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

    cfg = EnvConfig(num_envs=num_envs, num_threads=threads,
                    termination=TerminationConfig(self_collision=self_collision))
    return make_env(cfg, seed=seed)


def standing_state(seed: int = 0):
    """The compiled model of our env and one standing spawn state (qpos, act, mocap) from its reset."""
    from footsteps.envs.config import EnvConfig
    from footsteps.envs.footstep_env import FootstepEnv

    base = FootstepEnv(EnvConfig(num_envs=1, num_threads=1), seed=seed)
    base.reset()
    d = base.physics.datas[0]
    state = {
        "qpos": d.qpos.copy(),
        "act": d.act.copy(),
        "mocap_pos": d.mocap_pos.copy(),
        "mocap_quat": d.mocap_quat.copy(),
    }
    hm = base.hm
    base.close()
    return hm, state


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

WALKER_OBSERVABLES = (
    "joints_pos", "joints_vel", "actuator_activation", "body_height", "end_effectors_pos",
    "appendages_pos", "world_zaxis", "orientation", "sensors_gyro", "sensors_velocimeter",
    "sensors_accelerometer", "sensors_torque", "sensors_touch",
)


def make_composer_task(state: dict | None = None, floor_size=(20.0, 20.0)):
    from dm_control import composer
    from dm_control.locomotion.arenas import floors
    from dm_control.locomotion.walkers import cmu_humanoid

    class FallTask(composer.Task):
        """Stand the walker up; terminate (discount 0) once the root is below FALL_HEIGHT."""

        def __init__(self):
            self._walker = cmu_humanoid.CMUHumanoidPositionControlledV2020()
            self._arena = floors.Floor(size=floor_size)
            self._arena.add_free_entity(self._walker)
            for name in WALKER_OBSERVABLES:
                getattr(self._walker.observables, name).enabled = True
            self.set_timesteps(control_timestep=0.03, physics_timestep=0.005)

        @property
        def root_entity(self):
            return self._arena

        def initialize_episode(self, physics, random_state):
            if state is not None:  # the same standing spawn as our env and the physics-only run
                physics.data.qpos[:] = state["qpos"]
                physics.data.act[:] = state["act"]
                physics.data.ctrl[:] = state["act"]
            else:
                self._walker.reinitialize_pose(physics, random_state)

        def _fallen(self, physics) -> bool:
            return float(physics.bind(self._walker.root_body).xpos[2]) < FALL_HEIGHT

        def get_reward(self, physics):
            return 0.0

        def should_terminate_episode(self, physics):
            return self._fallen(physics)

        def get_discount(self, physics):
            return 0.0 if self._fallen(physics) else 1.0

    return FallTask()


def make_composer_torchrl(state: dict | None = None, recompile: bool = True, seed: int = 0):
    """composer.Environment -> TorchRL. DMControlWrapper's type check only admits
    dm_control.rl.control.Environment, so a composer env needs that check relaxed (a one-line
    subclass, what a user would write); everything else is the stock wrapper."""
    import dm_env
    from dm_control import composer
    from torchrl.envs import DMControlWrapper

    class ComposerWrapper(DMControlWrapper):
        def _check_kwargs(self, kwargs):
            if not isinstance(kwargs.get("env"), dm_env.Environment):
                raise TypeError("env must be a dm_env.Environment")

    env = composer.Environment(
        make_composer_task(state),
        random_state=np.random.RandomState(seed),
        strip_singleton_obs_buffer_dim=True,
        recompile_mjcf_every_episode=recompile,
    )
    if env.physics.model.nq != len(state["qpos"]) or env.physics.model.na != len(state["act"]):
        raise RuntimeError("composer model and our model disagree on the walker's state layout")
    return ComposerWrapper(env=env)


def _parallel_composer_worker(state: dict):  # module level: picklable for ParallelEnv's workers
    return make_composer_torchrl(state)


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
    cmd = [sys.executable, os.path.abspath(__file__), "--rss-child", str(num_envs),
           "--rss-steps", str(steps), "--threads", str(threads)]
    res = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT)
    for line in res.stdout.splitlines():
        if line.startswith("RSS_JSON "):
            return json.loads(line[len("RSS_JSON "):])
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
    print(f"\ncProfile of our env, {num_envs} envs, {steps} steps under the profiler "
          f"({steps * num_envs / elapsed:,.0f} control steps/s profiled, {episodes} episodes)")
    for key in ("cumulative", "tottime"):
        print(f"\n-- top {top} by {key} --")
        pstats.Stats(prof).sort_stats(key).print_stats(top)
    loop.close()


# ---------------------------------------------------------------------------------------------


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--quick", action="store_true", help="~20 s run (short windows, no ParallelEnv)")
    p.add_argument("--seconds", type=float, default=None,
                   help="timed seconds per contender per round (default 7, quick 0.8)")
    p.add_argument("--repeats", type=int, default=None, help="interleaved rounds (default 3, quick 2)")
    p.add_argument("--warmup", type=int, default=10, help="untimed steps per contender")
    p.add_argument("--threads", type=int, default=CORES, help="physics threads (default: all cores)")
    p.add_argument("--num-envs", type=int, nargs="+", default=[1, 8, 64])
    p.add_argument("--no-parallel", action="store_true", help="skip ParallelEnv(2) of composer envs")
    p.add_argument("--no-rss", action="store_true", help="skip the peak-RSS subprocess")
    p.add_argument("--no-extra", action="store_true",
                   help="skip the extra rows (ours without self-collision termination, composer "
                        "without recompiling)")
    p.add_argument("--profile", action="store_true", help="cProfile our env at the largest num_envs")
    p.add_argument("--profile-steps", type=int, default=300)
    p.add_argument("--rss-child", type=int, default=None, help=argparse.SUPPRESS)
    p.add_argument("--rss-steps", type=int, default=300, help=argparse.SUPPRESS)
    args = p.parse_args(argv)

    if args.rss_child is not None:
        rss_child(args.rss_child, args.rss_steps, args.threads)
        return

    seconds = args.seconds if args.seconds is not None else (0.8 if args.quick else 7.0)
    repeats = args.repeats if args.repeats is not None else (2 if args.quick else 3)
    warmup = 3 if args.quick else args.warmup
    if args.quick:
        args.no_parallel = True
    big = max(args.num_envs)
    t_start = time.perf_counter()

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

    print(f"env throughput: {CORES} cores, {args.threads} physics threads, torch {torch.__version__} "
          f"({torch.get_num_threads()} intra-op threads), torchrl {torchrl.__version__}, "
          f"mujoco {mujoco.__version__}")
    print(f"{repeats} interleaved rounds x {seconds:g} s per contender, {warmup} warm-up steps; "
          "random actions in [-1, 1]")

    hm, state = standing_state()
    contenders = []
    for n in args.num_envs:
        contenders.append(TorchRLLoop(f"ours  num_envs={n}", make_ours(n, args.threads), n, warmup))
    if not args.no_extra:
        contenders.append(TorchRLLoop(f"  ours num_envs={big}, no self-collision term.",
                                      make_ours(big, args.threads, self_collision=False), big, warmup))
    contenders.append(PhysicsOnly(f"physics-only  {big} envs, {args.threads} threads", hm, state,
                                  big, args.threads, warmup))
    contenders.append(PhysicsOnly("physics-only  1 env, 1 thread", hm, state, 1, 1, warmup))
    contenders.append(TorchRLLoop("composer+DMControlWrapper  1 env", make_composer_torchrl(state), 1, warmup))
    if not args.no_extra:
        contenders.append(TorchRLLoop("  same, recompile_mjcf_every_episode=False",
                                      make_composer_torchrl(state, recompile=False), 1, warmup))

    results = {c.name: [] for c in contenders}
    for _ in range(repeats):
        for c in contenders:
            results[c.name].append(c.run(seconds))
    for c in contenders:
        c.close()

    if not args.no_parallel:
        from torchrl.envs import ParallelEnv

        name = "composer ParallelEnv(2)  2 envs"
        penv = ParallelEnv(2, _parallel_composer_worker, create_env_kwargs={"state": state},
                           mp_start_method="spawn")
        loop = TorchRLLoop(name, penv, 2, warmup)
        results[name] = [loop.run(seconds) for _ in range(repeats)]
        loop.close()

    # -- table ----------------------------------------------------------------------------------
    def rate(name):
        rates = [s / e for s, e, _ in results[name]]
        return statistics.median(rates), min(rates), max(rates)

    print()
    header = f"{'contender':<46} {'control steps/s':>16} {'[min-max]':>17} {'steps':>8} {'episodes':>9} {'ep. len':>8}"
    print(header)
    print("-" * len(header))
    for name, runs in results.items():
        med, lo, hi = rate(name)
        steps = sum(s for s, _, _ in runs)
        eps = sum(e for _, _, e in runs)
        ep_len = f"{steps / eps:8.1f}" if eps else f"{'-':>8}"
        print(f"{name:<46} {med:16,.0f} {f'[{lo:,.0f}-{hi:,.0f}]':>17} {steps:8d} {eps:9d} {ep_len}")
    print("(steps and episodes are totals over the timed windows; 'episodes' counts dones = resets;"
          f"\n physics-only = physics steps/s / {hm.control_substeps} substeps)")

    ours_big = rate(f"ours  num_envs={big}")[0]
    phys_big = rate(f"physics-only  {big} envs, {args.threads} threads")[0]
    phys_one = rate("physics-only  1 env, 1 thread")[0]
    comp_one = rate("composer+DMControlWrapper  1 env")[0]
    print()
    r1 = ours_big / phys_big
    r2 = ours_big / comp_one
    print(f"ours@{big} / physics-only@{big}:        {r1:6.2f}   (target >= 0.75: {'met' if r1 >= 0.75 else 'NOT met'})")
    print(f"ours@{big} / composer (1 env):        {r2:6.2f}x  (target >= 5x:   {'met' if r2 >= 5 else 'NOT met'})")
    pname = "composer ParallelEnv(2)  2 envs"
    if pname in results:
        print(f"ours@{big} / composer ParallelEnv(2): {ours_big / rate(pname)[0]:6.2f}x")
    print(f"physics-only@{big} / physics-only@1:  {phys_big / phys_one:6.2f}   (thread scaling over {args.threads} threads)")
    if rss:
        print()
        for r in rss:
            print(f"peak RSS, fresh process, num_envs={r['num_envs']:<3} ({r['steps']} steps): "
                  f"{r['peak_hwm_mib']:7.1f} MiB  (ru_maxrss {r['ru_maxrss_mib']:.1f} MiB; after imports "
                  f"{r['imports_hwm_mib']:.1f}, after build {r['build_hwm_mib']:.1f})")
    print(f"\ntotal wall time {time.perf_counter() - t_start:.0f} s")

    if args.profile:
        profile_ours(big, args.threads, args.profile_steps, top=25)


if __name__ == "__main__":
    main()
