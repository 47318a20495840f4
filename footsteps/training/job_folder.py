"""Job folder names of a sweep: the job's overrides, with file paths shortened to a token.

`decoder.checkpoints.locomotion=/data/mocapact/locomotion/model.ckpt` would nest the job folder
four levels deep (the slashes) and make its name unreadable; it becomes
`decoder.checkpoints.locomotion=model-3f2a9c`: the file's stem and a hash of the full path, so
two different paths still give two folders and the same path the same folder on every launch
(which is what lets a re-launched sweep find and resume its jobs).
"""

from __future__ import annotations

import hashlib
import re

RESOLVER = "job_folder"
_ITEM = re.compile(r",(?=[\w.+~/-]+=)")  # item separators: a comma before the next key=


def _token(value: str) -> str:
    stem = value.rstrip("/").rsplit("/", 1)[-1].split(".", 1)[0] or "path"
    return f"{stem}-{hashlib.sha1(value.encode()).hexdigest()[:6]}"


def job_folder_name(override_dirname: str) -> str:
    """Hydra's override_dirname (key=value,key=value) with every path value tokenized."""
    items = []
    for item in _ITEM.split(override_dirname) if override_dirname else []:
        key, sep, value = item.partition("=")
        items.append(f"{key}{sep}{_token(value)}" if "/" in value else item)
    return ",".join(items)


def register_resolver() -> None:
    from omegaconf import OmegaConf

    if not OmegaConf.has_resolver(RESOLVER):
        OmegaConf.register_new_resolver(RESOLVER, job_folder_name)
