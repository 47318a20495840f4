"""SAC's replay buffer: TorchRL's TensorDictReplayBuffer over a LazyTensorStorage (RAM), and its
file beside the checkpoint.

Only the keys the loss reads are stored (raw observations: the networks normalize them at
forward time), not the many task-state keys of a collected batch. The storage is a ring:
`cursor` is where the next transition goes, `len` how many slots hold one.

On disk (save / load): `replay-<transitions added>.pt` in the checkpoint folder, a plain dict of
tensors written to a temporary file, fsynced and renamed, read back with weights_only=True (and
mmap). The name carries the count so that the file a checkpoint refers to is never overwritten
before the checkpoint that replaces it is on disk: a run killed between the two writes resumes
from the previous checkpoint with its own file. save() removes the files older than the one the
previous save wrote.
"""

from __future__ import annotations

import errno
import os
import pickle
from pathlib import Path
from typing import Any

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer

from footsteps.checkpoint import CheckpointDiskFullError, CheckpointError
from footsteps.safe_files import check_regular_file, refused_global

KEYS = ("observation", "action", ("next", "observation"), ("next", "reward"), ("next", "terminated"), ("next", "done"))
FORMAT = 1
PREFIX = "replay-"


def _name(key) -> str:
    return ".".join(key) if isinstance(key, tuple) else key


def _key(name: str):
    parts = tuple(name.split("."))
    return parts if len(parts) > 1 else parts[0]


class Replay:
    """The buffer, what it holds (`state()`), and its file (`save` / `load`)."""

    def __init__(self, size: int, batch_size: int, device: str | torch.device = "cpu"):
        if size < 1 or batch_size < 1:
            raise ValueError(f"algo.buffer_size ({size}) and algo.batch_size ({batch_size}) must be positive")
        self.size, self.batch_size, self.device = int(size), int(batch_size), torch.device(device)
        self.buffer = self._new_buffer()
        self._saved: str | None = None  # the file the last save wrote (or load read)

    def _new_buffer(self) -> TensorDictReplayBuffer:
        # no batch_size here: sample_batches() gives its own (TorchRL warns when a
        # sample's size differs from the constructor's)
        return TensorDictReplayBuffer(storage=LazyTensorStorage(self.size, device=self.device))

    # -- contents -----------------------------------------------------------------------------

    def extend(self, batch: TensorDictBase) -> int:
        """Add a collected batch (any batch shape; flattened), keeping only KEYS."""
        missing = [_name(k) for k in KEYS if k not in batch.keys(True)]
        if missing:
            raise KeyError(f"the collected batch lacks {missing}, which SAC's replay buffer stores")
        flat = batch.select(*KEYS).reshape(-1)
        flat = TensorDict({k: flat.get(k).detach().to(self.device) for k in KEYS}, batch_size=flat.batch_size)
        self.buffer.extend(flat)
        return flat.numel()

    def sample_batches(self, count: int) -> list[TensorDictBase]:
        """`count` batches of batch_size transitions, split from one draw of count x batch_size:
        the same uniform sampling with replacement as `count` draws of batch_size, with the
        buffer's per-call bookkeeping paid once (~0.4 ms of a ~25 ms gradient step here)."""
        return list(self.buffer.sample(self.batch_size * count).split(self.batch_size))

    def __len__(self) -> int:
        return len(self.buffer)

    @property
    def cursor(self) -> int:
        return int(self.buffer._writer._cursor)

    @property
    def added(self) -> int:
        """Transitions added since the start of the run (the ring keeps the last `size`)."""
        return int(self.buffer._writer._write_count)

    def _valid(self) -> TensorDictBase | None:
        n = len(self)
        return None if n == 0 else self.buffer._storage._storage[:n]

    def spec(self) -> dict[str, list]:
        """Per stored key: [shape of one transition, dtype] (empty before the first batch)."""
        data = self._valid()
        if data is None:
            return {}
        return {_name(k): [list(data.get(k).shape[1:]), str(data.get(k).dtype)] for k in KEYS}

    def state(self) -> dict[str, Any]:
        """What the checkpoint records of the buffer (plain values)."""
        return {
            "file": self.file_name(),
            "len": len(self),
            "cursor": self.cursor,
            "added": self.added,
            "size": self.size,
            "keys": self.spec(),
        }

    def file_name(self) -> str:
        return f"{PREFIX}{self.added:012d}.pt"

    # -- on disk ------------------------------------------------------------------------------

    def save(self, folder: str | Path) -> Path:
        """Write the valid part and the cursor to folder/file_name(), atomically."""
        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        path = folder / self.file_name()
        data = self._valid()
        payload = {
            "format": FORMAT,
            "len": len(self),
            "cursor": self.cursor,
            "added": self.added,
            # clone: a slice of the storage is a view, and torch.save writes a view's whole
            # storage (the buffer's full capacity, 2.2 GB for arch=simple), not the slice
            "data": {} if data is None else {_name(k): data.get(k).cpu().clone() for k in KEYS},
        }
        tmp = folder / f".{path.name}.tmp-{os.getpid()}"
        try:
            with open(tmp, "wb") as f:
                torch.save(payload, f)
                f.flush()
                os.fsync(f.fileno())
            os.replace(tmp, path)
        except BaseException as err:
            tmp.unlink(missing_ok=True)
            if isinstance(err, OSError) and err.errno in (errno.ENOSPC, errno.EDQUOT):
                raise CheckpointDiskFullError(
                    err.errno,
                    f"the disk is full: writing the replay buffer to {path} failed; the previous "
                    "checkpoint and its buffer are intact. Free space there and run again to resume",
                ) from None
            raise
        keep = {path.name, self._saved}
        for old in folder.glob(f"{PREFIX}*.pt"):
            if old.name not in keep:
                old.unlink(missing_ok=True)
        for stale in folder.glob(f".{PREFIX}*.tmp-*"):
            if not stale.name.endswith(f"-{os.getpid()}"):
                stale.unlink(missing_ok=True)
        self._saved = path.name
        return path

    def load(self, folder: str | Path, state: dict[str, Any]) -> None:
        """Read back the file `state` (what state() gave) names, checked against it."""
        _check_record(state)
        path = Path(folder) / state["file"]
        if state["len"] == 0 and not path.exists():
            # An empty buffer may have no file: nothing was saved before the first batch.
            self.buffer = self._new_buffer()
            self._saved = None
            return
        payload = _read_payload(path)
        problems = _payload_mismatches(payload, state) + self._size_mismatches(state)
        if problems:
            raise CheckpointError(
                f"{path}: the replay buffer does not match the checkpoint: {'; '.join(problems)}; {_FIX}"
            )
        self._restore(payload["data"], state)
        self._saved = path.name

    def _size_mismatches(self, state: dict[str, Any]) -> list[str]:
        """Whether the recorded length and cursor fit this buffer's size."""
        if state["len"] > self.size or state["cursor"] >= max(self.size, 1):
            return [
                f"{state['len']} transitions at cursor {state['cursor']} do not fit "
                f"algo.buffer_size={self.size} (keep the run's buffer_size to resume it)"
            ]
        return []

    def _restore(self, data: dict[str, torch.Tensor], state: dict[str, Any]) -> None:
        """A new buffer holding `data`, its ring cursor and count as recorded."""
        buffer = self._new_buffer()
        if state["len"]:
            buffer.extend(TensorDict({_key(n): t for n, t in data.items()}, batch_size=[state["len"]]))
        buffer._writer._cursor = state["cursor"]
        buffer._writer._write_count = state["added"]
        self.buffer = buffer


_FIX = (
    "the checkpoint and its replay buffer do not belong together; restore the file from a "
    "backup, or start the run afresh (resume=false)"
)


def _check_record(state: dict[str, Any]) -> None:
    """The checkpoint's replay record has every field state() writes."""
    for field in ("file", "len", "cursor", "added", "keys"):
        if field not in state:
            raise CheckpointError(
                f"the checkpoint's replay record lacks {field!r}: it was not written by this SAC "
                "learner; start the run afresh (resume=false)"
            )


def _read_payload(path: Path) -> dict[str, Any]:
    """The replay file's dict, read with weights_only; a missing, foreign or broken file is a CheckpointError."""
    if not path.exists():
        raise CheckpointError(f"{path}: the replay buffer the checkpoint refers to is missing; {_FIX}")
    check_regular_file(path, "replay buffer")
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True, mmap=True)
    except pickle.UnpicklingError as err:
        name = refused_global(err)
        what = f"it references {name}, which a replay file never holds" if name else str(err).splitlines()[0]
        raise CheckpointError(f"{path}: refusing the replay buffer ({what}); {_FIX}") from None
    except Exception as err:  # truncated or foreign files raise several types
        raise CheckpointError(
            f"{path} is not a readable replay buffer ({type(err).__name__}: "
            f"{next(iter(str(err).splitlines()), '')}); {_FIX}"
        ) from None
    if not isinstance(payload, dict) or payload.get("format") != FORMAT or not isinstance(payload.get("data"), dict):
        raise CheckpointError(f"{path} is not a footsteps replay buffer of format {FORMAT}; {_FIX}")
    return payload


def _payload_mismatches(payload: dict[str, Any], state: dict[str, Any]) -> list[str]:
    """Where the file differs from the checkpoint's record: counts, keys, each tensor's shape and dtype."""
    data = payload["data"]
    problems = []
    for field in ("len", "cursor", "added"):
        if payload.get(field) != state[field]:
            problems.append(f"{field} {payload.get(field)} (the checkpoint recorded {state[field]})")
    if set(data) != set(state["keys"]):
        problems.append(f"keys {sorted(data)} (the checkpoint recorded {sorted(state['keys'])})")
        return problems
    for name, (shape, dtype) in state["keys"].items():
        t = data[name]
        if not isinstance(t, torch.Tensor):
            problems.append(f"{name} is a {type(t).__name__}, not a tensor")
        elif list(t.shape) != [state["len"], *shape] or str(t.dtype) != dtype:
            problems.append(
                f"{name} has shape {list(t.shape)} and {t.dtype} "
                f"(the checkpoint recorded {[state['len'], *shape]} and {dtype})"
            )
    return problems
