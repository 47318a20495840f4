"""Checks shared by every loader of a file a user may have got from someone else.

Run checkpoints and MoCapAct decoders both arrive as `torch.save` files. Before a byte of
pickle is read, a file must be a regular file (a FIFO would block forever, a directory is a
different mistake than a missing file) and must not be a TorchScript archive: `torch.load`
hands those to `torch.jit.load`, which runs the archive's code. A refused pickle global is
named the way a Python 3 user would write it (`os.system`, not `posix.system`).

The small text files of a run folder are read as untrusted too (docs/run_folder_trust.md):
a path read from a file stays inside its run folder (`confined_path`); YAML is read without
aliases and within a size limit (`load_yaml_bounded`); a CSV keeps only complete rows of sane
length (`read_csv_table`); and a cell written for a spreadsheet never starts a formula
(`spreadsheet_safe`). No imports beyond the standard library (yaml is imported when used).
"""

from __future__ import annotations

import _compat_pickle
import csv
import os
import re
import stat
import zipfile
from pathlib import Path
from typing import Any

__all__ = [
    "UnsafeFileError",
    "check_regular_file",
    "confined_path",
    "load_yaml_bounded",
    "python3_global",
    "python3_name",
    "read_csv_table",
    "refuse_torchscript",
    "refused_global",
    "spreadsheet_safe",
]


class UnsafeFileError(ValueError):
    """A file that could run code, or that cannot be read as a plain file, was refused."""


# C modules whose functions pickle under their implementation's name.
_PUBLIC_MODULE = {
    "posix": "os",
    "nt": "os",
    "_io": "io",
    "_operator": "operator",
    "_functools": "functools",
    "_pickle": "pickle",
    "_codecs": "codecs",
}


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


# -- paths read from a run's files ------------------------------------------------------------


def confined_path(base: str | Path, relative: Any, what: str) -> Path:
    """`base / relative`, resolved (symlinks included), when it stays inside `base`; else raise.

    `relative` comes from a file (a plot's path in metrics.json, say): an absolute path, `..`, or a
    link that leads out of the folder is refused, so a report never embeds a file from elsewhere.
    """
    if not isinstance(relative, str) or not relative or "\x00" in relative:
        raise UnsafeFileError(f"{what}: {relative!r} is not a relative file path")
    root = Path(base).resolve()
    target = (root / relative).resolve()
    if Path(relative).is_absolute() or not target.is_relative_to(root):
        raise UnsafeFileError(
            f"{what}: {relative!r} leads outside {root} (to {target}); refusing to read it: a run's "
            "files may only name files inside the run's own folder"
        )
    return target


# -- YAML -------------------------------------------------------------------------------------

MAX_YAML_BYTES = 1_000_000  # a resolved footsteps config is a few KB


def load_yaml_bounded(path: str | Path, what: str, max_bytes: int = MAX_YAML_BYTES) -> Any:
    """Parse a YAML file safely: a regular file of at most `max_bytes`, plain data only (no tags
    beyond YAML's own), and no aliases, so a "billion laughs" file fails at once."""
    import yaml

    path = Path(path)
    check_regular_file(path, what)
    with open(path, "rb") as f:
        data = f.read(max_bytes + 1)
    if len(data) > max_bytes:
        raise UnsafeFileError(
            f"{what} {path} is larger than {max_bytes} bytes; refusing to parse it "
            "(a footsteps config is a few kilobytes: is this the right file?)"
        )

    class NoAliasLoader(yaml.SafeLoader):  # pure Python: the C loader composes aliases itself
        def compose_node(self, parent, index):
            if self.check_event(yaml.AliasEvent):
                raise UnsafeFileError(
                    f"{what} {path} uses a YAML alias (*{self.peek_event().anchor}, line "
                    f"{self.peek_event().start_mark.line + 1}); refusing it: aliases can expand a small "
                    "file into an enormous one, and a footsteps config has none"
                )
            return super().compose_node(parent, index)

    loader = NoAliasLoader(data)
    try:
        return loader.get_single_data()
    except yaml.YAMLError as err:
        problem = getattr(err, "problem", None) or str(err).splitlines()[0]
        mark = getattr(err, "problem_mark", None)
        where = f" (line {mark.line + 1})" if mark is not None else ""
        raise UnsafeFileError(f"{what} {path} is not valid YAML{where}: {problem}") from None
    except RecursionError:
        raise UnsafeFileError(f"{what} {path} is nested too deeply to be a footsteps config") from None
    finally:
        loader.dispose()


# -- CSV --------------------------------------------------------------------------------------

MAX_CSV_LINE = 64 * 1024  # a footsteps metrics row is a few KB; the csv module's field limit is 128 KB


def read_csv_table(path: str | Path, max_line: int = MAX_CSV_LINE) -> tuple[list[str], list[dict[str, str]], list[str]]:
    """(header, rows, problems) of a CSV file written one row per line, as footsteps writes them.

    Only complete rows are kept: a torn last line (no newline: a crash mid-write), a line longer
    than `max_line`, or a row with another number of fields than the header is dropped, and each
    reason is listed in `problems`. Never raises on content (a missing file: FileNotFoundError).
    """
    header: list[str] = []
    rows: list[dict[str, str]] = []
    problems: list[str] = []
    with open(path, newline="", encoding="utf-8", errors="replace") as f:
        number = 0
        while True:
            line = f.readline(max_line + 1)
            if not line:
                break
            number += 1
            if len(line) > max_line and not line.endswith("\n"):
                while line and not line.endswith("\n"):
                    line = f.readline(max_line + 1)
                problems.append(f"line {number} is longer than {max_line} characters")
                continue
            if not line.endswith("\n"):
                problems.append(f"line {number}, the last, is torn (no newline: a write was cut short)")
                break
            if not line.strip():
                continue
            try:
                fields = next(csv.reader([line]))
            except (csv.Error, StopIteration) as err:
                problems.append(f"line {number} is not CSV ({err})")
                continue
            if not header:
                if number != 1:
                    problems.append("the header line is damaged")
                    break
                header = fields
                continue
            if len(fields) != len(header):
                problems.append(f"line {number} has {len(fields)} fields, the header {len(header)}")
                continue
            rows.append(dict(zip(header, fields)))
    return header, rows, problems


_FORMULA_START = ("=", "+", "-", "@", "\t", "\r")


def spreadsheet_safe(value: Any) -> Any:
    """A CSV cell that a spreadsheet shows as text: a string starting a formula (=, +, -, @, tab,
    CR) gets a leading apostrophe; numbers, and strings that are numbers, are kept."""
    if not isinstance(value, str) or not value.startswith(_FORMULA_START):
        return value
    try:
        float(value)
        return value
    except ValueError:
        return "'" + value
