"""Hand-eye calibration (eye in hand, ``A X = X B``): the closed-form solvers, the refinement
of the hand-eye transform and the board pose on the reprojection error, its residuals, and the
fixed board's pose in the base."""

from __future__ import annotations

import dataclasses
import enum
import math
from collections.abc import Sequence

import cv2
import numpy as np
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

from ta40_task.kinematics.se3 import (
    mean_pose,
    nearest_rigid,
    pose_from_vector,
    rigid_inverse,
)
from ta40_task.vision.calibration.board import (
    MIN_CORNERS_PER_VIEW,
    CalibrationFailedError,
    CalibrationInputError,
    CharucoBoardSpec,
    CharucoDetection,
    _as_detection,
    _dist5,
    _rt_from_T,
    _spans_plane,
    board_pose,
)
from ta40_task.vision.calibration.stereo import (
    StereoResult,
)
from ta40_task.vision.camera import PinholeCamera
from ta40_task.vision.rig import StereoCalibration

MIN_HAND_EYE_POSES = 3
"""Fewest arm poses the hand-eye solvers accept (two independent motions)."""


def _as_poses(name: str, Ts: object) -> np.ndarray:
    try:
        arr = np.asarray(Ts, dtype=float)
    except (TypeError, ValueError):
        raise CalibrationInputError(f"{name}: expected a sequence of (4, 4) transforms") from None
    if arr.ndim != 3 or arr.shape[1:] != (4, 4):
        raise CalibrationInputError(
            f"{name}: expected shape (n, 4, 4), got {getattr(arr, 'shape', None)}"
        )
    if not np.all(np.isfinite(arr)):
        raise CalibrationInputError(f"{name}: expected finite values")
    R = arr[:, :3, :3]
    orth = np.abs(np.einsum("nji,njk->nik", R, R) - np.eye(3)).max(axis=(1, 2))
    bad = np.flatnonzero((orth > 1e-6) | (np.linalg.det(R) < 0) |
                         (np.abs(arr[:, 3] - (0, 0, 0, 1)).max(axis=1) > 1e-12))  # fmt: skip
    if bad.size:
        raise CalibrationInputError(f"{name}[{int(bad[0])}]: expected a rigid transform")
    return arr


# --- hand-eye -----------------------------------------------------------------------------------


class HandEyeMethod(enum.Enum):
    """Closed-form ``AX = XB`` solvers of ``cv2.calibrateHandEye``."""

    TSAI = "tsai"
    PARK = "park"
    HORAUD = "horaud"
    ANDREFF = "andreff"
    DANIILIDIS = "daniilidis"

    @property
    def cv_flag(self) -> int:
        """The OpenCV method constant."""
        return int(getattr(cv2, f"CALIB_HAND_EYE_{self.name}"))


def _hand_eye_inputs(
    T_base_flange_list: object, T_left_board_list: object
) -> tuple[np.ndarray, np.ndarray]:
    A = _as_poses("T_base_flange_list", T_base_flange_list)
    B = _as_poses("T_left_board_list", T_left_board_list)
    if len(A) != len(B):
        raise CalibrationInputError(
            f"T_left_board_list: expected as many poses as T_base_flange_list ({len(A)}), "
            f"got {len(B)}"
        )
    if len(A) < MIN_HAND_EYE_POSES:
        raise CalibrationInputError(
            f"T_base_flange_list: need at least {MIN_HAND_EYE_POSES} poses, got {len(A)}"
        )
    # AX = XB fixes X only if the flange motions turn about at least two different axes.
    rotvecs = Rotation.from_matrix(np.einsum("ji,njk->nik", A[0, :3, :3], A[1:, :3, :3]))
    rv = rotvecs.as_rotvec()
    big = rv[np.linalg.norm(rv, axis=1) > math.radians(0.5)]
    axes = big / np.linalg.norm(big, axis=1, keepdims=True)
    s = np.linalg.svd(axes, compute_uv=False) if len(axes) >= 2 else np.zeros(2)
    if len(axes) < 2 or s[1] < 0.05 * s[0]:
        raise CalibrationInputError(
            "T_base_flange_list: the flange must rotate about at least two different axes "
            "between poses (hand-eye is undetermined otherwise)"
        )
    return A, B


def calibrate_hand_eye(
    T_base_flange_list: Sequence[np.ndarray] | np.ndarray,
    T_left_board_list: Sequence[np.ndarray] | np.ndarray,
    method: HandEyeMethod = HandEyeMethod.PARK,
) -> np.ndarray:
    """Eye-in-hand calibration: the camera's pose on the flange, from a board fixed in the base.

    Wraps ``cv2.calibrateHandEye`` with ``R_gripper2base`` = flange in base and
    ``R_target2cam`` = board in camera.

    Args:
        T_base_flange_list: Flange poses in the base (forward kinematics of the encoder readings),
            shape (n, 4, 4), metres.
        T_left_board_list: Board poses in the left camera at the same instants, (n, 4, 4), metres.
        method: The closed-form solver.

    Returns:
        ``T_flange_left``, (4, 4), metres.

    Raises:
        CalibrationInputError: Mis-shaped or non-rigid poses, different lengths, fewer than
            ``MIN_HAND_EYE_POSES`` poses, or motions about a single axis.
        CalibrationFailedError: If OpenCV fails or returns a non-finite result.
    """
    if not isinstance(method, HandEyeMethod):
        raise CalibrationInputError("method: expected a HandEyeMethod")
    A, B = _hand_eye_inputs(T_base_flange_list, T_left_board_list)
    try:
        R, t = cv2.calibrateHandEye(
            list(A[:, :3, :3]), list(A[:, :3, 3:]), list(B[:, :3, :3]), list(B[:, :3, 3:]),
            method=method.cv_flag,
        )  # fmt: skip
    except cv2.error as exc:
        raise CalibrationFailedError(
            f"method {method.name}: cv2.calibrateHandEye failed ({exc})"
        ) from None
    X = np.eye(4)
    X[:3, :3] = R
    X[:3, 3] = np.asarray(t, dtype=float).reshape(3)
    if not np.all(np.isfinite(X)):
        raise CalibrationFailedError(f"method {method.name}: non-finite hand-eye result")
    return nearest_rigid(X)


def calibrate_hand_eye_all(
    T_base_flange_list: Sequence[np.ndarray] | np.ndarray,
    T_left_board_list: Sequence[np.ndarray] | np.ndarray,
) -> dict[HandEyeMethod, np.ndarray]:
    """Run every closed-form hand-eye method (see ``calibrate_hand_eye``).

    Returns:
        ``T_flange_left`` (4, 4) per method that succeeded, in ``HandEyeMethod`` order.

    Raises:
        CalibrationInputError: As ``calibrate_hand_eye``.
        CalibrationFailedError: If every method fails.
    """
    A, B = _hand_eye_inputs(T_base_flange_list, T_left_board_list)
    out: dict[HandEyeMethod, np.ndarray] = {}
    errors = []
    for method in HandEyeMethod:
        try:
            out[method] = calibrate_hand_eye(A, B, method)
        except CalibrationFailedError as exc:
            errors.append(str(exc))
    if not out:
        raise CalibrationFailedError("every hand-eye method failed: " + "; ".join(errors))
    return out




def board_in_base(
    T_base_flange_list: Sequence[np.ndarray] | np.ndarray,
    T_left_board_list: Sequence[np.ndarray] | np.ndarray,
    T_flange_left: np.ndarray,
) -> np.ndarray:
    """The fixed board's pose in the base implied by a hand-eye transform (mean over the views).

    Returns:
        ``T_base_board``, (4, 4), metres.
    """
    A, B = _hand_eye_inputs(T_base_flange_list, T_left_board_list)
    X = _as_poses("T_flange_left", [T_flange_left])[0]
    return mean_pose(_as_poses("Ts", A @ X @ B))


@dataclasses.dataclass(frozen=True)
class HandEyeRefinement:
    """Hand-eye transform and board pose refined on the corners' reprojection error.

    Attributes:
        T_flange_left: Pose of the left camera in the flange, (4, 4), metres.
        T_base_board: Pose of the fixed board in the base, (4, 4), metres.
        rms_px: RMS reprojection error over every corner used, pixels.
        per_view_rms_px: RMS of each view, shape (n,), pixels (NaN for a view not used).
        n_points: Corner observations used.
        success: The optimiser reported convergence.
    """

    T_flange_left: np.ndarray
    T_base_board: np.ndarray
    rms_px: float
    per_view_rms_px: np.ndarray
    n_points: int
    success: bool


def _project(
    obj: np.ndarray, T_cam_board: np.ndarray, camera: PinholeCamera, dist: np.ndarray
) -> np.ndarray:
    rvec, tvec = _rt_from_T(T_cam_board)
    return cv2.projectPoints(obj, rvec, tvec, camera.K, dist)[0].reshape(-1, 2)


def refine_hand_eye(
    T_base_flange_list: Sequence[np.ndarray] | np.ndarray,
    views_left: Sequence[CharucoDetection | tuple[np.ndarray, np.ndarray]],
    spec: CharucoBoardSpec,
    stereo: StereoResult | StereoCalibration,
    T_flange_left_init: np.ndarray,
    *,
    views_right: Sequence[CharucoDetection | tuple[np.ndarray, np.ndarray]] | None = None,
    T_base_board_init: np.ndarray | None = None,
    f_scale_px: float = 1.0,
    min_corners: int = MIN_CORNERS_PER_VIEW,
) -> HandEyeRefinement:
    """Refine the hand-eye transform and the board pose in the base together, minimising the
    reprojection error of the board corners in every image (nonlinear least squares, Huber loss).

    The model of view ``i`` is ``T_left_board = inv(X) inv(T_base_flange_i) T_base_board``, and
    for the right camera ``inv(T_left_right) T_left_board`` with the stereo calibration held.

    Args:
        T_base_flange_list: Flange poses from the encoders, (n, 4, 4), metres.
        views_left: Left detections of the same instants, n of them.
        spec: The board.
        stereo: The calibrated pair (intrinsics, distortion, ``T_left_right``).
        T_flange_left_init: Starting hand-eye transform (e.g. a closed-form one), (4, 4).
        views_right: Right detections too (n), or ``None`` to use the left camera only.
        T_base_board_init: Starting board pose; ``None`` derives it from the left views.
        f_scale_px: Residual beyond which the Huber loss turns linear, pixels.
        min_corners: Fewest corners for a view to be used.

    Returns:
        The refined transforms and the reprojection RMS.

    Raises:
        CalibrationInputError: Mis-shaped arguments or fewer than ``MIN_HAND_EYE_POSES`` views.
        CalibrationFailedError: If the optimisation fails.
    """
    A = _as_poses("T_base_flange_list", T_base_flange_list)
    if len(views_left) != len(A):
        raise CalibrationInputError(
            f"views_left: expected {len(A)} views (one per flange pose), got {len(views_left)}"
        )
    if views_right is not None and len(views_right) != len(A):
        raise CalibrationInputError(
            f"views_right: expected {len(A)} views (one per flange pose), got {len(views_right)}"
        )
    if not (math.isfinite(f_scale_px) and f_scale_px > 0):
        raise CalibrationInputError("f_scale_px: expected a positive number of pixels")
    X0 = _as_poses("T_flange_left_init", [T_flange_left_init])[0]
    T_right_left = rigid_inverse(np.asarray(stereo.T_left_right, dtype=float))
    cams = [(stereo.left, _dist5(stereo.dist_left), np.eye(4), views_left)]
    if views_right is not None:
        cams.append((stereo.right, _dist5(stereo.dist_right), T_right_left, views_right))
    # Observations: (view index, camera, distortion, T_cam_left, object points, image points).
    obs = []
    left_views = []
    for k, (cam, dist, T_cam_left, views) in enumerate(cams):
        side = ("views_left", "views_right")[k]
        for i, v in enumerate(views):
            det = _as_detection(v, f"{side}[{i}]", spec)
            if det.ids.size >= min_corners and _spans_plane(spec.object_points(det.ids)):
                obs.append((i, cam, dist, T_cam_left, spec.object_points(det.ids), det.corners_px))
                if k == 0:
                    left_views.append(i)
    if len(left_views) < MIN_HAND_EYE_POSES:
        raise CalibrationInputError(
            f"views_left: need {MIN_HAND_EYE_POSES}+ views with {min_corners}+ corners, "
            f"got {len(left_views)}"
        )
    if T_base_board_init is None:
        B_list = []
        for i in left_views:
            T_left_board = board_pose(views_left[i], spec, stereo.left, stereo.dist_left)
            B_list.append(A[i] @ X0 @ T_left_board)
        B0 = mean_pose(_as_poses("Ts", np.array(B_list)))
    else:
        B0 = _as_poses("T_base_board_init", [T_base_board_init])[0]
    A_inv = np.array([rigid_inverse(a) for a in A])

    def poses(p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return X0 @ pose_from_vector(p[:6]), B0 @ pose_from_vector(p[6:])

    def residuals(p: np.ndarray) -> np.ndarray:
        X, B = poses(p)
        X_inv = rigid_inverse(X)
        out = []
        for i, cam, dist, T_cam_left, obj, img in obs:
            T_cam_board = T_cam_left @ X_inv @ A_inv[i] @ B
            out.append((_project(obj, T_cam_board, cam, dist) - img).ravel())
        return np.concatenate(out)

    try:
        sol = least_squares(
            residuals, np.zeros(12), method="trf", loss="huber", f_scale=f_scale_px,
            x_scale=1e-3,
            xtol=1e-12, ftol=1e-12, gtol=1e-12, max_nfev=200,
        )  # fmt: skip
    except (ValueError, np.linalg.LinAlgError) as exc:
        raise CalibrationFailedError(f"hand-eye refinement failed ({exc})") from None
    if not np.all(np.isfinite(sol.x)):
        raise CalibrationFailedError("hand-eye refinement diverged")
    X, B = poses(sol.x)
    r = residuals(sol.x).reshape(-1, 2)
    sq = np.sum(r**2, axis=1)
    per_view = np.full(len(A), np.nan)
    start = 0
    sums = np.zeros(len(A))
    counts = np.zeros(len(A))
    for i, *_rest, img in obs:
        n = len(img)
        sums[i] += sq[start : start + n].sum()
        counts[i] += n
        start += n
    seen = counts > 0
    per_view[seen] = np.sqrt(sums[seen] / counts[seen])
    return HandEyeRefinement(
        T_flange_left=nearest_rigid(X),
        T_base_board=nearest_rigid(B),
        rms_px=float(np.sqrt(sq.mean())),
        per_view_rms_px=per_view,
        n_points=len(sq),
        success=bool(sol.success),
    )


def hand_eye_reprojection_rms_px(
    T_base_flange_list: Sequence[np.ndarray] | np.ndarray,
    views_left: Sequence[CharucoDetection | tuple[np.ndarray, np.ndarray]],
    spec: CharucoBoardSpec,
    stereo: StereoResult | StereoCalibration,
    T_flange_left: np.ndarray,
    *,
    min_corners: int = MIN_CORNERS_PER_VIEW,
) -> float:
    """How well a hand-eye transform explains the left images with one fixed board: the board
    pose in the base is averaged over the views, then the corners reprojected (pixels RMS).

    Useful to rank closed-form solutions without ground truth.
    """
    A = _as_poses("T_base_flange_list", T_base_flange_list)
    X = _as_poses("T_flange_left", [T_flange_left])[0]
    dets = [_as_detection(v, f"views_left[{i}]", spec) for i, v in enumerate(views_left)]
    use = [i for i, d in enumerate(dets) if d.ids.size >= min_corners]
    B_list = [A[i] @ X @ board_pose(dets[i], spec, stereo.left, stereo.dist_left) for i in use]
    B = mean_pose(_as_poses("Ts", np.array(B_list)))
    X_inv = rigid_inverse(X)
    d = _dist5(stereo.dist_left)
    err = [
        _project(spec.object_points(dets[i].ids), X_inv @ rigid_inverse(A[i]) @ B, stereo.left, d)
        - dets[i].corners_px
        for i in use
    ]
    return float(np.sqrt(np.mean(np.concatenate(err) ** 2) * 2))
