"""Jacobian against finite differences; manipulability and singularity distances."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy.spatial.transform import Rotation

from ta40_task.kinematics import (
    TA40,
    fk,
    fk_tool,
    jacobian,
    manipulability,
    singularity_distances,
)

H = 1e-6


def numeric_jacobian(q: np.ndarray, at_tool: bool = False) -> np.ndarray:
    f = (lambda x: fk_tool(x, robot)) if at_tool else fk
    J = np.empty((6, 6))
    for i in range(6):
        dq = np.zeros(6)
        dq[i] = H
        Tp, Tm = f(q + dq), f(q - dq)
        J[:3, i] = (Tp[:3, 3] - Tm[:3, 3]) / (2 * H)
        # Angular velocity in the base frame: log(Rp Rm^T) / 2h.
        J[3:, i] = Rotation.from_matrix(Tp[:3, :3] @ Tm[:3, :3].T).as_rotvec() / (2 * H)
    return J


T_flange_tool = np.eye(4)
T_flange_tool[:3, 3] = (0.02, -0.03, 0.25)
robot = TA40.with_tool(T_flange_tool)

joint_vectors = arrays(np.float64, 6, elements=st.floats(-math.pi, math.pi, allow_nan=False))


@given(joint_vectors)
def test_jacobian_matches_finite_differences(q):
    np.testing.assert_allclose(jacobian(q), numeric_jacobian(q), atol=1e-7)


def test_jacobian_at_tool_matches_finite_differences(rng):
    for q in rng.uniform(TA40.q_min, TA40.q_max, size=(20, 6)):
        np.testing.assert_allclose(
            jacobian(q, robot, at_tool=True), numeric_jacobian(q, True), atol=1e-7
        )


def test_jacobian_batched_equals_per_pose(rng):
    q = rng.uniform(TA40.q_min, TA40.q_max, size=(3, 4, 6))
    J = jacobian(q)
    assert J.shape == (3, 4, 6, 6)
    np.testing.assert_allclose(J[2, 1], jacobian(q[2, 1]), atol=1e-15)


def test_manipulability_vanishes_at_each_singularity(rng):
    q = rng.uniform(TA40.q_min, TA40.q_max, size=(200, 6))
    generic = manipulability(q)
    assert generic.min() > 1e-6
    wrist = q.copy()
    wrist[:, 4] = 0.0
    elbow = q.copy()
    elbow[:, 2] = TA40.elbow_singular_rad
    for sing in (wrist, elbow):
        assert manipulability(sing).max() < 1e-12
    d = singularity_distances(wrist)
    np.testing.assert_allclose(d.wrist_rad, 0.0, atol=1e-15)
    d = singularity_distances(elbow)
    np.testing.assert_allclose(d.elbow_rad, 0.0, atol=1e-15)


def test_singularity_distances_values():
    q = np.radians([10.0, 20.0, 30.0, 40.0, 50.0, 60.0])
    d = singularity_distances(q)
    assert d.wrist_rad == pytest.approx(math.radians(50.0))
    assert d.elbow_rad == pytest.approx(TA40.elbow_singular_rad - math.radians(30.0))
    # Shoulder: radius of the wrist centre (the frame-4 origin) from the joint-1 axis.
    wc = fk(q)[:3, 3] - TA40.d_m[5] * fk(q)[:3, 2]
    assert d.shoulder_m == pytest.approx(math.hypot(wc[0], wc[1]), abs=1e-15)
    q[4] = math.pi - 0.01
    assert singularity_distances(q).wrist_rad == pytest.approx(0.01)
