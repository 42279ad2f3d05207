"""Stereo triangulation of matched pixels in the calibrated wrist rig.

Three methods, all vectorised over the N matches:

* ``MIDPOINT``: the dissertation's method (section 3.5, Eq. 3.4.13 to 3.4.16): the midpoint of the
  common perpendicular of the two back-projected rays, in closed form.
* ``DLT``: linear triangulation, the null vector of the 4x4 DLT system per point (a batched SVD
  in normalised image coordinates, which keeps the system well conditioned).
* ``OPTIMAL``: the pixel-space maximum-likelihood correction of the match onto the epipolar
  geometry (Lindstrom's ``niter2``, P. Lindstrom, "Triangulation made easy", CVPR 2010, which
  reaches the Hartley-Sturm optimum to machine precision in all but pathological cases, in closed
  form), followed by DLT on the corrected, now exactly consistent, pair.

Pixels are first undistorted with each camera's OpenCV distortion coefficients (iterated to
machine precision), so a calibration with lens distortion triangulates exactly. ``OPTIMAL``
minimises the reprojection error in the undistorted (ideal pinhole) images.

Frames: ``left`` and ``right`` are the cameras (OpenCV axes: x right, y down, z forward). Points
come out in the left camera frame, metres. Pixel (u, v) as in OpenCV (centre of the top-left
pixel at (0, 0)).
"""

from __future__ import annotations

import dataclasses
import enum

import cv2
import numpy as np

from ta40_task.errors import TA40Error
from ta40_task.vision.camera import PinholeCamera
from ta40_task.vision.rig import StereoCalibration

# Undistortion: iterate until the normalised coordinates stop moving (machine precision); the
# OpenCV default is a fixed 5 iterations, off by up to 1e-8 (normalised) for moderate distortion.
_UNDISTORT_CRITERIA = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-16)


# Rays closer to parallel than this (sine of their angle) have no finite intersection.
_PARALLEL_SIN = 1e-12


class TriangulationInputError(TA40Error, ValueError):
    """An argument of a triangulation function is mis-shaped, not finite or of the wrong type;
    the message names the argument."""


class TriangulationMethod(enum.Enum):
    """How a 3-D point is computed from a stereo match."""

    MIDPOINT = "midpoint"
    """Midpoint of the shortest segment between the two rays (dissertation Eq. 3.4.13-16)."""
    DLT = "dlt"
    """Linear triangulation (SVD of the 4x4 DLT system, normalised image coordinates)."""
    OPTIMAL = "optimal"
    """Optimal (Lindstrom niter2 = Hartley-Sturm) correction in pixels, then DLT."""


class CameraSide(enum.Enum):
    """Which camera of the stereo rig."""

    LEFT = "left"
    RIGHT = "right"


@dataclasses.dataclass(frozen=True)
class TriangulationResult:
    """Triangulated points and per-point diagnostics (arrays are read-only).

    Attributes:
        points_left: Points, shape (N, 3), left camera frame, metres. NaN where the two rays
            are parallel (no finite intersection) or the method found no finite point.
        valid: Shape (N,), bool: the rays are not parallel, the point is finite and it lies in
            front of both cameras (z > 0 in the left and in the right camera frame).
        ray_gap_m: Shape (N,), metres: distance between the two back-projected rays of the
            measured (undistorted) pixels at their closest approach, whatever the method; 0 for a
            perfect match, it grows with matching noise and calibration error. NaN for parallel
            rays.
        reprojection_error_px: Shape (N, 2), pixels: distance between ``points_left`` projected
            (with distortion) into the left / right image and the measured pixels. NaN where the
            point is not finite or lies in a camera's focal plane.
        method: The method used.
    """

    points_left: np.ndarray
    valid: np.ndarray
    ray_gap_m: np.ndarray
    reprojection_error_px: np.ndarray
    method: TriangulationMethod

    def __post_init__(self) -> None:
        for field in ("points_left", "valid", "ray_gap_m", "reprojection_error_px"):
            getattr(self, field).setflags(write=False)


def _check_calib(calib: object) -> StereoCalibration:
    if not isinstance(calib, StereoCalibration):
        raise TriangulationInputError(
            f"calib: expected a StereoCalibration, got {type(calib).__name__}"
        )
    return calib


def _check_array(name: str, arr: object, cols: int) -> np.ndarray:
    """A finite float64 array of shape (N, cols), or TriangulationInputError naming ``name``."""
    try:
        out = np.asarray(arr, dtype=np.float64)
    except (TypeError, ValueError):
        raise TriangulationInputError(
            f"{name}: expected a numeric array of shape (N, {cols})"
        ) from None
    if out.ndim != 2 or out.shape[1] != cols:
        raise TriangulationInputError(
            f"{name}: expected shape (N, {cols}), got {out.shape} (reshape a single point to "
            f"(1, {cols}))"
        )
    if not np.all(np.isfinite(out)):
        bad = int(np.flatnonzero(~np.all(np.isfinite(out), axis=1))[0])
        raise TriangulationInputError(f"{name}: row {bad} is not finite")
    return out


def _pixels_to_normalised(
    uv: np.ndarray, cam: PinholeCamera, dist: np.ndarray | None = None
) -> np.ndarray:
    """Undistorted normalised image coordinates (x/z, y/z) of measured pixels.

    Args:
        uv: Measured (distorted) pixels, shape (N, 2).
        cam: Intrinsics of that camera (skew honoured).
        dist: Its OpenCV distortion coefficients, 4, 5 or 8; ``None`` for ideal pixels.

    Returns:
        Shape (N, 2), dimensionless, ideal pinhole coordinates.
    """
    y = (uv[:, 1] - cam.cy) / cam.fy
    x = (uv[:, 0] - cam.cx - cam.skew * y) / cam.fx
    xy = np.stack([x, y], axis=1)
    if dist is None or len(xy) == 0 or not np.any(dist):
        return xy
    # K = I on normalised coordinates: OpenCV ignores the skew of a camera matrix, so it is
    # removed above, by hand.
    out = cv2.undistortPoints(
        xy.reshape(-1, 1, 2), np.eye(3), dist, P=np.eye(3), criteria=_UNDISTORT_CRITERIA
    )
    return out.reshape(-1, 2)


def _normalised_to_pixels(xy: np.ndarray, cam: PinholeCamera) -> np.ndarray:
    """Pixels of normalised coordinates through ``cam``'s K, shape (N, 2)."""
    u = cam.fx * xy[:, 0] + cam.skew * xy[:, 1] + cam.cx
    v = cam.fy * xy[:, 1] + cam.cy
    return np.stack([u, v], axis=1)


def project(points_left: np.ndarray, calib: StereoCalibration, side: CameraSide) -> np.ndarray:
    """Project points into one camera of the rig, with its lens distortion.

    Args:
        points_left: Points, shape (N, 3), left camera frame, metres.
        calib: The stereo calibration.
        side: Which image.

    Returns:
        Pixels (u, v), shape (N, 2). A point behind the camera (z < 0 in its frame) projects
        through the pinhole formula all the same (to where its mirror image through the optical
        centre would), so that tests can build such matches; a point in the focal plane
        (z = 0) gives NaN.

    Raises:
        TriangulationInputError: ``points_left`` not finite (N, 3), ``calib`` or ``side`` of the
            wrong type.
    """
    calib = _check_calib(calib)
    if not isinstance(side, CameraSide):
        raise TriangulationInputError(f"side: expected a CameraSide, got {side!r}")
    p_left = _check_array("points_left", points_left, 3)
    if side is CameraSide.LEFT:
        cam, dist, p = calib.left, calib.dist_left, p_left
    else:
        T = calib.T_right_left
        cam, dist, p = calib.right, calib.dist_right, p_left @ T[:3, :3].T + T[:3, 3]
    out = np.full((len(p), 2), np.nan)
    ok = p[:, 2] != 0
    if not np.any(ok):
        return out
    xy = p[ok, :2] / p[ok, 2:3]
    if np.any(dist):
        # Project (x, y, 1): OpenCV applies the distortion to the normalised coordinates of z > 0
        # points; K = I so that the skew is applied by hand below.
        obj = np.concatenate([xy, np.ones((len(xy), 1))], axis=1)
        xy, _ = cv2.projectPoints(obj, np.zeros(3), np.zeros(3), np.eye(3), dist)
        xy = xy.reshape(-1, 2)
    out[ok] = _normalised_to_pixels(xy, cam)
    return out


def correct_matches(
    uv_left: np.ndarray, uv_right: np.ndarray, fundamental: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Optimal correction of matches onto the epipolar geometry (Lindstrom's niter2).

    Finds the pixel pair closest (sum of squared pixel distances) to the measured one that
    satisfies ``x_right^T F x_left = 0`` exactly: the Hartley-Sturm optimum, which niter2 reaches
    in two closed-form iterations (as ``cv2.correctMatches`` does with a degree-6 polynomial).

    Args:
        uv_left: Ideal (undistorted) pixels in the left image, shape (N, 2).
        uv_right: Ideal pixels in the right image, shape (N, 2).
        fundamental: F, shape (3, 3), with ``x_right^T F x_left = 0``; any scale.

    Returns:
        ``(uv_left_corrected, uv_right_corrected)``, each of shape (N, 2), pixels.

    Raises:
        TriangulationInputError: On mis-shaped or non-finite arguments.
    """
    xl = _check_array("uv_left", uv_left, 2)
    xr = _check_array("uv_right", uv_right, 2)
    if xl.shape != xr.shape:
        raise TriangulationInputError(
            f"uv_right: expected the shape of uv_left {xl.shape}, got {xr.shape}"
        )
    F = np.asarray(fundamental, dtype=np.float64)
    if F.shape != (3, 3) or not np.all(np.isfinite(F)):
        raise TriangulationInputError("fundamental: expected a finite (3, 3) matrix")
    F = F / np.linalg.norm(F)
    hl = np.concatenate([xl, np.ones((len(xl), 1))], axis=1)
    hr = np.concatenate([xr, np.ones((len(xr), 1))], axis=1)
    F2 = F[:2, :2]
    # Lindstrom's notation: x1 = right, x2 = left, E = F, constraint x1^T E x2 = 0.
    n1 = (hl @ F.T)[:, :2]  # gradient of the constraint with respect to the right pixel
    n2 = (hr @ F)[:, :2]  # ... with respect to the left pixel
    a = np.einsum("ni,ij,nj->n", n1, F2, n2)
    b = 0.5 * (np.einsum("ni,ni->n", n1, n1) + np.einsum("ni,ni->n", n2, n2))
    c = np.einsum("ni,ij,nj->n", hr, F, hl)
    d = np.sqrt(np.maximum(b * b - a * c, 0.0))
    with np.errstate(divide="ignore", invalid="ignore"):
        lam = c / (b + d)
        dx1 = lam[:, None] * n1
        dx2 = lam[:, None] * n2
        n1 = n1 - dx2 @ F2.T
        n2 = n2 - dx1 @ F2
        lam = lam * 2.0 * d / (np.einsum("ni,ni->n", n1, n1) + np.einsum("ni,ni->n", n2, n2))
    lam = np.where(c == 0.0, 0.0, lam)  # already consistent (also n = 0 there)
    return xl - lam[:, None] * n2, xr - lam[:, None] * n1


def _midpoint(a: np.ndarray, b: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Closed-form Eq. 3.4.15-16 for N ray pairs.

    The left ray is ``z a`` from the left centre, the right one ``t + z' b``; with the common
    perpendicular ``w = a x b``, ``z a + c w - z' b = t`` (Eq. 3.4.13/15, the dissertation writes
    ``+ z'`` with its direction convention), solved by Cramer's rule:
    ``z = ((t x b) . w) / |w|^2``, ``c = (t . w) / |w|^2``; then ``P = z a + c w / 2``
    (Eq. 3.4.16) and the gap is ``|c w|``.

    Args:
        a: Left ray directions, (N, 3), left frame.
        b: Right ray directions, (N, 3), left frame.
        t: Right optical centre, (3,), left frame, metres.

    Returns:
        ``(points (N, 3), gap (N,))``, metres; NaN for rays parallel to round-off.
    """
    w = np.cross(a, b)
    ww = np.einsum("ni,ni->n", w, w)
    # Parallel to round-off (sin of the ray angle below 1e-12, a point ~1e12 baselines away).
    aa_bb = np.einsum("ni,ni->n", a, a) * np.einsum("ni,ni->n", b, b)
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = np.where(ww > _PARALLEL_SIN**2 * aa_bb, 1.0 / ww, np.nan)
    z = np.einsum("ni,ni->n", np.cross(t, b), w) * inv
    c = (w @ t) * inv
    points = z[:, None] * a + 0.5 * c[:, None] * w
    return points, np.abs(c) * np.sqrt(ww)


def _dlt(xy_left: np.ndarray, xy_right: np.ndarray, T_right_left: np.ndarray) -> np.ndarray:
    """Linear triangulation of N normalised-coordinate pairs (batched SVD).

    Args:
        xy_left: Normalised coordinates in the left camera, (N, 2).
        xy_right: Those in the right camera, (N, 2).
        T_right_left: Pose of the left camera in the right frame, (4, 4) (the right camera's
            extrinsics; the left camera's are ``[I | 0]``).

    Returns:
        Points, (N, 3), left frame, metres (inf/NaN for points at infinity).
    """
    P_l = np.eye(3, 4)
    P_r = T_right_left[:3, :]
    A = np.stack(
        [
            xy_left[:, 0:1] * P_l[2] - P_l[0],
            xy_left[:, 1:2] * P_l[2] - P_l[1],
            xy_right[:, 0:1] * P_r[2] - P_r[0],
            xy_right[:, 1:2] * P_r[2] - P_r[1],
        ],
        axis=1,
    )  # (N, 4, 4)
    X = np.linalg.svd(A)[2][:, -1, :]
    with np.errstate(divide="ignore", invalid="ignore"):
        return X[:, :3] / X[:, 3:4]


def triangulate(
    uv_left: np.ndarray,
    uv_right: np.ndarray,
    calib: StereoCalibration,
    method: TriangulationMethod = TriangulationMethod.OPTIMAL,
) -> TriangulationResult:
    """Triangulate N stereo matches into the left camera frame.

    Args:
        uv_left: Measured pixels in the left image, shape (N, 2), row i matching row i of
            ``uv_right``; distorted (as imaged), undistorted here with ``calib.dist_left``.
        uv_right: Measured pixels in the right image, shape (N, 2).
        calib: The stereo calibration (intrinsics, distortion, ``T_left_right``).
        method: The triangulation method.

    Returns:
        The points in the left camera frame (metres) and per-point diagnostics.

    Raises:
        TriangulationInputError: Naming the argument: pixel arrays not of shape (N, 2), of
            different N, or not finite; ``calib`` or ``method`` of the wrong type.
    """
    calib = _check_calib(calib)
    if not isinstance(method, TriangulationMethod):
        raise TriangulationInputError(f"method: expected a TriangulationMethod, got {method!r}")
    uv_l = _check_array("uv_left", uv_left, 2)
    uv_r = _check_array("uv_right", uv_right, 2)
    if uv_l.shape != uv_r.shape:
        raise TriangulationInputError(
            f"uv_right: expected the shape of uv_left {uv_l.shape}, got {uv_r.shape}"
        )
    xy_l = _pixels_to_normalised(uv_l, calib.left, calib.dist_left)
    xy_r = _pixels_to_normalised(uv_r, calib.right, calib.dist_right)

    R, t = calib.T_left_right[:3, :3], calib.T_left_right[:3, 3]
    ones = np.ones((len(xy_l), 1))
    a = np.concatenate([xy_l, ones], axis=1)
    b = np.concatenate([xy_r, ones], axis=1) @ R.T
    mid, gap = _midpoint(a, b, t)

    T_rl = calib.T_right_left
    if method is TriangulationMethod.MIDPOINT:
        points = mid
    elif method is TriangulationMethod.DLT:
        points = _dlt(xy_l, xy_r, T_rl)
    else:
        px_l, px_r = correct_matches(
            _normalised_to_pixels(xy_l, calib.left),
            _normalised_to_pixels(xy_r, calib.right),
            calib.fundamental,
        )
        points = _dlt(
            _pixels_to_normalised(px_l, calib.left), _pixels_to_normalised(px_r, calib.right), T_rl
        )

    # Parallel rays (NaN gap) have no finite intersection, whatever the method's arithmetic says.
    finite = np.all(np.isfinite(points), axis=1) & np.isfinite(gap)
    points = np.where(finite[:, None], points, np.nan)
    z_right = points @ T_rl[2, :3] + T_rl[2, 3]
    with np.errstate(invalid="ignore"):
        valid = finite & (points[:, 2] > 0.0) & (z_right > 0.0)
    reproj = np.full((len(points), 2), np.nan)
    if np.any(finite):
        for k, (side, uv) in enumerate(((CameraSide.LEFT, uv_l), (CameraSide.RIGHT, uv_r))):
            reproj[finite, k] = np.linalg.norm(
                project(points[finite], calib, side) - uv[finite], axis=1
            )
    return TriangulationResult(
        points_left=points,
        valid=valid,
        ray_gap_m=gap,
        reprojection_error_px=reproj,
        method=method,
    )
