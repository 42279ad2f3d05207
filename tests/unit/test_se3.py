"""The rigid-transform helpers of kinematics/se3.py: inverses, pose vectors, angles, means."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from ta40_task.errors import KinematicsInputError
from ta40_task.kinematics.se3 import (
    mean_pose,
    nearest_rigid,
    pose_error,
    pose_from_vector,
    rigid_inverse,
    rotation_angle_rad,
    transform_points,
    vector_from_pose,
)


@pytest.fixture
def poses() -> np.ndarray:
    rng = np.random.default_rng(3)
    return np.array([pose_from_vector(rng.normal(0.0, 1.0, 6)) for _ in range(20)])


def test_rigid_inverse_inverts(poses):
    for T in poses:
        np.testing.assert_allclose(rigid_inverse(T) @ T, np.eye(4), atol=1e-14)
        np.testing.assert_allclose(rigid_inverse(T), np.linalg.inv(T), atol=1e-14)


def test_transform_points_matches_the_homogeneous_product(poses):
    p = np.random.default_rng(4).normal(size=(7, 3))
    for T in poses:
        expected = (T @ np.column_stack([p, np.ones(7)]).T).T[:, :3]
        np.testing.assert_allclose(transform_points(T, p), expected, atol=1e-14)
    np.testing.assert_allclose(transform_points(poses[0], p[0]), transform_points(poses[0], p)[0])


def test_pose_vector_round_trips(poses):
    for T in poses:
        x = vector_from_pose(T)
        assert x.shape == (6,) and np.linalg.norm(x[:3]) <= math.pi
        np.testing.assert_allclose(pose_from_vector(x), T, atol=1e-14)
    np.testing.assert_array_equal(pose_from_vector(np.zeros(6)), np.eye(4))


def test_rotation_angle_agrees_with_pose_error():
    for angle in (0.0, 1e-12, 1e-6, 0.3, 2.0, math.pi - 1e-9):
        R = Rotation.from_rotvec(angle * np.array([0.6, 0.0, 0.8])).as_matrix()
        assert rotation_angle_rad(R) == pytest.approx(angle, rel=1e-9, abs=1e-15)
        T = np.eye(4)
        T[:3, :3] = R
        assert pose_error(np.eye(4), T)[1] == pytest.approx(angle, rel=1e-7, abs=1e-15)


def test_nearest_rigid_projects_onto_se3(poses):
    rng = np.random.default_rng(5)
    for T in poses:
        np.testing.assert_allclose(nearest_rigid(T), T, atol=1e-14)
        bent = T + rng.normal(0.0, 1e-4, (4, 4))
        R = nearest_rigid(bent)
        np.testing.assert_allclose(R[:3, :3].T @ R[:3, :3], np.eye(3), atol=1e-14)
        assert np.linalg.det(R[:3, :3]) == pytest.approx(1.0)
        np.testing.assert_array_equal(R[:3, 3], bent[:3, 3])
        np.testing.assert_array_equal(R[3], (0.0, 0.0, 0.0, 1.0))


def test_mean_pose_of_a_symmetric_spread_is_the_centre():
    T0 = pose_from_vector(np.array([0.2, -0.1, 0.4, 0.5, -0.3, 1.0]))
    d = [pose_from_vector(np.array([s * 0.01, 0, 0, s * 0.002, 0, 0])) for s in (-1.0, 1.0)]
    np.testing.assert_allclose(mean_pose(np.array([T0 @ e for e in d])), T0, atol=1e-12)
    with pytest.raises(KinematicsInputError):
        mean_pose(np.zeros(0))
    with pytest.raises(KinematicsInputError):
        mean_pose(np.eye(4))
