"""One run of `python -m footsteps.train`, or one job of a multirun sweep.

Around the Trainer this adds what sweeps need:

* a status file, `<run_dir>/status.json`: state running | done | stopped | failed, frames, the
  final metrics, and for a failure the error and its traceback (footsteps.sweep_summary reads it);
* skip: a job whose status says done (at this config's algo.total_frames) returns at once, so a
  re-launched sweep (same hydra.sweep.dir) only runs what is missing, once its checkpoint agrees:
  the checkpoint's own config must be this one (as on resume) and its frames complete, else the
  job resumes (a status that claims more than the checkpoint holds is not believed) or is refused;
  a stopped, failed or killed job resumes from its checkpoint (the Trainer does that when
  resume=true);
* the run folder is claimed before anything is written there (footsteps.run_folder): a
  non-empty folder that footsteps did not make is refused, its files untouched;
* user faults (a bad setting, a bad file, a read-only or full disk, a run_dir that is a file, a
  folder deleted mid-run) end a single run with one message and exit status 2, no traceback
  (HYDRA_FULL_ERROR=1 or FOOTSTEPS_DEBUG=1 shows it);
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

import errno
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

from footsteps.run_folder import RunFolderError, claim_run_folder, is_claimed, status_file
from footsteps.training.run_lock import RunFolderBusyError, RunLock

log = logging.getLogger("footsteps.train")

STATES = ("running", "done", "stopped", "failed")
# After a SIGTERM under submitit: how long a saved job waits for the kill or the requeue signal.
SIGTERM_WAIT_ENV = "FOOTSTEPS_SIGTERM_WAIT_S"


# -- status file ------------------------------------------------------------------------------


def status_path(run_dir: str | Path) -> Path:
    return status_file(run_dir)


MAX_STATUS_BYTES = 4_000_000  # a status holds a traceback at most: a few KB


def _count(value: Any) -> int | None:
    """A frame or attempt count from a status file: an integer >= 0 (a whole float too), else None."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return None
    if isinstance(value, float) and not (math.isfinite(value) and value.is_integer()):
        return None
    return int(value) if value >= 0 else None


def sanitize_status(raw: Any, path: Path | str = "the status file") -> dict | None:
    """The fields of a status file that can be trusted; what is malformed is dropped, logged."""
    if raw is None:
        return None
    if not isinstance(raw, dict):
        log.warning(
            "ignoring %s: it holds a %s, not a job status (an object); it is rewritten", path, type(raw).__name__
        )
        return None
    status = dict(raw)
    if status.get("state") not in STATES:
        if "state" in status:
            log.warning("%s: ignoring its state %r (not one of %s)", path, status["state"], ", ".join(STATES))
        status.pop("state", None)
    for key in ("frames", "total_frames", "attempts", "updates"):
        if key in status and _count(status[key]) is None:
            log.warning("%s: ignoring its %s=%r (not a whole number >= 0)", path, key, status[key])
            status.pop(key)
        elif key in status:
            status[key] = _count(status[key])
    if "metrics" in status and not isinstance(status["metrics"], dict):
        status.pop("metrics")
    return status


def read_status(run_dir: str | Path) -> dict | None:
    """The run's status (malformed fields dropped with a warning), or None."""
    path = status_path(run_dir)
    try:
        with open(path, "rb") as f:
            data = f.read(MAX_STATUS_BYTES + 1)
        if len(data) > MAX_STATUS_BYTES:
            raise ValueError(f"larger than {MAX_STATUS_BYTES} bytes")
        return sanitize_status(json.loads(data), path)
    except FileNotFoundError:
        return None
    except (OSError, ValueError) as err:
        log.warning("ignoring unreadable %s: %s", path, err)
        return None


def write_status(run_dir: str | Path, state: str, **fields: Any) -> dict:
    """Merge `fields` into the status file and write it atomically (into an existing folder)."""
    assert state in STATES, state
    path = status_path(run_dir)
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
    """What the status claims: done, at this config's total_frames (check_finished then asks the
    checkpoint)."""
    return bool(
        status
        and status.get("state") == "done"
        and is_complete(_count(status.get("frames", 0)) or 0, cfg.algo.total_frames, cfg.algo.frames_per_batch)
    )


def check_finished(cfg, run_dir: Path, status: dict) -> bool:
    """Whether a run whose status says done really is: its checkpoint's own config is this one
    (else ResumeConfigError, as on resume) and its frames complete this config's total_frames.
    A status that claims more than the checkpoint holds, or a missing checkpoint, is not believed:
    False (the job runs, resuming from the checkpoint when there is one)."""
    from footsteps.checkpoint import checkpoint_path, load_checkpoint
    from footsteps.config import upgrade_saved_config
    from footsteps.training.resume_check import check_resume_config, with_current_defaults

    path = checkpoint_path(run_dir)
    if not path.exists():
        log.warning("%s says done, but there is no checkpoint %s: training it", status_path(run_dir), path)
        return False
    state = load_checkpoint(path)
    config = OmegaConf.to_container(OmegaConf.structured(cfg), resolve=True)
    check_resume_config(with_current_defaults(upgrade_saved_config(state["config"])), config, str(path))
    if not is_complete(state["frames"], cfg.algo.total_frames, cfg.algo.frames_per_batch):
        log.warning(
            "%s says done at %s frames, but its checkpoint holds %d of algo.total_frames=%d: resuming",
            status_path(run_dir),
            status.get("frames"),
            state["frames"],
            cfg.algo.total_frames,
        )
        return False
    return True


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
            dcfg.torch_threads,
            dcfg.env.num_threads,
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
    in_job = False
    try:
        _refuse_run_dir_in_multirun(dcfg, multirun)
        cfg = checked_config(dcfg, run_dir)
        in_job = True  # from here on train_job records its own attempt in the status
        metrics = train_job(cfg, run_dir, job, multirun=multirun)
    except (RunFolderBusyError, RunFolderError) as err:
        if not multirun:
            exit_with_message(err)
        # the folder is another job's (its status is the holder's) or not ours: nothing written
        log.error("job %s refused (the sweep goes on): %s", run_dir, err)
        return float("nan")
    except Exception as err:
        _record_failure(dcfg, run_dir, job, err, in_job)
        if not multirun:
            if is_user_fault(err):
                exit_with_message(err, run_dir)
            raise
        log.exception("job %s failed (the sweep goes on)", run_dir)
        return float("nan")
    _exit_if_stopped_by_signal(run_dir, multirun)
    return float(metrics.get("train/episode_reward", float("nan")))


def _refuse_run_dir_in_multirun(dcfg: DictConfig, multirun: bool) -> None:
    from footsteps.config_checks import ConfigError

    if multirun and dcfg.get("run_dir"):
        raise ConfigError(
            "run_dir is set in a multirun: every job would share it. Leave run_dir unset "
            "(each job gets hydra.sweep.dir/<overrides>) and set hydra.sweep.dir instead"
        )


def _record_failure(dcfg: DictConfig, run_dir: Path, job: dict, err: Exception, in_job: bool) -> None:
    """Mark the job failed (call from the except block: the status keeps the traceback), unless
    train_job already did or the folder is not ours to write in."""
    previous = read_status(run_dir) if run_dir.is_dir() else None
    if (not in_job or (previous or {}).get("state") != "failed") and _owned(run_dir, dcfg.get("resume", True), err):
        fields = {"job": job, "error": f"{type(err).__name__}: {err}", "traceback": traceback.format_exc()}
        if not in_job:  # refused before train_job: this launch is an attempt all the same
            fields["attempts"] = ((previous or {}).get("attempts") or 0) + 1
            total = OmegaConf.select(dcfg, "algo.total_frames", throw_on_missing=False)
            if isinstance(total, int) and not isinstance(total, bool):
                fields["total_frames"] = total
        try:  # failed before training
            write_status(run_dir, "failed", **fields)
        except OSError as status_err:
            log.warning("could not write the status of %s: %s", run_dir, status_err)


def _exit_if_stopped_by_signal(run_dir: Path, multirun: bool) -> None:
    stopped = read_status(run_dir) or {}
    if not multirun and stopped.get("state") == "stopped" and stopped.get("signal") in signal.Signals.__members__:
        # Saved, but not finished: say so to the shell or scheduler (128 + signal, as shells do).
        sys.exit(128 + signal.Signals[stopped["signal"]].value)


def checked_config(dcfg: DictConfig, run_dir: Path | None = None):
    """The typed Config of a composed DictConfig, once every setting passed config_checks: keys
    the schema does not have (added with +), values out of range; a dataclass's own check that
    fails is a ConfigError too. Raises one ConfigError listing every problem."""
    from footsteps.config_checks import MAX_TOTAL_FRAMES, ConfigError, check_config, unknown_keys

    fps = None
    total = OmegaConf.select(dcfg, "algo.total_frames", throw_on_missing=False)
    if isinstance(total, (int, float)) and total > MAX_TOTAL_FRAMES and run_dir is not None:
        fps = measured_fps(run_dir)
    check_config(dcfg, fps, also=unknown_keys(dcfg))
    try:
        return OmegaConf.to_object(dcfg)
    except Exception as err:  # noqa: BLE001 - a __post_init__ check or a type: one message
        cause = err.__cause__ or err.__context__ or err
        text = str(cause if isinstance(cause, ValueError) else err).splitlines()
        raise ConfigError("invalid config: " + (text[0] if text else type(err).__name__)) from None


def measured_fps(run_dir: str | Path) -> float | None:
    """The last time/fps that run_dir's metrics.csv logged (for a too-long run's ETA), or None."""
    from footsteps.run_folder import metrics_file
    from footsteps.safe_files import read_csv_table

    try:
        rows = read_csv_table(metrics_file(run_dir))[1]
    except OSError:
        return None
    for row in reversed(rows):
        try:
            fps = float(row.get("time/fps") or "nan")
        except ValueError:
            continue
        if math.isfinite(fps) and fps > 0:
            return fps
    return None


def _owned(run_dir: Path, resume: Any, err: BaseException) -> bool:
    """Whether a failure may be recorded in run_dir: ours already, or claimable (new, empty). A
    missing folder is made only for a config error (refused before anything ran): a folder that
    vanished during the job is not made again."""
    from footsteps.config_checks import ConfigError

    if is_claimed(run_dir):
        return True
    if not Path(run_dir).exists() and not isinstance(err, ConfigError):
        return False
    try:
        claim_run_folder(run_dir, resume if resume == "force" else True)
        return True
    except OSError:
        return False


# errno values of a file-system fault the user can fix: permissions, a read-only or full disk, a
# file where a folder should be, a path that vanished
_FS_FAULTS = {
    errno.EACCES,
    errno.EPERM,
    errno.EROFS,
    errno.ENOSPC,
    errno.EDQUOT,
    errno.ENOTDIR,
    errno.EISDIR,
    errno.ENOENT,
    errno.EEXIST,
    errno.ENAMETOOLONG,
    errno.ELOOP,
}


def is_user_fault(err: BaseException) -> bool:
    """A bad setting, a bad file, or a file-system fault: one message and exit 2, no traceback."""
    if isinstance(err, user_errors()):
        return True
    return isinstance(err, OSError) and err.errno in _FS_FAULTS and bool(err.filename or err.strerror)


def fault_message(err: BaseException, run_dir: Path | None = None) -> str:
    """The one or two lines that name a user fault and its fix."""
    if (
        not isinstance(err, OSError)
        or isinstance(err, (RunFolderError,))
        or err.errno not in _FS_FAULTS
        or not err.filename
    ):
        return str(err)
    where = err.filename
    fixes = {
        errno.EACCES: "permission denied: fix the permissions, or choose a run_dir you can write to",
        errno.EPERM: "operation not permitted: fix the permissions, or choose another run_dir",
        errno.EROFS: "the file system is read-only: choose a run_dir on a writable disk",
        errno.ENOSPC: "the disk is full: free space there (the last checkpoint is kept), then run again to resume",
        errno.EDQUOT: "the disk quota is used up: free space, then run again to resume",
        errno.ENOTDIR: "a part of the path is a file, not a folder: choose another run_dir",
        errno.EISDIR: "a folder is where a file should be: move it away, or choose another run_dir",
    }
    if err.errno == errno.ENOENT and run_dir is not None and not Path(run_dir).exists():
        return (
            f"the run folder {run_dir} no longer exists (deleted while the job ran?): {err.strerror}: "
            f"{where}. Restore it and run again to resume, or train in a new run_dir"
        )
    fix = fixes.get(err.errno, f"{err.strerror}: check the path, or choose another run_dir")
    return f"cannot use {where}: {fix}"


def user_errors() -> tuple[type[BaseException], ...]:
    """Errors whose message says everything (bad input, what to do): no traceback for those."""
    from footsteps.checkpoint import CheckpointDiskFullError, CheckpointError
    from footsteps.config_checks import ConfigError
    from footsteps.decoders import DecoderCheckpointError, DecoderFetchError
    from footsteps.safe_files import UnsafeFileError
    from footsteps.training.resume_check import ResumeConfigError

    return (
        ConfigError,
        DecoderCheckpointError,
        DecoderFetchError,
        UnsafeFileError,
        CheckpointError,
        CheckpointDiskFullError,
        ResumeConfigError,
        RunFolderBusyError,
        RunFolderError,
    )


DEBUG_ENV = ("HYDRA_FULL_ERROR", "FOOTSTEPS_DEBUG")


def exit_with_message(err: BaseException, run_dir: Path | None = None) -> None:
    """Print `error: <message>` and exit 2; with HYDRA_FULL_ERROR=1 or FOOTSTEPS_DEBUG=1, raise it
    (call from an except block) so the traceback shows."""
    if any(os.environ.get(name) == "1" for name in DEBUG_ENV):
        raise err
    print(f"error: {fault_message(err, run_dir)}", file=sys.stderr)
    sys.exit(2)


def train_job(cfg, run_dir: Path, job: dict | None = None, multirun: bool = False) -> dict:
    """Train `cfg` in `run_dir` with a status file; returns the final metrics.

    Importable (tests, scripts): without Hydra, call it with multirun=False.
    """

    # Ours before anything is written: a folder footsteps did not make is refused untouched.
    claim_run_folder(run_dir, cfg.resume)
    # Held from before the status is read until the job ends: one live job per run folder.
    with RunLock(run_dir, cfg.lock_lease_s) as lock:
        return _train_locked(cfg, Path(run_dir), lock, job, multirun)


def _train_locked(cfg, run_dir: Path, lock: RunLock, job: dict | None, multirun: bool) -> dict:
    from footsteps.training.loop import Trainer
    from footsteps.training.stop import StopRequest

    status = read_status(run_dir)
    if cfg.resume and finished(status, cfg) and check_finished(cfg, run_dir, status):
        log.info("%s: already done (%d frames), skipping", run_dir, status["frames"])
        return dict(status.get("metrics") or {})
    attempt = ((status or {}).get("attempts") or 0) + 1 if cfg.resume else 1
    common = {"total_frames": cfg.algo.total_frames, "job": job or {}, "attempts": attempt}
    _mark_running(run_dir, common)
    trainer = stop = None
    try:
        trainer = Trainer(cfg, run_dir, lock=lock)
        if attempt > 1 or trainer.frames:
            common["resumed_from"] = trainer.frames
        with StopRequest() as stop:
            metrics = trainer.train(stop)
    except BaseException as err:
        frames = trainer.frames if trainer is not None else (status or {}).get("frames", 0)
        _record_stop_or_failure(run_dir, err, frames, common)
        raise
    finally:
        if trainer is not None:
            trainer.close()
    metrics = {k: v for k, v in metrics.items() if isinstance(v, (int, float)) and math.isfinite(v)}
    if stop.signal is None:
        write_status(run_dir, "done", frames=trainer.frames, updates=trainer.updates, metrics=metrics, **common)
        return metrics
    _stopped_by_signal(run_dir, trainer, stop, metrics, common, lock, multirun)
    return metrics


def _mark_running(run_dir: Path, common: dict) -> None:
    """This attempt's status: running here, now; the last attempt's error and signal cleared."""
    write_status(
        run_dir,
        "running",
        pid=os.getpid(),
        host=socket.gethostname(),
        started=time.strftime("%Y-%m-%dT%H:%M:%S"),
        error=None,
        traceback=None,
        signal=None,
        **common,
    )


def _record_stop_or_failure(run_dir: Path, err: BaseException, frames: int, common: dict) -> None:
    """Status stopped (Ctrl-C) or failed, with the traceback: call from the except block."""
    interrupted = isinstance(err, KeyboardInterrupt)
    try:  # not into a folder that was deleted meanwhile (that would make it again)
        if run_dir.is_dir():
            write_status(
                run_dir,
                "stopped" if interrupted else "failed",
                frames=frames,
                error=f"{type(err).__name__}: {err}",
                traceback=traceback.format_exc(),
                **common,
            )
    except OSError as status_err:
        log.warning("could not write the status of %s: %s", run_dir, status_err)


def _stopped_by_signal(
    run_dir: Path, trainer, stop, metrics: dict, common: dict, lock: RunLock, multirun: bool
) -> None:
    """Saved after a signal: status stopped, the folder free for the requeued job, the signal handed
    on; a multirun ends instead of starting its next job."""
    name = signal.Signals(stop.signal).name
    write_status(
        run_dir, "stopped", frames=trainer.frames, updates=trainer.updates, signal=name, metrics=metrics, **common
    )
    lock.release()  # everything is saved; the requeued job (maybe on another node) may take over
    hand_on_signal(stop)
    if multirun:
        log.warning("%s: stopped by %s; ending the sweep (re-launch it to resume)", run_dir, name)
        sys.exit(128 + stop.signal)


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
