"""Robust panel pose from 2-D/3-D matches in both images, refined by reprojection error.

The initial pose comes from PnP RANSAC in one image (or from a rigid 3-D RANSAC on triangulated
points, the dissertation's way); the final pose of the panel in the left camera minimises the
reprojection error of every match in both images, with a robust (Huber) loss. Its covariance is
the Gauss-Newton inverse Hessian scaled by the inliers' residual variance.
"""

from __future__ import annotations

import dataclasses
import enum
import math

import cv2
import numpy as np
from scipy.optimize import least_squares

from ta40_task.kinematics.se3 import pose_from_vector, vector_from_pose
from ta40_task.vision.rig import StereoCalibration


class PoseStatus(enum.Enum):
    """Why a pose estimate succeeded or failed."""

    OK = "ok"
    TOO_FEW_FEATURES = "too few features"
    TOO_FEW_MATCHES = "too few matches"
    TOO_FEW_INLIERS = "too few inliers"
    COVARIANCE_TOO_LARGE = "covariance too large"


class PoseInit(enum.Enum):
    """How the initial pose is found."""

    PNP = "pnp"
    """PnP RANSAC on the image with more matches."""
    RIGID_3D = "rigid_3d"
    """Rigid 3-D RANSAC between triangulated stereo points and the map (the dissertation's
    triangulate-then-register, here only as a start for the refinement)."""


@dataclasses.dataclass(frozen=True)
class PoseParams:
    """Thresholds of the robust estimate and of its acceptance.

    Attributes:
        min_matches: Fewer 2-D/3-D matches than this (both images) fail.
        min_inliers: Fewer inliers after refinement than this fail.
        ransac_px: PnP RANSAC inlier threshold, pixels.
        ransac_iterations: PnP RANSAC iterations.
        huber_px: Scale of the robust loss, pixels.
        inlier_px: Residual below which a match counts as an inlier after refinement, pixels.
        max_sigma_pos_m: Largest accepted 1-sigma position uncertainty of the panel, metres.
        max_sigma_rot_deg: Largest accepted 1-sigma rotation uncertainty, degrees.
    """

    min_matches: int = 30
    min_inliers: int = 25
    ransac_px: float = 3.0
    ransac_iterations: int = 500
    huber_px: float = 1.0
    inlier_px: float = 2.5
    max_sigma_pos_m: float = 0.003
    max_sigma_rot_deg: float = 0.1


@dataclasses.dataclass(frozen=True)
class PanelPose:
    """The panel pose in the left camera, with its evidence.

    Attributes:
        status: OK or the reason of failure.
        T_left_panel: Pose of the panel in the left camera, (4, 4), metres (NaN on failure).
        covariance: Covariance of (rotation vector rad, translation m) of ``T_left_panel``,
            (6, 6), in the left camera frame (NaN on failure).
        inliers_left: Inlier matches in the left image.
        inliers_right: Inlier matches in the right image.
        matches: 2-D/3-D matches used (both images).
        rms_px: RMS reprojection error of the inliers, pixels.
    """

    status: PoseStatus
    T_left_panel: np.ndarray
    covariance: np.ndarray
    inliers_left: int = 0
    inliers_right: int = 0
    matches: int = 0
    rms_px: float = math.nan

    @property
    def ok(self) -> bool:
        return self.status is PoseStatus.OK

    @classmethod
    def failure(cls, status: PoseStatus, matches: int = 0, il: int = 0, ir: int = 0) -> PanelPose:
        nan = np.full((4, 4), np.nan)
        return cls(status, nan, np.full((6, 6), np.nan), il, ir, matches)


def _project(K: np.ndarray, P: np.ndarray) -> np.ndarray:
    return np.column_stack(
        [K[0, 0] * P[:, 0] / P[:, 2] + K[0, 1] * P[:, 1] / P[:, 2] + K[0, 2],
         K[1, 1] * P[:, 1] / P[:, 2] + K[1, 2]]
    )  # fmt: skip


def kabsch(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """Rigid transform T with ``B ~ T A`` in least squares (unweighted Kabsch).

    An estimator (it fits two point sets), so it lives here beside ``rigid_ransac``, not among the
    rigid-transform helpers of ``kinematics.se3``.

    Args:
        A: (N, 3) points.
        B: (N, 3) points.

    Returns:
        (4, 4).
    """
    ca, cb = A.mean(0), B.mean(0)
    U, _, Vt = np.linalg.svd((A - ca).T @ (B - cb))
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(Vt.T @ U.T))])
    R = Vt.T @ D @ U.T
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = cb - R @ ca
    return T


def rigid_ransac(
    A: np.ndarray, B: np.ndarray, tol_m: float, iterations: int, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """Rigid 3-D RANSAC (OpenCV has none): 3-point hypotheses, then Kabsch on the inliers.

    Args:
        A: (N, 3) points, e.g. triangulated in the camera.
        B: (N, 3) matching points, e.g. in the panel frame.
        tol_m: Inlier distance.
        iterations: Hypotheses to try.
        rng: Source of the samples.

    Returns:
        ``(T_B_A (4, 4), inlier mask (N,))``; the mask is empty of True if nothing fits.
    """
    n = len(A)
    best = np.zeros(n, dtype=bool)
    if n < 3:
        return np.full((4, 4), np.nan), best
    for _ in range(iterations):
        idx = rng.choice(n, 3, replace=False)
        T = kabsch(A[idx], B[idx])
        inl = np.linalg.norm(A @ T[:3, :3].T + T[:3, 3] - B, axis=1) < tol_m
        if inl.sum() > best.sum():
            best = inl
    if best.sum() < 3:
        return np.full((4, 4), np.nan), best
    T = kabsch(A[best], B[best])
    return T, np.linalg.norm(A @ T[:3, :3].T + T[:3, 3] - B, axis=1) < tol_m


def refine_panel_pose(
    T0_left_panel: np.ndarray,
    uv_left: np.ndarray,
    P_left: np.ndarray,
    uv_right: np.ndarray,
    P_right: np.ndarray,
    calib: StereoCalibration,
    params: PoseParams,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, float]:
    """Minimise the robust reprojection error in both images over the panel pose.

    Args:
        T0_left_panel: Starting pose, (4, 4).
        uv_left: Undistorted left pixels, (Nl, 2).
        P_left: Their panel points, (Nl, 3), metres.
        uv_right: Undistorted right pixels, (Nr, 2).
        P_right: Their panel points, (Nr, 3).
        calib: The rig.
        params: Loss scale and inlier threshold.

    Returns:
        ``(T_left_panel, covariance (6, 6), inlier mask left, inlier mask right, rms_px)``.
    """
    T_rl = calib.T_right_left
    Kl, Kr = calib.left.K, calib.right.K
    x0 = vector_from_pose(T0_left_panel)

    def residuals(x: np.ndarray) -> np.ndarray:
        T = pose_from_vector(x)
        Pl = P_left @ T[:3, :3].T + T[:3, 3]
        Tr = T_rl @ T
        Pr = P_right @ Tr[:3, :3].T + Tr[:3, 3]
        return np.concatenate([(_project(Kl, Pl) - uv_left).ravel(),
                               (_project(Kr, Pr) - uv_right).ravel()])  # fmt: skip

    sol = least_squares(residuals, x0, loss="huber", f_scale=params.huber_px, method="trf",
                        x_scale=np.array([1e-3] * 3 + [1e-3] * 3))  # fmt: skip
    r = sol.fun.reshape(-1, 2)
    err = np.hypot(r[:, 0], r[:, 1])
    inl = err < params.inlier_px
    nl = len(uv_left)
    J = sol.jac.reshape(-1, 2, 6)[inl].reshape(-1, 6)
    dof = max(1, 2 * int(inl.sum()) - 6)
    sigma2 = float(np.sum(r[inl] ** 2) / dof) if inl.any() else math.inf
    try:
        cov = np.linalg.inv(J.T @ J) * sigma2
    except np.linalg.LinAlgError:
        cov = np.full((6, 6), np.inf)
    rms = float(np.sqrt(np.mean(err[inl] ** 2))) if inl.any() else math.nan
    return pose_from_vector(sol.x), cov, inl[:nl], inl[nl:], rms


GROSS_OUTLIER_FACTOR = 10.0
"""Matches farther than this many inlier thresholds from the starting pose are not fitted."""
GROSS_OUTLIER_MIN_PX = 25.0
"""... and never nearer than this."""


def _reprojection_px(T_cam_panel: np.ndarray, P: np.ndarray, uv: np.ndarray, K: np.ndarray):
    """Reprojection error of panel points ``P`` (N, 3) at pixels ``uv`` (N, 2), (N,), px."""
    if len(P) == 0:
        return np.zeros(0)
    r = _project(K, P @ T_cam_panel[:3, :3].T + T_cam_panel[:3, 3]) - uv
    return np.hypot(r[:, 0], r[:, 1])


def estimate_panel_pose(
    uv_left: np.ndarray,
    P_left: np.ndarray,
    uv_right: np.ndarray,
    P_right: np.ndarray,
    calib: StereoCalibration,
    params: PoseParams,
    T_init_left_panel: np.ndarray | None = None,
) -> PanelPose:
    """Robust pose of the panel in the left camera from matches in both images.

    Args:
        uv_left: Undistorted left pixels, (Nl, 2).
        P_left: Their panel points, (Nl, 3), metres, panel frame.
        uv_right: Undistorted right pixels, (Nr, 2).
        P_right: Their panel points, (Nr, 3).
        calib: The rig.
        params: Thresholds.
        T_init_left_panel: A starting pose from elsewhere (e.g. rigid 3-D RANSAC); None runs
            PnP RANSAC in the image with more matches.

    Returns:
        The pose with its covariance, or a failure with its reason.
    """
    n = len(uv_left) + len(uv_right)
    if n < params.min_matches:
        return PanelPose.failure(PoseStatus.TOO_FEW_MATCHES, n)
    T0 = T_init_left_panel
    if T0 is None or not np.all(np.isfinite(T0)):
        use_left = len(uv_left) >= len(uv_right)
        uv, P, cam = (uv_left, P_left, calib.left) if use_left else (uv_right, P_right, calib.right)
        if len(uv) < 6:
            return PanelPose.failure(PoseStatus.TOO_FEW_MATCHES, n)
        # EPnP is poor on a planar map (the panel face): as RANSAC's minimal solver its best
        # sample explained ~55 of ~300 correct matches within the threshold, and as its final
        # fit on the inliers it left a pose ~20 px off, from which the refinement sometimes
        # failed. AP3P samples find the inliers; Levenberg-Marquardt from the homography (or
        # DLT, off the plane) fits them.
        P64, uv64 = P.astype(np.float64), uv.astype(np.float64)
        ok, rvec, tvec, inliers = cv2.solvePnPRansac(
            P64, uv64, cam.K, None,
            iterationsCount=params.ransac_iterations, reprojectionError=params.ransac_px,
            confidence=0.999, flags=cv2.SOLVEPNP_AP3P,
        )  # fmt: skip
        if not ok or inliers is None or len(inliers) < 6:
            return PanelPose.failure(PoseStatus.TOO_FEW_INLIERS, n)
        inl = inliers[:, 0]
        ok, rvec, tvec = cv2.solvePnP(
            P64[inl], uv64[inl], cam.K, None, flags=cv2.SOLVEPNP_ITERATIVE
        )
        if not ok:
            return PanelPose.failure(PoseStatus.TOO_FEW_INLIERS, n)
        T0 = pose_from_vector(np.concatenate([rvec.ravel(), tvec.ravel()]))
        if not use_left:
            T0 = calib.T_left_right @ T0
    # Matches the start puts far off are left out of the fit: with a loss that grows without
    # bound, 31 of them 1000-1500 px off outweighed 291 matches within 0.3 px (seed 184) and
    # pulled the pose away. None of them could be an inlier of a pose near the start.
    gross = max(GROSS_OUTLIER_FACTOR * params.inlier_px, GROSS_OUTLIER_MIN_PX)
    keep_l = _reprojection_px(T0, P_left, uv_left, calib.left.K) < gross
    keep_r = _reprojection_px(calib.T_right_left @ T0, P_right, uv_right, calib.right.K) < gross
    T, cov, kin_l, kin_r, rms = refine_panel_pose(
        T0, uv_left[keep_l], P_left[keep_l], uv_right[keep_r], P_right[keep_r], calib, params
    )
    inl_l, inl_r = np.zeros(len(uv_left), bool), np.zeros(len(uv_right), bool)
    inl_l[keep_l], inl_r[keep_r] = kin_l, kin_r
    il, ir = int(inl_l.sum()), int(inl_r.sum())
    if il + ir < params.min_inliers:
        return PanelPose.failure(PoseStatus.TOO_FEW_INLIERS, n, il, ir)
    sig_rot = math.degrees(math.sqrt(max(np.linalg.eigvalsh(cov[:3, :3]).max(), 0.0)))
    sig_pos = math.sqrt(max(np.linalg.eigvalsh(cov[3:, 3:]).max(), 0.0))
    status = PoseStatus.OK
    if not (sig_pos <= params.max_sigma_pos_m and sig_rot <= params.max_sigma_rot_deg):
        status = PoseStatus.COVARIANCE_TOO_LARGE
    return PanelPose(status, T, cov, il, ir, n, rms)
