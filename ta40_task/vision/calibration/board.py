"""The ChArUco board: its geometry, its printed image, corner detection, and the board's pose
in a calibrated camera from one view; and what the whole package shares (its errors, the
smallest usable view, the solvers' termination, OpenCV's rotation-vector poses)."""

from __future__ import annotations

import dataclasses
import enum
import functools
import math
from typing import NamedTuple

import cv2
import numpy as np

from ta40_task.errors import TA40Error
from ta40_task.vision.camera import PinholeCamera

MIN_CORNERS_PER_VIEW = 8
"""A view with fewer ChArUco corners than this is not used (default of the solvers)."""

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
# OpenCV's rotation-vector poses (``cv2.Rodrigues``), the convention of its solvers. They stay
# here: ``kinematics.se3`` may not import cv2, and SciPy's rotation vectors
# (``se3.pose_from_vector``) differ from Rodrigues' in the last bits.


def _T_from_rt(rvec: np.ndarray, tvec: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = cv2.Rodrigues(np.asarray(rvec, dtype=float).reshape(3, 1))[0]
    T[:3, 3] = np.asarray(tvec, dtype=float).reshape(3)
    return T


def _rt_from_T(T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return cv2.Rodrigues(np.ascontiguousarray(T[:3, :3]))[0], T[:3, 3].reshape(3, 1).copy()



def _dist5(dist: np.ndarray) -> np.ndarray:
    flat = np.asarray(dist, dtype=float).reshape(-1)
    out = np.zeros(5)
    out[: min(5, flat.size)] = flat[:5]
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
