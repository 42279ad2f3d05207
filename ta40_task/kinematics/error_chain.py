"""The arm's chain with generalized errors (GEC): ``T = E0 A1 E1 ... A6 E6``, its forward
kinematics and the Newton refinement of analytic IK solutions on it.

Split from ``calibration`` so that ``ik`` can refine on a calibrated chain without importing
the identification (which uses ``ik``). Pure NumPy and SciPy.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from ta40_task.errors import KinematicsInputError
from ta40_task.kinematics._arrays import as_joints
from ta40_task.kinematics.gec import N_FRAMES, error_transform
from ta40_task.kinematics.robot import TA40, RobotDescription

N_ERRORS = 6 * N_FRAMES
"""Generalized errors of the chain: six for each of the frames 0..6."""


def dh_transforms(q: np.ndarray, robot: RobotDescription = TA40) -> np.ndarray:
    """The six DH transforms ``A_i = Rz(theta) Tz(d) Tx(a) Rx(alpha)``.

    Args:
        q: Joint positions, shape (..., 6), radians.
        robot: The nominal DH table.

    Returns:
        ``A``, shape (..., 6, 4, 4).
    """
    q = as_joints(q)
    th = q + robot.theta_offset
    ct, st = np.cos(th), np.sin(th)
    al = np.asarray(robot.alpha_rad)
    ca, sa = np.cos(al), np.sin(al)
    a, d = np.asarray(robot.a_m), np.asarray(robot.d_m)
    A = np.zeros(q.shape + (4, 4))
    A[..., 0, 0], A[..., 0, 1], A[..., 0, 2], A[..., 0, 3] = ct, -st * ca, st * sa, a * ct
    A[..., 1, 0], A[..., 1, 1], A[..., 1, 2], A[..., 1, 3] = st, ct * ca, -ct * sa, a * st
    A[..., 2, 1], A[..., 2, 2], A[..., 2, 3] = sa, ca, d
    A[..., 3, 3] = 1.0
    return A


def _as_errors(eps: object) -> np.ndarray:
    arr = np.zeros((N_FRAMES, 6)) if eps is None else np.asarray(eps, dtype=float)
    if arr.shape == (N_ERRORS,):
        arr = arr.reshape(N_FRAMES, 6)
    if arr.shape != (N_FRAMES, 6) or not np.all(np.isfinite(arr)):
        raise KinematicsInputError(
            f"eps: expected finite errors of shape (7, 6) or (42,), got {np.shape(eps)}"
        )
    return arr


def _chain(q: np.ndarray, eps: np.ndarray, robot: RobotDescription):
    """Prefixes ``P_i = E0 A1 E1 ... A_i`` (before ``E_i``) and the error transforms."""
    A = dh_transforms(q, robot)
    E = error_transform(eps)  # (7, 4, 4)
    batch = A.shape[:-3]
    P = np.empty(batch + (N_FRAMES, 4, 4))
    P[..., 0, :, :] = np.eye(4)
    T = np.broadcast_to(E[0], batch + (4, 4))
    for i in range(1, N_FRAMES):
        P[..., i, :, :] = T @ A[..., i - 1, :, :]
        T = P[..., i, :, :] @ E[i]
    return P, E, T


def fk_with_errors(q: np.ndarray, eps: object, robot: RobotDescription = TA40) -> np.ndarray:
    """Flange pose of the arm with generalized errors: ``E0 A1 E1 ... A6 E6``.

    Args:
        q: Joint positions, shape (..., 6), radians.
        eps: Errors of frames 0..6, shape (7, 6) or (42,), metres and radians.
        robot: The nominal DH table.

    Returns:
        ``T_base_flange``, shape (..., 4, 4), metres.
    """
    return _chain(as_joints(q), _as_errors(eps), robot)[2]



REFINE_TOL_M = 1e-10
"""Position error (and rotation error times 1 m) at which ``refine_on_errors`` stops."""


def refine_on_errors(
    T_base_flange: np.ndarray, q0: np.ndarray, robot: RobotDescription, max_iterations: int = 10
) -> tuple[np.ndarray, np.ndarray]:
    """Newton refinement of joint solutions on the calibrated chain of ``robot``.

    Args:
        T_base_flange: Target flange poses, (..., 4, 4), metres.
        q0: Starting joint positions (usually the nominal analytic solution), (..., 6).
        robot: A calibrated model (``robot.frame_errors`` set).
        max_iterations: Newton steps at most.

    Returns:
        ``(q, converged)``: (..., 6) radians and (...) booleans.
    """
    eps = robot.errors
    T = np.asarray(T_base_flange, dtype=float)
    q = np.array(q0, dtype=float)
    batch = q.shape[:-1]
    flat_T, flat_q = T.reshape(-1, 4, 4), q.reshape(-1, 6)
    err = np.zeros((len(flat_q), 6))
    for _ in range(max_iterations):
        P, E, F = _chain(flat_q, eps, robot)
        err[:, :3] = flat_T[:, :3, 3] - F[:, :3, 3]
        dR = flat_T[:, :3, :3] @ np.swapaxes(F[:, :3, :3], -1, -2)
        err[:, 3:] = Rotation.from_matrix(dR).as_rotvec()
        if np.all(np.linalg.norm(err[:, :3], axis=1) < REFINE_TOL_M) and np.all(
            np.linalg.norm(err[:, 3:], axis=1) < REFINE_TOL_M
        ):
            break
        frames = P[:, :6] @ E[:6]  # joint j + 1 turns about z of frame j (errors included)
        z, o = frames[:, :, :3, 2], frames[:, :, :3, 3]
        J = np.empty((len(flat_q), 6, 6))
        J[:, :3, :] = np.swapaxes(np.cross(z, F[:, None, :3, 3] - o), 1, 2)
        J[:, 3:, :] = np.swapaxes(z, 1, 2)
        flat_q = flat_q + np.linalg.solve(J, err[..., None])[..., 0]
    P, E, F = _chain(flat_q, eps, robot)
    pos = np.linalg.norm(flat_T[:, :3, 3] - F[:, :3, 3], axis=1)
    dR = flat_T[:, :3, :3] @ np.swapaxes(F[:, :3, :3], -1, -2)
    rot = np.linalg.norm(Rotation.from_matrix(dR).as_rotvec(), axis=1)
    converged = (pos < 1e-9) & (rot < 1e-9)
    return flat_q.reshape(batch + (6,)), converged.reshape(batch)
