"""Forward and inverse kinematics of the TA-40: dissertation figures and invariants."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from ta40_task.errors import KinematicsInputError, RobotDescriptionError, UnsupportedRobotError
from ta40_task.kinematics import (
    EXACT_POS_TOL_M,
    EXACT_ROT_TOL_RAD,
    TA40,
    IKReason,
    fk,
    fk_frames,
    fk_tool,
    ik,
    ik_all,
    pose_error,
)

# Dissertation Table 6 (decimal joint angles, deg) and Table 2 (end point, mm) for the same poses.
TABLE6_Q_DEG = np.array(
    [
        [16.9, 18.5, 58.7, 51.2, 27.6, 167.3],
        [44.6, 51.8, 15.9, 81.4, 64.0, 10.0],
        [15.3, -3.0, -10.7, 9.4, 128.2, 0.0],
        [25.9, 29.7, 20.5, 47.4, 60.0, -42.6],
    ]
)
TABLE2_XYZ_MM = np.array([[1888, 436, 289], [1298, 830, 467], [1167, 272, -659], [1662, 553, 87]])
# Table 2's integer angles with their end points; these match exactly up to rounding to 1 mm.
TABLE2_Q_DEG = np.array([[0, 90, -90, 0, 90, 0]])
TABLE2_Q_XYZ_MM = np.array([[663, 0, 6]])

ROUNDTRIP_TOL_RAD = 1e-8


def random_q(rng: np.random.Generator, n: int) -> np.ndarray:
    return rng.uniform(TA40.q_min, TA40.q_max, size=(n, 6))


def angle_diff(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.abs((a - b + math.pi) % (2 * math.pi) - math.pi)


def appendix_a_xyz(q: np.ndarray) -> np.ndarray:
    """The dissertation's closed-form end-point equations (Appendix A), in metres."""
    a1, a2, a3, d4, d6 = 0.115, 0.753, 0.188, 0.747, 0.360
    c = [np.cos(q[..., i]) for i in range(6)]
    s = [np.sin(q[..., i]) for i in range(6)]
    c1, c2, c3, c4, c5 = c[:5]
    s1, s2, s3, s4, s5 = s[:5]
    X = (
        (((c1 * c2 * c3 - c1 * s2 * s3) * c4 + s1 * s4) * s5 - (-c1 * c2 * s3 - c1 * s2 * c3) * c5)
        * d6
        + (c1 * c2 * s3 + c1 * s2 * c3) * d4
        + c1 * c2 * a3 * c3
        - c1 * s2 * a3 * s3
        + c1 * a2 * c2
        + a1 * c1
    )
    Y = (
        (((s1 * c2 * c3 - s1 * s2 * s3) * c4 - c1 * s4) * s5 - (-s1 * c2 * s3 - s1 * s2 * c3) * c5)
        * d6
        + (s1 * c2 * s3 + s1 * s2 * c3) * d4
        + s1 * c2 * a3 * c3
        - s1 * s2 * a3 * s3
        + s1 * a2 * c2
        + a1 * s1
    )
    Z = (
        ((s2 * c3 + c2 * s3) * c4 * s5 - (-s2 * s3 + c2 * c3) * c5) * d6
        + (s2 * s3 - c2 * c3) * d4
        + s2 * a3 * c3
        + c2 * a3 * s3
        + a2 * s2
    )
    return np.stack([X, Y, Z], axis=-1)


# --- forward kinematics ------------------------------------------------------------------------


def test_fk_reproduces_table2_with_table6_angles():
    xyz_mm = fk(np.radians(TABLE6_Q_DEG))[:, :3, 3] * 1000.0
    assert np.abs(xyz_mm - TABLE2_XYZ_MM).max() <= 2.0
    xyz_mm = fk(np.radians(TABLE2_Q_DEG))[:, :3, 3] * 1000.0
    assert np.abs(xyz_mm - TABLE2_Q_XYZ_MM).max() <= 0.5


def test_fk_equals_appendix_a_closed_form(rng):
    q = rng.uniform(-math.pi, math.pi, size=(2000, 6))
    assert np.abs(fk(q)[:, :3, 3] - appendix_a_xyz(q)).max() < 1e-12


def test_fk_frames_chain_and_tool(rng):
    q = random_q(rng, 50)
    frames = fk_frames(q)
    assert frames.shape == (50, 7, 4, 4)
    np.testing.assert_array_equal(frames[:, 0], np.broadcast_to(np.eye(4), (50, 4, 4)))
    np.testing.assert_allclose(frames[:, 6], fk(q), atol=1e-15)
    T_flange_tool = np.eye(4)
    T_flange_tool[:3, 3] = (0.0, 0.05, 0.3)
    robot = TA40.with_tool(T_flange_tool)
    np.testing.assert_allclose(fk_tool(q, robot), fk(q) @ T_flange_tool, atol=1e-15)
    # Each frame is rigid.
    R = frames[..., :3, :3]
    np.testing.assert_allclose(
        R @ np.swapaxes(R, -1, -2), np.broadcast_to(np.eye(3), R.shape), atol=1e-14
    )


def test_fk_keeps_batch_shape(rng):
    q = random_q(rng, 24).reshape(2, 3, 4, 6)
    assert fk(q).shape == (2, 3, 4, 4, 4)
    assert fk(q[0, 0, 0]).shape == (4, 4)


def test_fk_of_one_configuration_equals_the_batch_exactly(rng):
    """One configuration takes a written-out path of Python floats; it must give the batch's
    bits, also where joints sit at 0 or 90 degrees and DH terms vanish."""
    q = random_q(rng, 200)
    special = rng.choice([0.0, math.pi / 2, -math.pi / 2, math.pi], size=(200, 6))
    q = np.concatenate([q, np.where(rng.random((200, 6)) < 0.5, special, q)])
    batch = fk(q)
    for q_i, T_i in zip(q, batch, strict=True):
        T = fk(q_i)
        assert np.array_equal(T, T_i)
        assert not np.signbit(T[T == 0.0]).any()  # no -0.0, as the batch path's dropped terms

# --- inverse kinematics: round trips ------------------------------------------------------------


def check_roundtrip(q: np.ndarray, tol_rad: float = ROUNDTRIP_TOL_RAD) -> None:
    T = fk(q)
    br = ik_all(T)
    assert br.q.shape == q.shape[:-1] + (8, 6)
    # Every branch flagged exact really reproduces the pose (independent FK).
    pos, rot = pose_error(fk(br.q), T[..., None, :, :])
    assert pos[br.exact].max(initial=0.0) <= EXACT_POS_TOL_M
    assert rot[br.exact].max(initial=0.0) <= EXACT_ROT_TOL_RAD
    # Reported residuals are the real ones.
    np.testing.assert_allclose(br.pos_err_m, pos, atol=1e-12)
    np.testing.assert_allclose(br.rot_err_rad, rot, atol=1e-12)
    sol = ik(T, q)
    assert np.all(sol.ok)
    assert np.all(angle_diff(sol.q, q) <= tol_rad)
    assert np.abs(sol.q - q).max() <= tol_rad  # wrapped to the representative nearest q
    assert np.all(TA40.within_limits(sol.q))


def test_ik_roundtrip_100k_seeded():
    rng = np.random.default_rng(2006)
    q = random_q(rng, 100_000)
    check_roundtrip(q)
    br = ik_all(fk(q))
    # Generic poses: 8 exact branches, or 4 when reaching back over the shoulder is too far.
    counts = br.exact.sum(axis=-1)
    assert set(np.unique(counts)) <= {4, 8}


finite_q = arrays(
    np.float64,
    6,
    elements=st.floats(0.0, 1.0, allow_nan=False, allow_infinity=False),
).map(lambda u: TA40.q_min + u * (TA40.q_max - TA40.q_min))


@given(finite_q)
def test_ik_roundtrip_hypothesis(q):
    check_roundtrip(q[None])
    sol = ik(fk(q), q)
    assert isinstance(sol.ok, bool) and sol.ok
    assert sol.reason in (IKReason.OK, IKReason.SINGULAR)
    assert 0 <= sol.branch < 8


@pytest.mark.parametrize("q5", [1e-3, -1e-3, 1e-6, -1e-6])
def test_ik_roundtrip_near_wrist_singularity(rng, q5):
    q = random_q(rng, 2000)
    q[:, 4] = q5
    # q4 and q6 are conditioned as 1 / sin(q5): rounding of the target pose and of R03^T R
    # (up to ~2e-14 for the angles sampled here) grows by that factor.
    check_roundtrip(q, tol_rad=1e-13 / abs(math.sin(q5)) + 1e-9)


@pytest.mark.parametrize("q5", [0.0, 1e-12, -1e-12, 1e-11])
def test_wrist_singularity_keeps_q4_at_reference(rng, q5):
    q = random_q(rng, 500)
    q[:, 4] = q5
    q[:, 5] = rng.uniform(-5.0, 5.0, 500)  # so that q6 + 0.3 stays within the q6 limits
    T = fk(q)
    q_ref = q.copy()
    q_ref[:, 3] = np.clip(q[:, 3] + 0.3, TA40.q_min[3], TA40.q_max[3])
    sol = ik(T, q_ref)
    assert np.all(sol.ok)
    assert np.all(sol.reason == IKReason.SINGULAR)
    np.testing.assert_allclose(sol.q[:, 3], q_ref[:, 3], atol=1e-15)
    # The rotation about the common axis goes into q6 ...
    np.testing.assert_allclose(
        angle_diff(sol.q[:, 5], q[:, 5] + q[:, 3] - q_ref[:, 3]), 0.0, atol=1e-9
    )
    # ... and the pose is reproduced exactly.
    pos, rot = pose_error(fk(sol.q), T)
    assert pos.max() <= EXACT_POS_TOL_M and rot.max() <= EXACT_ROT_TOL_RAD


@pytest.mark.parametrize("delta", [1e-3, 1e-6, 1e-9, 0.0])
def test_ik_exact_at_and_near_elbow_singularity(rng, delta):
    # The stretched elbow lies just outside the q3 limit, so widen the limits for this test.
    wide = dataclasses.replace(
        TA40,
        q_min_rad=(-math.pi,) * 3 + TA40.q_min_rad[3:],
        q_max_rad=(math.pi,) * 3 + TA40.q_max_rad[3:],
    )
    q = rng.uniform(wide.q_min, wide.q_max, size=(2000, 6))
    # Keep the wrist clear of its own singularity, which would amplify the elbow's q errors.
    q[:, 4] = np.where(np.abs(q[:, 4]) < 0.1, 0.1, q[:, 4])
    for q3 in (wide.elbow_singular_rad - delta, wide.elbow_singular_rad - math.pi + delta):
        q[:, 2] = q3
        T = fk(q, wide)
        sol = ik(T, q, wide)
        assert np.all(sol.ok)
        pos, rot = pose_error(fk(sol.q, wide), T)
        assert pos.max() <= EXACT_POS_TOL_M and rot.max() <= EXACT_ROT_TOL_RAD
        # Joint values are ill-conditioned there (the elbow branches merge): sqrt(eps)-level.
        assert angle_diff(sol.q, q).max() <= 1e-6


def test_ik_roundtrip_at_the_q3_limit_next_to_the_elbow_singularity(rng):
    q = random_q(rng, 5000)
    q[:, 2] = TA40.q_max[2]
    check_roundtrip(q)


def test_shoulder_singularity_keeps_q1_at_reference():
    # Put the wrist centre on the joint-1 axis: radial reach r = a2 c2 + a3 c23 + d4 s23 = -a1.
    from scipy.optimize import brentq

    a1, a2, a3, d4 = 0.115, 0.753, 0.188, 0.747
    q3 = 0.2

    def reach(q2):
        return a1 + a2 * math.cos(q2) + a3 * math.cos(q2 + q3) + d4 * math.sin(q2 + q3)

    q2 = brentq(reach, 1.5, 2.5)
    wide = dataclasses.replace(TA40, q_max_rad=(TA40.q_max_rad[0], math.pi) + TA40.q_max_rad[2:])
    q = np.array([0.4, q2, q3, 0.3, 0.9, -0.2])
    T = fk(q, wide)
    q_ref = q + np.array([0.25, 0, 0, 0, 0, 0])
    sol = ik(T, q_ref, wide)
    assert sol.ok and sol.reason == IKReason.SINGULAR
    assert sol.q[0] == pytest.approx(q_ref[0], abs=1e-12)
    pos, rot = pose_error(fk(sol.q, wide), T)
    assert pos <= EXACT_POS_TOL_M and rot <= EXACT_ROT_TOL_RAD


# --- inverse kinematics: failures and shapes ----------------------------------------------------


def test_ik_unreachable_pose():
    T = np.eye(4)
    T[:3, 3] = (3.0, 0.0, 0.0)
    sol = ik(T, np.zeros(6))
    assert not sol.ok and sol.reason == IKReason.UNREACHABLE and sol.branch == -1
    np.testing.assert_array_equal(sol.q, np.zeros(6))  # holds the reference: commanding it is safe
    assert not ik_all(T).exact.any()
    assert str(sol.reason) == "unreachable"


def test_ik_outside_limits():
    q = np.radians([150.0, 30.0, 20.0, 10.0, 40.0, 5.0])  # q1 beyond 90 deg; q1 - 180 below -10
    sol = ik(fk(q), np.zeros(6))
    assert not sol.ok and sol.reason == IKReason.OUTSIDE_LIMITS
    br = sol.branches
    assert br.exact.any() and not br.valid.any()


def test_ik_batch_shapes_and_mixed_reasons(rng):
    q = random_q(rng, 6).reshape(2, 3, 6)
    T = fk(q)
    T[1, 2, :3, 3] = (5.0, 0.0, 0.0)
    br = ik_all(T)
    assert br.q.shape == (2, 3, 8, 6) and br.exact.shape == (2, 3, 8)
    sol = ik(T, q)
    assert sol.q.shape == (2, 3, 6) and sol.ok.shape == (2, 3)
    assert sol.reason[1, 2] == IKReason.UNREACHABLE and sol.ok.sum() == 5
    sol0 = ik(T, q[0, 0])  # one reference for the whole batch
    assert sol0.q.shape == (2, 3, 6)


def test_ik_branches_are_distinct_and_named(rng):
    from ta40_task.kinematics import BRANCH_NAMES

    q = random_q(rng, 200)
    br = ik_all(fk(q))
    full = br.exact.all(axis=-1)
    qb = br.q[full]
    # Pairwise distinct joint vectors for generic poses.
    diffs = angle_diff(qb[:, :, None, :], qb[:, None, :, :]).max(axis=-1)
    off_diag = ~np.eye(8, dtype=bool)
    assert diffs[:, off_diag].min() > 1e-6
    assert len(set(BRANCH_NAMES)) == 8
    # Branch bit 0 is the wrist flip: q5 changes sign.
    assert np.all(np.sign(br.q[..., 0::2, 4]) >= 0) and np.all(np.sign(br.q[..., 1::2, 4]) <= 0)


# --- bad input ----------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "q, match",
    [
        (np.zeros(5), r"q: expected shape \(\.\.\., 6\)"),
        (np.zeros((3, 7)), r"q: expected shape \(\.\.\., 6\)"),
        (np.array([0, 0, np.nan, 0, 0, 0.0]), "q: expected finite"),
        (np.array([0, 0, np.inf, 0, 0, 0.0]), "q: expected finite"),
        ("abc", "q: expected an array"),
    ],
)
def test_fk_rejects_bad_q(q, match):
    with pytest.raises(KinematicsInputError, match=match):
        fk(q)
    assert issubclass(KinematicsInputError, ValueError)


def _bad_poses():
    skew = np.eye(4)
    skew[0, 1] = 0.1
    mirror = np.diag([1.0, 1.0, -1.0, 1.0])
    row = np.eye(4)
    row[3, 0] = 1.0
    nan = np.eye(4)
    nan[0, 3] = np.nan
    return [
        (np.eye(3), r"T: expected shape \(\.\.\., 4, 4\)"),
        (np.zeros((2, 4, 3)), r"T: expected shape \(\.\.\., 4, 4\)"),
        (skew, "T: rotation part is not orthonormal"),
        (mirror, "T: rotation part is not orthonormal"),
        (row, r"T: expected bottom row"),
        (nan, "T: expected finite"),
    ]


@pytest.mark.parametrize("T, match", _bad_poses())
def test_ik_rejects_bad_T(T, match):
    with pytest.raises(KinematicsInputError, match=match):
        ik_all(T)
    with pytest.raises(KinematicsInputError, match=match):
        ik(T, np.zeros(6))


def test_ik_rejects_bad_q_ref():
    with pytest.raises(KinematicsInputError, match="q_ref"):
        ik(np.broadcast_to(fk(np.zeros(6)), (3, 4, 4)), np.zeros((2, 6)))
    with pytest.raises(KinematicsInputError, match="q_ref: expected finite"):
        ik(fk(np.zeros(6)), np.full(6, np.nan))


def test_ik_rejects_unsupported_structure():
    other = dataclasses.replace(TA40, alpha_rad=(0.0,) * 6)
    with pytest.raises(UnsupportedRobotError, match="alpha_rad"):
        ik_all(np.eye(4), other)


# --- robot description --------------------------------------------------------------------------


def test_ta40_description_values():
    np.testing.assert_allclose(TA40.a, [0.115, 0.753, 0.188, 0, 0, 0])
    np.testing.assert_allclose(TA40.d, [0, 0, 0, 0.747, 0, 0.360])
    np.testing.assert_allclose(np.degrees(TA40.alpha), [90, 0, 90, -90, 90, 0])
    np.testing.assert_allclose(np.degrees([TA40.q_min[0], TA40.q_max[0]]), [-10, 90])
    # Elbow up: q3 stays strictly between the folded and the stretched elbow singularities.
    assert (
        TA40.elbow_singular_rad - math.pi < TA40.q_min[2] < TA40.q_max[2] < TA40.elbow_singular_rad
    )
    # Every configuration of the dissertation's tables lies within the limits.
    assert TA40.within_limits(np.radians(np.vstack([TABLE6_Q_DEG, TABLE2_Q_DEG]))).all()
    assert TA40.limits_source
    with pytest.raises(dataclasses.FrozenInstanceError):
        TA40.name = "x"  # type: ignore[misc]
    with pytest.raises(ValueError):
        TA40.a[0] = 1.0  # read-only view


@pytest.mark.parametrize(
    "change, match",
    [
        ({"a_m": (1.0, 2.0)}, r"a_m: expected shape \(6,\)"),
        ({"q_min_rad": (1.0,) * 6, "q_max_rad": (0.0,) * 6}, "q_min < q_max"),
        ({"qd_max_rad_s": (0.0,) * 6}, "qd_max_rad_s: expected positive"),
        ({"d_m": (0, 0, 0, float("nan"), 0, 0)}, "d_m: expected finite"),
        ({"T_flange_tool": np.diag([1.0, 1.0, -1.0, 1.0])}, "T_flange_tool"),
    ],
)
def test_robot_description_validation(change, match):
    with pytest.raises(RobotDescriptionError, match=match):
        dataclasses.replace(TA40, **change)


def test_generalized_error_transform_is_rigid_and_first_order_eq_2_4_2(rng):
    from ta40_task.kinematics.gec import error_transform

    eps = rng.uniform(-3e-3, 3e-3, size=(100, 6))
    E = error_transform(eps)
    R = E[:, :3, :3]
    np.testing.assert_allclose(
        R @ np.swapaxes(R, -1, -2), np.broadcast_to(np.eye(3), R.shape), atol=1e-14
    )
    x, y, z, s, r, p = eps.T
    first_order = np.zeros_like(E)
    first_order[:, 0] = np.stack([np.ones(100), -r, s, x], -1)
    first_order[:, 1] = np.stack([r, np.ones(100), -p, y], -1)
    first_order[:, 2] = np.stack([-s, p, np.ones(100), z], -1)
    first_order[:, 3, 3] = 1.0
    np.testing.assert_allclose(E, first_order, atol=1e-5)  # second order in 3 mrad
    np.testing.assert_array_equal(error_transform(np.zeros(6)), np.eye(4))
    with pytest.raises(KinematicsInputError, match="eps"):
        error_transform(np.zeros(5))
