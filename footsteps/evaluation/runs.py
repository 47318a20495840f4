"""Find and load a training run: its resolved config, its checkpoint, and what it logged to.

A run folder holds config.yaml (the resolved config), checkpoints/checkpoint.pt, metrics.csv
and, for logger=wandb, a wandb/ offline run and wandb_run_id. A checkpoint file may be given
instead of the folder; its own embedded config is used when no config.yaml sits beside its run.
Every problem raises RunError naming the path and what is wrong.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from footsteps import run_folder
from footsteps.run_folder import CHECKPOINT_FILE, CONFIG_FILE

_NOT_RUN_FOLDERS = (".hydra", "wandb")


class RunError(ValueError):
    """The given path is not a usable training run."""


@dataclass(frozen=True)
class RunFiles:
    run_dir: Path  # the run folder (for a loose checkpoint file: the folder holding it)
    checkpoint: Path
    config_file: Path | None  # None: use the config stored in the checkpoint

    @property
    def metrics_csv(self) -> Path:
        return run_folder.metrics_file(self.run_dir)

    @property
    def wandb_id_file(self) -> Path:
        return run_folder.wandb_id_file(self.run_dir)


def locate_run(path: str | Path) -> RunFiles:
    """The files of the run at `path` (a run folder or a checkpoint file)."""
    if path is None or str(path).strip() in ("", "???"):
        raise RunError("no run given: pass run=PATH (a training run folder or a checkpoint file)")
    p = Path(path).expanduser()
    if not p.exists():
        raise RunError(f"{p}: no such file or folder (run= must be a training run folder or a checkpoint file)")
    if p.is_file():
        run_dir = run_folder.run_dir_of_checkpoint(p)
        config = run_folder.config_file(run_dir)
        return RunFiles(run_dir, p, config if config.is_file() else None)
    missing = [name for name in (CONFIG_FILE, CHECKPOINT_FILE) if not (p / name).is_file()]
    if missing:
        found = sorted(child.name for child in p.iterdir())[:10]
        raise RunError(
            f"{p} is not a training run folder: missing {' and '.join(missing)} "
            f"(found: {', '.join(found) or 'nothing'}). A run folder is what "
            "`python -m footsteps.train run_dir=...` writes; a checkpoint file may be passed instead."
        )
    return RunFiles(p, run_folder.checkpoint_file(p), run_folder.config_file(p))


def refuse_interpolations(config: dict, source: str | Path) -> None:
    """A saved config is resolved: a `${...}` in it (an interpolation or resolver, which could
    expand without bound or read the environment) means it was altered; refused."""
    stack = [("", config)]
    while stack:
        prefix, value = stack.pop()
        if isinstance(value, dict):
            stack += [(f"{prefix}.{k}" if prefix else str(k), v) for k, v in value.items()]
        elif isinstance(value, (list, tuple)):
            stack += [(f"{prefix}[{i}]", v) for i, v in enumerate(value)]
        elif isinstance(value, str) and "${" in value:
            raise RunError(
                f"{source}: {prefix}={value[:80]!r} is an interpolation; a saved footsteps "
                "config is resolved and holds none, so this file was altered: refusing it"
            )


def config_from_dict(config: dict, source: str | Path):
    """The typed footsteps Config of a saved (resolved) config dict."""
    from omegaconf import OmegaConf
    from omegaconf.errors import OmegaConfBaseException

    from footsteps.config import structured_config, upgrade_saved_config

    def build(d: dict):
        return OmegaConf.to_object(structured_config(d))

    try:
        return build(upgrade_saved_config(config))
    except OmegaConfBaseException as err:
        raise RunError(f"{source}: the saved config does not fit this version of footsteps' Config: {err}") from err
    except (TypeError, ValueError) as err:
        raise RunError(f"{source}: the saved config is not valid: {err}") from err


@dataclass
class LoadedRun:
    files: RunFiles
    config: Any  # footsteps.config.Config
    config_dict: dict
    state: dict  # the checkpoint (footsteps.checkpoint.load_checkpoint)

    @property
    def arch(self) -> str:
        return self.config.arch.name

    @property
    def frames(self) -> int:
        return int(self.state.get("frames", 0))

    @property
    def run_dir(self) -> Path:
        return self.files.run_dir

    @property
    def name(self) -> str:
        return self.files.run_dir.name

    @property
    def seed(self) -> int:
        return int(self.config.seed)

    @property
    def wandb_run_id(self) -> str | None:
        f = self.files.wandb_id_file
        return f.read_text().strip() or None if f.is_file() else None

    @property
    def used_wandb(self) -> bool:
        return self.config.logger.backend == "wandb" or self.wandb_run_id is not None


def load_run(path: str | Path, decoder_checkpoint: str | None = None) -> LoadedRun:
    """Locate, read and cross-check a run: config and checkpoint must be of one architecture."""
    files = locate_run(path)  # before the heavy imports: bad paths fail fast
    from footsteps.checkpoint import load_checkpoint

    try:
        state = load_checkpoint(files.checkpoint)
    except (FileNotFoundError, RuntimeError, ValueError) as err:  # ValueError: UnsafeFileError
        raise RunError(str(err)) from None
    for key in ("policy", "config"):
        if key not in state:
            raise RunError(f"{files.checkpoint} has no '{key}' entry: not a footsteps training checkpoint")
    if files.config_file is not None:
        from footsteps.safe_files import UnsafeFileError, load_yaml_bounded

        try:  # no aliases, a size limit: a hostile config.yaml fails at once
            config_dict = load_yaml_bounded(files.config_file, "run config")
        except (UnsafeFileError, FileNotFoundError) as err:
            raise RunError(str(err)) from None
        source = files.config_file
    else:
        config_dict = copy.deepcopy(state["config"])
        source = f"{files.checkpoint} (embedded config)"
    if not isinstance(config_dict, dict):
        raise RunError(f"{source} is not a footsteps config (a mapping)")
    refuse_interpolations(config_dict, source)
    config_arch = (config_dict.get("arch") or {}).get("name")
    ckpt_arch = state.get("arch") or (state["config"].get("arch") or {}).get("name")
    if config_arch != ckpt_arch:
        raise RunError(
            f"{files.checkpoint} was trained with arch={ckpt_arch}, but {source} says "
            f"arch={config_arch}: the checkpoint does not belong to this run's config"
        )
    config = config_from_dict(config_dict, source)
    if decoder_checkpoint:
        config.decoder.checkpoint = str(Path(decoder_checkpoint).expanduser())
    return LoadedRun(files, config, config_dict, state)


def find_sweep_runs(sweep: str | Path) -> list[Path]:
    """Every run folder under a Hydra multirun folder (any depth), sorted."""
    root = Path(sweep).expanduser()
    if not root.is_dir():
        raise RunError(f"{root}: no such folder (sweep= must be a Hydra multirun folder)")
    runs: list[Path] = []
    for config in sorted(root.rglob(CONFIG_FILE), key=lambda c: (len(c.parts), c)):
        folder = config.parent
        rel = folder.relative_to(root).parts
        if folder == root or any(part in _NOT_RUN_FOLDERS for part in rel):
            continue  # Hydra's own .hydra/config.yaml, wandb's files/config.yaml
        if any(folder.is_relative_to(run) for run in runs):
            continue
        runs.append(folder)
    runs.sort()
    if not runs:
        raise RunError(f"{root} holds no run folders (no subfolder has a {CONFIG_FILE})")
    return runs


def input_errors() -> tuple[type[BaseException], ...]:
    """Exceptions that mean bad input (reported as one message, no traceback, by the CLIs)."""
    errors: tuple[type[BaseException], ...] = (RunError, ValueError, FileNotFoundError)
    try:
        from footsteps.decoders import DecoderCheckpointError, DecoderFetchError

        errors += (DecoderFetchError, DecoderCheckpointError)
    except ImportError:
        pass
    return errors
