"""Run checkpoints: written atomically, read back safely, with errors that say what is wrong.

A checkpoint holds only tensors and plain Python values (dicts, lists, tuples, str, int, float,
bool, None): the RNG states are stored as such, so it is read with
`torch.load(weights_only=True)` and a file that references any other class (a planted
`__reduce__` to `os.system`, say) is refused before anything in it runs.
"""

from __future__ import annotations

import errno
import io
import os
import pickle
import random
from pathlib import Path
from typing import Any

import numpy as np
import torch

from footsteps.run_folder import CHECKPOINT_FILE, checkpoint_file
from footsteps.safe_files import UnsafeFileError, check_regular_file, refuse_torchscript, refused_global

# 2: RNG states as plain values (format 1 pickled numpy arrays and needed weights_only=False).
FORMAT_VERSION = 2
CHECKPOINT_NAME = Path(CHECKPOINT_FILE).name
_TMP_PREFIX = f".{CHECKPOINT_NAME}.tmp-"


class CheckpointError(RuntimeError):
    """A checkpoint file that is damaged or not footsteps's."""


class CheckpointDiskFullError(OSError):
    """The disk filled up while a checkpoint was written; the previous one is untouched."""


def checkpoint_path(run_dir: str | Path) -> Path:
    return checkpoint_file(run_dir)


def save_checkpoint(path: str | Path, state: dict[str, Any]) -> Path:
    """Serialize in memory, write a temporary file in the same folder, fsync, rename over `path`.

    A run killed while saving, or a full disk, leaves the previous checkpoint intact.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    buffer = io.BytesIO()  # serialized first, so a write error is the OS's, not torch's zip writer
    torch.save({"format": FORMAT_VERSION, **state}, buffer)
    tmp = path.with_name(f"{_TMP_PREFIX}{os.getpid()}")
    try:
        with open(tmp, "wb") as f:
            f.write(buffer.getbuffer())
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException as err:  # a failed or interrupted save: keep the old file, drop the partial one
        tmp.unlink(missing_ok=True)
        if isinstance(err, OSError) and err.errno in (errno.ENOSPC, errno.EDQUOT):
            previous = f"the previous checkpoint {path} is intact" if path.exists() else "no earlier checkpoint exists"
            raise CheckpointDiskFullError(
                err.errno,
                f"the disk is full: writing a {buffer.tell() / 1e6:.1f} MB checkpoint to {path.parent} "
                f"failed; {previous}. Free space there and run again to resume",
            ) from None
        raise
    return path


def remove_stale_temporaries(folder: str | Path) -> list[Path]:
    """Delete partial checkpoint files left by killed processes (call with the run lock held)."""
    removed = []
    for tmp in Path(folder).glob(f"{_TMP_PREFIX}*"):
        if tmp.name != f"{_TMP_PREFIX}{os.getpid()}":
            tmp.unlink(missing_ok=True)
            removed.append(tmp)
    return removed


def load_checkpoint(path: str | Path) -> dict[str, Any]:
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"no checkpoint at {path}")
    check_regular_file(path, "checkpoint")
    refuse_torchscript(path, "checkpoint")
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as err:
        name = refused_global(err)
        if name is None:
            raise _unreadable(path, err) from None
        hint = (" (footsteps before checkpoint format 2 stored numpy RNG states; such a run "
                "cannot be resumed safely: start it afresh)" if name.startswith("numpy") else "")
        raise UnsafeFileError(
            f"{path}: refusing to load the checkpoint: it references {name}, which a footsteps "
            f"checkpoint never holds, so loading it could run code{hint}"
        ) from None
    except Exception as err:  # torch raises several types for a truncated or foreign file
        raise _unreadable(path, err) from None
    if not isinstance(state, dict) or state.get("format") != FORMAT_VERSION:
        raise CheckpointError(
            f"{path} is not a footsteps checkpoint of format {FORMAT_VERSION} "
            f"(found {state.get('format') if isinstance(state, dict) else type(state).__name__})"
        )
    return state


def _unreadable(path: Path, err: Exception) -> CheckpointError:
    return CheckpointError(
        f"{path} is not a readable footsteps checkpoint ({type(err).__name__}: {_first_line(err)}); "
        "delete it to start the run afresh, or point run_dir at another run"
    )


def _first_line(err: Exception) -> str:
    return next(iter(str(err).splitlines()), "")


def rng_state() -> dict[str, Any]:
    """Torch, numpy and python global RNG states as a tensor and plain values."""
    kind, keys, pos, has_gauss, cached = np.random.get_state()
    return {
        "torch": torch.get_rng_state(),
        "numpy": {"kind": kind, "keys": keys.tolist(), "pos": int(pos),
                  "has_gauss": int(has_gauss), "cached_gaussian": float(cached)},
        "python": random.getstate(),
    }


def set_rng_state(state: dict[str, Any]) -> None:
    torch.set_rng_state(state["torch"])
    np_state = state["numpy"]
    np.random.set_state((np_state["kind"], np.asarray(np_state["keys"], dtype=np.uint32), np_state["pos"],
                         np_state["has_gauss"], np_state["cached_gaussian"]))
    version, internal, gauss = state["python"]
    random.setstate((version, tuple(internal), gauss))


# The learner's own entries of a checkpoint saved before footsteps/learners/ (always PPO's).
_PPO_TOP_LEVEL = ("critic", "optimizer", "return_norm")


def upgrade_checkpoint(state: dict[str, Any]) -> dict[str, Any]:
    """A checkpoint of an older footsteps in today's layout: the learner's entries under
    "learner" and the algorithm's name under "algo" (runs before algo=sac were all PPO)."""
    if "learner" not in state and all(key in state for key in _PPO_TOP_LEVEL):
        state = dict(state)
        state["learner"] = {key: state.pop(key) for key in _PPO_TOP_LEVEL}
        state.setdefault("algo", "ppo")
    return state
