"""Rotation maths, the project's one copy: quaternions (w, x, y, z, MuJoCo's order) and yaw.

Poses of footsteps, boxes and targets are (x, y, z, yaw) rows; the functions on them rotate
about the world z axis only. Quaternion helpers take numpy arrays; `yaw_quat` also takes torch
tensors (the reward terms), so both sides use the same formula.
"""

from __future__ import annotations

import math
import sys

import numpy as np


def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product a * b of quaternions [..., 4]."""
    aw, ax, ay, az = np.moveaxis(a, -1, 0)
    bw, bx, by, bz = np.moveaxis(b, -1, 0)
    return np.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        axis=-1,
    )


def quat_conj(q: np.ndarray) -> np.ndarray:
    """The inverse of unit quaternions [..., 4]."""
    return np.asarray(q) * np.array([1.0, -1.0, -1.0, -1.0])


def yaw_quat(yaw):
    """Unit quaternions [..., 4] of rotations by `yaw` [...] about the world z axis.

    A torch tensor gives a tensor (the orient reward), anything else a numpy array.
    """
    torch = sys.modules.get("torch")  # not imported here: the task code runs without it
    if torch is not None and isinstance(yaw, torch.Tensor):
        zero = torch.zeros_like(yaw)
        return torch.stack((torch.cos(yaw / 2), zero, zero, torch.sin(yaw / 2)), dim=-1)
    yaw = np.asarray(yaw, dtype=float)
    zero = np.zeros_like(yaw)
    return np.stack([np.cos(yaw / 2), zero, zero, np.sin(yaw / 2)], axis=-1)


def yaw_times(yaw: float, q) -> tuple[float, float, float, float]:
    """yaw_quat(yaw) * q for one scalar yaw and one quaternion q, written out: an episode start
    needs one, and numpy's per-call overhead would cost more than the arithmetic."""
    c, s = math.cos(yaw / 2), math.sin(yaw / 2)
    w, x, y, z = q
    return (c * w - s * z, c * x - s * y, c * y + s * x, c * z + s * w)


def quat_yaw(q: np.ndarray) -> np.ndarray:
    """The heading (rotation about z) of quaternions [..., 4]; exact for pure-yaw rotations."""
    w, x, y, z = np.moveaxis(q, -1, 0)
    return np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def wrap_angle(angle: np.ndarray) -> np.ndarray:
    """Wrap angles to [-pi, pi)."""
    return (np.asarray(angle) + np.pi) % (2 * np.pi) - np.pi


def rotate_poses(poses: np.ndarray, yaw: np.ndarray, shift_xy: np.ndarray | float = 0.0) -> np.ndarray:
    """Poses [..., K, 4] rotated by yaw [..., 1] about z, x and y then shifted by [..., 1, 2]."""
    cos, sin = np.cos(yaw), np.sin(yaw)
    x, y = poses[..., 0], poses[..., 1]
    out = np.empty(np.broadcast_shapes(poses.shape, yaw.shape[:-1] + (1, 4)))
    out[..., 0] = cos * x - sin * y
    out[..., 1] = sin * x + cos * y
    out[..., :2] += shift_xy
    out[..., 2] = poses[..., 2]
    out[..., 3] = wrap_angle(poses[..., 3] + yaw)
    return out


def place_in_world(local: np.ndarray, spawn_xy: np.ndarray, spawn_yaw: np.ndarray) -> np.ndarray:
    """Poses [..., K, 4] from the spawn frame to the world: rotate and shift x, y, add yaw.

    Batched: local [K,4] with spawn_xy [2], spawn_yaw scalar, or [N,K,4] with [N,2], [N].
    z is unchanged: plan heights are already measured from the floor. Works for footsteps and
    for boxes.
    """
    local = np.asarray(local, dtype=float)
    yaw = np.asarray(spawn_yaw, dtype=float)[..., None]
    origin = np.asarray(spawn_xy, dtype=float)[..., None, :]
    return rotate_poses(local, yaw, origin)


def to_root_frame(targets_world: np.ndarray, root_pos: np.ndarray,
                  root_yaw: np.ndarray) -> np.ndarray:
    """Targets [N,K,4] seen from the root's heading frame: the policy's T1, T2 observation.

    x, y are rotated by -root_yaw about the root, z is relative to the root height and yaw is
    relative to the root heading, wrapped to [-pi, pi). root_pos [N,3], root_yaw [N].
    """
    targets_world = np.asarray(targets_world, dtype=float)
    root_pos = np.asarray(root_pos, dtype=float)[..., None, :]
    yaw = np.asarray(root_yaw, dtype=float)[..., None]
    offset = np.zeros(root_pos.shape[:-1] + (4,))
    offset[..., :3] = root_pos
    return rotate_poses(targets_world - offset, -yaw)
