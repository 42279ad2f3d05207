"""Kinematic calibration by the GEC method (dissertation ch. 2 and 4.4): the error chain, its
identification Jacobian, the independent parameters, identification and compensation.

The chain is ``T = E0 A1 E1 ... A6 E6`` (``gec.error_transform``), 42 generalized errors ordered
frame by frame as ``(x, y, z, s, r, p)``; ``s, r, p`` are rotations about y, z, x. Errors are
named ``E<x|y|z|s|r|p><frame>`` as in the dissertation's Table 3 (``Ex0``, ``Ey0``, ``Es0``...).

Pure NumPy and SciPy.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import scipy.linalg
from scipy.spatial.transform import Rotation

from ta40_task.errors import KinematicsInputError
from ta40_task.kinematics._arrays import as_joints
from ta40_task.kinematics.error_chain import (
    N_ERRORS,
    _as_errors,
    _chain,
    dh_transforms,
    fk_with_errors,
)
from ta40_task.kinematics.gec import ERROR_NAMES, N_FRAMES
from ta40_task.kinematics.ik import ik
from ta40_task.kinematics.robot import TA40, RobotDescription

ERROR_LABELS = tuple(f"E{name}{frame}" for frame in range(N_FRAMES) for name in ERROR_NAMES)
"""The 42 generalized errors, in Jacobian column order."""
DISSERTATION_REMOVED = (3, 5, 9, 11, 15, 17, 21, 23, 27, 29, 32, 33, 34, 35, 40, 41, 42)
"""Columns (1-based) the dissertation removes for position measured on the joint-6 axis."""
RANK_TOL = 1e-9
"""Relative singular value (of column-scaled Jacobians) below which a direction is unobservable."""
# Position of each error's rotation in the rotation vector w = (about x, about y, about z).
_W_INDEX = {"s": 1, "r": 2, "p": 0}


class IdentificationInputError(KinematicsInputError):
    """Calibration data that cannot identify the errors; the message says why."""


def _skew(v: np.ndarray) -> np.ndarray:
    K = np.zeros(v.shape[:-1] + (3, 3))
    K[..., 0, 1], K[..., 0, 2] = -v[..., 2], v[..., 1]
    K[..., 1, 0], K[..., 1, 2] = v[..., 2], -v[..., 0]
    K[..., 2, 0], K[..., 2, 1] = -v[..., 1], v[..., 0]
    return K


def _right_jacobian_so3(w: np.ndarray) -> np.ndarray:
    theta = float(np.linalg.norm(w))
    K = _skew(w)
    if theta < 1e-8:
        return np.eye(3) - 0.5 * K + K @ K / 6.0
    return (np.eye(3) - (1 - math.cos(theta)) / theta**2 * K
            + (theta - math.sin(theta)) / theta**3 * (K @ K))  # fmt: skip


def identification_jacobian(
    q: np.ndarray,
    eps: object = None,
    robot: RobotDescription = TA40,
    *,
    point_m: np.ndarray | None = None,
    full_pose: bool = False,
) -> np.ndarray:
    """Analytic derivative of the measured point (and orientation) with respect to the 42
    generalized errors, at errors ``eps``.

    Args:
        q: Joint positions, shape (..., 6), radians.
        eps: Errors at which to linearise, shape (7, 6) or (42,); None is zero (the nominal).
        robot: The nominal DH table.
        point_m: The measured point in DH frame 6, (3,), metres; None is its origin.
        full_pose: Also the orientation rows (a small rotation of the flange, in the base
            frame, radians).

    Returns:
        ``J``, shape (..., 3, 42), or (..., 6, 42) with ``full_pose``: position rows (m per m
        or per rad), then orientation rows.
    """
    q = as_joints(q)
    eps_a = _as_errors(eps)
    P, E, _ = _chain(q, eps_a, robot)
    A = dh_transforms(q, robot)
    p6 = np.zeros(3) if point_m is None else np.asarray(point_m, dtype=float).reshape(3)
    batch = q.shape[:-1]
    rows = 6 if full_pose else 3
    J = np.zeros(batch + (rows, N_ERRORS))
    # Suffix S_i = A_{i+1} E_{i+1} ... A6 E6 applied to the point, built backwards.
    v = np.broadcast_to(np.append(p6, 1.0), batch + (4,)).copy()
    R_suffix = np.broadcast_to(np.eye(3), batch + (3, 3)).copy()  # rotation of S_i
    for i in range(N_FRAMES - 1, -1, -1):
        if i < N_FRAMES - 1:
            S_step = A[..., i, :, :] @ E[i + 1]  # A_{i+1} E_{i+1}
            v = np.einsum("...ij,...j->...i", S_step, v)
            R_suffix = S_step[..., :3, :3] @ R_suffix
        R_P = P[..., i, :3, :3]
        R_E = E[i, :3, :3]
        w = np.array([eps_a[i, 5], eps_a[i, 3], eps_a[i, 4]])
        Jr = _right_jacobian_so3(w)
        point_in_child = v[..., :3]
        for k, name in enumerate(ERROR_NAMES):
            col = 6 * i + k
            if k < 3:
                J[..., :3, col] = R_P[..., :, k]
                continue
            axis = Jr[:, _W_INDEX[name]]  # d(rotation) in the child frame of E_i
            dpos = -(R_E @ _skew(point_in_child)) @ axis
            J[..., :3, col] = np.einsum("...ij,...j->...i", R_P, dpos)
            if full_pose:
                J[..., 3:, col] = np.einsum("...ij,j->...i", R_P, R_E @ axis)
    return J


def _scaled(J: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    norms = np.linalg.norm(J, axis=0)
    scale = np.where(norms > 0, norms, 1.0)
    return J / scale, scale


def numerical_rank(J: np.ndarray) -> int:
    """Rank of a stacked identification Jacobian (rows, n), by SVD on unit-norm columns."""
    s = np.linalg.svd(_scaled(J)[0], compute_uv=False)
    return int(np.sum(s > RANK_TOL * s[0])) if s.size else 0


def independent_columns(J: np.ndarray) -> tuple[int, ...]:
    """A set of independent columns, as many as the rank: QR with column pivoting on
    unit-norm columns, the pivots returned in ascending order (0-based)."""
    Js, _ = _scaled(J)
    rank = numerical_rank(J)
    _, _, piv = scipy.linalg.qr(Js, mode="economic", pivoting=True)
    return tuple(sorted(int(c) for c in piv[:rank]))


def dissertation_columns() -> tuple[int, ...]:
    """The 25 columns (0-based) the dissertation keeps for position on the joint-6 axis."""
    removed = {c - 1 for c in DISSERTATION_REMOVED}
    return tuple(c for c in range(N_ERRORS) if c not in removed)


@dataclasses.dataclass(frozen=True)
class CalibratedModel:
    """The arm with identified generalized errors.

    Attributes:
        robot: The nominal DH table (and tool).
        eps: The identified errors of frames 0..6, (7, 6), metres and radians; the eliminated
            ones are zero.
    """

    robot: RobotDescription
    eps: np.ndarray

    def fk(self, q: np.ndarray) -> np.ndarray:
        """``T_base_flange`` with the identified errors, shape (..., 4, 4), metres."""
        return fk_with_errors(q, self.eps, self.robot)

    def ik(self, T_base_flange: np.ndarray, q_ref: np.ndarray) -> tuple[np.ndarray, bool]:
        """Compensated IK: the nominal analytic solution nearest ``q_ref``, refined by Newton
        steps on the calibrated chain (``ik`` of the calibrated description).

        Args:
            T_base_flange: Target flange pose, (4, 4), metres.
            q_ref: Reference configuration (picks the branch), (6,), radians.

        Returns:
            ``(q, converged)``: joint positions (6,), radians, and whether the calibrated
            chain reaches the pose to 1e-9 m (and 1e-9 rad) within the limits.
        """
        sol = ik(np.asarray(T_base_flange, dtype=float), q_ref,
                 self.robot.with_frame_errors(self.eps))  # fmt: skip
        return np.asarray(sol.q, dtype=float), bool(sol.ok)


@dataclasses.dataclass(frozen=True)
class Identification:
    """The result of ``identify``.

    Attributes:
        n_params: Independent errors identified.
        names: Their names (``ERROR_LABELS``), in column order.
        errors: Name -> identified value, metres or radians.
        std: Name -> its standard deviation (from the residuals).
        residual_rms: RMS of the position residuals after identification, metres.
        residual_rot_rms: RMS of the orientation residuals (measured poses), radians; NaN for
            measured positions.
        condition_number: Of the column-scaled identification Jacobian at the poses.
        observability: Borm and Menq's O1: the geometric mean of the scaled Jacobian's singular
            values over the square root of the number of poses.
        iterations: Levenberg-Marquardt iterations taken.
        model: The calibrated model.
    """

    n_params: int
    names: tuple[str, ...]
    errors: dict[str, float]
    std: dict[str, float]
    residual_rms: float
    condition_number: float
    observability: float
    iterations: int
    model: CalibratedModel
    residual_rot_rms: float = math.nan


MAX_CONDITION = 1e8
"""A scaled identification Jacobian worse conditioned than this cannot be trusted."""


def observability_o1(J: np.ndarray, n_poses: int) -> float:
    """Borm and Menq's O1 index of a stacked, column-scaled identification Jacobian."""
    s = np.linalg.svd(_scaled(J)[0], compute_uv=False)
    if s.size == 0 or s[-1] <= 0:
        return 0.0
    return float(np.exp(np.mean(np.log(s))) / math.sqrt(n_poses))


REFERENCE_POSES = 60
"""Poses, spread over the joint ranges, on which the independent errors are chosen."""


def _reference_poses(robot: RobotDescription) -> np.ndarray:
    rng = np.random.default_rng(0)  # a fixed design, not a random draw per call
    return rng.uniform(robot.q_min, robot.q_max, (REFERENCE_POSES, 6))


def identify(
    q: np.ndarray,
    measured: np.ndarray,
    robot: RobotDescription = TA40,
    *,
    point_m: np.ndarray | None = None,
    max_iterations: int = 50,
) -> Identification:
    """Identify the independent generalized errors from measured positions or poses.

    Args:
        q: Joint encoder readings at the measurements, shape (m, 6), radians.
        measured: Measured positions of the point (default: the origin of DH frame 6) in the
            base frame, shape (m, 3), metres; or measured poses of DH frame 6 in the base frame,
            shape (m, 4, 4) (a six-degree-of-freedom tracker: 30 independent errors, the
            flange's orientation errors among them).
        robot: The nominal DH table.
        point_m: The measured point in DH frame 6, (3,); None is its origin (on the joint-6
            axis: 25 independent errors, the dissertation's; off the axis there are 27).
            Positions only.
        max_iterations: Levenberg-Marquardt iterations at most, after the linear solution.

    Returns:
        The identification, with its calibrated model. Pose residuals weigh a radian as a
        metre: give both noises in the same numbers (e.g. 0.1 mm and 0.1 mrad).

    Raises:
        IdentificationInputError: For mis-shaped or non-finite data, fewer equations than
            parameters, or poses that cannot separate the errors (near singularities).
    """
    try:
        q = as_joints(q, "q")
    except KinematicsInputError as exc:
        raise IdentificationInputError(str(exc)) from None
    meas = np.asarray(measured, dtype=float)
    full_pose = meas.ndim == 3
    if q.ndim != 2 or meas.shape not in ((len(q), 3), (len(q), 4, 4)):
        m_text = len(q) if q.ndim == 2 else "m"
        raise IdentificationInputError(
            f"measured: expected shape ({m_text}, 3) or ({m_text}, 4, 4) to match q {q.shape}, "
            f"got {meas.shape}"
        )
    if not np.all(np.isfinite(meas)):
        raise IdentificationInputError("measured: expected finite values (found NaN or inf)")
    if full_pose and point_m is not None:
        raise IdentificationInputError("point_m: measured poses are of DH frame 6 itself")
    m = len(q)
    rows = 6 if full_pose else 3
    on_axis = point_m is None or np.allclose(np.asarray(point_m, dtype=float)[:2], 0.0)
    J0 = identification_jacobian(q, None, robot, point_m=point_m, full_pose=full_pose)
    J0 = J0.reshape(rows * m, N_ERRORS)
    if on_axis and not full_pose:
        cols = dissertation_columns()
    else:  # which errors are independent is a property of the chain, not of these poses
        J_ref = identification_jacobian(
            _reference_poses(robot), None, robot, point_m=point_m, full_pose=full_pose
        )
        cols = independent_columns(J_ref.reshape(-1, N_ERRORS))
    n = len(cols)
    if rows * m < n:
        raise IdentificationInputError(
            f"q: {m} poses give {rows * m} equations, fewer than the {n} parameters"
        )
    Js = _scaled(J0[:, cols])[0]
    s = np.linalg.svd(Js, compute_uv=False)
    cond = float(s[0] / s[-1]) if s[-1] > 0 else math.inf
    if numerical_rank(J0[:, cols]) < n or cond > MAX_CONDITION:
        raise IdentificationInputError(
            f"q: the {m} poses cannot separate the {n} errors (condition number {cond:.3g}); "
            "spread them over the workspace, away from singularities"
        )
    p6 = np.zeros(3) if point_m is None else np.asarray(point_m, dtype=float)
    p_meas = meas[:, :3, 3] if full_pose else meas

    def residual(eps_full: np.ndarray) -> np.ndarray:
        """Measured minus predicted, (rows * m,): per pose the position, then (poses) the
        small rotation from the predicted to the measured orientation, base frame."""
        T = fk_with_errors(q, eps_full, robot)
        r_pos = p_meas - (T[:, :3, :3] @ p6 + T[:, :3, 3])
        if not full_pose:
            return r_pos.reshape(-1)
        r_rot = Rotation.from_matrix(meas[:, :3, :3] @ np.swapaxes(T[:, :3, :3], -1, -2))
        return np.hstack([r_pos, r_rot.as_rotvec()]).reshape(-1)

    def full(x: np.ndarray) -> np.ndarray:
        e = np.zeros(N_ERRORS)
        e[list(cols)] = x
        return e

    # Linear solution (Eq. 2.4.7, on scaled columns), then Levenberg-Marquardt.
    r = residual(np.zeros(N_ERRORS))
    Jc, scale = _scaled(J0[:, cols])
    x = np.linalg.lstsq(Jc, r, rcond=None)[0] / scale
    cost = float(np.sum(residual(full(x)) ** 2))
    lam = 1e-3
    it = 0
    while it < max_iterations:
        it += 1
        J = identification_jacobian(q, full(x), robot, point_m=point_m, full_pose=full_pose)
        Jc, scale = _scaled(J.reshape(rows * m, -1)[:, cols])
        r = residual(full(x))
        H = Jc.T @ Jc
        g = Jc.T @ r
        improved = False
        for _ in range(10):
            step = np.linalg.solve(H + lam * np.diag(np.diag(H)), g) / scale
            new_cost = float(np.sum(residual(full(x + step)) ** 2))
            if new_cost < cost:
                x, lam, improved = x + step, max(lam / 10, 1e-12), True
                break
            lam *= 10
        if not improved or abs(cost - new_cost) <= 1e-18 + 1e-12 * cost:
            cost = min(cost, new_cost)
            break
        cost = new_cost
    J = identification_jacobian(q, full(x), robot, point_m=point_m, full_pose=full_pose)
    J = J.reshape(rows * m, -1)[:, cols]
    res = residual(full(x))
    dof = max(rows * m - n, 1)
    sigma2 = float(res @ res) / dof
    cov = sigma2 * np.linalg.pinv(J.T @ J)
    names = tuple(ERROR_LABELS[c] for c in cols)
    return Identification(
        n_params=n,
        names=names,
        errors=dict(zip(names, x.tolist(), strict=True)),
        std=dict(zip(names, np.sqrt(np.maximum(np.diag(cov), 0.0)).tolist(), strict=True)),
        residual_rms=float(np.sqrt(np.mean(res.reshape(m, rows)[:, :3] ** 2) * 3)),
        residual_rot_rms=(
            float(np.sqrt(np.mean(res.reshape(m, rows)[:, 3:] ** 2) * 3)) if full_pose else math.nan
        ),
        condition_number=cond,
        observability=observability_o1(J0[:, cols], m),
        iterations=it,
        model=CalibratedModel(robot, full(x).reshape(N_FRAMES, 6)),
    )


def select_poses(
    q_candidates: np.ndarray,
    m: int,
    robot: RobotDescription = TA40,
    *,
    point_m: np.ndarray | None = None,
) -> np.ndarray:
    """Choose ``m`` calibration poses from candidates to maximise observability.

    Greedy D-optimal design on the dissertation's independent columns (scaled by their norms
    over all candidates): each step adds the candidate that most increases ``det(J^T J)``,
    which for a fixed number of poses is what maximises Borm and Menq's O1.

    Args:
        q_candidates: Candidate poses, (n, 6), radians (for example random, within limits).
        m: Poses to choose (at most n).
        robot: The nominal DH table.
        point_m: The measured point in DH frame 6; None is its origin.

    Returns:
        Indices into ``q_candidates``, (m,), in the order chosen.

    Raises:
        IdentificationInputError: If ``m`` is not in 1..n.
    """
    q_c = as_joints(q_candidates, "q_candidates")
    n = len(q_c)
    if not 1 <= m <= n:
        raise IdentificationInputError(f"m: expected 1..{n} poses, got {m}")
    on_axis = point_m is None or np.allclose(np.asarray(point_m, dtype=float)[:2], 0.0)
    J_all = identification_jacobian(q_c, None, robot, point_m=point_m)  # (n, 3, 42)
    cols = (dissertation_columns() if on_axis
            else independent_columns(J_all.reshape(-1, N_ERRORS)))  # fmt: skip
    J = J_all[:, :, list(cols)]
    J = J / _scaled(J.reshape(-1, len(cols)))[1]
    k = len(cols)
    info = 1e-9 * np.eye(k) * float(np.mean(np.sum(J**2, axis=(0, 1)))) * n
    chosen: list[int] = []
    free = np.ones(n, dtype=bool)
    for _ in range(m):
        inv = np.linalg.inv(info)
        # det(info + Jc^T Jc) / det(info) = det(I_3 + Jc inv Jc^T), for every candidate at once.
        G = np.einsum("nik,kl,njl->nij", J, inv, J) + np.eye(3)
        gain = np.where(free, np.linalg.slogdet(G)[1], -np.inf)
        best = int(np.argmax(gain))
        chosen.append(best)
        free[best] = False
        info = info + J[best].T @ J[best]
    return np.array(chosen)
