"""Checks shared by every loader of a file a user may have got from someone else.

Run checkpoints and MoCapAct decoders both arrive as `torch.save` files. Before a byte of
pickle is read, a file must be a regular file (a FIFO would block forever, a directory is a
different mistake than a missing file) and must not be a TorchScript archive: `torch.load`
hands those to `torch.jit.load`, which runs the archive's code. A refused pickle global is
named the way a Python 3 user would write it (`os.system`, not `posix.system`).
"""

from __future__ import annotations

import _compat_pickle
import os
import re
import stat
import zipfile
from pathlib import Path

__all__ = [
    "UnsafeFileError",
    "check_regular_file",
    "python3_global",
    "python3_name",
    "refuse_torchscript",
    "refused_global",
]


class UnsafeFileError(ValueError):
    """A file that could run code, or that cannot be read as a plain file, was refused."""


# C modules whose functions pickle under their implementation's name.
_PUBLIC_MODULE = {"posix": "os", "nt": "os", "_io": "io", "_operator": "operator",
                  "_functools": "functools", "_pickle": "pickle", "_codecs": "codecs"}


def python3_global(module: str, name: str) -> tuple[str, str]:
    """A pickled global's Python 3 module and name (protocol-2 pickles say __builtin__.set)."""
    if (module, name) in _compat_pickle.NAME_MAPPING:
        return _compat_pickle.NAME_MAPPING[(module, name)]
    return _compat_pickle.IMPORT_MAPPING.get(module, module), name


def python3_name(module: str, name: str) -> str:
    """`module.name` as a Python 3 user writes it: C modules by their facade (os, not posix)."""
    module, name = python3_global(module, name)
    return f"{_PUBLIC_MODULE.get(module, module)}.{name}"


def check_regular_file(path: Path, what: str) -> None:
    """Raise unless `path` is an existing regular file (symlinks to one are fine)."""
    try:
        mode = os.stat(path).st_mode
    except FileNotFoundError:
        raise FileNotFoundError(f"{what} {path} does not exist") from None
    except OSError as err:
        raise UnsafeFileError(f"{what} {path} cannot be read: {err.strerror}") from None
    if stat.S_ISDIR(mode):
        raise UnsafeFileError(f"{what} {path} is a directory, not a file; give the file inside it")
    if not stat.S_ISREG(mode):
        kind = "a FIFO" if stat.S_ISFIFO(mode) else "a socket" if stat.S_ISSOCK(mode) else "not a regular file"
        raise UnsafeFileError(f"{what} {path} is {kind}; refusing to read it (give a regular file)")


def refuse_torchscript(path: Path, what: str) -> None:
    """TorchScript archives carry code (`code/`, `constants.pkl`); torch.load would run it."""
    if not zipfile.is_zipfile(path):
        return
    try:
        with zipfile.ZipFile(path) as archive:
            names = archive.namelist()
    except (zipfile.BadZipFile, OSError):
        return  # torch.load reports the damage
    if any(n.endswith("/constants.pkl") or "/code/" in n for n in names):
        raise UnsafeFileError(
            f"{what} {path} is a TorchScript archive, which carries code; refusing to load it "
            "(only torch.save checkpoints of tensors are read)"
        )


# torch's weights-only unpickler names the refused global in one of these forms (builtins.x
# is printed as plain x).
_TORCH_REFUSED = re.compile(r"GLOBAL ([\w.]+) (?:was not an allowed global|whose module)")


def refused_global(err: BaseException) -> str | None:
    """The global torch.load(weights_only=True) refused, from its error, in Python 3 spelling."""
    match = _TORCH_REFUSED.search(str(err))
    if not match:
        return None
    module, _, name = match.group(1).rpartition(".")
    return python3_name(module or "builtins", name)
