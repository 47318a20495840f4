"""The names of a run folder's files, defined once (training writes them, evaluation, the sweep
summary and job handling read them). No imports beyond the standard library, so light tools
(footsteps.sweep_summary) can use it without torch.

    <run>/config.yaml                 the resolved config
    <run>/metrics.csv                 every logged metric, one row per update
    <run>/checkpoints/checkpoint.pt   the latest checkpoint (written atomically)
    <run>/status.json                 job state: running | done | stopped | failed
    <run>/wandb_run_id                the wandb run id, kept across resumes
    <run>/wandb_last_step             the last step sent to wandb (a resume only sends later ones)
    <run>/.footsteps.lock             held by the one live job of the folder (pid, host, start)
    <run>/eval/                       evaluation outputs (metrics.json, metrics.csv, plots, ...)
    <run>/videos/frames_<N>.mp4       evaluation videos during training (logger.video_every)
"""

from __future__ import annotations

from pathlib import Path

CONFIG_FILE = "config.yaml"
METRICS_FILE = "metrics.csv"
CHECKPOINT_DIR = "checkpoints"
CHECKPOINT_FILE = f"{CHECKPOINT_DIR}/checkpoint.pt"
STATUS_FILE = "status.json"
WANDB_ID_FILE = "wandb_run_id"
WANDB_LAST_STEP_FILE = "wandb_last_step"
LOCK_FILE = ".footsteps.lock"
EVAL_DIR = "eval"
EVAL_METRICS_FILE = "metrics.json"  # in EVAL_DIR; EVAL_DIR also holds a metrics.csv per mode
VIDEOS_DIR = "videos"


def config_file(run_dir: str | Path) -> Path:
    return Path(run_dir) / CONFIG_FILE


def metrics_file(run_dir: str | Path) -> Path:
    return Path(run_dir) / METRICS_FILE


def checkpoint_file(run_dir: str | Path) -> Path:
    return Path(run_dir) / CHECKPOINT_FILE


def status_file(run_dir: str | Path) -> Path:
    return Path(run_dir) / STATUS_FILE


def wandb_id_file(run_dir: str | Path) -> Path:
    return Path(run_dir) / WANDB_ID_FILE


def wandb_last_step_file(run_dir: str | Path) -> Path:
    return Path(run_dir) / WANDB_LAST_STEP_FILE


def lock_file(run_dir: str | Path) -> Path:
    return Path(run_dir) / LOCK_FILE


def eval_dir(run_dir: str | Path) -> Path:
    return Path(run_dir) / EVAL_DIR


def run_dir_of_checkpoint(checkpoint: str | Path) -> Path:
    """The run folder of a checkpoint file (a loose file: the folder holding it)."""
    p = Path(checkpoint)
    return p.parent.parent if p.parent.name == CHECKPOINT_DIR else p.parent


def training_video_file(run_dir: str | Path, frames: int) -> Path:
    """The evaluation video recorded during training at `frames` collected frames."""
    return Path(run_dir) / VIDEOS_DIR / f"frames_{int(frames):012d}.mp4"
