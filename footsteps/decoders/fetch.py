"""Download MoCapAct's released multi-clip policies and find decoder checkpoints.

The release is one gzip tar, ``multiclip_policy.tar.gz`` (about 107 MB), in the Hugging Face
model repository ``microsoft/mocapact-models``. It is downloaded with ``huggingface_hub``'s
``hf_hub_download``, into the Hugging Face cache (``$HF_HUB_CACHE``, default
``~/.cache/huggingface/hub``): an interrupted download resumes, ``HF_HUB_OFFLINE=1`` uses the
cache only, ``HF_TOKEN`` is sent, ``HF_ENDPOINT`` picks a mirror. Before the download one
request without retries checks that the Hub answers, so that offline fails at once with
instructions for installing the files by hand. The archive's SHA-256 is checked against the
Hub's ETag of the file (an LFS file's ETag is its SHA-256).

We keep only the archive's two Lightning checkpoints: ``full_dataset`` (trained on all clips,
"general") and ``locomotion_dataset`` ("locomotion"), as ``<cache>/general.ckpt`` and
``<cache>/locomotion.ckpt``. Every file is written as ``*.partial`` and renamed only once
complete and validated, so an interruption never leaves a half file under the final name.
"""

from __future__ import annotations

import gzip
import hashlib
import os
import re
import shutil
import tarfile
import zlib
from pathlib import Path, PurePosixPath

from tqdm import tqdm

from .checkpoint import DecoderCheckpointError, load_decoder_checkpoint

__all__ = [
    "ARCHIVE_MEMBERS",
    "DecoderFetchError",
    "MOCAPACT_MODELS_URL",
    "cached_checkpoint_path",
    "default_cache_dir",
    "download_archive",
    "extract_checkpoints",
    "fetch_decoders",
    "resolve_checkpoint",
]

MOCAPACT_REPO = "microsoft/mocapact-models"
ARCHIVE_NAME = "multiclip_policy.tar.gz"
MOCAPACT_MODELS_URL = f"https://huggingface.co/{MOCAPACT_REPO}/resolve/main/{ARCHIVE_NAME}"
ARCHIVE_MEMBERS = {
    "general": "multiclip_policy/full_dataset/model/model.ckpt",
    "locomotion": "multiclip_policy/locomotion_dataset/model/model.ckpt",
}
DOWNLOAD_TIMEOUT_S = 15.0
_CHUNK = 1 << 20
_SHA256 = re.compile(r"[0-9a-f]{64}")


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
    endpoint: str | None = None,
    hub_cache: str | Path | None = None,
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
            + manual_install_instructions(_cache(cache_dir))
        )
    return fetch_decoders(cache_dir, endpoint=endpoint, hub_cache=hub_cache)[name]


def fetch_decoders(
    cache_dir: str | Path | None = None,
    force: bool = False,
    endpoint: str | None = None,
    hub_cache: str | Path | None = None,
    timeout: float = DOWNLOAD_TIMEOUT_S,
    progress: bool = True,
) -> dict[str, Path]:
    """Download the release archive (or take it from the Hugging Face cache), extract and
    validate both checkpoints. `endpoint`: a Hub endpoint (default: $HF_ENDPOINT or the Hub);
    `hub_cache`: the Hugging Face cache folder (default: $HF_HUB_CACHE)."""
    cache = _cache(cache_dir)
    targets = {name: cache / f"{name}.ckpt" for name in ARCHIVE_MEMBERS}
    if not force and all(target.is_file() for target in targets.values()):
        return targets
    cache.mkdir(parents=True, exist_ok=True)
    archive = download_archive(
        cache, force=force, endpoint=endpoint, hub_cache=hub_cache, timeout=timeout, progress=progress
    )
    return extract_checkpoints(archive, cache)


def download_archive(
    cache: Path,
    force: bool = False,
    endpoint: str | None = None,
    hub_cache: str | Path | None = None,
    timeout: float = DOWNLOAD_TIMEOUT_S,
    progress: bool = True,
) -> Path:
    """The release archive in the Hugging Face cache, downloaded unless it is there already
    (`force`: download again). `cache` is only named in the error messages."""
    from huggingface_hub import get_hf_file_metadata, hf_hub_download, hf_hub_url, is_offline_mode
    from huggingface_hub.errors import LocalEntryNotFoundError

    where = dict(repo_id=MOCAPACT_REPO, filename=ARCHIVE_NAME, cache_dir=hub_cache, endpoint=endpoint)
    if not force:
        try:
            return _checked(Path(hf_hub_download(**where, local_files_only=True)), None, cache)
        except LocalEntryNotFoundError:
            pass
    url = hf_hub_url(MOCAPACT_REPO, ARCHIVE_NAME, endpoint=endpoint)
    if is_offline_mode():
        raise DecoderFetchError(
            f"HF_HUB_OFFLINE is set and {ARCHIVE_NAME} is not in the Hugging Face cache.\n"
            + manual_install_instructions(cache, url)
        )
    try:
        # One request, no retries: offline, this fails now rather than after a minute of backoff.
        etag = get_hf_file_metadata(url, timeout=timeout).etag
        path = hf_hub_download(
            **where, force_download=force, etag_timeout=timeout, tqdm_class=None if progress else _SilentBar
        )
    except _hub_errors() as err:
        raise DecoderFetchError(
            f"could not download {url}: {_reason(err)}\n" + manual_install_instructions(cache, url)
        ) from None
    return _checked(Path(path), etag, cache)


def _hub_errors() -> tuple[type[BaseException], ...]:
    import httpx
    from huggingface_hub.errors import EntryNotFoundError, HfHubHTTPError, OfflineModeIsEnabled

    return (HfHubHTTPError, EntryNotFoundError, OfflineModeIsEnabled, httpx.HTTPError, OSError)


class _SilentBar(tqdm):
    def __init__(self, *args, **kwargs):
        kwargs["disable"] = True
        super().__init__(*args, **kwargs)


def _checked(path: Path, etag: str | None, cache: Path) -> Path:
    """`path` if its SHA-256 is the Hub's: `etag`, or, for a file already in the cache, the
    name of its blob (the Hugging Face cache names blobs by ETag). A mismatch deletes the blob,
    so that the next fetch downloads it again."""
    blob = path.resolve()
    expected = next((e for e in (etag, blob.name) if e and _SHA256.fullmatch(e)), None)
    if expected is None:
        raise DecoderFetchError(
            f"{path}: the Hub gave no SHA-256 for {ARCHIVE_NAME} (ETag {etag!r}), so it cannot be checked; "
            "is HF_ENDPOINT a Hugging Face Hub?\n" + manual_install_instructions(cache)
        )
    digest = hashlib.sha256()
    with blob.open("rb") as f:
        while chunk := f.read(_CHUNK):
            digest.update(chunk)
    if digest.hexdigest() != expected:
        blob.unlink(missing_ok=True)
        raise DecoderFetchError(
            f"{path}: SHA-256 {digest.hexdigest()} is not the Hub's {expected}: the download is corrupt "
            "and was deleted; fetch again (python -m footsteps.decoders fetch)"
        )
    return path


def _reason(err: BaseException) -> str:
    cause = err.__cause__ or err.__context__
    text = f"{type(err).__name__}: {err}"
    if cause is not None and str(cause) not in text:
        text += f" ({type(cause).__name__}: {cause})"
    return text


def manual_install_instructions(cache: Path, url: str = MOCAPACT_MODELS_URL) -> str:
    general, locomotion = (cache / f"{name}.ckpt" for name in ("general", "locomotion"))
    return (
        "To install the MoCapAct decoders by hand:\n"
        f"  1. on a machine with internet access, download {url} (about 107 MB);\n"
        f"  2. extract {ARCHIVE_MEMBERS['general']} to {general}\n"
        f"     and {ARCHIVE_MEMBERS['locomotion']} to {locomotion}\n"
        "     (or run `python -m footsteps.decoders fetch --cache-dir DIR` there and copy DIR's .ckpt files "
        f"to {cache});\n"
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
