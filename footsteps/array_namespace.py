"""numpy or torch for one computation: the task maths runs on whatever the caller holds.

The env calls the task and observation functions on its physics' own arrays every control step
(MuJoCo: numpy on the host; MuJoCo Warp: torch tensors on its device); episode starts, analysis
code and tests call the same functions with numpy arrays. Each
function picks its namespace from its inputs, so there is one formula for both, numpy in gives
numpy out, and a tensor stays on its device. torch is looked up, not imported: the task code
runs without it.
"""

from __future__ import annotations

import sys

import numpy as np


def namespace(*arrays):
    """The torch module if any of `arrays` is a torch tensor, else numpy."""
    torch = sys.modules.get("torch")
    if torch is not None and any(isinstance(a, torch.Tensor) for a in arrays):
        return torch
    return np


def asarray(x, xp):
    """`x` as an array of namespace `xp` (numpy: np.asarray; torch: tensors are kept as they are)."""
    return x if xp is not np else np.asarray(x)


def constant(value, like):
    """numpy constant `value` in the namespace, dtype and device of the array `like`."""
    if isinstance(like, np.ndarray) or namespace(like) is np:
        return np.asarray(value, dtype=np.asarray(like).dtype)
    import torch

    return torch.as_tensor(np.asarray(value), dtype=like.dtype, device=like.device)


def copy(x):
    """A copy of the array `x` (numpy .copy(), torch .clone())."""
    return x.copy() if namespace(x) is np else x.clone()


def norm(x):
    """Euclidean norm over the last axis."""
    if namespace(x) is np:
        return np.linalg.norm(x, axis=-1)
    import torch

    return torch.linalg.vector_norm(x, dim=-1)
