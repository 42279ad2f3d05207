"""SE(3) helpers with frame-explicit names: the one home of rigid-transform arithmetic.

A transform ``T_a_b`` (4, 4) is the pose of frame ``b`` in frame ``a``: it maps points in ``b`` to
``a`` (``transform_points``). Two 6-vector parametrisations are used, and are not the same:

- a pose offset ``(x, y, z, roll, pitch, yaw)``, metres and radians, of a child frame in its parent
  frame (``offset_to_transform``), as the docking offsets and the drift are given;
- a pose vector ``(rotation vector, translation)``, radians and metres (``pose_from_vector``), as
  the estimators perturb and report poses (covariances are in these coordinates).

A rotation angle comes two ways here, which differ in the last bits, so both are kept:
``pose_error`` takes it from the Frobenius distance of the rotations, ``rotation_angle_rad`` from
the rotation vector. Neither uses ``arccos`` of the trace, which is inaccurate below about 1e-8 rad.
Inverses come two ways in the package too: ``rigid_inverse`` (analytic) here, ``np.linalg.inv``
where callers use it; they are not interchangeable bit for bit.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial.transform import Rotation

from ta40_task.errors import KinematicsInputError

OFFSET_DIM = 6
"""Length of a pose offset ``(x, y, z, roll, pitch, yaw)``."""

_GIMBAL_COS_TOL = 1e-12
"""Below this |cos(pitch)|, roll and yaw are not separable; ``transform_to_offset`` sets roll 0."""


def as_finite(
    name: str, value: object, tail: tuple[int, ...], error: type[Exception] = KinematicsInputError
) -> np.ndarray:
    """``value`` as a float array whose trailing shape is ``tail`` and whose entries are finite;
    else ``error`` naming ``name``."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise error(f"{name}: expected a float array, got {value!r}") from exc
    if arr.ndim < len(tail) or arr.shape[arr.ndim - len(tail) :] != tail:
        want = ", ".join(str(d) for d in tail)
        raise error(f"{name}: expected shape (..., {want}), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise error(f"{name}: expected finite values")
    return arr


def pose_error(T_a: np.ndarray, T_b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Translation distance and rotation angle between two poses of the same frame.

    The angle comes from the Frobenius distance of the rotations, which stays accurate down to
    about 1e-16 rad where ``arccos`` of the trace does not.

    Args:
        T_a: Poses, shape (..., 4, 4), metres.
        T_b: Poses, broadcastable with ``T_a``, metres.

    Returns:
        ``(pos_err_m, rot_err_rad)``, each of the broadcast shape (...).
    """
    T_a = np.asarray(T_a, dtype=float)
    T_b = np.asarray(T_b, dtype=float)
    pos = np.linalg.norm(T_a[..., :3, 3] - T_b[..., :3, 3], axis=-1)
    fro = np.linalg.norm(T_a[..., :3, :3] - T_b[..., :3, :3], axis=(-2, -1))
    rot = 2.0 * np.arcsin(np.minimum(fro / (2.0 * math.sqrt(2.0)), 1.0))
    return pos, rot


def offset_to_transform(offset: np.ndarray) -> np.ndarray:
    """Homogeneous transform of pose offsets.

    The rotation is ``R = Rz(yaw) @ Ry(pitch) @ Rx(roll)`` (intrinsic z-y'-x'', i.e. yaw first
    about the parent z axis, then pitch about the new y, then roll about the newest x); the
    translation is ``(x, y, z)`` in the parent frame. A zero offset gives exactly the identity.

    Args:
        offset: Pose offsets ``(x, y, z, roll, pitch, yaw)`` of a child frame in its parent frame,
            shape (..., 6), metres and radians.

    Returns:
        ``T_parent_child``, shape (..., 4, 4), metres.

    Raises:
        KinematicsInputError: If ``offset`` is mis-shaped or not finite.
    """
    o = as_finite("offset", offset, (OFFSET_DIM,))
    cr, sr = np.cos(o[..., 3]), np.sin(o[..., 3])
    cp, sp = np.cos(o[..., 4]), np.sin(o[..., 4])
    cy, sy = np.cos(o[..., 5]), np.sin(o[..., 5])
    T = np.zeros((*o.shape[:-1], 4, 4))
    T[..., 0, 0] = cy * cp
    T[..., 0, 1] = cy * sp * sr - sy * cr
    T[..., 0, 2] = cy * sp * cr + sy * sr
    T[..., 1, 0] = sy * cp
    T[..., 1, 1] = sy * sp * sr + cy * cr
    T[..., 1, 2] = sy * sp * cr - cy * sr
    T[..., 2, 0] = -sp
    T[..., 2, 1] = cp * sr
    T[..., 2, 2] = cp * cr
    T[..., :3, 3] = o[..., :3]
    T[..., 3, 3] = 1.0
    return T


def transform_to_offset(T: np.ndarray) -> np.ndarray:
    """Pose offsets of homogeneous transforms; the inverse of ``offset_to_transform``.

    Angles come back with roll and yaw in [-pi, pi] and pitch in [-pi/2, pi/2]. At pitch = +-pi/2
    (gimbal lock) roll is set to 0 and the whole rotation about z is put in yaw. Only the rotation
    and translation parts of ``T`` are read; ``R`` is assumed orthonormal.

    Args:
        T: ``T_parent_child``, shape (..., 4, 4), metres.

    Returns:
        Offsets ``(x, y, z, roll, pitch, yaw)``, shape (..., 6), metres and radians.

    Raises:
        KinematicsInputError: If ``T`` is mis-shaped or not finite.
    """
    T = as_finite("T", T, (4, 4))
    R = T[..., :3, :3]
    cos_pitch = np.hypot(R[..., 0, 0], R[..., 1, 0])
    locked = cos_pitch < _GIMBAL_COS_TOL
    out = np.empty((*T.shape[:-2], OFFSET_DIM))
    out[..., :3] = T[..., :3, 3]
    out[..., 3] = np.where(locked, 0.0, np.arctan2(R[..., 2, 1], R[..., 2, 2]))
    # atan2 against the column norm stays accurate near +-pi/2, where arcsin does not.
    out[..., 4] = np.arctan2(-R[..., 2, 0], cos_pitch)
    out[..., 5] = np.where(
        locked, np.arctan2(-R[..., 0, 1], R[..., 1, 1]), np.arctan2(R[..., 1, 0], R[..., 0, 0])
    )
    return out


def rigid_inverse(T_a_b: np.ndarray) -> np.ndarray:
    """Inverse of a rigid transform, analytically: ``R^T`` and ``-R^T t``.

    Exact for an orthonormal ``R`` up to rounding, and not the same bits as ``np.linalg.inv``
    (which the callers that use it keep). Only the rotation and translation of ``T_a_b`` are read.

    Args:
        T_a_b: Pose of frame ``b`` in frame ``a``, shape (4, 4), metres.

    Returns:
        ``T_b_a``, shape (4, 4), metres.
    """
    out = np.eye(4)
    R = T_a_b[:3, :3]
    out[:3, :3] = R.T
    out[:3, 3] = -R.T @ T_a_b[:3, 3]
    return out


def transform_points(T_a_b: np.ndarray, p_b: np.ndarray) -> np.ndarray:
    """Points of frame ``b`` expressed in frame ``a``: ``p_b @ R^T + t``.

    Args:
        T_a_b: Pose of frame ``b`` in frame ``a``, shape (4, 4), metres.
        p_b: Points in frame ``b``, shape (n, 3) (or (3,)), metres.

    Returns:
        ``p_a``, the shape of ``p_b``, metres.
    """
    return p_b @ T_a_b[:3, :3].T + T_a_b[:3, 3]


def pose_from_vector(x: np.ndarray) -> np.ndarray:
    """Transform of a pose vector ``(rotation vector rad, translation m)``.

    The rotation is SciPy's ``Rotation.from_rotvec`` (not OpenCV's ``Rodrigues``, whose bits
    differ) and the translation is taken as it is: this is not the SE(3) exponential map, whose
    translation would be ``V(w) t``. It serves as a local perturbation ``T0 @ pose_from_vector(dx)``
    in the least-squares refinements, and as the parametrisation of estimated poses.

    Args:
        x: Pose vector, shape (6,): rotation vector, radians, then translation, metres.

    Returns:
        The transform, shape (4, 4), metres.
    """
    T = np.eye(4)
    T[:3, :3] = Rotation.from_rotvec(x[:3]).as_matrix()
    T[:3, 3] = x[3:]
    return T


def vector_from_pose(T: np.ndarray) -> np.ndarray:
    """Pose vector of a transform; the inverse of ``pose_from_vector``.

    Args:
        T: Rigid transform, shape (4, 4), metres.

    Returns:
        ``(rotation vector rad, translation m)``, shape (6,); the rotation angle is in [0, pi].
    """
    return np.concatenate([Rotation.from_matrix(T[:3, :3]).as_rotvec(), T[:3, 3]])


def rotation_angle_rad(R: np.ndarray) -> float:
    """Angle of a rotation matrix, radians in [0, pi], as the norm of its rotation vector.

    Accurate near zero, like ``pose_error``'s angle, but computed another way (SciPy's rotation
    vector rather than the Frobenius distance), so the two differ in the last bits.

    Args:
        R: Rotation matrix, shape (3, 3).

    Returns:
        The angle, radians.
    """
    return float(np.linalg.norm(Rotation.from_matrix(np.asarray(R, dtype=float)).as_rotvec()))


def nearest_rigid(T: np.ndarray) -> np.ndarray:
    """The rigid transform nearest to an almost rigid one: its rotation block projected onto
    SO(3) by SVD (``U diag(1, 1, det(U V^T)) V^T``), its translation kept, its last row set to
    ``(0, 0, 0, 1)``.

    Args:
        T: Transform, shape (4, 4), metres; e.g. a solver's output with rounding in ``R``.

    Returns:
        A new rigid transform, shape (4, 4), metres.
    """
    U, _, Vt = np.linalg.svd(T[:3, :3])
    out = T.copy()
    out[:3, :3] = U @ np.diag([1.0, 1.0, np.linalg.det(U @ Vt)]) @ Vt
    out[3] = (0.0, 0.0, 0.0, 1.0)
    return out


def mean_pose(T_a_b: np.ndarray) -> np.ndarray:
    """Average of poses of one frame: the chordal L2 mean rotation (SciPy's ``Rotation.mean``)
    and the mean translation.

    Args:
        T_a_b: Poses of frame ``b`` in frame ``a``, shape (n, 4, 4), metres; the rotations are
            taken as orthonormal.

    Returns:
        The mean pose, shape (4, 4), metres.

    Raises:
        KinematicsInputError: If ``T_a_b`` is not a finite (n, 4, 4) array.
    """
    Ts = as_finite("T_a_b", T_a_b, (4, 4))
    if Ts.ndim != 3:
        raise KinematicsInputError(f"T_a_b: expected shape (n, 4, 4), got {Ts.shape}")
    T = np.eye(4)
    T[:3, :3] = Rotation.from_matrix(Ts[:, :3, :3]).mean().as_matrix()
    T[:3, 3] = Ts[:, :3, 3].mean(axis=0)
    return T


def translate(x: float = 0.0, y: float = 0.0, z: float = 0.0) -> np.ndarray:
    """A pure translation, shape (4, 4), metres."""
    T = np.eye(4)
    T[:3, 3] = (x, y, z)
    return T


def rot_z(angle_rad: float) -> np.ndarray:
    """A rotation about z, shape (4, 4)."""
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    T = np.eye(4)
    T[:2, :2] = ((c, -s), (s, c))
    return T


def rot_x(angle_rad: float) -> np.ndarray:
    """A rotation about x, shape (4, 4)."""
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    T = np.eye(4)
    T[1:3, 1:3] = ((c, -s), (s, c))
    return T
