"""Rotation maths, the project's one copy: quaternions (w, x, y, z, MuJoCo's order) and yaw.

Poses of footsteps, boxes and targets are (x, y, z, yaw) rows; the functions on them rotate
about the world z axis only. Every function takes numpy arrays or torch tensors and returns the
same kind (footsteps.array_namespace): numpy at episode starts and in analysis, torch on the
env's device every control step and in the reward terms, so both sides use the same formula.
"""

from __future__ import annotations

import math

import numpy as np

from footsteps.array_namespace import asarray, namespace


def quat_mul(a, b):
    """Hamilton product a * b of quaternions [..., 4]."""
    xp = namespace(a, b)
    a, b = asarray(a, xp), asarray(b, xp)
    aw, ax, ay, az = xp.moveaxis(a, -1, 0)
    bw, bx, by, bz = xp.moveaxis(b, -1, 0)
    return xp.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        axis=-1,
    )


def quat_conj(q):
    """The inverse of unit quaternions [..., 4]."""
    xp = namespace(q)
    q = asarray(q, xp)
    return xp.concatenate([q[..., :1], -q[..., 1:]], axis=-1)


def yaw_quat(yaw):
    """Unit quaternions [..., 4] of rotations by `yaw` [...] about the world z axis."""
    xp = namespace(yaw)
    yaw = asarray(yaw, xp) if xp is not np else np.asarray(yaw, dtype=float)
    zero = xp.zeros_like(yaw)
    return xp.stack([xp.cos(yaw / 2), zero, zero, xp.sin(yaw / 2)], axis=-1)


def yaw_times(yaw: float, q) -> tuple[float, float, float, float]:
    """yaw_quat(yaw) * q for one scalar yaw and one quaternion q, written out: an episode start
    needs one, and numpy's per-call overhead would cost more than the arithmetic."""
    c, s = math.cos(yaw / 2), math.sin(yaw / 2)
    w, x, y, z = q
    return (c * w - s * z, c * x - s * y, c * y + s * x, c * z + s * w)


def quat_yaw(q):
    """The heading (rotation about z) of quaternions [..., 4]; exact for pure-yaw rotations."""
    xp = namespace(q)
    w, x, y, z = xp.moveaxis(asarray(q, xp), -1, 0)
    return xp.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def wrap_angle(angle):
    """Wrap angles to [-pi, pi)."""
    return (asarray(angle, namespace(angle)) + np.pi) % (2 * np.pi) - np.pi


def rotate_poses(poses, yaw, shift_xy=None):
    """Poses [..., K, 4] rotated by yaw [..., 1] about z, x and y then shifted by [..., 1, 2]."""
    xp = namespace(poses, yaw)
    cos, sin = xp.cos(yaw), xp.sin(yaw)
    x, y = poses[..., 0], poses[..., 1]
    out_x, out_y = cos * x - sin * y, sin * x + cos * y
    if shift_xy is not None:
        out_x, out_y = out_x + shift_xy[..., 0], out_y + shift_xy[..., 1]
    out = [out_x, out_y, poses[..., 2], wrap_angle(poses[..., 3] + yaw)]
    broadcast = np.broadcast_arrays if xp is np else xp.broadcast_tensors
    return xp.stack(broadcast(*out), axis=-1)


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


def to_root_frame(targets_world: np.ndarray, root_pos: np.ndarray, root_yaw: np.ndarray) -> np.ndarray:
    """Targets [N,K,4] seen from the root's heading frame: the policy's T1, T2 observation.

    x, y are rotated by -root_yaw about the root, z is relative to the root height and yaw is
    relative to the root heading, wrapped to [-pi, pi). root_pos [N,3], root_yaw [N].
    """
    xp = namespace(targets_world, root_pos, root_yaw)
    if xp is np:
        targets_world, root_pos, root_yaw = (np.asarray(a, dtype=float) for a in (targets_world, root_pos, root_yaw))
    relative = xp.concatenate([targets_world[..., :3] - root_pos[..., None, :], targets_world[..., 3:]], axis=-1)
    return rotate_poses(relative, -root_yaw[..., None])
