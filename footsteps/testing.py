"""Tiny trained runs for tests of evaluation and comparison (seconds, not hours).

smoke_run(run_dir, arch) trains `experiment=smoke` at toy size in-process through
footsteps.train.run_training, composing the config with Hydra exactly as the CLI does; the
hierarchical archs get a small decoder checkpoint in the real MoCapAct format
(footsteps.decoders.testing).
"""

from __future__ import annotations

from pathlib import Path

from footsteps import run_folder
from footsteps.conf_dir import conf_dir

CONF_DIR = conf_dir()
SMOKE_OVERRIDES = (
    "experiment=smoke",
    "algo.total_frames=1024",
    "algo.frames_per_batch=512",
    "logger=csv",
)


def compose_train_config(overrides: list[str]):
    """The typed training Config for `python -m footsteps.train OVERRIDES`."""
    from hydra import compose, initialize_config_dir
    from omegaconf import OmegaConf

    from footsteps.config import register_configs

    register_configs()
    with initialize_config_dir(str(CONF_DIR), version_base="1.3"):
        dcfg = compose("config", overrides=list(overrides))
    return OmegaConf.to_object(dcfg)


DECODER_SEEDS = {"locomotion": 0, "general": 1}  # two different (random) decoders


def decoder_checkpoint(path: str | Path, embed_size: int = 8, seed: int = 0) -> Path:
    """A small decoder file in MoCapAct's format at `path` (kept if it exists)."""
    from footsteps.decoders.testing import write_mocapact_checkpoint

    path = Path(path)
    if not path.is_file():
        path.parent.mkdir(parents=True, exist_ok=True)
        write_mocapact_checkpoint(path, embed_size=embed_size, seed=seed)
    return path


def smoke_run(run_dir: str | Path, arch: str = "simple", extra: list[str] | tuple = ()) -> Path:
    """Train a toy run of `arch` into run_dir (once: an existing checkpoint is kept)."""
    from footsteps.train import run_training

    run_dir = Path(run_dir)
    if run_folder.checkpoint_file(run_dir).is_file():
        return run_dir
    overrides = [*SMOKE_OVERRIDES, f"arch={arch}", f"run_dir={run_dir}", *extra]
    if arch != "simple":
        decoder = decoder_checkpoint(run_dir.parent / f"{arch}_decoder.ckpt", seed=DECODER_SEEDS.get(arch, 0))
        overrides.append(f"decoder.checkpoint={decoder}")
    cfg = compose_train_config(overrides)
    run_training(cfg, run_dir)
    return run_dir
