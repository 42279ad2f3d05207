"""Generalized error transforms (the dissertation's Eq. 2.4.2), one per DH frame.

Frame i (0..6) carries six generalized errors ``(x, y, z, s, r, p)``: translations along x, y, z
and small rotations p about x, s about y and r about z. The chain with errors is
``T = E0 A1 E1 A2 E2 ... A6 E6``.
"""

from __future__ import annotations

import numpy as np

from ta40_task.errors import KinematicsInputError

N_FRAMES = 7
ERROR_NAMES = ("x", "y", "z", "s", "r", "p")


def error_transform(eps: np.ndarray) -> np.ndarray:
    """The rigid transform of generalized errors.

    Eq. 2.4.2 is its first-order form ``I + [w]x + t`` with ``w = (p, s, r)``; this is the exact
    rotation ``exp([w]x)``, so a simulated "true" arm stays rigid whatever the error size.

    Args:
        eps: Errors ``(x, y, z, s, r, p)``, shape (..., 6), metres and radians.

    Returns:
        ``E``, shape (..., 4, 4).
    """
    eps = np.asarray(eps, dtype=float)
    if eps.ndim < 1 or eps.shape[-1] != 6 or not np.all(np.isfinite(eps)):
        raise KinematicsInputError(
            f"eps: expected finite values of shape (..., 6), got {eps.shape}"
        )
    w = np.stack([eps[..., 5], eps[..., 3], eps[..., 4]], axis=-1)  # about x, y, z
    angle = np.linalg.norm(w, axis=-1)[..., None, None]
    K = np.zeros(eps.shape[:-1] + (3, 3))
    K[..., 0, 1], K[..., 0, 2] = -w[..., 2], w[..., 1]
    K[..., 1, 0], K[..., 1, 2] = w[..., 2], -w[..., 0]
    K[..., 2, 0], K[..., 2, 1] = -w[..., 1], w[..., 0]
    with np.errstate(invalid="ignore", divide="ignore"):
        a = np.where(angle > 1e-12, np.sin(angle) / angle, 1.0 - angle**2 / 6)
        b = np.where(angle > 1e-12, (1 - np.cos(angle)) / angle**2, 0.5 - angle**2 / 24)
    E = np.zeros(eps.shape[:-1] + (4, 4))
    E[..., :3, :3] = np.eye(3) + a * K + b * (K @ K)
    E[..., :3, 3] = eps[..., :3]
    E[..., 3, 3] = 1.0
    return E
