"""ChArUco calibration of the wrist stereo rig: the board, corner detection, stereo intrinsics
and extrinsics, and the hand-eye transform (eye-in-hand).

This is what a team does on deck or in the test tank: show the cameras a ChArUco board from many
poses, calibrate each camera and the stereo pair from the corners, then bolt the board to the
vehicle (fixed relative to the arm base), move the arm through a set of poses, and solve
``A X = X B`` from the joint encoders (forward kinematics of the nominal model) and the board pose
seen by the left camera.

Frames:
    board: The ChArUco board, OpenCV's convention: origin at the outer top-left corner of the
        chessboard as printed (``board_image``), x along the columns, y down the rows, z into the
        board. Metres.
    face: The printed face, as the simulator's textured plates use it: origin at the image centre,
        x right, y up (towards image row 0), z out of the face (towards the viewer).
    left, right: The cameras, OpenCV axes (x right, y down, z forward).
    base, flange: DH frames 0 and 6 of the arm.

Pixels follow OpenCV: the centre of the top-left pixel is (0, 0).
"""

from __future__ import annotations

import dataclasses
import enum
import functools
import math
from collections.abc import Sequence
from typing import NamedTuple

import cv2
import numpy as np
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

from ta40_task.errors import TA40Error
from ta40_task.vision.camera import PinholeCamera
from ta40_task.vision.rig import StereoCalibration

MIN_CORNERS_PER_VIEW = 8
"""A view with fewer ChArUco corners than this is not used (default of the solvers)."""
MIN_VIEWS = 4
"""Fewest usable views ``calibrate_stereo`` accepts."""
MIN_HAND_EYE_POSES = 3
"""Fewest arm poses the hand-eye solvers accept (two independent motions)."""

_TERMINATION = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 200, 1e-12)


class CalibrationInputError(TA40Error, ValueError):
    """An argument of a calibration function is mis-shaped, of the wrong type, or too small a
    data set; the message names the argument."""


class CalibrationFailedError(TA40Error, RuntimeError):
    """A calibration step could not produce a result from otherwise valid data (degenerate
    views, a solver that did not converge)."""


# --- the board ----------------------------------------------------------------------------------


class ArucoDictionary(enum.Enum):
    """Predefined ArUco dictionaries (the value is the OpenCV constant's name)."""

    DICT_4X4_50 = "DICT_4X4_50"
    DICT_4X4_100 = "DICT_4X4_100"
    DICT_5X5_50 = "DICT_5X5_50"
    DICT_5X5_100 = "DICT_5X5_100"
    DICT_5X5_250 = "DICT_5X5_250"
    DICT_6X6_50 = "DICT_6X6_50"
    DICT_6X6_250 = "DICT_6X6_250"

    @property
    def cv_id(self) -> int:
        """The ``cv2.aruco`` dictionary id."""
        return int(getattr(cv2.aruco, self.value))

    @property
    def n_markers(self) -> int:
        """Markers in the dictionary."""
        return int(self.value.rsplit("_", 1)[1])


@dataclasses.dataclass(frozen=True)
class CharucoBoardSpec:
    """Geometry of a ChArUco board (as manufactured: known exactly to the calibrator).

    Attributes:
        squares_x: Chessboard squares along the board's x (columns).
        squares_y: Squares along y (rows).
        square_length_m: Side of a chessboard square, metres.
        marker_length_m: Side of an ArUco marker (inside the white squares), metres.
        dictionary: The markers' dictionary.
    """

    squares_x: int = 9
    squares_y: int = 6
    square_length_m: float = 0.040
    marker_length_m: float = 0.030
    dictionary: ArucoDictionary = ArucoDictionary.DICT_5X5_100

    def __post_init__(self) -> None:
        for name in ("squares_x", "squares_y"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 3:
                raise CalibrationInputError(f"{name}: expected an integer of at least 3, got {v!r}")
        if not (math.isfinite(self.square_length_m) and self.square_length_m > 0):
            raise CalibrationInputError("square_length_m: expected a positive length in metres")
        if not (0 < self.marker_length_m < self.square_length_m):
            raise CalibrationInputError(
                "marker_length_m: expected a positive length below square_length_m"
            )
        if not isinstance(self.dictionary, ArucoDictionary):
            raise CalibrationInputError("dictionary: expected an ArucoDictionary")
        if (self.squares_x * self.squares_y) // 2 > self.dictionary.n_markers:
            raise CalibrationInputError(
                f"dictionary: {self.dictionary.value} has too few markers for "
                f"{self.squares_x}x{self.squares_y} squares"
            )

    @property
    def size_m(self) -> tuple[float, float]:
        """Width (x) and height (y) of the chessboard, metres."""
        return (self.squares_x * self.square_length_m, self.squares_y * self.square_length_m)

    @property
    def n_corners(self) -> int:
        """Number of inner chessboard corners (the ChArUco corners)."""
        return (self.squares_x - 1) * (self.squares_y - 1)

    def object_points(self, ids: np.ndarray | None = None) -> np.ndarray:
        """Positions of ChArUco corners in the board frame.

        Args:
            ids: Corner ids, shape (n,); ``None`` is all of them in id order.

        Returns:
            Points, shape (n, 3), metres, board frame (z = 0).

        Raises:
            CalibrationInputError: If an id is out of range.
        """
        if ids is None:
            ids = np.arange(self.n_corners)
        ids = np.asarray(ids).reshape(-1)
        if ids.size and (
            not np.issubdtype(ids.dtype, np.integer) or ids.min() < 0 or ids.max() >= self.n_corners
        ):
            raise CalibrationInputError(f"ids: expected integers in [0, {self.n_corners})")
        nx = self.squares_x - 1
        s = self.square_length_m
        out = np.zeros((ids.size, 3))
        out[:, 0] = (ids % nx + 1) * s
        out[:, 1] = (ids // nx + 1) * s
        return out

    @property
    def T_face_board(self) -> np.ndarray:
        """Pose of the board frame in the face frame (centre, x right, y up, z out), (4, 4), m."""
        w, h = self.size_m
        T = np.diag([1.0, -1.0, -1.0, 1.0])
        T[:3, 3] = (-w / 2, h / 2, 0.0)
        return T


@functools.lru_cache(maxsize=16)
def _cv_board(spec: CharucoBoardSpec) -> cv2.aruco.CharucoBoard:
    dictionary = cv2.aruco.getPredefinedDictionary(spec.dictionary.cv_id)
    return cv2.aruco.CharucoBoard(
        (spec.squares_x, spec.squares_y), spec.square_length_m, spec.marker_length_m, dictionary
    )


@functools.lru_cache(maxsize=16)
def _cv_detector(spec: CharucoBoardSpec) -> cv2.aruco.CharucoDetector:
    params = cv2.aruco.DetectorParameters()
    params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
    charuco = cv2.aruco.CharucoParameters()
    charuco.tryRefineMarkers = True
    return cv2.aruco.CharucoDetector(_cv_board(spec), charuco, params)


def board_image(
    spec: CharucoBoardSpec, px_per_mm: float = 4.0, *, white: int = 255, black: int = 0
) -> np.ndarray:
    """The printed board, edge to edge (no margin), for a textured plate.

    Args:
        spec: The board.
        px_per_mm: Print resolution. The image is ``squares * square_length * px_per_mm`` pixels
            wide and high, so board point ``(X, Y)`` lies at pixel ``(X, Y) * px_per_m - 0.5``.
        white: Grey level of the light squares (a matt grey board keeps a camera with lamps
            close by out of saturation, which would bias the corners).
        black: Grey level of the dark squares, below ``white``.

    Returns:
        RGB image, shape (H, W, 3), uint8.

    Raises:
        CalibrationInputError: If ``px_per_mm`` is not positive, or gives a non-integer image
            size or fewer than 20 pixels per square, or the grey levels are not
            ``0 <= black < white <= 255``.
    """
    if not (math.isfinite(px_per_mm) and px_per_mm > 0):
        raise CalibrationInputError("px_per_mm: expected a positive resolution")
    if not (0 <= int(black) < int(white) <= 255):
        raise CalibrationInputError("white/black: expected grey levels 0 <= black < white <= 255")
    w_m, h_m = spec.size_m
    size = (w_m * 1000.0 * px_per_mm, h_m * 1000.0 * px_per_mm)
    if any(abs(v - round(v)) > 1e-6 for v in size):
        raise CalibrationInputError(
            f"px_per_mm: {px_per_mm} gives a non-integer image size {size}; the corners would "
            "not fall where the board geometry says"
        )
    if spec.square_length_m * 1000.0 * px_per_mm < 20:
        raise CalibrationInputError("px_per_mm: expected at least 20 pixels per square")
    grey = _cv_board(spec).generateImage((round(size[0]), round(size[1])), marginSize=0)
    if (black, white) != (0, 255):
        lut = np.round(black + (white - black) * np.arange(256) / 255.0).astype(np.uint8)
        grey = cv2.LUT(grey, lut)
    return cv2.cvtColor(grey, cv2.COLOR_GRAY2RGB)


# --- detection ----------------------------------------------------------------------------------


class CharucoDetection(NamedTuple):
    """ChArUco corners found in one image.

    Attributes:
        ids: Corner ids, shape (n,), int32, ascending.
        corners_px: Their sub-pixel image positions (u, v), shape (n, 2), float64, pixels.
    """

    ids: np.ndarray
    corners_px: np.ndarray

    @property
    def empty(self) -> bool:
        """No corner was found."""
        return self.ids.size == 0


def _empty_detection() -> CharucoDetection:
    return CharucoDetection(np.zeros(0, dtype=np.int32), np.zeros((0, 2)))


def _as_grey(image: object, name: str) -> np.ndarray:
    if not isinstance(image, np.ndarray):
        raise CalibrationInputError(f"{name}: expected a numpy array, got {type(image).__name__}")
    if image.dtype != np.uint8:
        raise CalibrationInputError(f"{name}: expected dtype uint8, got {image.dtype}")
    if image.ndim == 3 and image.shape[2] == 3:
        return cv2.cvtColor(np.ascontiguousarray(image), cv2.COLOR_RGB2GRAY)
    if image.ndim == 2:
        return np.ascontiguousarray(image)
    raise CalibrationInputError(
        f"{name}: expected an (H, W, 3) RGB or (H, W) grey image, got shape {image.shape}"
    )


def detect_charuco(image_rgb: np.ndarray, spec: CharucoBoardSpec) -> CharucoDetection:
    """Find the ChArUco corners of a board in an image.

    The markers are detected and decoded, the chessboard corners interpolated from them and
    refined to sub-pixel accuracy by OpenCV's ``CharucoDetector`` (``cornerSubPix`` with a window
    sized per corner to stay clear of the markers). A further fixed-window ``cornerSubPix`` pass
    was measured on simulated underwater views and made the corners worse (0.10-0.13 px rms
    against 0.09 px), so there is none.

    Args:
        image_rgb: Image, shape (H, W, 3) uint8 RGB (or (H, W) uint8 grey).
        spec: The board to look for.

    Returns:
        The corners seen, sorted by id; empty (not an error) when the board is not in view.

    Raises:
        CalibrationInputError: If the image has the wrong type, dtype or shape.
    """
    grey = _as_grey(image_rgb, "image_rgb")
    corners, ids, _, _ = _cv_detector(spec).detectBoard(grey)
    if ids is None or corners is None or len(ids) == 0:
        return _empty_detection()
    ids = ids.reshape(-1).astype(np.int32)
    pts = corners.reshape(-1, 2).astype(np.float64)
    order = np.argsort(ids, kind="stable")
    return CharucoDetection(ids[order], pts[order])


def _as_detection(view: object, name: str, spec: CharucoBoardSpec) -> CharucoDetection:
    try:
        ids, corners = view  # type: ignore[misc]
    except (TypeError, ValueError):
        raise CalibrationInputError(f"{name}: expected an (ids, corners_px) pair") from None
    ids = np.asarray(ids).reshape(-1)
    corners = np.asarray(corners, dtype=float)
    if ids.size == 0:
        return _empty_detection()
    if not np.issubdtype(ids.dtype, np.integer):
        raise CalibrationInputError(f"{name}: ids: expected integers, got {ids.dtype}")
    if corners.shape != (ids.size, 2) or not np.all(np.isfinite(corners)):
        raise CalibrationInputError(
            f"{name}: corners_px: expected finite shape ({ids.size}, 2), got {corners.shape}"
        )
    if ids.min() < 0 or ids.max() >= spec.n_corners or np.unique(ids).size != ids.size:
        raise CalibrationInputError(
            f"{name}: ids: expected distinct corner ids in [0, {spec.n_corners})"
        )
    return CharucoDetection(ids.astype(np.int32), corners)


def _spans_plane(obj: np.ndarray) -> bool:
    """Whether board points are not all on one line (a homography is determined)."""
    if len(obj) < 4:
        return False
    centred = obj[:, :2] - obj[:, :2].mean(axis=0)
    s = np.linalg.svd(centred, compute_uv=False)
    return bool(s[1] > 1e-6 * max(s[0], 1e-12))


# --- transforms -----------------------------------------------------------------------------


def _T_from_rt(rvec: np.ndarray, tvec: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = cv2.Rodrigues(np.asarray(rvec, dtype=float).reshape(3, 1))[0]
    T[:3, 3] = np.asarray(tvec, dtype=float).reshape(3)
    return T


def _rt_from_T(T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return cv2.Rodrigues(np.ascontiguousarray(T[:3, :3]))[0], T[:3, 3].reshape(3, 1).copy()


def _inv(T: np.ndarray) -> np.ndarray:
    out = np.eye(4)
    R = T[:3, :3]
    out[:3, :3] = R.T
    out[:3, 3] = -R.T @ T[:3, 3]
    return out


def _exp_se3(xi: np.ndarray) -> np.ndarray:
    """Rigid transform of a 6-vector (rotation vector, translation) — a local perturbation."""
    T = np.eye(4)
    T[:3, :3] = Rotation.from_rotvec(xi[:3]).as_matrix()
    T[:3, 3] = xi[3:]
    return T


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


def rotation_angle_rad(R: np.ndarray) -> float:
    """Angle of a rotation matrix, radians in [0, pi] (accurate near zero)."""
    return float(np.linalg.norm(Rotation.from_matrix(np.asarray(R, dtype=float)).as_rotvec()))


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


def _image_size(image_size: object) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in image_size)  # type: ignore[union-attr]
        ok = all(int(v) == v for v in image_size)  # type: ignore[union-attr]
    except (TypeError, ValueError):
        raise CalibrationInputError("image_size: expected (width_px, height_px)") from None
    if not ok or w <= 0 or h <= 0:
        raise CalibrationInputError("image_size: expected positive integers (width_px, height_px)")
    return w, h


def _dist5(dist: np.ndarray) -> np.ndarray:
    flat = np.asarray(dist, dtype=float).reshape(-1)
    out = np.zeros(5)
    out[: min(5, flat.size)] = flat[:5]
    return out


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
        T_left_right=_orthonormalised(_inv(T_right_left)),
        rms_px=float(rms),
        left_result=left,
        right_result=right,
        view_indices=tuple(used),
        T_left_board=np.array([_T_from_rt(r, tv) for r, tv in zip(rvecs, tvecs, strict=True)]),
        refinement=refinement,
    )


def _orthonormalised(T: np.ndarray) -> np.ndarray:
    U, _, Vt = np.linalg.svd(T[:3, :3])
    out = T.copy()
    out[:3, :3] = U @ np.diag([1.0, 1.0, np.linalg.det(U @ Vt)]) @ Vt
    out[3] = (0.0, 0.0, 0.0, 1.0)
    return out


def board_pose(
    detection: CharucoDetection | tuple[np.ndarray, np.ndarray],
    spec: CharucoBoardSpec,
    camera: PinholeCamera,
    dist: np.ndarray | None = None,
    *,
    min_corners: int = MIN_CORNERS_PER_VIEW,
) -> np.ndarray:
    """Pose of the board in a calibrated camera from one view (PnP: IPPE, then Levenberg-Marquardt
    on the reprojection error).

    Args:
        detection: The view's corners ``(ids (n,), corners_px (n, 2))``.
        spec: The board.
        camera: Intrinsics.
        dist: Distortion coefficients; ``None`` is none.
        min_corners: Fewest corners accepted.

    Returns:
        ``T_cam_board``, (4, 4), metres.

    Raises:
        CalibrationInputError: If the view has too few corners or they are collinear.
        CalibrationFailedError: If PnP fails.
    """
    det = _as_detection(detection, "detection", spec)
    obj = spec.object_points(det.ids)
    if det.ids.size < min_corners or not _spans_plane(obj):
        raise CalibrationInputError(
            f"detection: need {min_corners}+ non-collinear corners, got {det.ids.size}"
        )
    d = np.zeros(5) if dist is None else _dist5(dist)
    img = det.corners_px.reshape(-1, 1, 2)
    ok, rvec, tvec = cv2.solvePnP(obj, img, camera.K, d, flags=cv2.SOLVEPNP_IPPE)
    if not ok:
        raise CalibrationFailedError("detection: PnP found no board pose")
    rvec, tvec = cv2.solvePnPRefineLM(obj, img, camera.K, d, rvec, tvec, _TERMINATION)
    return _T_from_rt(rvec, tvec)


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
    return _orthonormalised(X)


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


def mean_pose(Ts: np.ndarray) -> np.ndarray:
    """Average of rigid transforms: chordal L2 mean rotation, mean translation.

    Args:
        Ts: Poses, shape (n, 4, 4).

    Returns:
        The mean pose, (4, 4).
    """
    Ts = _as_poses("Ts", Ts)
    T = np.eye(4)
    T[:3, :3] = Rotation.from_matrix(Ts[:, :3, :3]).mean().as_matrix()
    T[:3, 3] = Ts[:, :3, 3].mean(axis=0)
    return T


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
    return mean_pose(A @ X @ B)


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
    T_right_left = _inv(np.asarray(stereo.T_left_right, dtype=float))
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
        B0 = mean_pose(np.array(B_list))
    else:
        B0 = _as_poses("T_base_board_init", [T_base_board_init])[0]
    A_inv = np.array([_inv(a) for a in A])

    def poses(p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return X0 @ _exp_se3(p[:6]), B0 @ _exp_se3(p[6:])

    def residuals(p: np.ndarray) -> np.ndarray:
        X, B = poses(p)
        X_inv = _inv(X)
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
        T_flange_left=_orthonormalised(X),
        T_base_board=_orthonormalised(B),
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
    B = mean_pose(
        np.array([A[i] @ X @ board_pose(dets[i], spec, stereo.left, stereo.dist_left) for i in use])
    )
    X_inv = _inv(X)
    d = _dist5(stereo.dist_left)
    err = [
        _project(spec.object_points(dets[i].ids), X_inv @ _inv(A[i]) @ B, stereo.left, d)
        - dets[i].corners_px
        for i in use
    ]
    return float(np.sqrt(np.mean(np.concatenate(err) ** 2) * 2))
