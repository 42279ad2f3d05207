"""SIFT features, RootSIFT descriptors, ratio-test matching and the stereo epipolar constraint."""

from __future__ import annotations

import dataclasses
from concurrent.futures import ThreadPoolExecutor

import cv2
import numpy as np

from ta40_task.errors import TA40Error
from ta40_task.vision.rig import StereoCalibration


class ImageInputError(TA40Error, ValueError):
    """An image is the wrong size, type or empty."""


@dataclasses.dataclass(frozen=True)
class FeatureParams:
    """SIFT and matching settings.

    Attributes:
        max_features: Keep at most this many keypoints per image (strongest first); 0 keeps all.
        contrast_threshold: SIFT's contrast threshold (lower finds more, weaker features).
        root_sift: Use RootSIFT (Hellinger-normalised) descriptors.
        ratio: Lowe's ratio test threshold.
        epipolar_tol_px: Largest distance of a right keypoint from the left one's epipolar line.
        clahe_clip: Contrast-limited histogram equalisation of the grey image before SIFT (0 turns
            it off): underwater images are dim and low in contrast, and SIFT's contrast threshold
            is absolute.
    """

    max_features: int = 1500
    contrast_threshold: float = 0.03
    root_sift: bool = True
    ratio: float = 0.8
    epipolar_tol_px: float = 1.5
    clahe_clip: float = 3.0

    def __post_init__(self) -> None:
        if self.max_features < 0:
            raise ValueError("max_features: expected >= 0")
        if not 0 < self.ratio < 1:
            raise ValueError("ratio: expected 0 < ratio < 1")
        if self.epipolar_tol_px <= 0:
            raise ValueError("epipolar_tol_px: expected > 0")


@dataclasses.dataclass(frozen=True)
class Features:
    """Keypoints of one image.

    Attributes:
        uv_px: Sub-pixel keypoint positions, shape (N, 2), float64, pixels.
        size_px: Keypoint diameters, shape (N,).
        descriptors: Descriptors, shape (N, 128), float32 (RootSIFT if requested).
    """

    uv_px: np.ndarray
    size_px: np.ndarray
    descriptors: np.ndarray

    def __len__(self) -> int:
        return int(self.uv_px.shape[0])


def check_image(image: object, name: str, size_px: tuple[int, int] | None = None) -> np.ndarray:
    """Validate an RGB or grey image.

    Args:
        image: The image, (H, W, 3) or (H, W), uint8.
        name: Argument name for messages.
        size_px: Expected (width, height), or None.

    Returns:
        The image as a uint8 array.

    Raises:
        ImageInputError: If it is not uint8, has the wrong shape, is empty or is blank.
    """
    arr = np.asarray(image)
    if arr.dtype != np.uint8:
        raise ImageInputError(f"{name}: expected a uint8 image, got dtype {arr.dtype}")
    if arr.ndim not in (2, 3) or (arr.ndim == 3 and arr.shape[2] != 3) or arr.size == 0:
        raise ImageInputError(f"{name}: expected shape (H, W, 3) or (H, W), got {arr.shape}")
    if size_px is not None and (arr.shape[1], arr.shape[0]) != tuple(size_px):
        raise ImageInputError(
            f"{name}: expected {size_px[0]}x{size_px[1]} pixels, got {arr.shape[1]}x{arr.shape[0]}"
        )
    if int(arr.max()) == int(arr.min()):
        raise ImageInputError(f"{name}: the image is blank (one value everywhere)")
    return arr


def _sift(params: FeatureParams) -> cv2.SIFT:
    return cv2.SIFT_create(
        nfeatures=params.max_features, contrastThreshold=params.contrast_threshold
    )


def detect(image: np.ndarray, params: FeatureParams) -> Features:
    """SIFT keypoints (sub-pixel, as OpenCV refines them) and descriptors.

    Args:
        image: (H, W, 3) RGB or (H, W) grey, uint8.
        params: Settings.

    Returns:
        The image's features.
    """
    img = check_image(image, "image")
    gray = cv2.cvtColor(img, cv2.COLOR_RGB2GRAY) if img.ndim == 3 else img
    if params.clahe_clip > 0:
        gray = cv2.createCLAHE(clipLimit=params.clahe_clip, tileGridSize=(8, 8)).apply(gray)
    kps, desc = _sift(params).detectAndCompute(gray, None)
    if desc is None or not kps:
        return Features(np.zeros((0, 2)), np.zeros(0), np.zeros((0, 128), np.float32))
    desc = desc.astype(np.float32)
    if params.root_sift:
        desc = np.sqrt(desc / (np.abs(desc).sum(axis=1, keepdims=True) + 1e-12))
    uv = np.array([k.pt for k in kps], dtype=float)
    size = np.array([k.size for k in kps], dtype=float)
    return Features(uv, size, desc)


def detect_pair(
    left: np.ndarray, right: np.ndarray, params: FeatureParams
) -> tuple[Features, Features]:
    """``detect`` on both images of a stereo pair at once, one thread each.

    SIFT spreads little of its work over OpenCV's threads: two single-threaded detections side
    by side take about two thirds of the time of two multi-threaded ones in turn on two cores.
    OpenCV's thread count is set to one for the call and restored after it. A process already
    held to one thread (``cv2.setNumThreads(1)``, as in campaign workers) detects in turn.

    Args:
        left: Left image, as for ``detect``.
        right: Right image, likewise.
        params: Settings.

    Returns:
        The features of (left, right), as two ``detect`` calls would give them.
    """
    n_threads = cv2.getNumThreads()
    if n_threads <= 1:  # a process held to one thread (a campaign worker): one after the other
        return detect(left, params), detect(right, params)
    cv2.setNumThreads(1)
    try:
        with ThreadPoolExecutor(max_workers=2) as pool:
            fut = pool.submit(detect, right, params)
            f_left = detect(left, params)
            return f_left, fut.result()
    finally:
        cv2.setNumThreads(n_threads)


class DescriptorIndex:
    """Approximate nearest-neighbour search over fixed reference descriptors (FLANN k-d trees),
    built once and queried many times.

    Args:
        descriptors: Reference descriptors, (N, D) float32.
    """

    def __init__(self, descriptors: np.ndarray) -> None:
        self.size = len(descriptors)
        self._matcher = cv2.FlannBasedMatcher({"algorithm": 1, "trees": 4}, {"checks": 32})
        if self.size >= 2:
            # FLANN's randomised k-d trees draw from OpenCV's global generator: seed it, or the
            # same images give different matches depending on what ran before.
            cv2.setRNGSeed(0)
            self._matcher.add([np.ascontiguousarray(descriptors, dtype=np.float32)])
            self._matcher.train()

    def match(self, query: np.ndarray, ratio: float) -> tuple[np.ndarray, np.ndarray]:
        """Nearest references of each query descriptor that pass Lowe's ratio test.

        Args:
            query: (Nq, D) float32.
            ratio: Best distance must be below ``ratio`` times the second best.

        Returns:
            ``(iq, iref)``: indices of matched pairs, each (M,).
        """
        if len(query) == 0 or self.size < 2:
            return np.zeros(0, int), np.zeros(0, int)
        knn = self._matcher.knnMatch(np.ascontiguousarray(query, dtype=np.float32), k=2)
        iq, ir = [], []
        for pair in knn:
            if len(pair) == 2 and pair[0].distance < ratio * pair[1].distance:
                iq.append(pair[0].queryIdx)
                ir.append(pair[0].trainIdx)
        return np.array(iq, dtype=int), np.array(ir, dtype=int)


def ratio_match(
    desc_a: np.ndarray, desc_b: np.ndarray, ratio: float
) -> tuple[np.ndarray, np.ndarray]:
    """Nearest-neighbour matches of ``a`` in ``b`` that pass Lowe's ratio test.

    Args:
        desc_a: Query descriptors, (Na, D) float32.
        desc_b: Reference descriptors, (Nb, D) float32.
        ratio: Best distance must be below ``ratio`` times the second best.

    Returns:
        ``(ia, ib)``: indices of matched pairs, each (M,).
    """
    return DescriptorIndex(desc_b).match(desc_a, ratio)


def epipolar_distance_px(uv_left: np.ndarray, uv_right: np.ndarray, F: np.ndarray) -> np.ndarray:
    """Distance of right points from the epipolar lines of their left partners.

    Args:
        uv_left: (N, 2) pixels in the left image.
        uv_right: (N, 2) pixels in the right image.
        F: Fundamental matrix with ``x_r^T F x_l = 0``.

    Returns:
        (N,) pixels.
    """
    xl = np.column_stack([uv_left, np.ones(len(uv_left))])
    xr = np.column_stack([uv_right, np.ones(len(uv_right))])
    lines = xl @ F.T  # epipolar lines in the right image
    return np.abs(np.sum(lines * xr, axis=1)) / np.hypot(lines[:, 0], lines[:, 1])


def stereo_match(
    left: Features, right: Features, calib: StereoCalibration, params: FeatureParams
) -> tuple[np.ndarray, np.ndarray]:
    """Left-right matches: ratio test and the calibrated epipolar constraint.

    Returns:
        ``(il, ir)``: indices into ``left`` and ``right``, each (M,).
    """
    il, ir = ratio_match(left.descriptors, right.descriptors, params.ratio)
    if il.size == 0:
        return il, ir
    uv_l = _undistort(left.uv_px[il], calib, "left")
    uv_r = _undistort(right.uv_px[ir], calib, "right")
    keep = epipolar_distance_px(uv_l, uv_r, calib.fundamental) <= params.epipolar_tol_px
    return il[keep], ir[keep]


def _undistort(uv: np.ndarray, calib: StereoCalibration, side: str) -> np.ndarray:
    cam = calib.left if side == "left" else calib.right
    dist = calib.dist_left if side == "left" else calib.dist_right
    if not np.any(dist) or len(uv) == 0:
        return uv
    pts = cv2.undistortPoints(uv.reshape(-1, 1, 2).astype(np.float64), cam.K, dist, P=cam.K)
    return pts.reshape(-1, 2)


undistort_px = _undistort
