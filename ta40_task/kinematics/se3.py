"""Small SE(3) helpers with frame-explicit names."""

from __future__ import annotations

import math

import numpy as np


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
