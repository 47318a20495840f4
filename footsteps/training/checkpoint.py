"""Run checkpoints: written atomically, read back with errors that say what is wrong."""

from __future__ import annotations

import os
import random
from pathlib import Path
from typing import Any

import numpy as np
import torch

from footsteps.run_folder import checkpoint_file

FORMAT_VERSION = 1


def checkpoint_path(run_dir: str | Path) -> Path:
    return checkpoint_file(run_dir)


def save_checkpoint(path: str | Path, state: dict[str, Any]) -> Path:
    """torch.save to a temporary file in the same folder, fsync, then rename over `path`.

    A run killed while saving leaves the previous checkpoint intact.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    try:
        with open(tmp, "wb") as f:
            torch.save({"format": FORMAT_VERSION, **state}, f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:  # a failed or interrupted save: keep the old file, drop the partial one
        tmp.unlink(missing_ok=True)
        raise
    return path


def load_checkpoint(path: str | Path) -> dict[str, Any]:
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no checkpoint at {path}")
    try:
        # Our own file: it holds RNG states (numpy, python) besides tensors.
        state = torch.load(path, map_location="cpu", weights_only=False)
    except Exception as err:  # torch raises several types for a truncated or foreign file
        raise RuntimeError(
            f"{path} is not a readable footsteps checkpoint ({type(err).__name__}: {err}); "
            "delete it to start the run afresh, or point run_dir at another run"
        ) from err
    if not isinstance(state, dict) or state.get("format") != FORMAT_VERSION:
        raise RuntimeError(
            f"{path} is not a footsteps checkpoint of format {FORMAT_VERSION} "
            f"(found {state.get('format') if isinstance(state, dict) else type(state).__name__})"
        )
    return state


def rng_state() -> dict[str, Any]:
    return {"torch": torch.get_rng_state(), "numpy": np.random.get_state(), "python": random.getstate()}


def set_rng_state(state: dict[str, Any]) -> None:
    torch.set_rng_state(state["torch"])
    np.random.set_state(state["numpy"])
    random.setstate(state["python"])
