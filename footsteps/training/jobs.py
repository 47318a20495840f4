"""One run of `python -m footsteps.train`, or one job of a multirun sweep.

Around the Trainer this adds what sweeps need:

* a status file, `<run_dir>/status.json`: state running | done | stopped | failed, frames, the
  final metrics, and for a failure the error and its traceback (footsteps.sweep_summary reads it);
* skip: a job whose status says done (at this config's algo.total_frames) returns at once, so a
  re-launched sweep (same hydra.sweep.dir) only runs what is missing; a stopped, failed or killed
  job resumes from its checkpoint (the Trainer does that when resume=true);
* in multirun mode a job that raises is logged, marked failed and returns NaN, so the launcher
  goes on with the other jobs (a single run still raises: non-zero exit);
* in multirun mode: logger.group defaults to the sweep folder's name (one wandb group per
  sweep), and torch_threads / env.num_threads left at 0 (auto) get the job's share of the
  cores from the launcher (joblib: cores // n_jobs; submitit: cpus_per_task; ray:
  ray.remote.num_cpus), so parallel jobs do not oversubscribe the machine;
* signals: SIGTERM/SIGINT/SIGUSR2 save a checkpoint at the next minibatch boundary (StopRequest).
  Under submitit the signal is then handed on: SIGUSR2 (timeout or preemption) to submitit's
  handler, which requeues the job with the same arguments - the same sweep subdir, where the
  Trainer resumes; SIGTERM (which submitit itself ignores: SLURM sends it before SIGKILL on
  preemption or scancel) leaves the saved job waiting for what follows (the kill, after which
  SLURM requeues a preempted job, or SIGUSR2). Elsewhere, a multirun stopped by a signal ends
  the sweep (exit 128 + signal) instead of starting its next job.
"""

from __future__ import annotations

import json
import logging
import math
import os
import signal
import socket
import sys
import time
import traceback
from pathlib import Path
from typing import Any

from omegaconf import DictConfig, OmegaConf

from footsteps.run_folder import status_file
from footsteps.training.run_lock import RunFolderBusyError, RunLock

log = logging.getLogger("footsteps.train")

STATES = ("running", "done", "stopped", "failed")
# After a SIGTERM under submitit: how long a saved job waits for the kill or the requeue signal.
SIGTERM_WAIT_ENV = "FOOTSTEPS_SIGTERM_WAIT_S"


# -- status file ------------------------------------------------------------------------------


def status_path(run_dir: str | Path) -> Path:
    return status_file(run_dir)


def read_status(run_dir: str | Path) -> dict | None:
    path = status_path(run_dir)
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        return None
    except (OSError, ValueError) as err:
        log.warning("ignoring unreadable %s: %s", path, err)
        return None


def write_status(run_dir: str | Path, state: str, **fields: Any) -> dict:
    """Merge `fields` into the status file and write it atomically."""
    assert state in STATES, state
    path = status_path(run_dir)
    path.parent.mkdir(parents=True, exist_ok=True)
    status = read_status(run_dir) or {}
    status.update(fields, state=state, updated=time.strftime("%Y-%m-%dT%H:%M:%S"))
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    tmp.write_text(json.dumps(status, indent=2, default=_json_default) + "\n")
    os.replace(tmp, path)
    return status


def _json_default(value):
    try:
        return float(value)
    except (TypeError, ValueError):
        return str(value)


def is_complete(frames: int, total_frames: int, frames_per_batch: int) -> bool:
    """The Trainer's own test: no whole batch left to collect."""
    return total_frames - frames < frames_per_batch


def finished(status: dict | None, cfg) -> bool:
    return bool(
        status
        and status.get("state") == "done"
        and is_complete(int(status.get("frames", 0)), cfg.algo.total_frames, cfg.algo.frames_per_batch)
    )


# -- sweep defaults ---------------------------------------------------------------------------


def thread_budget(launcher: DictConfig | None, cores: int | None = None) -> int | None:
    """Threads one job may use under `launcher` (hydra.launcher), or None: leave the defaults.

    joblib runs n_jobs jobs at once on this machine: cores // n_jobs each. submitit gives each
    job cpus_per_task (on SLURM that is also its allocation). ray: ray.remote.num_cpus. The
    basic launcher runs one job at a time: all cores (None).
    """
    from footsteps.training.collectors import available_cores

    if launcher is None:
        return None
    cores = cores or available_cores()
    target = str(launcher.get("_target_", ""))
    if "joblib" in target:
        n = launcher.get("n_jobs")
        if n is None or n == 0:
            n = 1
        elif n < 0:  # joblib: -1 all cores, -2 all but one, ...
            n = max(1, cores + 1 + n)
        return max(1, cores // n)
    if "submitit" in target:
        cpus = launcher.get("cpus_per_task")
        return int(cpus) if cpus else None
    if "ray" in target:
        cpus = OmegaConf.select(launcher, "ray.remote.num_cpus")
        return max(1, int(cpus)) if cpus else None
    return None


def apply_sweep_defaults(dcfg: DictConfig, hydra_cfg) -> None:
    """Multirun job: wandb group = sweep folder name; per-job thread budget for auto threads."""
    if dcfg.logger.get("group") is None:
        dcfg.logger.group = Path(str(hydra_cfg.sweep.dir)).name
    budget = thread_budget(hydra_cfg.get("launcher"))
    if budget:
        if not dcfg.torch_threads:
            dcfg.torch_threads = budget
        if not dcfg.env.num_threads:
            dcfg.env.num_threads = budget
        log.info(
            "job thread budget: torch_threads=%d env.num_threads=%d",
            dcfg.torch_threads, dcfg.env.num_threads,
        )


# -- the job ----------------------------------------------------------------------------------


def run_job(dcfg: DictConfig) -> float:
    """Body of the Hydra task: returns the final train/episode_reward (NaN when unknown)."""
    from hydra.core.hydra_config import HydraConfig
    from hydra.types import RunMode

    hc = HydraConfig.get()
    multirun = hc.mode == RunMode.MULTIRUN
    if multirun:
        apply_sweep_defaults(dcfg, hc)
    # A multirun job always runs in its own folder (also for the error below).
    run_dir = Path(hc.runtime.output_dir if multirun else dcfg.get("run_dir") or hc.runtime.output_dir)
    job = {
        "num": hc.job.get("num"),
        "id": hc.job.get("id"),
        "overrides": list(hc.overrides.task),
    }
    try:
        if multirun and dcfg.get("run_dir"):
            raise ValueError(
                "run_dir is set in a multirun: every job would share it. Leave run_dir unset "
                "(each job gets hydra.sweep.dir/<overrides>) and set hydra.sweep.dir instead"
            )
        cfg = OmegaConf.to_object(dcfg)
        metrics = train_job(cfg, run_dir, job, multirun=multirun)
    except RunFolderBusyError as err:
        if not multirun:
            exit_with_message(err)
        log.error("job %s refused (the sweep goes on): %s", run_dir, err)  # its status is the holder's
        return float("nan")
    except Exception as err:
        if (read_status(run_dir) or {}).get("state") != "failed":  # failed before training
            write_status(
                run_dir, "failed", job=job, error=f"{type(err).__name__}: {err}",
                traceback=traceback.format_exc(),
            )
        if not multirun:
            if isinstance(err, user_errors()):
                exit_with_message(err)
            raise
        log.exception("job %s failed (the sweep goes on)", run_dir)
        return float("nan")
    stopped = read_status(run_dir) or {}
    if not multirun and stopped.get("state") == "stopped" and stopped.get("signal"):
        # Saved, but not finished: say so to the shell or scheduler (128 + signal, as shells do).
        sys.exit(128 + signal.Signals[stopped["signal"]].value)
    return float(metrics.get("train/episode_reward", float("nan")))


def user_errors() -> tuple[type[BaseException], ...]:
    """Errors whose message says everything (bad input, what to do): no traceback for those."""
    from footsteps.config_checks import ConfigError
    from footsteps.decoders import DecoderCheckpointError, DecoderFetchError
    from footsteps.safe_files import UnsafeFileError
    from footsteps.training.checkpoint import CheckpointDiskFullError, CheckpointError
    from footsteps.training.resume_check import ResumeConfigError

    return (ConfigError, DecoderCheckpointError, DecoderFetchError, UnsafeFileError, CheckpointError,
            CheckpointDiskFullError, ResumeConfigError, RunFolderBusyError)


def exit_with_message(err: BaseException) -> None:
    print(f"error: {err}", file=sys.stderr)
    sys.exit(2)


def train_job(cfg, run_dir: Path, job: dict | None = None, multirun: bool = False) -> dict:
    """Train `cfg` in `run_dir` with a status file; returns the final metrics.

    Importable (tests, scripts): without Hydra, call it with multirun=False.
    """

    # Held from before the status is read until the job ends: one live job per run folder.
    with RunLock(run_dir, cfg.lock_lease_s) as lock:
        return _train_locked(cfg, Path(run_dir), lock, job, multirun)


def _train_locked(cfg, run_dir: Path, lock: RunLock, job: dict | None, multirun: bool) -> dict:
    from footsteps.training.stop import StopRequest
    from footsteps.training.loop import Trainer

    status = read_status(run_dir)
    if cfg.resume and finished(status, cfg):
        log.info("%s: already done (%d frames), skipping", run_dir, status["frames"])
        return dict(status.get("metrics") or {})
    attempt = int((status or {}).get("attempts", 0)) + 1 if cfg.resume else 1
    common = {"total_frames": cfg.algo.total_frames, "job": job or {}, "attempts": attempt}
    write_status(
        run_dir, "running", pid=os.getpid(), host=socket.gethostname(),
        started=time.strftime("%Y-%m-%dT%H:%M:%S"), error=None, traceback=None, signal=None,
        **common,
    )
    trainer = stop = None
    try:
        trainer = Trainer(cfg, run_dir, lock=lock)
        if attempt > 1 or trainer.frames:
            common["resumed_from"] = trainer.frames
        with StopRequest() as stop:
            metrics = trainer.train(stop)
    except BaseException as err:
        frames = trainer.frames if trainer is not None else (status or {}).get("frames", 0)
        interrupted = isinstance(err, KeyboardInterrupt)
        write_status(
            run_dir, "stopped" if interrupted else "failed", frames=frames,
            error=f"{type(err).__name__}: {err}", traceback=traceback.format_exc(), **common,
        )
        raise
    finally:
        if trainer is not None:
            trainer.close()
    metrics = {k: v for k, v in metrics.items() if isinstance(v, (int, float)) and math.isfinite(v)}
    if stop.signal is None:
        write_status(run_dir, "done", frames=trainer.frames, updates=trainer.updates, metrics=metrics, **common)
        return metrics
    name = signal.Signals(stop.signal).name
    write_status(run_dir, "stopped", frames=trainer.frames, updates=trainer.updates, signal=name, metrics=metrics, **common)
    lock.release()  # everything is saved; the requeued job (maybe on another node) may take over
    hand_on_signal(stop)
    if multirun:
        log.warning("%s: stopped by %s; ending the sweep (re-launch it to resume)", run_dir, name)
        sys.exit(128 + stop.signal)
    return metrics


def _is_submitit_handler(handler) -> bool:
    owner = getattr(handler, "__self__", None)
    return owner is not None and type(owner).__module__.startswith("submitit")


def hand_on_signal(stop) -> None:
    """After the checkpoint is saved: give the signal to the scheduler's handler (submitit)."""
    sig = stop.signal
    previous = stop.previous.get(sig)
    if not _is_submitit_handler(previous):
        return
    if sig == signal.SIGTERM:
        # submitit bypasses SIGTERM: on SLURM it precedes SIGKILL (preemption, scancel), after
        # which SLURM requeues a preempted job; a timeout or a signalled preemption sends
        # SIGUSR2, which submitit's (restored) handler turns into a requeue.
        wait = float(os.environ.get(SIGTERM_WAIT_ENV, "600"))
        log.warning("SIGTERM under submitit: checkpoint saved; waiting %.0f s for the scheduler", wait)
        deadline = time.monotonic() + wait
        while time.monotonic() < deadline:
            time.sleep(1.0)
        return
    log.warning("handing %s on to submitit (checkpoint saved): requeue", signal.Signals(sig).name)
    previous(sig, None)  # checkpoints the submission, requeues it, and exits
