"""env.backend=warp throughput (issue 11): env control steps/s against physics alone, end-to-end PPO
frames/s, peak GPU memory, with the CPU backend (env.backend=mujoco) as the baseline row.

Rows, all measured in this run on this machine:

  env warp N         FootstepEnv(EnvConfig(num_envs=N, backend="warp")) on --device, stepped with
                     step_and_maybe_reset (the collector's path), actions from action_spec.rand()
                     (the humanoid falls within a second, so resets are part of the number)
  physics-only N     the same env's WarpPhysicsBatch alone: 6 x mjw.step + mjw.forward per
                     control step (a CUDA graph on GPU), ctrl unchanged, no task, no resets
  env mujoco N'      the CPU backend, the same stepping, N' = min(N, --cpu-envs) envs on all cores
  ppo <arch> <backend>  footsteps.training.loop.Trainer.train, unchanged, for --updates updates
                     (the first one, warm-up, not counted): frames / (collection + update time)

GPU memory: torch's peak allocation and the device's used memory (warp allocates outside torch's
allocator) after all rows. On the CPU device these are n/a.

    python benchmarks/gpu_throughput.py                          # a GPU: 1,024 / 4,096 / 8,192 worlds
    python benchmarks/gpu_throughput.py --tiny --device cpu      # seconds on warp's CPU device (the test)

The first warp run compiles MuJoCo Warp's kernels (minutes on 2 cores, cached in ~/.cache/warp).
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
import warnings
from pathlib import Path

warnings.filterwarnings("ignore", message=".*DISPLAY.*")
warnings.filterwarnings("ignore", category=DeprecationWarning)

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

import torch  # noqa: E402


def parse_args(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--device", default="cuda" if torch.cuda.is_available() else "cpu")
    p.add_argument("--worlds", type=int, nargs="+", default=[1024, 4096, 8192])
    p.add_argument("--steps", type=int, default=100, help="control steps per env row")
    p.add_argument("--cpu-envs", type=int, default=64, help="most envs of the CPU baseline row")
    p.add_argument("--archs", nargs="+", default=["simple", "locomotion"])
    p.add_argument("--ppo-worlds", type=int, default=4096)
    p.add_argument("--ppo-steps", type=int, default=16, help="control steps per env per update")
    p.add_argument("--updates", type=int, default=3, help="PPO updates per row (first: warm-up)")
    p.add_argument("--hidden", type=int, default=1024, help="MLP width (3 layers; thesis: 1024)")
    p.add_argument(
        "--algos",
        nargs="+",
        default=["ppo", "sac"],
        choices=["ppo", "sac"],
        help="learners whose end-to-end frames/s are measured (the real Trainer)",
    )
    p.add_argument(
        "--sac-steps",
        type=int,
        default=64,
        help="SAC gradient steps per update (batch 256, 2x256 networks; FastSAC-style "
        "many envs, few steps: utd = steps / frames per update)",
    )
    p.add_argument(
        "--tiny",
        action="store_true",
        help="seconds on a CPU: 2 worlds, 2 steps, 32-wide networks, 1 update of 8 frames",
    )
    args = p.parse_args(argv)
    if args.tiny:
        args.worlds, args.steps, args.cpu_envs = [2], 2, 2
        args.ppo_worlds, args.ppo_steps, args.updates, args.hidden = 2, 4, 1, 32
        args.sac_steps = 2
    return args


def make_env(backend: str, n: int, device: str):
    from footsteps.envs.config import EnvConfig
    from footsteps.envs.factory import make_env as make

    return make(EnvConfig(num_envs=n, backend=backend), seed=0, device=device)


def env_steps_per_s(env, steps: int) -> float:
    td = env.reset()
    td = env.step_and_maybe_reset(td.set("action", env.action_spec.rand()))[1]  # warm-up
    sync(env.device)
    start = time.perf_counter()
    for _ in range(steps):
        td = env.step_and_maybe_reset(td.set("action", env.action_spec.rand()))[1]
    sync(env.device)
    return env.batch_size[0] * steps / (time.perf_counter() - start)


def physics_steps_per_s(physics, steps: int) -> float:
    physics.physics_only(1)  # warm-up (and the CUDA graph capture)
    start = time.perf_counter()
    physics.physics_only(steps)
    return physics.num_envs * steps / (time.perf_counter() - start)


def sync(device) -> None:
    if str(device).startswith("cuda"):
        torch.cuda.synchronize()


def algo_overrides(algo: str, frames: int, args) -> list[str]:
    """The learner's settings of one end-to-end row (frames collected per update)."""
    if algo == "ppo":
        return [
            f"algo.minibatch_size={frames}",
            "algo.target_kl=null",
            f"algo.hidden_sizes=[{','.join([str(args.hidden)] * 3)}]",
        ]
    width = min(args.hidden, 256)
    return [
        "algo=sac",
        "algo.warmup_frames=0",
        f"algo.utd_ratio={args.sac_steps / frames}",
        f"algo.buffer_size={max(frames * args.updates, 256)}",
        f"algo.hidden_sizes=[{width},{width}]",
        f"algo.critic_hidden_sizes=[{width},{width}]",
    ]


def trainer_frames_per_s(algo: str, arch: str, backend: str, n: int, args, folder: Path) -> tuple[float, int]:
    from hydra import compose, initialize_config_dir
    from omegaconf import OmegaConf

    from footsteps.config import register_configs
    from footsteps.training.loop import Trainer

    register_configs()
    frames = n * args.ppo_steps
    overrides = [
        f"arch={arch}",
        "experiment=paper",
        "logger=none",
        "logger.progress_bar=false",
        f"env.backend={backend}",
        f"device={args.device if backend == 'warp' else 'cpu'}",
        f"env.num_envs={n}",
        f"algo.frames_per_batch={frames}",
        f"algo.total_frames={frames * args.updates}",
        *algo_overrides(algo, frames, args),
        "checkpoint_every=1000000",
        "resume=false",
    ]
    if arch != "simple":
        from footsteps.decoders.testing import write_mocapact_checkpoint

        path, _ = write_mocapact_checkpoint(folder / f"{arch}.ckpt", embed_size=20, hidden_sizes=(args.hidden,) * 3)
        overrides.append(f"decoder.checkpoint={path}")
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
        cfg = OmegaConf.to_object(compose("config", overrides=overrides))
    trainer = Trainer(cfg, folder / f"{algo}-{arch}-{backend}")
    times = []

    def record(metrics, _batch):
        times.append(metrics["time/collect_s"] + metrics["time/update_s"])

    try:
        trainer.train(_NoStop(), on_batch=record)
    finally:
        trainer.close()
    counted = times[1:] or times
    return frames * len(counted) / sum(counted), frames


class _NoStop:  # Trainer.train's stop flag
    def __bool__(self):
        return False


def gpu_memory(device: str) -> str:
    if not str(device).startswith("cuda"):
        return "n/a (CPU device)"
    free, total = torch.cuda.mem_get_info()
    return (
        f"torch peak {torch.cuda.max_memory_allocated() / 2**30:.2f} GiB, device used "
        f"{(total - free) / 2**30:.2f} of {total / 2**30:.1f} GiB"
    )


def main(argv=None) -> list[tuple[str, float, str]]:
    args = parse_args(argv)
    rows: list[tuple[str, float, str]] = []

    def row(name, value, unit):
        rows.append((name, value, unit))
        print(f"{name:<34} {value:>12,.1f} {unit}", flush=True)

    print(f"device={args.device} cores={os.cpu_count()} load={os.getloadavg()[0]:.2f}", flush=True)
    for n in args.worlds:
        env = make_env("warp", n, args.device)
        row(f"env warp {n}", env_steps_per_s(env, args.steps), "control steps/s")
        row(f"physics-only {n}", physics_steps_per_s(env.base_env.physics, args.steps), "control steps/s")
        env.close()
        cpu_n = min(n, args.cpu_envs)
        env = make_env("mujoco", cpu_n, "cpu")
        row(f"env mujoco {cpu_n} (CPU baseline)", env_steps_per_s(env, args.steps), "control steps/s")
        env.close()
    with tempfile.TemporaryDirectory() as tmp:
        for algo in args.algos:
            for arch in args.archs:
                for backend, n in (("warp", args.ppo_worlds), ("mujoco", min(args.ppo_worlds, args.cpu_envs))):
                    fps, frames = trainer_frames_per_s(algo, arch, backend, n, args, Path(tmp))
                    row(f"{algo} {arch} {backend} {n} envs", fps, f"frames/s ({frames} per update)")
    print(f"GPU memory: {gpu_memory(args.device)}")
    print(f"load={os.getloadavg()[0]:.2f}")
    return rows


if __name__ == "__main__":
    main()
