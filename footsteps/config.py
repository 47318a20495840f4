"""Structured-config schemas: every key Hydra may compose, with its type and default.

Registered in Hydra's ConfigStore as `config_schema`, the first entry of conf/config.yaml's
defaults, so a misspelled key or a value of the wrong type fails at start with Hydra's message.
The env-side dataclasses are the env's own settings (footsteps.envs.config), reused here.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Optional

from hydra.core.config_store import ConfigStore
from omegaconf import MISSING

from footsteps.envs.config import EnvConfig, RewardConfig, TaskConfig


@dataclass
class DecoderConfig:
    """The frozen MoCapAct low-level decoder; set by arch=locomotion|general, none for simple."""

    name: Optional[str] = None  # released checkpoint: locomotion | general; None: no decoder
    checkpoint: Optional[str] = None  # a local .ckpt file; overrides `name`
    cache_dir: Optional[str] = None  # default: $FOOTSTEPS_CACHE or ~/.cache/footsteps/decoders
    auto_fetch: bool = True  # download MoCapAct's release on first use when missing
    max_latent: float = 3.0  # the policy's latent box, +-


@dataclass
class ArchConfig:
    name: str = MISSING  # simple | locomotion | general (each also sets `decoder`)
    init_std: float = 0.5  # initial action std of the policy
    action_bound: float = 1.0  # the policy's action box, +-


@dataclass
class PPOConfig:
    total_frames: int = 100_000_000
    frames_per_batch: int = 57_600
    epochs: int = 4
    minibatch_size: int = 9_600
    clip_epsilon: float = 0.2
    target_kl: Optional[float] = 0.3  # stop the epochs once approx. KL > 1.5 * target (SB3)
    max_grad_norm: float = 1.0
    gae_lambda: float = 0.95
    gamma: float = 0.99
    entropy_coef: float = 0.0
    critic_coef: float = 0.5
    lr: float = 1e-4
    normalize_observations: bool = True
    normalize_rewards: bool = True
    hidden_sizes: list[int] = field(default_factory=lambda: [1024, 1024, 1024])
    activation: str = "tanh"  # tanh | relu | elu


@dataclass
class CollectorConfig:
    """How frames are collected. `backend` follows torchrl.collectors.Collector."""

    name: str = "single"
    backend: str = "direct"  # direct (in-process) | process | ray
    num_workers: int = 1  # collector processes (process / ray), each with its own batched env
    sync: bool = True
    ray_address: Optional[str] = None  # ray: an existing cluster ("auto"), else a local one


@dataclass
class LoggerConfig:
    backend: str = "wandb"  # wandb | csv | none
    project: str = "footsteps"
    group: Optional[str] = None
    entity: Optional[str] = None
    mode: Optional[str] = None  # wandb mode; None: $WANDB_MODE, else offline
    tags: list[str] = field(default_factory=list)
    progress_bar: bool = True


@dataclass
class Config:
    arch: ArchConfig = field(default_factory=ArchConfig)
    decoder: DecoderConfig = field(default_factory=DecoderConfig)
    env: EnvConfig = field(default_factory=EnvConfig)
    task: TaskConfig = field(default_factory=TaskConfig)
    reward: RewardConfig = field(default_factory=RewardConfig)
    algo: PPOConfig = field(default_factory=PPOConfig)
    collector: CollectorConfig = field(default_factory=CollectorConfig)
    logger: LoggerConfig = field(default_factory=LoggerConfig)
    experiment: str = "default"
    seed: int = 0
    device: str = "cpu"
    torch_threads: int = 0  # 0: torch's default
    run_dir: Optional[str] = None  # None: Hydra's output dir
    resume: bool = True  # continue from run_dir's checkpoint when there is one
    checkpoint_every: int = 10  # updates between checkpoints (and one at the end)
    extra: dict[str, Any] = field(default_factory=dict)  # free-form notes, logged with the run


def register_configs() -> None:
    ConfigStore.instance().store(name="config_schema", node=Config)
