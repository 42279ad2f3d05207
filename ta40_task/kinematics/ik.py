"""Analytic (Pieper) inverse kinematics of the TA-40: all eight branches, vectorised.

The wrist axes 4, 5 and 6 meet at one point, the wrist centre. Its position fixes joints 1 to 3
(two shoulder and two elbow choices); the orientation then fixes joints 4 to 6 (two wrist
choices). Branch index ``b = 4 * shoulder + 2 * elbow + wrist``:

====== ========================== ===================================================
bit    0                          1
====== ========================== ===================================================
4      shoulder: ``q1`` faces the  ``q1 + pi`` (reaching back over the shoulder)
       wrist centre
2      elbow up (``q3`` below the  elbow down
       stretched singularity)
1      ``q5 >= 0``                ``q5 <= 0`` (``q4 + pi``, ``q6 + pi``)
====== ========================== ===================================================

Every trigonometric value is formed algebraically from the target pose, and ``atan2`` is used
only to report angles, which keeps the solver exact (about 1e-15 m) and fast. The residual of each
branch is the forward kinematics of its joint cosines and sines (equal to those of the returned
angles to within two ulp), evaluated in DH frame 3.
"""

from __future__ import annotations

import dataclasses
import enum
import math

import numpy as np

from ta40_task.errors import KinematicsInputError, UnsupportedRobotError
from ta40_task.kinematics._arrays import as_joints, as_poses_t, snap
from ta40_task.kinematics.error_chain import refine_on_errors
from ta40_task.kinematics.robot import LIMIT_TOL_RAD, TA40, RobotDescription

EXACT_POS_TOL_M = 1e-9
"""A branch is exact when its flange position is within this of the target, metres."""
EXACT_ROT_TOL_RAD = 1e-9
"""... and its flange orientation within this angle, radians."""
SINGULAR_TOL = 1e-10
"""``|sin q5|`` (wrist) or the wrist-centre radius in metres (shoulder) below which a joint is
held at its reference, because the pose no longer determines it."""

BRANCH_NAMES = tuple(
    "/".join((("front", "back")[s], ("elbow-up", "elbow-down")[e], ("wrist-pos", "wrist-neg")[w]))
    for s in (0, 1)
    for e in (0, 1)
    for w in (0, 1)
)
"""Human-readable name of each branch index 0..7."""

_TWO_PI = 2.0 * math.pi


class IKReason(enum.IntEnum):
    """Why an IK request succeeded or failed."""

    OK = 0
    """Solved: an exact branch within the limits."""
    SINGULAR = 1
    """Solved, at a singularity: a joint the pose does not determine was held at its reference
    (q4 at the wrist singularity, q1 at the shoulder singularity)."""
    UNREACHABLE = 2
    """No branch reproduces the pose: it lies outside the workspace."""
    OUTSIDE_LIMITS = 3
    """Exact branches exist, but each violates a joint limit."""

    def __str__(self) -> str:
        return self.name.lower().replace("_", " ")


@dataclasses.dataclass(frozen=True)
class IKBranches:
    """All eight analytic branches for a batch of target poses.

    Attributes:
        q: Joint positions of each branch, shape (..., 8, 6), radians, wrapped into the limits
            where possible (nearest to the reference).
        exact: Whether the branch's FK reproduces the target, shape (..., 8).
        within_limits: Whether the branch respects the joint limits, shape (..., 8).
        pos_err_m: Flange position residual of the branch, shape (..., 8), metres.
        rot_err_rad: Flange orientation residual of the branch, shape (..., 8), radians.
        singular: Whether a joint was held at its reference because the pose does not determine
            it (wrist or shoulder singularity), shape (..., 8).
    """

    q: np.ndarray
    exact: np.ndarray
    within_limits: np.ndarray
    pos_err_m: np.ndarray
    rot_err_rad: np.ndarray
    singular: np.ndarray

    @property
    def valid(self) -> np.ndarray:
        """Exact and within limits, shape (..., 8)."""
        return self.exact & self.within_limits


@dataclasses.dataclass(frozen=True)
class IKSolution:
    """The branch of an IK request nearest to a reference configuration.

    Attributes:
        q: The solution, shape (..., 6), radians. Where ``ok`` is False it holds the reference
            configuration, so commanding it moves nothing.
        ok: Whether a valid solution was found, shape (...) (a bool for a single pose).
        reason: An ``IKReason`` for a single pose; an int8 array of ``IKReason`` codes, shape
            (...), for a batch.
        branch: Index 0..7 of the chosen branch, or -1 where ``ok`` is False, shape (...).
        branches: Every branch, for diagnosis.
    """

    q: np.ndarray
    ok: np.ndarray | bool
    reason: np.ndarray | IKReason
    branch: np.ndarray | int
    branches: IKBranches


def check_supported(robot: RobotDescription) -> None:
    """Raise ``UnsupportedRobotError`` unless the analytic solver fits the robot's DH structure.

    The solver needs the TA-40 layout: twists (90, 0, 90, -90, 90, 0) deg, ``d2 = d3 = 0``, and a
    spherical wrist (``a4 = a5 = a6 = d5 = 0``). Link lengths ``a1..a3``, ``d1``, ``d4``, ``d6`` and
    the joint offsets are free.
    """
    twist = tuple(snap(math.sin(a)) for a in robot.alpha_rad)
    twist_c = tuple(snap(math.cos(a)) for a in robot.alpha_rad)
    if twist != (1.0, 0.0, 1.0, -1.0, 1.0, 0.0) or twist_c != (0.0, 1.0, 0.0, 0.0, 0.0, 1.0):
        raise UnsupportedRobotError(
            f"robot {robot.name!r}: alpha_rad must be (90, 0, 90, -90, 90, 0) deg for analytic IK"
        )
    for field, idx in (("d_m", 1), ("d_m", 2), ("a_m", 3), ("a_m", 4), ("a_m", 5), ("d_m", 4)):
        if abs(getattr(robot, field)[idx]) > 1e-15:
            raise UnsupportedRobotError(
                f"robot {robot.name!r}: {field}[{idx}] must be 0 for analytic IK (spherical wrist)"
            )
    if robot.a_m[1] <= 0 or math.hypot(robot.a_m[2], robot.d_m[3]) <= 0:
        raise UnsupportedRobotError(f"robot {robot.name!r}: a2 and the forearm must be nonzero")


def _wrap(theta: np.ndarray, offset: float, lo: float, hi: float, ref: np.ndarray) -> np.ndarray:
    """Joint value ``theta - offset + 2 pi k`` nearest to ``ref`` among those in [lo, hi].

    ``theta`` lies in [-pi, 2 pi]. If no representative is within the limits, ``theta`` itself is
    returned (and the caller flags the branch).
    """
    q = theta - offset if offset else theta.copy()
    if hi - lo >= _TWO_PI:
        q += _TWO_PI * np.round((ref - q) * (1.0 / _TWO_PI))
    # Otherwise at most one representative fits, so the reference cannot matter.
    np.subtract(
        q, _TWO_PI, out=q, where=(q > hi + LIMIT_TOL_RAD) & (q >= lo + _TWO_PI - LIMIT_TOL_RAD)
    )
    np.add(q, _TWO_PI, out=q, where=(q < lo - LIMIT_TOL_RAD) & (q <= hi - _TWO_PI + LIMIT_TOL_RAD))
    return q


def ik_all(
    T: np.ndarray,
    robot: RobotDescription = TA40,
    *,
    q_ref: np.ndarray | None = None,
) -> IKBranches:
    """Solve every analytic IK branch for target flange poses.

    Args:
        T: ``T_base_flange``, target poses of DH frame 6 in the base frame, shape (..., 4, 4),
            metres.
        robot: The arm; see ``check_supported`` for the structures it handles.
        q_ref: Reference configuration, shape (..., 6) or (6,), radians. Each joint is reported as
            the ``2 pi`` representative nearest to it within the limits, and at a singularity the
            undetermined joint takes its value. Defaults to the middle of the limits.

    Returns:
        The eight branches with their masks and residuals.

    Raises:
        KinematicsInputError: If ``T`` or ``q_ref`` is mis-shaped, not finite, or ``T`` is not a
            rigid transform.
        UnsupportedRobotError: If the robot's DH structure does not fit the solver.
    """
    check_supported(robot)
    T, Tt = as_poses_t(T, "T")
    batch = T.shape[:-2]
    if q_ref is None:
        ref = np.broadcast_to(0.5 * (robot.q_min + robot.q_max), batch + (6,))
    else:
        ref = as_joints(q_ref, "q_ref")
        try:
            ref = np.broadcast_to(ref, batch + (6,))
        except ValueError as exc:
            raise KinematicsInputError(
                f"q_ref: expected shape (6,) or {batch + (6,)}, got {ref.shape}"
            ) from exc
    n = int(np.prod(batch, dtype=np.int64))
    ref = ref.reshape(n, 6)
    out = _solve(Tt, ref, robot)
    return IKBranches(*(a.reshape(batch + a.shape[1:]) for a in out))


_CHUNK = 4096
"""Poses solved per block: keeps the working arrays in cache."""


def _solve(Tt: np.ndarray, ref: np.ndarray, robot: RobotDescription):
    """Core of ``ik_all`` on flat arrays: ``Tt`` (4, 4, n), ``ref`` (n, 6).

    Results are stored pose-axis-last and returned as transposed views, shapes (n, 8, 6) and
    (n, 8): the solver's loops then run along contiguous memory.
    """
    n = Tt.shape[-1]
    q = np.empty((6, 8, n))
    masks = np.empty((3, 8, n), dtype=bool)  # exact, within limits, singular
    errs = np.empty((2, 8, n))  # position, rotation
    for lo in range(0, n, _CHUNK):
        hi = min(lo + _CHUNK, n)
        _solve_block(
            Tt[:, :, lo:hi],
            ref[lo:hi],
            robot,
            q[:, :, lo:hi],
            masks[:, :, lo:hi],
            errs[:, :, lo:hi],
        )
    return q.transpose(2, 1, 0), masks[0].T, masks[1].T, errs[0].T, errs[1].T, masks[2].T


def _solve_block(Tt, ref, robot, q_out, masks_out, errs_out) -> None:
    """One block of ``_solve``, written into the given output slices.

    Branch axes lead and the pose axis is last and contiguous: shapes are (S, 1, 1, n) for
    shoulder, (S, E, 1, n) for elbow and (S, E, W, n) for wrist values.
    """
    a1, a2, a3 = robot.a_m[:3]
    d1, d4, d6 = robot.d_m[0], robot.d_m[3], robot.d_m[5]
    off = robot.theta_offset_rad
    k = math.hypot(a3, d4)
    phi = math.atan2(d4, a3)
    cphi, sphi = math.cos(phi), math.sin(phi)
    ref_t = np.ascontiguousarray(ref.T)  # (6, n)
    nb = Tt.shape[-1]

    zx, zy, zz = Tt[0, 2], Tt[1, 2], Tt[2, 2]
    x = Tt[0, 3] - d6 * zx
    y = Tt[1, 3] - d6 * zy
    h = Tt[2, 3] - d6 * zz - d1
    rho = np.hypot(x, y)
    shoulder_sing = rho < SINGULAR_TOL
    if shoulder_sing.any():
        safe_rho = np.where(shoulder_sing, 1.0, rho)
        t1 = ref_t[0] + off[0]
        c1 = np.where(shoulder_sing, np.cos(t1), x / safe_rho)
        s1 = np.where(shoulder_sing, np.sin(t1), y / safe_rho)
    else:
        c1, s1 = x / rho, y / rho
    sign = np.array([1.0, -1.0]).reshape(2, 1, 1, 1)
    c1 = c1 * sign  # (2, 1, 1, n)
    s1 = s1 * sign
    r = c1 * x + s1 * y - a1  # radial reach in the arm plane
    rh2 = r * r + h * h

    D = (rh2 - (a2 * a2 + k * k)) * (1.0 / (2.0 * a2 * k))
    cb = np.clip(D, -1.0, 1.0)  # cos(q3 - phi)
    sb = np.sqrt(1.0 - cb * cb) * np.array([-1.0, 1.0]).reshape(1, 2, 1, 1)  # elbow up: q3 < phi
    c3 = cphi * cb - sphi * sb  # (2, 2, 1, n)
    s3 = sphi * cb + cphi * sb
    # q2 = atan2(h, r) - atan2(k sb, a2 + k cb), by the angle-difference identity.
    u = a2 + k * cb
    v = k * sb
    norm = np.sqrt(rh2 * (u * u + v * v))
    norm[norm == 0.0] = 1.0
    inv = 1.0 / norm
    c2 = (r * u + h * v) * inv
    s2 = (h * u - r * v) * inv
    c23 = c2 * c3 - s2 * s3
    s23 = s2 * c3 + c2 * s3

    # M = R03^T R, with R03 = [[c1 c23, s1, c1 s23], [s1 c23, -c1, s1 s23], [s23, 0, -c23]].
    a00, a10 = c1 * c23, s1 * c23
    a02, a12 = c1 * s23, s1 * s23

    def rot_col(j):
        rx, ry, rz = Tt[0, j], Tt[1, j], Tt[2, j]
        return (a00 * rx + a10 * ry + s23 * rz, s1 * rx - c1 * ry, a02 * rx + a12 * ry - c23 * rz)

    m00, m10, m20 = rot_col(0)
    m01, m11, m21 = rot_col(1)
    m02, m12, m22 = rot_col(2)

    s5 = np.hypot(m02, m12)  # (2, 2, 1, n), the wrist-positive branch
    c5 = m22
    wrist_sing = s5 < SINGULAR_TOL
    if wrist_sing.any():
        safe_s5 = np.where(wrist_sing, 1.0, s5)
        t4r = ref_t[3] + off[3]
        c4 = np.where(wrist_sing, np.cos(t4r), m02 / safe_s5)
        s4 = np.where(wrist_sing, np.sin(t4r), m12 / safe_s5)
    else:
        inv5 = 1.0 / s5
        c4, s4 = m02 * inv5, m12 * inv5
    c4c5, s4c5 = c4 * c5, s4 * c5
    c6 = c4c5 * m00 + s4c5 * m10 - s5 * m20
    s6 = c4 * m10 - s4 * m00

    # Joint angles, each wrapped at its own branch width before it is spread over the 8 branches.
    t4 = np.arctan2(s4, c4)
    t5 = np.arctan2(s5, c5)
    t6 = np.arctan2(s6, c6)
    per_joint = (
        ((np.arctan2(s1, c1), slice(None)),),
        ((np.arctan2(s2, c2), slice(None)),),
        ((np.arctan2(s3, c3), slice(None)),),
        ((t4, slice(0, 1)), (t4 + math.pi, slice(1, 2))),
        ((t5, slice(0, 1)), (-t5, slice(1, 2))),
        ((t6, slice(0, 1)), (t6 + math.pi, slice(1, 2))),
    )
    q_view = q_out.reshape(6, 2, 2, 2, nb)
    within = masks_out[1].reshape(2, 2, 2, nb)
    within[...] = True
    for j, parts in enumerate(per_joint):
        lo, hi = robot.q_min_rad[j], robot.q_max_rad[j]
        for theta, w in parts:
            qj = _wrap(theta, off[j], lo, hi, ref_t[j])
            within[:, :, w] &= (qj >= lo - LIMIT_TOL_RAD) & (qj <= hi + LIMIT_TOL_RAD)
            q_view[j, :, :, w] = qj

    # Residuals, in DH frame 3 (R03 is orthonormal, so distances are those of the flange frame).
    # Wrist-centre error: FK of joints 1..3 minus the target wrist centre, rotated into frame 3.
    reach = a1 + a2 * c2 + a3 * c23 + d4 * s23
    px = c1 * reach - x
    py = s1 * reach - y
    pz = a2 * s2 + a3 * s23 - d4 * c23 - h
    e0 = a00 * px + a10 * py + s23 * pz
    e1 = s1 * px - c1 * py
    e2 = a02 * px + a12 * py - c23 * pz
    # R36 of the branch's wrist joints; the wrist-negative branch negates c4, s4, s5, c6 and s6,
    # which leaves R36 unchanged, so it is formed from those negated values explicitly.
    fl = np.array([1.0, -1.0]).reshape(1, 1, 2, 1)
    c4w, s4w, s5w, c6w, s6w = c4 * fl, s4 * fl, s5 * fl, c6 * fl, s6 * fl
    c5c6, c5s6 = c5 * c6w, c5 * s6w
    z0, z1, z2 = c4w * s5w, s4w * s5w, c5
    x0 = c4w * c5c6 - s4w * s6w
    x1 = s4w * c5c6 + c4w * s6w
    x2 = -s5w * c6w
    y0 = -c4w * c5s6 - s4w * c6w
    y1 = c4w * c6w - s4w * c5s6
    y2 = s5w * s6w
    dz0, dz1, dz2 = z0 - m02, z1 - m12, z2 - m22
    ex = e0 + d6 * dz0
    ey = e1 + d6 * dz1
    ez = e2 + d6 * dz2
    perr = np.sqrt(ex * ex + ey * ey + ez * ez)
    fro2 = dz0 * dz0 + dz1 * dz1 + dz2 * dz2
    for fk_val, target in ((x0, m00), (x1, m10), (x2, m20), (y0, m01), (y1, m11), (y2, m21)):
        dlt = fk_val - target
        fro2 = fro2 + dlt * dlt
    # ||Ra - Rb||_F = 2 sqrt(2) sin(angle / 2); accurate at small angles, unlike the trace.
    rerr = 2.0 * np.arcsin(np.minimum(np.sqrt(fro2) * (1.0 / (2.0 * math.sqrt(2.0))), 1.0))
    errs_out[0] = perr.reshape(8, nb)
    errs_out[1] = rerr.reshape(8, nb)
    np.logical_and(
        errs_out[0] <= EXACT_POS_TOL_M, errs_out[1] <= EXACT_ROT_TOL_RAD, out=masks_out[0]
    )
    masks_out[2] = np.broadcast_to(wrist_sing | shoulder_sing, (2, 2, 2, nb)).reshape(8, nb)


def ik(
    T: np.ndarray,
    q_ref: np.ndarray,
    robot: RobotDescription = TA40,
) -> IKSolution:
    """The exact, within-limits IK branch nearest to a reference configuration.

    At the wrist singularity (``q5 = 0``) ``q4`` keeps its reference value and the rotation about
    the common axis goes into ``q6``, as the dissertation does. For a calibrated ``robot``
    (``frame_errors``) the analytic branch is refined by Newton steps on the error chain (the
    branch data stay nominal).

    Args:
        T: ``T_base_flange``, target poses of DH frame 6, shape (..., 4, 4), metres.
        q_ref: Reference configuration (usually the current one), shape (..., 6) or (6,), radians.
        robot: The arm.

    Returns:
        The nearest valid branch with its reason; never None.

    Raises:
        KinematicsInputError: If ``T`` or ``q_ref`` is mis-shaped or not finite, or ``T`` is not a
            rigid transform.
    """
    ref = as_joints(q_ref, "q_ref")
    br = ik_all(T, robot, q_ref=ref)
    batch = br.exact.shape[:-1]
    ref = np.broadcast_to(ref, batch + (6,))
    valid = br.valid
    dist = np.sum((br.q - ref[..., None, :]) ** 2, axis=-1)
    dist = np.where(valid, dist, np.inf)
    best = np.argmin(dist, axis=-1)
    ok = np.any(valid, axis=-1)
    q_best = np.take_along_axis(br.q, best[..., None, None], axis=-2)[..., 0, :]
    sing = np.take_along_axis(br.singular, best[..., None], axis=-1)[..., 0]
    reason = np.where(
        ok,
        np.where(sing, IKReason.SINGULAR, IKReason.OK),
        np.where(np.any(br.exact, axis=-1), IKReason.OUTSIDE_LIMITS, IKReason.UNREACHABLE),
    ).astype(np.int8)
    q_out = np.where(ok[..., None], q_best, ref)
    if robot.frame_errors is not None:
        # Where the nominal arm has no branch, Newton may still reach it from the reference.
        q_out, converged = refine_on_errors(T, q_out, robot)
        converged &= robot.within_limits(q_out)
        reason = np.where(converged, np.where(ok, reason, IKReason.OK), IKReason.UNREACHABLE)
        reason = reason.astype(np.int8)
        ok = converged
    branch = np.where(ok, best, -1)
    if not batch:
        return IKSolution(q_out, bool(ok), IKReason(int(reason)), int(branch), br)
    return IKSolution(q_out, ok, reason, branch, br)
