"""Tracking the panel between full localisations: the left camera alone, frame to frame.

A full localisation (``Localiser.localise``) costs a stereo pair, SIFT in both images and a
search of the map. Between two of them the base moves little, so the map points it matched in
the left image are followed into the next left image by pyramidal Lucas-Kanade optical flow,
starting where the predicted pose (the last estimate and the encoders) projects them; the pose
is refined on them with the same robust reprojection fit. Each point keeps the map point it was
matched to, so the pose does not drift along the chain. What the chain loses (points that leave
the view, or are occluded, or fail the forward-backward check) the next localisation brings
back. Points are never added from the tracked pose itself: each would carry that pose's error
into the next, and a chain of them drifts (tried: 2.7 mm at the 95th percentile, against
0.7 mm without).
"""

from __future__ import annotations

import dataclasses
import time

import cv2
import numpy as np

from ta40_task.errors import TA40Error
from ta40_task.kinematics import RobotDescription, fk
from ta40_task.kinematics._arrays import as_joints
from ta40_task.vision.features import check_image, undistort_px
from ta40_task.vision.localise import (
    Localisation,
    LocaliserConfig,
    TrackPoints,
    base_from_panel,
    inlier_track,
    stage_timings,
)
from ta40_task.vision.panel_map import PanelMap
from ta40_task.vision.pose import PanelPose, PoseStatus, estimate_panel_pose
from ta40_task.vision.rig import StereoCalibration


class TrackerConfigError(TA40Error, ValueError):
    """A tracker setting out of its range."""


@dataclasses.dataclass(frozen=True)
class TrackerConfig:
    """Panel tracker settings.

    Attributes:
        window_px: Side of the optical-flow window, pixels (odd).
        pyramid_levels: Pyramid levels above the full image.
        max_fb_error_px: Largest forward-backward error of a followed point, pixels.
        min_points: A track with fewer inliers than this fails (a full localisation is due).
        max_points: Follow at most this many points, spread over the image.
    """

    window_px: int = 21
    pyramid_levels: int = 3
    max_fb_error_px: float = 0.5
    min_points: int = 30
    max_points: int = 400

    def __post_init__(self) -> None:
        if self.window_px < 5 or self.window_px % 2 == 0:
            raise TrackerConfigError(
                f"TrackerConfig.window_px: expected an odd number >= 5, got {self.window_px}"
            )
        if self.pyramid_levels < 0:
            raise TrackerConfigError(
                f"TrackerConfig.pyramid_levels: expected >= 0, got {self.pyramid_levels}"
            )
        if not self.max_fb_error_px > 0:
            raise TrackerConfigError(
                f"TrackerConfig.max_fb_error_px: expected > 0, got {self.max_fb_error_px}"
            )
        if self.min_points < 6 or self.max_points < self.min_points:
            raise TrackerConfigError(
                "TrackerConfig: expected 6 <= min_points <= max_points, got "
                f"{self.min_points} and {self.max_points}"
            )


class PanelTracker:
    """Follows the panel's map points in the left camera from one image to the next.

    Args:
        calib: The calibrated rig.
        panel_map: The map built from the panel CAD.
        robot: The kinematic model the controller knows.
        config: Tracker settings.
        localiser_config: The pose thresholds and the base uncertainty test, shared with the
            full localisation.
    """

    def __init__(
        self,
        calib: StereoCalibration,
        panel_map: PanelMap,
        robot: RobotDescription,
        config: TrackerConfig | None = None,
        localiser_config: LocaliserConfig | None = None,
    ) -> None:
        self.calib = calib
        self.map = panel_map
        self.robot = robot
        self.config = config or TrackerConfig()
        self.localiser_config = localiser_config or LocaliserConfig()
        self._gray: np.ndarray | None = None
        self._points = TrackPoints.empty()

    @property
    def active(self) -> bool:
        """There are points to follow (``start`` was called and the last track held)."""
        return self._gray is not None and len(self._points) >= self.config.min_points

    @property
    def n_points(self) -> int:
        """Points being followed."""
        return len(self._points)

    def reset(self) -> None:
        """Forget the points: the next fix must be a full localisation."""
        self._gray, self._points = None, TrackPoints.empty()

    def start(self, left: np.ndarray, points: TrackPoints) -> None:
        """Follow these points from this image on.

        Args:
            left: The left image of a full localisation, (H, W, 3) uint8 RGB.
            points: Its inlier matches (``Localisation.track``).
        """
        size = (self.calib.left.width_px, self.calib.left.height_px)
        gray = _gray(check_image(left, "left", size))
        pts = points
        if len(pts) > self.config.max_points:
            pts = _spread(pts, self.config.max_points, size)
        self._gray, self._points = gray, pts

    def track(
        self,
        left: np.ndarray,
        q: np.ndarray,
        prior_T_panel_base: np.ndarray,
        p_check_panel: np.ndarray | None = None,
    ) -> Localisation:
        """Estimate the base pose from the next left image.

        Args:
            left: Left image, (H, W, 3) uint8 RGB, of the calibrated size.
            q: Joint encoder readings when it was taken, (6,), radians.
            prior_T_panel_base: The current base estimate, (4, 4): it predicts where the
                points have gone.
            p_check_panel: A working point, (3,), metres, panel frame, for the uncertainty test
                (as in ``Localiser.localise``).

        Returns:
            The estimate, or a failure with its reason (the tracker then needs a ``start``).

        Raises:
            ImageInputError: For an image of the wrong size, type, or blank.
            KinematicsInputError: For a mis-shaped or non-finite ``q``.
        """
        cfg, lcfg = self.config, self.localiser_config
        size = (self.calib.left.width_px, self.calib.left.height_px)
        gray = _gray(check_image(left, "left", size))
        q = as_joints(q, "q")
        t0 = time.perf_counter()
        if not self.active:
            return self._fail(PoseStatus.TOO_FEW_MATCHES, len(self._points), (t0, t0, t0))
        pts = self._points
        T_base_left = fk(q, self.robot) @ self.calib.T_flange_left
        T_pred = np.linalg.inv(T_base_left) @ np.linalg.inv(prior_T_panel_base)
        P = self.map.points_panel[pts.map_index]
        rvec, _ = cv2.Rodrigues(T_pred[:3, :3])
        guess, _ = cv2.projectPoints(P, rvec, T_pred[:3, 3], self.calib.left.K,
                                     self.calib.dist_left)  # fmt: skip
        lk = dict(
            winSize=(cfg.window_px, cfg.window_px), maxLevel=cfg.pyramid_levels,
            criteria=(cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 30, 0.01),
            flags=cv2.OPTFLOW_USE_INITIAL_FLOW,
        )  # fmt: skip
        guess = guess.astype(np.float32)
        # The points lie on the face: the last image, warped by the plane's homography onto the
        # predicted view, looks like the new one even where the camera turned (a valve turn
        # rolls it tens of degrees between images, which square windows cannot follow).
        last = pts.uv_px.reshape(-1, 1, 2).astype(np.float32)
        H, _ = cv2.findHomography(last, guess)
        if H is None:
            return self._fail(PoseStatus.TOO_FEW_MATCHES, len(pts), (t0, t0, t0))
        prev_gray = cv2.warpPerspective(self._gray, H, size, flags=cv2.INTER_LINEAR)
        prev = cv2.perspectiveTransform(last, H)
        nxt, st, _ = cv2.calcOpticalFlowPyrLK(prev_gray, gray, prev, guess.copy(), **lk)
        back, st_b, _ = cv2.calcOpticalFlowPyrLK(gray, prev_gray, nxt, prev.copy(), **lk)
        fb = np.linalg.norm((back - prev).reshape(-1, 2), axis=1)
        w, h = size
        uv = nxt.reshape(-1, 2)
        ok = (
            (st.ravel() == 1) & (st_b.ravel() == 1) & (fb < cfg.max_fb_error_px)
            & (uv[:, 0] >= 0) & (uv[:, 0] < w) & (uv[:, 1] >= 0) & (uv[:, 1] < h)
        )  # fmt: skip
        t1 = time.perf_counter()
        uv_ok, idx_ok = uv[ok].astype(float), pts.map_index[ok]
        panel = estimate_panel_pose(
            undistort_px(uv_ok, self.calib, "left"), self.map.points_panel[idx_ok],
            np.zeros((0, 2)), np.zeros((0, 3)), self.calib, lcfg.pose, T_pred,
        )  # fmt: skip
        inliers = (
            inlier_track(panel.T_left_panel, uv_ok, idx_ok, self.map, self.calib, lcfg.pose)
            if panel.status in (PoseStatus.OK, PoseStatus.COVARIANCE_TOO_LARGE)
            else TrackPoints.empty()
        )
        if len(inliers) < cfg.min_points:
            return self._fail(PoseStatus.TOO_FEW_INLIERS, int(ok.sum()), (t0, t1, t1), panel)
        judged_at_point = (
            p_check_panel is not None and panel.status is PoseStatus.COVARIANCE_TOO_LARGE
        )
        if not (panel.ok or judged_at_point):
            return self._fail(panel.status, int(ok.sum()), (t0, t1, t1), panel)
        status, T_panel_base, cov_base, sigma = base_from_panel(
            panel, T_base_left, p_check_panel, lcfg.max_sigma_base_m
        )
        t2 = time.perf_counter()
        self._gray, self._points = gray, inliers
        return Localisation(
            status, T_panel_base, cov_base, panel, (len(pts), 0), (int(ok.sum()), 0), 0,
            stage_timings((t0, t0, t1, t2)), inliers, sigma,
        )  # fmt: skip

    def _fail(self, status, n_followed, times, panel: PanelPose | None = None) -> Localisation:
        self.reset()
        return Localisation(
            status, np.full((4, 4), np.nan), np.full((6, 6), np.nan),
            panel or PanelPose.failure(status), (n_followed, 0), (n_followed, 0), 0,
            stage_timings((times[0], *times)),
        )  # fmt: skip


def _gray(rgb: np.ndarray) -> np.ndarray:
    return cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY) if rgb.ndim == 3 else rgb


def _spread(points: TrackPoints, n: int, size: tuple[int, int]) -> TrackPoints:
    """At most ``n`` of the points, spread over the image: one per cell of a grid first."""
    cells = max(1, int(np.sqrt(n)))
    w, h = size
    cx = np.minimum((points.uv_px[:, 0] / w * cells).astype(int), cells - 1)
    cy = np.minimum((points.uv_px[:, 1] / h * cells).astype(int), cells - 1)
    cell = cy * cells + cx
    # Rank of each point within its cell, in the given order; take rank 0 of all cells first.
    order = np.lexsort((np.arange(len(cell)), cell))
    rank = np.empty(len(cell), dtype=int)
    starts = np.r_[0, np.flatnonzero(np.diff(cell[order])) + 1]
    counts = np.diff(np.r_[starts, len(cell)])
    rank[order] = np.arange(len(cell)) - np.repeat(starts, counts)
    keep = np.sort(np.lexsort((np.arange(len(cell)), rank))[:n])
    return TrackPoints(points.uv_px[keep], points.map_index[keep])
