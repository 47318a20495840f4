"""The `collector=` choices: where the frames of one run are collected.

  single        one batched FootstepEnv in the training process (TorchRL `Collector`).
  multiprocess  `collector.num_workers` worker processes on this machine, each with its own
                batched env of `env.num_envs` simulations (TorchRL `Collector(backend="process")`,
                a `MultiSyncCollector`).
  ray           `collector.num_workers` Ray actors, on this machine or across a Ray cluster
                (TorchRL `Collector(backend="ray")`, a `RayCollector`); needs `pip install ray`.

The training loop is the same for all three: every batch has `algo.frames_per_batch` frames laid
out [envs, time], all workers' envs side by side on the first dimension (worker w holds rows
w * num_envs ... (w + 1) * num_envs - 1), and `collector.update_policy_weights_()` after each
update sends the policy's parameters *and buffers* (the observation-normalization statistics
live inside the policy) to every worker.

Workers build their env from `EnvFactory`, a picklable callable over the (dataclass) config,
with a seed of their own and (env.num_threads, or this process's cores when 0) // num_workers
MuJoCo threads; on resume the worker envs start from new seeds (their random streams are not in
the checkpoint, only the in-process env's are). Collection is synchronous: every worker waits
for the new weights before its next batch, so a batch is collected with one policy version, as
PPO requires.

The stairs curriculum in workers: the trainer cannot set `curriculum_frames` on envs that live
in other processes, so each worker's env counts frames itself. It starts at the trainer's frame
count (the checkpoint's on resume) and each step adds `frame_scale * num_envs` with
`frame_scale = num_workers`: frames seen by one of W equal workers, times W. With synchronous
collection this equals the trainer's global count at every batch boundary (within a batch it
runs ahead by at most one batch, where the in-process env holds the value of the batch start).
"""

from __future__ import annotations

import dataclasses
import logging
import os

import numpy as np
import torch
from torchrl.collectors import Collector

from footsteps.config import Config
from footsteps.rollouts.env import make_env

log = logging.getLogger(__name__)

BACKENDS = ("single", "multiprocess", "ray")  # as the collector= options are named


def available_cores() -> int:
    """CPU cores this process may use (the SLURM/cgroup allocation, not the machine's count)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


def worker_seed(seed: int, worker: int, start_frames: int) -> int:
    """A distinct env seed per worker, and per resume point so a resumed run sees new episodes."""
    return int(np.random.SeedSequence([seed, worker, start_frames]).generate_state(1)[0])


@dataclasses.dataclass
class EnvFactory:
    """Builds one worker's batched env (picklable: it is sent to worker processes / Ray actors)."""

    cfg: Config
    seed: int
    start_frames: int = 0
    frame_scale: int = 1
    num_threads: int = 0  # MuJoCo threads of this worker's env; 0: env.num_threads

    def __call__(self):
        env_cfg = self.cfg.env
        if self.num_threads:
            env_cfg = dataclasses.replace(env_cfg, num_threads=self.num_threads)
        env = make_env(self.cfg, seed=self.seed, env_cfg=env_cfg)
        env.base_env.set_progress(frames=self.start_frames)
        env.base_env.frame_scale = self.frame_scale
        return env


def worker_env_factories(cfg: Config, start_frames: int) -> list[EnvFactory]:
    workers = cfg.collector.num_workers
    # MuJoCo threads per worker: the run's budget (env.num_threads, or this process's cores when
    # 0) split across the workers, so W workers do not start W x cores threads.
    threads = max(1, (cfg.env.num_threads or available_cores()) // workers)
    return [
        EnvFactory(cfg, worker_seed(cfg.seed, w, start_frames), start_frames, workers, threads) for w in range(workers)
    ]


def validate(cfg: Config) -> None:
    c = cfg.collector
    if c.backend not in BACKENDS:
        raise ValueError(f"collector.backend must be one of {BACKENDS}, got {c.backend!r}")
    if c.backend == "single":
        if c.num_workers != 1:
            raise ValueError(
                f"collector.backend=single collects in the training process: num_workers must be 1 "
                f"(got {c.num_workers}); use collector=multiprocess or collector=ray for more"
            )
        return
    if c.num_workers < 1:
        raise ValueError(f"collector.num_workers must be >= 1 (got {c.num_workers})")
    if not c.sync:
        raise ValueError(
            "collector.sync=false (asynchronous collection) is not supported: PPO is on-policy, "
            "every batch must come from the current policy; set collector.sync=true"
        )
    per_step = c.num_workers * cfg.env.num_envs
    if cfg.algo.frames_per_batch % per_step:
        raise ValueError(
            f"algo.frames_per_batch ({cfg.algo.frames_per_batch}) must be a multiple of "
            f"collector.num_workers x env.num_envs ({c.num_workers} x {cfg.env.num_envs} = "
            f"{per_step}) so every worker collects whole steps of its batched env"
        )


def make_collector(cfg: Config, env, actor, total_frames: int):
    """The collector of `cfg.collector`; `env` is the trainer's in-process env.

    The trainer sets `env.base_env.curriculum_frames` to its frame count before calling this,
    which is where worker envs start their own count.

    Args:
        cfg: the run's Config; collector.backend / num_workers / sync / ray_address,
            algo.frames_per_batch, env.num_envs / num_threads, seed and device are read.
        env: the trainer's TransformedEnv (footsteps.rollouts.env.make_env). backend=single
            collects from it; process / ray only read its base env's curriculum_frames and build
            worker envs of their own (EnvFactory: seed worker_seed(cfg.seed, w, start_frames),
            MuJoCo threads (env.num_threads or this process's cores) // num_workers).
        actor: the policy module, reading "observation" and writing "action" (the learner's
            policy); its parameters and buffers are what update_policy_weights_() sends.
        total_frames: frames to collect before iteration ends (-1: without end, TorchRL's
            convention); the trainer passes the frames its run has left.

    Returns:
        An iterable of batches of algo.frames_per_batch frames, each a TensorDict laid out
        [envs, time] (all workers' envs side by side on the first dimension), with
        update_policy_weights_() and shutdown(): a torchrl Collector for single and multiprocess
        (process: a MultiSyncCollector over shared-memory buffers, results concatenated on
        dim 0), or make_ray_collector's WorkerStack for ray.

    Raises:
        ValueError: collector.backend is not single / multiprocess / ray; backend=single with
            num_workers != 1; num_workers < 1; sync=false; algo.frames_per_batch not a multiple
            of num_workers x env.num_envs (process / ray).
        ImportError: backend=ray without Ray installed.
    """
    validate(cfg)
    backend = cfg.collector.backend
    common = {
        "frames_per_batch": cfg.algo.frames_per_batch,
        "total_frames": total_frames,
        "device": cfg.device,
    }
    if backend == "single":
        # The policy is stateless: no policy-side transforms for the collector to register.
        return Collector(env, actor, auto_register_policy_transforms=False, **common)

    start_frames = int(env.base_env.curriculum_frames)
    factories = worker_env_factories(cfg, start_frames)
    workers = cfg.collector.num_workers
    log.info(
        "collector=%s: %d %s workers x %d envs, %d frames per worker per batch",
        cfg.collector.name,
        workers,
        backend,
        cfg.env.num_envs,
        cfg.algo.frames_per_batch // workers,
    )
    if backend == "multiprocess":
        return Collector(
            factories,
            actor,
            backend="process",
            num_collectors=workers,
            sync=True,
            auto_register_policy_transforms=False,
            use_buffers=True,  # workers write batches into shared memory
            backend_options={
                "cat_results": 0,  # [workers * num_envs, time]: the loop's [envs, time] layout
                "num_threads": torch.get_num_threads(),  # keep the trainer's thread count
            },
            **common,
        )
    return make_ray_collector(cfg, factories, actor, common)


def make_ray_collector(cfg: Config, factories, actor, common: dict):
    """A synchronous TorchRL RayCollector with one Ray actor per worker env, its batches flattened.

    Ray is started locally (collector.ray_address None) or joins a running cluster ("auto" or
    an address); each actor asks for num_cpus = its env's MuJoCo threads (num_gpus and memory
    left to Ray's defaults). The policy's weights are sent once here, so the weight sync is set
    up before the first batch.

    Args:
        cfg: the run's Config; only collector.ray_address is read.
        factories: one EnvFactory per worker (worker_env_factories), all with the same
            num_threads; len(factories) is the number of Ray actors.
        actor: the policy module ("observation" -> "action") the workers run.
        common: the keyword arguments every backend shares: frames_per_batch, total_frames,
            device.

    Returns:
        A WorkerStack over the RayCollector: iterating yields each [workers, num_envs, time]
        batch as [workers * num_envs, time]; update_policy_weights_(), shutdown() and any other
        attribute go to the RayCollector.

    Raises:
        ImportError: Ray is not installed (pip install 'ray[default]>=2.30').
    """
    try:
        import ray  # noqa: F401
    except ImportError as err:
        raise ImportError(
            "collector=ray needs Ray: pip install 'ray[default]>=2.30' (or pip install -e '.[ray]')"
        ) from err
    threads = factories[0].num_threads
    collector = Collector(
        factories,
        actor,
        backend="ray",
        num_collectors=len(factories),
        sync=True,
        backend_options={
            # address None starts a local Ray instance; "auto" joins the cluster of `ray start`.
            "ray_init_config": {
                "address": cfg.collector.ray_address,
                "ignore_reinit_error": True,
                "include_dashboard": False,
                "log_to_driver": False,
            },
            "remote_configs": {"num_cpus": threads, "num_gpus": None, "memory": None},
        },
        **common,
    )
    collector.update_policy_weights_()  # set up the weight sync before the first batch
    return WorkerStack(collector)


class WorkerStack:
    """Yields a RayCollector's [workers, num_envs, time] batches as [workers * num_envs, time]."""

    def __init__(self, collector):
        self.collector = collector

    def __iter__(self):
        for data in self.collector:
            yield data.flatten(0, 1) if data.ndim == 3 else data

    def update_policy_weights_(self, *args, **kwargs):
        return self.collector.update_policy_weights_(*args, **kwargs)

    def shutdown(self, *args, **kwargs):
        return self.collector.shutdown(*args, **kwargs)

    def __getattr__(self, name):
        return getattr(self.collector, name)
