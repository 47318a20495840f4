"""Run checkpoints: written atomically, read back safely, with errors that say what is wrong.

A checkpoint holds only tensors and plain Python values (dicts, lists, tuples, str, int, float,
bool, None): the RNG states are stored as such, so it is read with
`torch.load(weights_only=True)` and a file that references any other class (a planted
`__reduce__` to `os.system`, say) is refused before anything in it runs.

What it holds is then checked once, for resume and evaluation alike (`check_checkpoint_state`):
the entries every learner's Trainer writes, with their types, and every tensor anywhere in the
file finite. A NaN weight is the checkpoint's fault and is named so, before any env step.
Learner-specific entries live under `learner` (a dict) and are checked generically; loading one
into a module or optimizer goes through `load_state_checked`, which turns a missing key or a
shape that does not fit into one CheckpointError naming the file, the entry and the fix.
"""

from __future__ import annotations

import errno
import io
import os
import pickle
import random
from collections.abc import Iterator
from contextlib import contextmanager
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


def load_checkpoint(path: str | Path, validate: bool = True) -> dict[str, Any]:
    """Read a run checkpoint safely and check it (check_checkpoint_state); validate=False only
    reads it (tests of the writer, which save partial states)."""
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
        hint = (
            " (footsteps before checkpoint format 2 stored numpy RNG states; such a run "
            "cannot be resumed safely: start it afresh)"
            if name.startswith("numpy")
            else ""
        )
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
    if validate:
        check_checkpoint_state(state, path)
    return state


_FIX = "resume from an intact copy of the run, or start afresh (resume=false, or another run_dir)"

# The entries every Trainer writes: key -> (test, what it must be)
_COMMON = {
    "arch": (lambda v: isinstance(v, str) and bool(v), "a non-empty string (arch.name)"),
    "policy": (
        lambda v: isinstance(v, dict) and all(isinstance(k, str) and isinstance(t, torch.Tensor) for k, t in v.items()),
        "a dict of tensors (the policy's state_dict)",
    ),
    "frames": (lambda v: isinstance(v, int) and not isinstance(v, bool) and v >= 0, "an integer >= 0"),
    "updates": (lambda v: isinstance(v, int) and not isinstance(v, bool) and v >= 0, "an integer >= 0"),
    "rng": (
        lambda v: (
            isinstance(v, dict) and {"torch", "numpy", "python"} <= set(v) and isinstance(v["torch"], torch.Tensor)
        ),
        "a dict of the torch, numpy and python random states",
    ),
    "env_rng": (lambda v: isinstance(v, (list, tuple, dict)), "a list of the env's random streams"),
    "config": (lambda v: isinstance(v, dict) and isinstance(v.get("arch"), dict), "a dict (the run's resolved config)"),
}
REQUIRED_KEYS = tuple(_COMMON)
LEARNER_KEY = "learner"
# Entries that checkpoints of older runs lack: key -> (test, what it must be)
_OPTIONAL = {
    # the frames of the init_from chain before this run (a fresh run from scratch: 0)
    "frames_before": _COMMON["frames"],
}


def _show(value: Any) -> str:
    text = repr(value) if not isinstance(value, torch.Tensor) else f"a tensor of shape {tuple(value.shape)}"
    return text if len(text) <= 60 else text[:57] + "..."


def _entry_name(parts: tuple) -> str:
    return "".join(f"[{p!r}]" if i else str(p) for i, p in enumerate(parts))


def _non_finite(value: Any, parts: tuple = ()) -> tuple[tuple, torch.Tensor] | None:
    """The first tensor (its key path) holding NaN or inf anywhere inside `value`."""
    if isinstance(value, torch.Tensor):
        if (
            (value.is_floating_point() or value.is_complex())
            and value.numel()
            and not bool(torch.isfinite(value).all())
        ):
            return parts, value
        return None
    if isinstance(value, dict):
        items = value.items()
    elif isinstance(value, (list, tuple)):
        items = enumerate(value)
    else:
        return None
    for key, item in items:
        found = _non_finite(item, (*parts, key))
        if found is not None:
            return found
    return None


def check_checkpoint_state(state: dict, path: str | Path) -> None:
    """Raise one CheckpointError naming `path` and the fault, or return: the common entries with
    their types, `learner` a dict, arch and config agree, every tensor finite."""
    missing = [k for k in REQUIRED_KEYS if k not in state]
    if missing:
        raise CheckpointError(
            f"{path} has no {', '.join(repr(k) for k in missing)} "
            f"entr{'ies' if len(missing) > 1 else 'y'}: it is not a complete footsteps training "
            f"checkpoint (damaged, or written by something else); {_FIX}"
        )
    for key, (ok, kind) in {**_COMMON, **_OPTIONAL}.items():
        if key in state and not ok(state[key]):
            raise CheckpointError(
                f"{path}: the checkpoint's {key!r} entry is {_show(state[key])}, but "
                f"must be {kind}: the file is damaged; {_FIX}"
            )
    if LEARNER_KEY in state and not isinstance(state[LEARNER_KEY], dict):
        raise CheckpointError(
            f"{path}: the checkpoint's {LEARNER_KEY!r} entry is {_show(state[LEARNER_KEY])}, "
            f"but must be a dict of the learner's states: the file is damaged; {_FIX}"
        )
    config_arch = state["config"]["arch"].get("name")
    if config_arch is not None and config_arch != state["arch"]:
        raise CheckpointError(
            f"{path}: the checkpoint says arch={state['arch']!r} but its own config says "
            f"arch={config_arch!r}: the file is damaged or was altered; {_FIX}"
        )
    found = _non_finite({k: v for k, v in state.items() if k != "config"})
    if found is not None:
        parts, tensor = found
        bad = int((~torch.isfinite(tensor)).sum())
        raise CheckpointError(
            f"{path}: {_entry_name(parts)} holds {bad} non-finite value{'s' * (bad > 1)} (NaN or inf) of "
            f"{tensor.numel()}: the checkpoint is damaged (saved after the run diverged, or altered), "
            f"not a problem of the settings; {_FIX}"
        )


def checkpoint_entry(state: dict, path: str | Path, *keys: str, kind: type | tuple | None = None) -> Any:
    """state[keys[0]][keys[1]]..., or one CheckpointError naming the file and the missing entry.

    For a learner's own entries: `checkpoint_entry(state, path, "learner", "optimizer", kind=dict)`.
    """
    value: Any = state
    for depth, key in enumerate(keys):
        if not isinstance(value, dict) or key not in value:
            raise CheckpointError(
                f"{path} has no {_entry_name(keys[: depth + 1])} entry: it was written by another "
                f"learner or version, or is damaged; {_FIX}"
            )
        value = value[key]
    if kind is not None and not isinstance(value, kind):
        names = " or ".join(k.__name__ for k in (kind if isinstance(kind, tuple) else (kind,)))
        raise CheckpointError(
            f"{path}: the checkpoint's {_entry_name(keys)} entry is {_show(value)}, but "
            f"must be a {names}: the file is damaged; {_FIX}"
        )
    return value


def _first_lines(err: BaseException, n: int = 3) -> str:
    lines = [line.strip() for line in str(err).splitlines() if line.strip()]
    text = "; ".join(lines[:n]) + (f"; ... ({len(lines) - n} more)" if len(lines) > n else "")
    return text if len(text) <= 600 else text[:597] + "..."


_FIT = (
    "the checkpoint does not fit the networks this config builds (another arch, algo, "
    "hidden_sizes or observation keys?): train in another run_dir, or pass resume=false to "
    "start this run afresh"
)


@contextmanager
def checked_load(what: str, path: str | Path) -> Iterator[None]:
    """Around any loading of checkpoint entries (a learner's own load_state_dict, which loads
    several): a KeyError, a shape mismatch and the like become one CheckpointError naming `path`,
    `what` and the fix.  `with checked_load("the learner's state", path): learner.load_state_dict(s)`"""
    try:
        yield
    except CheckpointError:
        raise
    except (KeyError, RuntimeError, ValueError, TypeError, IndexError, AttributeError) as err:
        detail = f"missing entry {err}" if isinstance(err, KeyError) else _first_lines(err)
        raise CheckpointError(
            f"{path}: cannot load {what} from the checkpoint ({type(err).__name__}: {detail}); {_FIT}"
        ) from None


def load_state_checked(target: Any, state: Any, what: str, path: str | Path) -> None:
    """`target.load_state_dict(state)` (a module or an optimizer), or one CheckpointError that names
    `path`, `what` (e.g. "the critic") and the fix, for a missing or unexpected key, a tensor
    whose shape does not fit, or a state of the wrong kind."""
    fix = _FIT
    if not isinstance(state, dict):
        raise CheckpointError(
            f"{path}: {what} in the checkpoint is {_show(state)}, not a state dict: the file is damaged; {_FIX}"
        )
    with checked_load(what, path):
        target.load_state_dict(state)
    if isinstance(target, torch.optim.Optimizer):
        for group in target.param_groups:
            for param in group["params"]:
                for name, value in target.state.get(param, {}).items():
                    if isinstance(value, torch.Tensor) and value.dim() > 0 and value.shape != param.shape:
                        raise CheckpointError(
                            f"{path}: cannot load {what} from the checkpoint: its {name!r} state has "
                            f"shape {tuple(value.shape)} for a parameter of shape {tuple(param.shape)}; "
                            f"{fix}"
                        )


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
        "numpy": {
            "kind": kind,
            "keys": keys.tolist(),
            "pos": int(pos),
            "has_gauss": int(has_gauss),
            "cached_gaussian": float(cached),
        },
        "python": random.getstate(),
    }


def set_rng_state(state: dict[str, Any]) -> None:
    torch.set_rng_state(state["torch"])
    np_state = state["numpy"]
    np.random.set_state(
        (
            np_state["kind"],
            np.asarray(np_state["keys"], dtype=np.uint32),
            np_state["pos"],
            np_state["has_gauss"],
            np_state["cached_gaussian"],
        )
    )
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
