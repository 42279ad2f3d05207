"""SE(3) helpers with frame-explicit names: the one home of rigid-transform arithmetic.

A pose offset is a 6-vector ``(x, y, z, roll, pitch, yaw)``, metres and radians, of a child frame
in its parent frame (``offset_to_transform``).
"""

from __future__ import annotations

import math

import numpy as np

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
