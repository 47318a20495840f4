"""Download MoCapAct's released multi-clip policies and find decoder checkpoints.

The release is one gzip tar, ``multiclip_policy.tar.gz`` (about 107 MB), in the model
repository ``microsoft/mocapact-models``. We keep only its two Lightning checkpoints:
``full_dataset`` (trained on all clips, "general") and ``locomotion_dataset``
("locomotion"), as ``<cache>/general.ckpt`` and ``<cache>/locomotion.ckpt``.
Every file is written as ``*.partial`` and renamed only once complete and validated,
so an interrupted download never leaves a half file under the final name.
"""

from __future__ import annotations

import gzip
import os
import shutil
import socket
import tarfile
import urllib.error
import urllib.request
import zlib
from pathlib import Path, PurePosixPath
from typing import IO

from tqdm import tqdm

from .checkpoint import DecoderCheckpointError, load_decoder_checkpoint

__all__ = [
    "ARCHIVE_MEMBERS",
    "DecoderFetchError",
    "MOCAPACT_MODELS_URL",
    "cached_checkpoint_path",
    "default_cache_dir",
    "extract_checkpoints",
    "fetch_decoders",
    "resolve_checkpoint",
]

MOCAPACT_MODELS_URL = "https://huggingface.co/microsoft/mocapact-models/resolve/main/multiclip_policy.tar.gz"
ARCHIVE_NAME = "multiclip_policy.tar.gz"
ARCHIVE_MEMBERS = {
    "general": "multiclip_policy/full_dataset/model/model.ckpt",
    "locomotion": "multiclip_policy/locomotion_dataset/model/model.ckpt",
}
DOWNLOAD_TIMEOUT_S = 15.0
_CHUNK = 1 << 20


class DecoderFetchError(RuntimeError):
    """The decoder checkpoints could not be downloaded, extracted or found."""


def default_cache_dir() -> Path:
    """``$FOOTSTEPS_CACHE`` if set, else ``~/.cache/footsteps/decoders``."""
    env = os.environ.get("FOOTSTEPS_CACHE")
    return Path(env).expanduser() if env else Path.home() / ".cache" / "footsteps" / "decoders"


def cached_checkpoint_path(name: str, cache_dir: str | Path | None = None) -> Path:
    if name not in ARCHIVE_MEMBERS:
        raise ValueError(f"unknown decoder {name!r}; choose one of {sorted(ARCHIVE_MEMBERS)} or pass a path")
    return _cache(cache_dir) / f"{name}.ckpt"


def _cache(cache_dir: str | Path | None) -> Path:
    return Path(cache_dir).expanduser() if cache_dir is not None else default_cache_dir()


def resolve_checkpoint(
    name: str,
    path: str | Path | None,
    cache_dir: str | Path | None = None,
    auto_fetch: bool = True,
    url: str = MOCAPACT_MODELS_URL,
) -> Path:
    """The checkpoint file to load: ``path`` if given, else the cached ``name``.

    A missing cached file is downloaded when ``auto_fetch``; offline this fails fast
    with instructions for installing the files by hand.
    """
    if path is not None:
        explicit = Path(path).expanduser()
        if not explicit.exists():
            raise DecoderFetchError(f"decoder checkpoint {explicit} (decoder.checkpoint) does not exist")
        return explicit  # a directory or FIFO is named as such by the loader
    cached = cached_checkpoint_path(name, cache_dir)
    if cached.is_file():
        return cached
    if not auto_fetch:
        raise DecoderFetchError(
            f"decoder checkpoint {cached} is not there and auto-fetch is off.\n"
            + manual_install_instructions(_cache(cache_dir), url)
        )
    return fetch_decoders(cache_dir, url=url)[name]


def fetch_decoders(
    cache_dir: str | Path | None = None,
    force: bool = False,
    url: str = MOCAPACT_MODELS_URL,
    timeout: float = DOWNLOAD_TIMEOUT_S,
    progress: bool = True,
) -> dict[str, Path]:
    """Download the release archive, extract and validate both checkpoints."""
    cache = _cache(cache_dir)
    targets = {name: cache / f"{name}.ckpt" for name in ARCHIVE_MEMBERS}
    if not force and all(target.is_file() for target in targets.values()):
        return targets
    cache.mkdir(parents=True, exist_ok=True)
    archive = cache / ARCHIVE_NAME
    try:
        download(url, archive, timeout=timeout, progress=progress)
        return extract_checkpoints(archive, cache)
    finally:
        archive.unlink(missing_ok=True)  # only the two checkpoints are kept


def download(url: str, target: Path, timeout: float = DOWNLOAD_TIMEOUT_S, progress: bool = True) -> Path:
    """Stream ``url`` to ``target`` (through ``target.partial``) with a progress bar."""
    partial = target.with_name(target.name + ".partial")
    try:
        with urllib.request.urlopen(url, timeout=timeout) as response, partial.open("wb") as out:
            _copy_with_progress(response, out, _content_length(response), target.name, progress)
    except (urllib.error.URLError, socket.timeout, TimeoutError, ConnectionError) as err:
        partial.unlink(missing_ok=True)
        raise DecoderFetchError(
            f"could not download {url}: {_reason(err)}\n" + manual_install_instructions(target.parent, url)
        ) from err
    except BaseException:
        partial.unlink(missing_ok=True)
        raise
    partial.replace(target)
    return target


def _content_length(response) -> int | None:
    length = response.headers.get("Content-Length")
    return int(length) if length and length.isdigit() else None


def _copy_with_progress(source: IO[bytes], out: IO[bytes], total: int | None, label: str, progress: bool) -> None:
    with tqdm(total=total, unit="B", unit_scale=True, unit_divisor=1024, desc=label, disable=not progress) as bar:
        while chunk := source.read(_CHUNK):
            out.write(chunk)
            bar.update(len(chunk))


def _reason(err: BaseException) -> str:
    reason = getattr(err, "reason", None) or err
    return f"{type(err).__name__}: {reason}"


def manual_install_instructions(cache: Path, url: str = MOCAPACT_MODELS_URL) -> str:
    general, locomotion = (cache / f"{name}.ckpt" for name in ("general", "locomotion"))
    return (
        "To install the MoCapAct decoders by hand:\n"
        f"  1. on a machine with internet access, download {url} (about 107 MB);\n"
        f"  2. extract {ARCHIVE_MEMBERS['general']} to {general}\n"
        f"     and {ARCHIVE_MEMBERS['locomotion']} to {locomotion}\n"
        f"     (or run `python -m footsteps.decoders fetch --cache-dir DIR` there and copy DIR's .ckpt files to {cache});\n"
        "  3. or set decoder.checkpoint=PATH to use any local MoCapAct multi-clip checkpoint file."
    )


# --- extraction ---------------------------------------------------------------------


def extract_checkpoints(archive: str | Path, cache_dir: str | Path) -> dict[str, Path]:
    """Extract and validate both checkpoints of a ``multiclip_policy.tar.gz``."""
    archive, cache = Path(archive), Path(cache_dir)
    partials = {name: cache / f"{name}.ckpt.partial" for name in ARCHIVE_MEMBERS}
    try:
        _extract_members(archive, partials)
        for name, partial in partials.items():
            _validate(partial, archive, ARCHIVE_MEMBERS[name])
        targets = {name: cache / f"{name}.ckpt" for name in ARCHIVE_MEMBERS}
        for name, partial in partials.items():
            partial.replace(targets[name])
        return targets
    finally:
        for partial in partials.values():
            partial.unlink(missing_ok=True)


def _extract_members(archive: Path, partials: dict[str, Path]) -> None:
    wanted = {member: name for name, member in ARCHIVE_MEMBERS.items()}
    found: set[str] = set()
    try:
        with tarfile.open(archive, "r:gz") as tar:
            for member in tar:
                _check_member_path(member, archive)
                if member.name in wanted:
                    _copy_member(tar, member, partials[wanted[member.name]], archive)
                    found.add(member.name)
    except (tarfile.TarError, EOFError, gzip.BadGzipFile, zlib.error) as err:
        raise DecoderFetchError(f"{archive} is not a readable gzip tar archive: {err}") from err
    missing = sorted(set(wanted) - found)
    if missing:
        raise DecoderFetchError(f"{archive} has no {missing}; is it MoCapAct's {ARCHIVE_NAME}?")


def _check_member_path(member: tarfile.TarInfo, archive: Path) -> None:
    # Safe extraction: refuse archives naming absolute paths or climbing with '..'.
    path = PurePosixPath(member.name)
    if path.is_absolute() or ".." in path.parts or member.name.startswith(("/", "\\")):
        raise DecoderFetchError(f"{archive}: refusing unsafe member path {member.name!r}")


def _copy_member(tar: tarfile.TarFile, member: tarfile.TarInfo, target: Path, archive: Path) -> None:
    if not member.isfile():
        raise DecoderFetchError(f"{archive}: {member.name} is not a regular file")
    source = tar.extractfile(member)
    with source, target.open("wb") as out:
        shutil.copyfileobj(source, out, _CHUNK)


def _validate(checkpoint: Path, archive: Path, member: str) -> None:
    try:
        load_decoder_checkpoint(checkpoint)
    except DecoderCheckpointError as err:
        raise DecoderFetchError(f"{archive}: {member} is not a valid decoder checkpoint: {err}") from err
