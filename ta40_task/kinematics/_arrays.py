"""Input checks shared by the kinematics functions, and a struct-of-arrays rigid-transform chain.

The chain keeps each matrix entry as its own array: for stacks of small matrices that is several
times faster than ``np.matmul``, and it lets constant zeros and ones in the DH table drop out.
"""

from __future__ import annotations

import numpy as np

from ta40_task.errors import KinematicsInputError

ORTHONORMAL_TOL = 1e-6


def as_joints(q: object, name: str = "q") -> np.ndarray:
    """Check and convert joint vectors.

    Args:
        q: Joint positions, shape (..., 6), radians.
        name: Argument name used in error messages.

    Returns:
        A float64 array, shape (..., 6).

    Raises:
        KinematicsInputError: If the shape is not (..., 6) or a value is not finite.
    """
    try:
        arr = np.asarray(q, dtype=float)
    except (TypeError, ValueError) as exc:
        raise KinematicsInputError(f"{name}: expected an array of shape (..., 6)") from exc
    if arr.ndim < 1 or arr.shape[-1] != 6:
        raise KinematicsInputError(f"{name}: expected shape (..., 6), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise KinematicsInputError(f"{name}: expected finite values, found NaN or inf")
    return arr


def as_poses(T: object, name: str = "T") -> np.ndarray:
    """Check and convert homogeneous rigid transforms; see ``as_poses_t``.

    Returns:
        A float64 array, shape (..., 4, 4).
    """
    arr, _ = as_poses_t(T, name)
    return arr


def as_poses_t(T: object, name: str = "T") -> tuple[np.ndarray, np.ndarray]:
    """Check and convert homogeneous rigid transforms.

    Args:
        T: Poses, shape (..., 4, 4), metres.
        name: Argument name used in error messages.

    Returns:
        The float64 array, shape (..., 4, 4), and a contiguous copy with the poses flattened onto
        the last axis, shape (4, 4, n), which is how the vectorised solvers read them.

    Raises:
        KinematicsInputError: If the shape is not (..., 4, 4), a value is not finite, the bottom
            row is not (0, 0, 0, 1), or the rotation is not orthonormal with determinant +1.
    """
    try:
        arr = np.asarray(T, dtype=float)
    except (TypeError, ValueError) as exc:
        raise KinematicsInputError(f"{name}: expected an array of shape (..., 4, 4)") from exc
    if arr.ndim < 2 or arr.shape[-2:] != (4, 4):
        raise KinematicsInputError(f"{name}: expected shape (..., 4, 4), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise KinematicsInputError(f"{name}: expected finite values, found NaN or inf")
    if np.any(arr[..., 3, :] != np.array([0.0, 0.0, 0.0, 1.0])):
        raise KinematicsInputError(f"{name}: expected bottom row (0, 0, 0, 1)")
    # Checked on (4, 4, n) so that each test runs along contiguous memory.
    t = np.ascontiguousarray(arr.reshape(-1, 4, 4).transpose(1, 2, 0))
    c0, c1, c2 = t[:3, 0], t[:3, 1], t[:3, 2]
    dev = 0.0
    for u, v, target in (
        (c0, c0, 1),
        (c1, c1, 1),
        (c2, c2, 1),
        (c0, c1, 0),
        (c0, c2, 0),
        (c1, c2, 0),
    ):
        dot = u[0] * v[0] + u[1] * v[1] + u[2] * v[2]
        dev = max(dev, float(np.abs(dot - target).max(initial=0.0)))
    det = (
        c0[0] * (c1[1] * c2[2] - c1[2] * c2[1])
        - c0[1] * (c1[0] * c2[2] - c1[2] * c2[0])
        + c0[2] * (c1[0] * c2[1] - c1[1] * c2[0])
    )
    if dev > ORTHONORMAL_TOL or float(det.min(initial=1.0)) < 0.0:
        raise KinematicsInputError(
            f"{name}: rotation part is not orthonormal with det +1 (tolerance {ORTHONORMAL_TOL})"
        )
    return arr, t


def snap(x: float) -> float:
    """Round cos/sin of a DH twist to exactly 0 or +-1 when within 1e-12, so those terms vanish."""
    for exact in (0.0, 1.0, -1.0):
        if abs(x - exact) < 1e-12:
            return exact
    return x


def lin(ca, x, cb, y):
    """``ca * x + cb * y`` for arrays or Python scalars, skipping terms that are exactly zero."""
    tx, ty = _term(ca, x), _term(cb, y)
    if tx is None:
        return 0.0 if ty is None else ty
    return tx if ty is None else tx + ty


def _term(coef, val):
    """``coef * val``, or None when a scalar factor is exactly zero; a unit ``coef`` is free."""
    if isinstance(val, float | int) and val == 0:
        return None
    if isinstance(coef, float | int):
        if coef == 0:
            return None
        if coef == 1:
            return val
        if coef == -1:
            return -val
    return coef * val


class SoAFrame:
    """A rigid transform stored column by column: ``cols[j][i]`` is ``R[i, j]``; ``p[i]`` is the
    translation. Entries are arrays of one common shape, or Python scalars."""

    __slots__ = ("cols", "p")

    def __init__(self, cols, p):
        self.cols = cols
        self.p = p

    @classmethod
    def identity(cls) -> SoAFrame:
        return cls([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]], [0.0, 0.0, 0.0])

    def dh_step(self, c, s, a: float, d: float, calpha: float, salpha: float) -> SoAFrame:
        """Right-multiply by ``Rz(theta) Tz(d) Tx(a) Rx(alpha)`` given ``cos/sin(theta)`` arrays."""
        if type(c) is float:
            return self._dh_step_floats(c, s, a, d, calpha, salpha)
        r0, r1, r2 = self.cols
        u = [lin(c, r0[i], s, r1[i]) for i in range(3)]
        ms = -s
        v = [lin(ms, r0[i], c, r1[i]) for i in range(3)]
        w = r2
        col1 = [lin(calpha, v[i], salpha, w[i]) for i in range(3)]
        col2 = [lin(-salpha, v[i], calpha, w[i]) for i in range(3)]
        p = [lin(1.0, lin(a, u[i], d, w[i]), 1.0, self.p[i]) for i in range(3)]
        return SoAFrame([u, col1, col2], p)

    def _dh_step_floats(self, c, s, a, d, calpha, salpha) -> SoAFrame:
        """``dh_step`` of a chain of Python floats (one configuration), with the same bits.

        Written out, it is about ten times faster than ``lin``'s general terms. Adding ``0.0``
        turns a ``-0.0`` into ``0.0``, as ``lin`` (which drops exact zeros) would give it; every
        other sum equals ``lin``'s, since ``0 * x + y == y`` and ``1 * x == x`` exactly.
        """
        (x0, x1, x2), (y0, y1, y2), w = self.cols
        u = [c * x0 + s * y0 + 0.0, c * x1 + s * y1 + 0.0, c * x2 + s * y2 + 0.0]
        v0, v1, v2 = -s * x0 + c * y0, -s * x1 + c * y1, -s * x2 + c * y2
        w0, w1, w2 = w
        col1 = [calpha * v0 + salpha * w0 + 0.0, calpha * v1 + salpha * w1 + 0.0,
                calpha * v2 + salpha * w2 + 0.0]  # fmt: skip
        col2 = [-salpha * v0 + calpha * w0 + 0.0, -salpha * v1 + calpha * w1 + 0.0,
                -salpha * v2 + calpha * w2 + 0.0]  # fmt: skip
        p0, p1, p2 = self.p
        p = [a * u[0] + d * w0 + p0 + 0.0, a * u[1] + d * w1 + p1 + 0.0,
             a * u[2] + d * w2 + p2 + 0.0]  # fmt: skip
        return SoAFrame([u, col1, col2], p)

    def to_matrix(self, shape: tuple[int, ...]) -> np.ndarray:
        """Pack into an array of shape ``shape + (4, 4)``."""
        if not shape:  # one configuration: entries are Python floats
            (a, b, c), (d, e, f), (g, h, i) = self.cols
            x, y, z = self.p
            return np.array([[a, d, g, x], [b, e, h, y], [c, f, i, z], [0.0, 0.0, 0.0, 1.0]])
        out = np.zeros(shape + (4, 4))
        for j in range(3):
            for i in range(3):
                out[..., i, j] = self.cols[j][i]
        for i in range(3):
            out[..., i, 3] = self.p[i]
        out[..., 3, 3] = 1.0
        return out
