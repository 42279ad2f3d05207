"""Single-camera and stereo calibration from ChArUco views (``cv2.calibrateCamera`` and
``cv2.stereoCalibrate``), their results, corner outlier rejection, and the stereo yaw."""

from __future__ import annotations

import dataclasses
import enum
import math
from collections.abc import Sequence

import cv2
import numpy as np

from ta40_task.errors import TA40Error
from ta40_task.kinematics.se3 import nearest_rigid, rigid_inverse, rotation_angle_rad
from ta40_task.vision.calibration.board import (
    _TERMINATION,
    MIN_CORNERS_PER_VIEW,
    CalibrationFailedError,
    CalibrationInputError,
    CharucoBoardSpec,
    CharucoDetection,
    _as_detection,
    _dist5,
    _spans_plane,
    _T_from_rt,
)
from ta40_task.vision.camera import PinholeCamera
from ta40_task.vision.rig import StereoCalibration

MIN_VIEWS = 4
"""Fewest usable views ``calibrate_stereo`` accepts."""


def stereo_yaw_rad(T_left_right: np.ndarray) -> float:
    """Rotation of the right camera about the left camera's y axis (the part of the relative
    orientation that biases stereo depth), radians: ``atan2(R[0, 2], R[2, 2])``."""
    R = np.asarray(T_left_right, dtype=float)[:3, :3]
    return float(math.atan2(R[0, 2], R[2, 2]))


# --- single-camera and stereo calibration -------------------------------------------------------


class DistortionModel(enum.Enum):
    """Which OpenCV distortion coefficients a calibration estimates (the others are held at 0)."""

    NONE = "none"
    """An ideal pinhole: every coefficient fixed at zero."""
    RADIAL_2 = "k1k2"
    """Radial k1, k2 (tangential terms and k3 held at 0): the default. A narrow lens needs no
    more, and the tangential terms trade off against the principal point and the stereo yaw."""
    RADIAL_2_TANGENTIAL = "k1k2p1p2"
    """Radial k1, k2 and tangential p1, p2 (k3 held at 0)."""
    RADIAL_3_TANGENTIAL = "k1k2p1p2k3"
    """OpenCV's full five-coefficient model, k1, k2, p1, p2, k3."""

    @property
    def flags(self) -> int:
        """``cv2.calibrateCamera`` flags that hold the unused coefficients."""
        fix_k3 = cv2.CALIB_FIX_K3
        return {
            DistortionModel.NONE: cv2.CALIB_FIX_K1 | cv2.CALIB_FIX_K2 | fix_k3
            | cv2.CALIB_ZERO_TANGENT_DIST,
            DistortionModel.RADIAL_2: fix_k3 | cv2.CALIB_ZERO_TANGENT_DIST,
            DistortionModel.RADIAL_2_TANGENTIAL: fix_k3,
            DistortionModel.RADIAL_3_TANGENTIAL: 0,
        }[self]  # fmt: skip


class StereoRefinement(enum.Enum):
    """How ``calibrate_stereo`` solves the pair after calibrating each camera."""

    FIX_INTRINSIC = "fix_intrinsic"
    """Hold each camera's own calibration; estimate only the right camera's pose."""
    JOINT = "joint"
    """Then refine everything (both intrinsics, distortion and the pose) on the common views."""
    BUNDLE = "bundle"
    """Refine everything jointly by least squares from the two cameras' own solutions and the
    median of the per-view relative poses (``bundle_stereo``), rather than from
    ``cv2.stereoCalibrate``'s own start: the repair for a pair that OpenCV's refinement sends
    astray though each camera alone calibrates well."""


@dataclasses.dataclass(frozen=True)
class CameraCalibrationResult:
    """One camera calibrated from board views.

    Attributes:
        camera: Estimated intrinsics.
        dist: Distortion coefficients (k1, k2, p1, p2, k3), shape (5,).
        rms_px: RMS reprojection error over all corners used, pixels.
        view_indices: Indices (into the input views) of the views used.
        T_cam_board: Board pose in the camera for each used view, shape (m, 4, 4), metres.
        per_view_rms_px: RMS reprojection error of each used view, shape (m,), pixels.
        views: The input views with outlier corners removed (all of them, used or not).
    """

    camera: PinholeCamera
    dist: np.ndarray
    rms_px: float
    view_indices: tuple[int, ...]
    T_cam_board: np.ndarray
    per_view_rms_px: np.ndarray
    views: tuple[CharucoDetection, ...] = ()


@dataclasses.dataclass(frozen=True)
class StereoResult:
    """The stereo pair calibrated from board views.

    Attributes:
        left: Left intrinsics.
        right: Right intrinsics.
        dist_left: Left distortion (k1, k2, p1, p2, k3), shape (5,).
        dist_right: Right distortion, shape (5,).
        T_left_right: Pose of the right camera in the left camera frame, (4, 4), metres.
        rms_px: RMS reprojection error of the stereo solution over both cameras, pixels.
        left_result: The left camera's own calibration.
        right_result: The right camera's own calibration.
        view_indices: Views used for the stereo solution (both cameras saw enough common corners).
        T_left_board: Board pose in the left camera for each of those views, (k, 4, 4), metres.
        refinement: How the pair was solved.
    """

    left: PinholeCamera
    right: PinholeCamera
    dist_left: np.ndarray
    dist_right: np.ndarray
    T_left_right: np.ndarray
    rms_px: float
    left_result: CameraCalibrationResult
    right_result: CameraCalibrationResult
    view_indices: tuple[int, ...]
    T_left_board: np.ndarray
    refinement: StereoRefinement

    def to_stereo_calibration(
        self, T_flange_left: np.ndarray, source: str = ""
    ) -> StereoCalibration:
        """The rig file content, once the hand-eye transform is known.

        Args:
            T_flange_left: Pose of the left camera in the flange frame, (4, 4), metres.
            source: How the calibration was obtained, for the record.
        """
        return StereoCalibration(
            left=self.left, right=self.right, dist_left=self.dist_left,
            dist_right=self.dist_right, T_left_right=self.T_left_right,
            T_flange_left=T_flange_left, reprojection_rms_px=self.rms_px, source=source,
        )  # fmt: skip

    def view_relative_poses(self) -> tuple[tuple[int, ...], np.ndarray]:
        """Each stereo view's own relative pose ``T_left_right``, from the two cameras' board
        poses alone (their own calibrations).

        Returns:
            ``(views, T_left_right)``: the views of ``view_indices`` that both cameras
            calibrated on, and their relative poses, shape (k, 4, 4), metres.
        """
        T_l = dict(zip(self.left_result.view_indices, self.left_result.T_cam_board, strict=True))
        T_r = dict(zip(self.right_result.view_indices, self.right_result.T_cam_board,
                       strict=True))  # fmt: skip
        views = tuple(i for i in self.view_indices if i in T_l and i in T_r)
        rel = [T_l[i] @ rigid_inverse(T_r[i]) for i in views]
        return views, np.array(rel).reshape(-1, 4, 4)

    def relative_pose_spread(
        self, T_left_right: np.ndarray | None = None
    ) -> tuple[tuple[int, ...], np.ndarray, np.ndarray]:
        """How far each stereo view's own relative pose (``view_relative_poses``) lies from
        ``T_left_right`` (the solution's, by default): the stereo consistency.

        Returns:
            ``(views, mm, deg)``: the views, and the translation distance and rotation angle
            of each, shapes (k,), millimetres and degrees.
        """
        ref = self.T_left_right if T_left_right is None else np.asarray(T_left_right, float)
        views, rel = self.view_relative_poses()
        mm = 1e3 * np.linalg.norm(rel[:, :3, 3] - ref[:3, 3], axis=1)
        deg = np.array([math.degrees(rotation_angle_rad(T[:3, :3].T @ ref[:3, :3])) for T in rel])
        return views, mm, deg


def _image_size(image_size: object) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in image_size)  # type: ignore[union-attr]
        ok = all(int(v) == v for v in image_size)  # type: ignore[union-attr]
    except (TypeError, ValueError):
        raise CalibrationInputError("image_size: expected (width_px, height_px)") from None
    if not ok or w <= 0 or h <= 0:
        raise CalibrationInputError("image_size: expected positive integers (width_px, height_px)")
    return w, h


def _camera_from_K(K: np.ndarray, size: tuple[int, int], name: str) -> PinholeCamera:
    K = np.asarray(K, dtype=float)
    try:
        return PinholeCamera(
            fx=float(K[0, 0]), fy=float(K[1, 1]), cx=float(K[0, 2]), cy=float(K[1, 2]),
            width_px=size[0], height_px=size[1], skew=float(K[0, 1]),
        )  # fmt: skip
    except TA40Error as exc:
        raise CalibrationFailedError(
            f"{name}: calibration gave unphysical intrinsics ({exc})"
        ) from None


@dataclasses.dataclass(frozen=True)
class OutlierRejection:
    """Corner outlier rejection after a first calibration. In each round, the worst corner of
    every view whose reprojection error exceeds ``max(floor_px, factor * median error)`` is
    dropped and the camera recalibrated (one per view and round, so that a gross outlier does not
    take the neighbours it pulled with it), until no corner exceeds the limit.

    Attributes:
        floor_px: Errors below this are always kept, pixels.
        factor: Multiple of the median corner error beyond which a corner is an outlier.
        max_rounds: Recalibrations at most.
    """

    floor_px: float = 0.5
    factor: float = 6.0
    max_rounds: int = 8

    def __post_init__(self) -> None:
        if not (self.floor_px > 0 and self.factor > 1 and self.max_rounds >= 0):
            raise CalibrationInputError(
                "OutlierRejection: expected floor_px > 0, factor > 1 and max_rounds >= 0"
            )


def _calibrate_once(
    dets: list[CharucoDetection], spec: CharucoBoardSpec, size: tuple[int, int],
    flags: int, min_corners: int, name: str,
) -> tuple[CameraCalibrationResult, list[np.ndarray]]:  # fmt: skip
    used, obj, img = [], [], []
    for i, d in enumerate(dets):
        o = spec.object_points(d.ids)
        if d.ids.size >= min_corners and _spans_plane(o):
            used.append(i)
            obj.append(o.astype(np.float32))
            img.append(d.corners_px.astype(np.float32).reshape(-1, 1, 2))
    if len(used) < MIN_VIEWS:
        raise CalibrationInputError(
            f"{name}: need at least {MIN_VIEWS} views with {min_corners}+ corners (not "
            f"collinear), got {len(used)} of {len(dets)}"
        )
    try:
        rms, K, dist, rvecs, tvecs, _, _, per_view = cv2.calibrateCameraExtended(
            obj, img, size, None, None, flags=flags, criteria=_TERMINATION
        )
    except cv2.error as exc:
        raise CalibrationFailedError(f"{name}: cv2.calibrateCamera failed ({exc})") from None
    result = CameraCalibrationResult(
        camera=_camera_from_K(K, size, name),
        dist=_dist5(dist),
        rms_px=float(rms),
        view_indices=tuple(used),
        T_cam_board=np.array([_T_from_rt(r, t) for r, t in zip(rvecs, tvecs, strict=True)]),
        per_view_rms_px=np.asarray(per_view, dtype=float).reshape(-1),
        views=tuple(dets),
    )
    errors = [
        np.linalg.norm(
            cv2.projectPoints(o, r, t, K, dist)[0].reshape(-1, 2) - im.reshape(-1, 2), axis=1
        )
        for o, im, r, t in zip(obj, img, rvecs, tvecs, strict=True)
    ]
    return result, errors


def calibrate_camera(
    views: Sequence[CharucoDetection | tuple[np.ndarray, np.ndarray]],
    spec: CharucoBoardSpec,
    image_size: tuple[int, int],
    *,
    distortion: DistortionModel = DistortionModel.RADIAL_2,
    min_corners: int = MIN_CORNERS_PER_VIEW,
    outliers: OutlierRejection | None = OutlierRejection(),
    name: str = "views",
) -> CameraCalibrationResult:
    """Calibrate one camera (``cv2.calibrateCamera``) from ChArUco views.

    Args:
        views: Detections ``(ids (n,), corners_px (n, 2))``, one per image; views with fewer than
            ``min_corners`` corners, or all on one line, are skipped.
        spec: The board.
        image_size: ``(width_px, height_px)``.
        distortion: Coefficients to estimate.
        min_corners: Fewest corners for a view to be used.
        outliers: Corner outlier rejection, or ``None`` to keep every corner.
        name: Argument name for error messages.

    Returns:
        Intrinsics, distortion, board poses, reprojection errors and the cleaned views.

    Raises:
        CalibrationInputError: Bad arguments, or fewer than ``MIN_VIEWS`` usable views.
        CalibrationFailedError: If OpenCV fails or returns unphysical intrinsics.
    """
    size = _image_size(image_size)
    if not isinstance(distortion, DistortionModel):
        raise CalibrationInputError("distortion: expected a DistortionModel")
    if int(min_corners) != min_corners or min_corners < 4:
        raise CalibrationInputError("min_corners: expected an integer of at least 4")
    dets = [_as_detection(v, f"{name}[{i}]", spec) for i, v in enumerate(views)]
    result, errors = _calibrate_once(dets, spec, size, distortion.flags, min_corners, name)
    rounds = 0 if outliers is None else outliers.max_rounds
    for _ in range(rounds):
        assert outliers is not None
        limit = max(outliers.floor_px, outliers.factor * float(np.median(np.concatenate(errors))))
        if max(float(e.max()) for e in errors) <= limit:
            break
        for i, e in zip(result.view_indices, errors, strict=True):
            worst = int(np.argmax(e))
            if e[worst] > limit:
                keep = np.arange(e.size) != worst
                dets[i] = CharucoDetection(dets[i].ids[keep], dets[i].corners_px[keep])
        result, errors = _calibrate_once(dets, spec, size, distortion.flags, min_corners, name)
    return result


def _common(
    dl: CharucoDetection, dr: CharucoDetection
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Corner ids seen in both images and their positions in each, matched by id."""
    ids, il, ir = np.intersect1d(dl.ids, dr.ids, assume_unique=True, return_indices=True)
    return ids, dl.corners_px[il], dr.corners_px[ir]


def calibrate_stereo(
    views_left: Sequence[CharucoDetection | tuple[np.ndarray, np.ndarray]],
    views_right: Sequence[CharucoDetection | tuple[np.ndarray, np.ndarray]],
    spec: CharucoBoardSpec,
    image_size: tuple[int, int],
    *,
    distortion: DistortionModel = DistortionModel.RADIAL_2,
    refinement: StereoRefinement = StereoRefinement.JOINT,
    min_corners: int = MIN_CORNERS_PER_VIEW,
    outliers: OutlierRejection | None = OutlierRejection(),
) -> StereoResult:
    """Calibrate the stereo pair from simultaneous ChArUco views.

    Each camera is calibrated on its own (``cv2.calibrateCamera``, all its views, outlier corners
    rejected), then the pair (``cv2.stereoCalibrate``) on the views where both cameras saw at
    least ``min_corners`` of the same corners, matched by corner id.

    The defaults are what measured best on the simulated rig (four 30-view underwater sessions,
    0.4-0.9 m, tilts to 40 deg): radial k1, k2 only (with p1, p2 free the tangential terms trade
    off against the principal point and the stereo yaw: mean yaw error 0.014 against 0.004 deg),
    and a joint refinement of both cameras with the rigid stereo constraint rather than holding
    the per-camera intrinsics (mean focal-length error 0.11 against 0.27 px, yaw error 0.004
    against 0.010 deg).

    Args:
        views_left: Left detections ``(ids (n,), corners_px (n, 2))``, one per capture.
        views_right: Right detections of the same captures, same length.
        spec: The board.
        image_size: ``(width_px, height_px)`` of both cameras.
        distortion: Distortion coefficients to estimate.
        refinement: Hold each camera's intrinsics in the stereo step, or refine all jointly.
        min_corners: Fewest corners (common corners, for the stereo step) for a view to count.
        outliers: Corner outlier rejection in the per-camera step, or ``None``.

    Returns:
        The pair's intrinsics, extrinsics, board poses, reprojection RMS and cleaned views.

    Raises:
        CalibrationInputError: Bad arguments, lists of different lengths, or too few usable views.
        CalibrationFailedError: If OpenCV fails.
    """
    if len(views_left) != len(views_right):
        raise CalibrationInputError(
            f"views_right: expected as many views as views_left ({len(views_left)}), "
            f"got {len(views_right)}"
        )
    if not isinstance(refinement, StereoRefinement):
        raise CalibrationInputError("refinement: expected a StereoRefinement")
    size = _image_size(image_size)
    kw = dict(distortion=distortion, min_corners=min_corners, outliers=outliers)
    left = calibrate_camera(views_left, spec, size, name="views_left", **kw)
    right = calibrate_camera(views_right, spec, size, name="views_right", **kw)
    if refinement is StereoRefinement.BUNDLE:
        return bundle_stereo(left, right, spec, size, distortion=distortion,
                             min_corners=min_corners)  # fmt: skip
    used, obj, img_l, img_r = [], [], [], []
    for i, (vl, vr) in enumerate(zip(left.views, right.views, strict=True)):
        ids, pl, pr = _common(vl, vr)
        o = spec.object_points(ids)
        if ids.size >= min_corners and _spans_plane(o):
            used.append(i)
            obj.append(o.astype(np.float32))
            img_l.append(pl.astype(np.float32).reshape(-1, 1, 2))
            img_r.append(pr.astype(np.float32).reshape(-1, 1, 2))
    if len(used) < MIN_VIEWS:
        raise CalibrationInputError(
            f"views_left/views_right: need at least {MIN_VIEWS} views where both cameras see "
            f"{min_corners}+ common corners, got {len(used)}"
        )
    if refinement is StereoRefinement.FIX_INTRINSIC:
        flags = cv2.CALIB_FIX_INTRINSIC
    else:
        flags = cv2.CALIB_USE_INTRINSIC_GUESS | distortion.flags
    try:
        rms, K1, d1, K2, d2, R, t, _, _, rvecs, tvecs, _ = cv2.stereoCalibrateExtended(
            obj, img_l, img_r, left.camera.K, left.dist.copy(), right.camera.K, right.dist.copy(),
            size, None, None, flags=flags, criteria=_TERMINATION,
        )  # fmt: skip
    except cv2.error as exc:
        raise CalibrationFailedError(f"cv2.stereoCalibrate failed ({exc})") from None
    T_right_left = np.eye(4)
    T_right_left[:3, :3] = R
    T_right_left[:3, 3] = np.asarray(t, dtype=float).reshape(3)
    return StereoResult(
        left=_camera_from_K(K1, size, "left"),
        right=_camera_from_K(K2, size, "right"),
        dist_left=_dist5(d1),
        dist_right=_dist5(d2),
        T_left_right=nearest_rigid(rigid_inverse(T_right_left)),
        rms_px=float(rms),
        left_result=left,
        right_result=right,
        view_indices=tuple(used),
        T_left_board=np.array([_T_from_rt(r, tv) for r, tv in zip(rvecs, tvecs, strict=True)]),
        refinement=refinement,
    )


def bundle_stereo(
    left: CameraCalibrationResult,
    right: CameraCalibrationResult,
    spec: CharucoBoardSpec,
    image_size: tuple[int, int],
    *,
    distortion: DistortionModel = DistortionModel.RADIAL_2,
    min_corners: int = MIN_CORNERS_PER_VIEW,
) -> StereoResult:
    """Refine both cameras and their relative pose together, by least squares on the
    reprojection error of every common corner, from each camera's own calibration.

    The start is each camera's intrinsics and board poses (``calibrate_camera``) and the
    median of the per-view relative poses; it needs no start of its own, so a view whose board
    pose OpenCV's stereo step starts from badly cannot send it astray.

    Args:
        left: The left camera's own calibration (its ``views`` are the cleaned detections).
        right: The right camera's, on the same captures.
        spec: The board.
        image_size: ``(width_px, height_px)``.
        distortion: ``NONE`` or ``RADIAL_2`` (the other models are not refined here).
        min_corners: Fewest common corners for a view to count.

    Returns:
        The pair, ``refinement`` ``BUNDLE``.

    Raises:
        CalibrationInputError: Too few views both cameras calibrated on, or another
            distortion model.
        CalibrationFailedError: If the solution has unphysical intrinsics.
    """
    from scipy.optimize import least_squares
    from scipy.sparse import lil_matrix
    from scipy.spatial.transform import Rotation

    if distortion not in (DistortionModel.NONE, DistortionModel.RADIAL_2):
        raise CalibrationInputError("distortion: bundle_stereo refines NONE or RADIAL_2 only")
    size = _image_size(image_size)
    T_l = dict(zip(left.view_indices, left.T_cam_board, strict=True))
    T_r = dict(zip(right.view_indices, right.T_cam_board, strict=True))
    used, obj, uv_l, uv_r = [], [], [], []
    for i, (vl, vr) in enumerate(zip(left.views, right.views, strict=True)):
        if i not in T_l or i not in T_r:
            continue
        ids, pl, pr = _common(vl, vr)
        o = spec.object_points(ids)
        if ids.size >= min_corners and _spans_plane(o):
            used += [i]
            obj.append(o)
            uv_l.append(pl)
            uv_r.append(pr)
    if len(used) < MIN_VIEWS:
        raise CalibrationInputError(
            f"views: need at least {MIN_VIEWS} views both cameras calibrated on with "
            f"{min_corners}+ common corners, got {len(used)}"
        )
    rel = [T_r[i] @ rigid_inverse(T_l[i]) for i in used]  # T_right_left of each view
    rv0 = Rotation.from_matrix(np.array([T[:3, :3] for T in rel])).mean().as_rotvec()
    t0 = np.median(np.array([T[:3, 3] for T in rel]), axis=0)
    free_k = distortion is DistortionModel.RADIAL_2

    def cam_params(c: CameraCalibrationResult) -> list[float]:
        k = [c.dist[0], c.dist[1]] if free_k else [0.0, 0.0]
        return [c.camera.fx, c.camera.fy, c.camera.cx, c.camera.cy, *k]

    poses = []
    for i in used:
        poses += [*Rotation.from_matrix(T_l[i][:3, :3]).as_rotvec(), *T_l[i][:3, 3]]
    x0 = np.array([*cam_params(left), *cam_params(right), *rv0, *t0, *poses])
    n_pts = [len(o) for o in obj]

    def unpack(x: np.ndarray):
        kl, kr = x[0:6], x[6:12]
        T_rl = np.eye(4)
        T_rl[:3, :3] = Rotation.from_rotvec(x[12:15]).as_matrix()
        T_rl[:3, 3] = x[15:18]
        pv = x[18:].reshape(-1, 6)
        R = Rotation.from_rotvec(pv[:, :3]).as_matrix()
        T_lb = np.tile(np.eye(4), (len(pv), 1, 1))
        T_lb[:, :3, :3] = R
        T_lb[:, :3, 3] = pv[:, 3:]
        return kl, kr, T_rl, T_lb

    view = np.repeat(np.arange(len(obj)), n_pts)
    P_all = np.concatenate(obj)
    uv_all = np.concatenate([np.concatenate(uv_l), np.concatenate(uv_r)])
    # Residual rows go view by view in the sparsity below; ``order`` maps to them.
    starts = np.cumsum([0, *n_pts[:-1]])
    order = np.concatenate([np.r_[np.arange(s0, s0 + n), sum(n_pts) + np.arange(s0, s0 + n)]
                            for s0, n in zip(starts, n_pts, strict=True)])  # fmt: skip

    def residuals(x: np.ndarray) -> np.ndarray:
        kl, kr, T_rl, T_lb = unpack(x)
        if not free_k:
            kl, kr = np.r_[kl[:4], 0.0, 0.0], np.r_[kr[:4], 0.0, 0.0]
        T = T_lb[view]
        P_l = np.einsum("nij,nj->ni", T[:, :3, :3], P_all) + T[:, :3, 3]
        P_r = P_l @ T_rl[:3, :3].T + T_rl[:3, 3]
        uv = []
        for P, k in ((P_l, kl), (P_r, kr)):
            x_, y_ = P[:, 0] / P[:, 2], P[:, 1] / P[:, 2]
            r2 = x_ * x_ + y_ * y_
            f = 1.0 + k[4] * r2 + k[5] * r2 * r2
            uv.append(np.column_stack([k[0] * x_ * f + k[2], k[1] * y_ * f + k[3]]))
        return (np.concatenate(uv) - uv_all)[order].ravel()

    n_res = 4 * sum(n_pts)
    sparsity = lil_matrix((n_res, x0.size), dtype=int)
    row = 0
    cam_cols = 6 if free_k else 4
    for v, n in enumerate(n_pts):
        pose = slice(18 + 6 * v, 24 + 6 * v)
        sparsity[row:row + 2 * n, 0:cam_cols] = 1
        sparsity[row:row + 2 * n, pose] = 1
        row += 2 * n
        sparsity[row:row + 2 * n, 6:6 + cam_cols] = 1
        sparsity[row:row + 2 * n, 12:18] = 1
        sparsity[row:row + 2 * n, pose] = 1
        row += 2 * n
    fit = least_squares(residuals, x0, jac_sparsity=sparsity, method="trf", x_scale="jac",
                        xtol=1e-12, ftol=1e-12, gtol=1e-12, max_nfev=200)  # fmt: skip
    kl, kr, T_rl, T_lb = unpack(fit.x)
    if not free_k:
        kl, kr = np.r_[kl[:4], 0.0, 0.0], np.r_[kr[:4], 0.0, 0.0]
    e = fit.fun.reshape(-1, 2)
    K_l = np.array([[kl[0], 0.0, kl[2]], [0.0, kl[1], kl[3]], [0.0, 0.0, 1.0]])
    K_r = np.array([[kr[0], 0.0, kr[2]], [0.0, kr[1], kr[3]], [0.0, 0.0, 1.0]])
    return StereoResult(
        left=_camera_from_K(K_l, size, "left"),
        right=_camera_from_K(K_r, size, "right"),
        dist_left=np.array([kl[4], kl[5], 0.0, 0.0, 0.0]),
        dist_right=np.array([kr[4], kr[5], 0.0, 0.0, 0.0]),
        T_left_right=nearest_rigid(rigid_inverse(T_rl)),
        rms_px=float(np.sqrt(np.mean(np.sum(e * e, axis=1)))),
        left_result=left,
        right_result=right,
        view_indices=tuple(used),
        T_left_board=T_lb,
        refinement=StereoRefinement.BUNDLE,
    )
