"""Rotation maths (footsteps.geometry) against MuJoCo's own quaternion functions."""

import mujoco
import numpy as np
import pytest
import torch

from footsteps.geometry import quat_conj, quat_mul, quat_yaw, wrap_angle, yaw_quat, yaw_times


def _random_quats(rng, n):
    q = rng.normal(size=(n, 4))
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def test_quat_mul_and_conj_match_mujoco():
    rng = np.random.default_rng(0)
    a, b = _random_quats(rng, 5), _random_quats(rng, 5)
    ours = quat_mul(a, b)
    for i in range(5):
        expected = np.zeros(4)
        mujoco.mju_mulQuat(expected, a[i], b[i])
        np.testing.assert_allclose(ours[i], expected, atol=1e-12)
        negated = np.zeros(4)
        mujoco.mju_negQuat(negated, a[i])
        np.testing.assert_allclose(quat_conj(a[i]), negated, atol=0)


def test_yaw_quat_is_a_rotation_about_z_and_quat_yaw_reads_it_back():
    yaw = np.linspace(-3.1, 3.1, 13)
    q = yaw_quat(yaw)
    for i, angle in enumerate(yaw):
        expected = np.zeros(4)
        mujoco.mju_axisAngle2Quat(expected, np.array([0.0, 0.0, 1.0]), angle)
        np.testing.assert_allclose(q[i], expected, atol=1e-12)
    np.testing.assert_allclose(wrap_angle(quat_yaw(q) - yaw), 0.0, atol=1e-12)


def test_yaw_quat_of_a_tensor_is_the_same_tensor_formula():
    yaw = np.linspace(-3.0, 3.0, 7)
    q = yaw_quat(torch.tensor(yaw, dtype=torch.float32))
    assert isinstance(q, torch.Tensor) and q.dtype == torch.float32 and q.shape == (7, 4)
    np.testing.assert_allclose(q.numpy(), yaw_quat(yaw), atol=1e-6)


@pytest.mark.parametrize("yaw", [0.0, 0.7, -2.9])
def test_the_written_out_yaw_product_equals_quat_mul(yaw):
    q = _random_quats(np.random.default_rng(1), 1)[0]
    np.testing.assert_allclose(yaw_times(yaw, q), quat_mul(yaw_quat(yaw), q), atol=1e-15)
