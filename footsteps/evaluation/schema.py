"""Structured schemas of `python -m footsteps.evaluate` and `python -m footsteps.compare`.

Registered in Hydra's ConfigStore as `evaluate_schema` and `compare_schema`, the first entries
of conf/evaluate.yaml and conf/compare.yaml, so a misspelled key or a wrong type fails at start.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Optional

from hydra.core.config_store import ConfigStore
from omegaconf import MISSING

from footsteps.rollouts.modes import EVAL_MODES
from footsteps.rollouts.video import VideoConfig


@dataclass
class EvaluateConfig:
    run: str = MISSING  # a run folder (config.yaml + checkpoints/checkpoint.pt) or a checkpoint
    modes: list[str] = field(default_factory=lambda: list(EVAL_MODES))
    episodes: int = 5  # per mode
    seed: int = 0  # env seed of every mode: the same spawns and plans for every run
    num_envs: Optional[int] = None  # parallel simulations; None: min(episodes, run's num_envs)
    max_steps: Optional[int] = None  # episode truncation; None: the run's env.termination.max_steps
    out_dir: Optional[str] = None  # None: <run>/eval
    analysis_mode: str = "forward"  # mode of Table 8.1 and Figs 8.3-8.4 (first mode if absent)
    video: bool = True
    render: VideoConfig = field(default_factory=VideoConfig)  # how videos are rendered
    wandb: Optional[bool] = None  # None: true when the run logged to wandb
    wandb_mode: Optional[str] = None  # None: $WANDB_MODE, else offline
    decoder_checkpoint: Optional[str] = None  # replaces the run's decoder file (moved runs)
    device: str = "cpu"
    torch_threads: int = 0  # 0: torch's default


@dataclass
class CompareConfig:
    runs: list[str] = field(default_factory=list)  # run folders or checkpoint files
    sweep: Optional[str] = None  # a Hydra multirun folder: every subfolder with a config.yaml
    out_dir: Optional[str] = None  # None: <sweep>/compare, else ./compare
    reevaluate: bool = False  # evaluate again even where <run>/eval/metrics.json exists
    skip_incomplete: bool = False  # leave out (with a warning) runs without a checkpoint
    curves: str = "band"  # Fig 8.2: band (per architecture, mean ± std over its runs) | seeds (every run)
    # Fig 8.2's trailing moving average, in logged updates (1: none). The thesis plots 500
    # samples per point; at the paper's 57,600 frames per update, one update holds about 57,600 /
    # (mean episode length) episodes.
    smoothing_window: int = 1
    # How runs without an evaluation are evaluated (written to <run>/eval as usual).
    evaluate: EvaluateConfig = field(default_factory=lambda: EvaluateConfig(run="", video=False, wandb=False))


def register_configs() -> None:
    cs = ConfigStore.instance()
    cs.store(name="evaluate_schema", node=EvaluateConfig)
    cs.store(name="compare_schema", node=CompareConfig)
