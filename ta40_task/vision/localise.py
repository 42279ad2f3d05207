"""Base localisation from one stereo pair: where is the arm's base relative to the panel?

Inputs are what a real system has: the two images, the joint encoder readings, the nominal (or
calibrated) kinematic model, the calibrated rig, and the panel map built from the panel CAD.

Pipeline:
1. SIFT in both images (RootSIFT descriptors).
2. Matches to the panel map in the left image (ratio test), and left-right matches (ratio test
   and the epipolar constraint from the calibrated rig), which pass them to the right image.
3. A robust pose of the panel in the left camera (PnP RANSAC, or rigid 3-D RANSAC on
   triangulated points); guided matching in both images around the projected map; a refinement
   over both images with a robust loss.
4. The base: ``T_panel_base = inv(T_left_panel) inv(fk(q) T_flange_left)``, with the pose
   covariance carried through.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Sequence

import cv2
import numpy as np
from scipy.spatial import cKDTree

from ta40_task.errors import TA40Error
from ta40_task.kinematics import RobotDescription, fk
from ta40_task.kinematics._arrays import as_joints
from ta40_task.kinematics.se3 import pose_from_vector, vector_from_pose
from ta40_task.vision.features import (
    DescriptorIndex,
    FeatureParams,
    Features,
    check_image,
    detect,
    detect_pair,
    stereo_match,
    undistort_px,
)
from ta40_task.vision.panel_map import PanelMap
from ta40_task.vision.pose import (
    PanelPose,
    PoseInit,
    PoseParams,
    PoseStatus,
    estimate_panel_pose,
    rigid_ransac,
)
from ta40_task.vision.rig import StereoCalibration


class LocaliserConfigError(TA40Error, ValueError):
    """A localiser setting out of its range."""


@dataclasses.dataclass(frozen=True)
class LocaliserConfig:
    """Localiser settings.

    Attributes:
        features: SIFT and matching.
        pose: Robust estimation and acceptance thresholds.
        init: How the initial pose is found.
        min_features: Fewer keypoints than this in both images together fail.
        max_sigma_base_m: Largest accepted 1-sigma uncertainty of the base position, metres.
        guided_radius_px: After the first pose, keypoints within this of a projected map point
            are matched to it (0 turns guided matching off).
        guided_max_distance: Largest descriptor distance of a guided match (unit-norm RootSIFT).
        guided_max_matches: Keep at most this many guided matches per image, the closest first:
            beyond a few hundred well spread points the pose gains little and costs time.
        prior_radius_px: Search radius around the map points a prior estimate projects.
        prior_min_inliers: A pose found from a prior with fewer inliers than this (both images
            together) is checked against a search of the whole map, and the one with more
            inliers kept: from a prior further off than ``prior_radius_px``, the candidates
            near where it projects can still agree on a pose close to the prior, with tens of
            inliers where the right pose has hundreds, and the innovation gate, which compares
            a fix with that same prior, would pass it.
        guided_passes: Most rounds of guided matching and refinement.
        guided_converged_px: Guided matching stops once a round moves the matched map points
            by less than this in the left image, pixels.
    """

    features: FeatureParams = dataclasses.field(default_factory=FeatureParams)
    pose: PoseParams = dataclasses.field(default_factory=PoseParams)
    init: PoseInit = PoseInit.PNP
    min_features: int = 100
    max_sigma_base_m: float = 0.004
    guided_radius_px: float = 4.0
    guided_max_distance: float = 0.45
    guided_max_matches: int = 700
    prior_radius_px: float = 60.0
    prior_min_inliers: int = 400
    guided_passes: int = 3
    guided_converged_px: float = 0.5

    def __post_init__(self) -> None:
        if (self.min_features < 0 or self.prior_min_inliers < 0 or self.guided_max_matches < 1
                or self.guided_passes < 1):  # fmt: skip
            raise LocaliserConfigError(
                "LocaliserConfig: min_features and prior_min_inliers must be >= 0, "
                "guided_max_matches and guided_passes >= 1"
            )
        for name in ("max_sigma_base_m", "guided_max_distance", "prior_radius_px",
                     "guided_converged_px"):  # fmt: skip
            value = getattr(self, name)
            if not value > 0:
                raise LocaliserConfigError(f"LocaliserConfig.{name}: expected > 0, got {value}")
        if not self.guided_radius_px >= 0:
            raise LocaliserConfigError(
                f"LocaliserConfig.guided_radius_px: expected >= 0, got {self.guided_radius_px}"
            )


@dataclasses.dataclass(frozen=True)
class TrackPoints:
    """Image points of the panel map in one (left) image.

    Attributes:
        uv_px: Pixel positions as imaged (distorted), (N, 2), float32.
        map_index: The map point of each, (N,), int.
    """

    uv_px: np.ndarray
    map_index: np.ndarray

    def __len__(self) -> int:
        return len(self.map_index)

    @classmethod
    def empty(cls) -> TrackPoints:
        return cls(np.zeros((0, 2), np.float32), np.zeros(0, dtype=int))


@dataclasses.dataclass(frozen=True)
class Localisation:
    """A base pose estimate, or a failure with its reason.

    Attributes:
        status: OK or why it failed.
        T_panel_base: Estimated pose of the base (DH frame 0) in the panel frame, (4, 4), metres
            (NaN on failure).
        covariance_base: Covariance of the base pose as (rotation vector rad, position m) in the
            panel frame, (6, 6).
        panel: The panel pose in the left camera.
        features: Keypoints in the (left, right) images.
        map_matches: Matches to the map in the (left, right) images.
        stereo_matches: Left-right matches.
        timings_ms: Time spent in ``features``, ``matching``, ``estimation`` and ``total``.
        track: The left image's inlier matches to the map, for ``PanelTracker.start``.
        sigma_check_m: Largest 1-sigma position uncertainty of the tested point (the working
            point, or the base origin), metres.
    """

    status: PoseStatus
    T_panel_base: np.ndarray
    covariance_base: np.ndarray
    panel: PanelPose
    features: tuple[int, int]
    map_matches: tuple[int, int]
    stereo_matches: int
    timings_ms: dict[str, float]
    track: TrackPoints = dataclasses.field(default_factory=lambda: TrackPoints.empty())
    sigma_check_m: float = math.nan

    @property
    def ok(self) -> bool:
        return self.status is PoseStatus.OK

    @property
    def reason(self) -> str:
        return self.status.value

    @property
    def sigma_base_pos_m(self) -> float:
        """Largest 1-sigma position uncertainty of the base, metres."""
        c = self.covariance_base[3:, 3:]
        return (
            math.sqrt(max(np.linalg.eigvalsh(c).max(), 0.0)) if np.all(np.isfinite(c)) else math.inf
        )


FUSED_MIN_INLIERS = 8
"""Least PnP inliers of one view's hypothesis when several weak views are fused."""
FUSED_RANSAC_PX = 4.0
"""That PnP's inlier threshold, pixels."""
FUSED_AGREE_PX = 12.0
"""A view's match agrees with a hypothesis within this, pixels: wider than a fix's own
threshold, as the base drifts a few millimetres between survey views."""
FUSED_MIN_VIEW_INLIERS = 5
"""A view agrees with a hypothesis when this many of its matches do."""
GUIDED_NEIGHBOURS = 8
"""Projected map points compared with each keypoint in guided matching."""
GUIDED_NEIGHBOURS_WIDE = 48
"""Likewise for the wide search around a prior estimate."""


class Localiser:
    """Localises the arm's base against a panel map.

    Args:
        calib: The calibrated rig (from the calibration file).
        panel_map: The map built from the panel CAD.
        robot: The kinematic model the controller knows.
        config: Settings.
    """

    def __init__(
        self,
        calib: StereoCalibration,
        panel_map: PanelMap,
        robot: RobotDescription,
        config: LocaliserConfig | None = None,
    ) -> None:
        self.calib = calib
        self.map = panel_map
        self.robot = robot
        self.config = config or LocaliserConfig()
        self._index = DescriptorIndex(panel_map.descriptors)
        # First calls into SIFT and FLANN pay one-off set-up costs: pay them here, not in a survey.
        warm = np.random.default_rng(0).integers(0, 255, (64, 64), dtype=np.uint8)
        self._index.match(detect(warm, self.config.features).descriptors, 0.8)

    def localise(
        self,
        left: np.ndarray,
        right: np.ndarray,
        q: np.ndarray,
        rng: np.random.Generator | None = None,
        p_check_panel: np.ndarray | None = None,
        prior_T_panel_base: np.ndarray | None = None,
    ) -> Localisation:
        """Estimate the base pose from a stereo pair taken at encoder reading ``q``.

        Args:
            left: Left image, (H, W, 3) uint8 RGB, of the calibrated size.
            right: Right image, likewise.
            q: Joint encoder readings when the pair was taken, (6,), radians.
            rng: Samples for the rigid 3-D RANSAC (``PoseInit.RIGID_3D`` only).
            p_check_panel: A working point, (3,), metres, panel frame: the uncertainty test
                (``max_sigma_base_m``) is then on where the estimate puts this point in the
                base frame, not on the base origin. Close to the panel the view is small and
                the base's rotation poorly known, but a point near the view is still well placed.
            prior_T_panel_base: A recent estimate, (4, 4): matching starts from the map points
                it projects (within ``prior_radius_px``) instead of a search of the whole map;
                faster, and robust when little of the panel is in view. A pose found so with
                fewer than ``prior_min_inliers`` inliers, or none, is checked against a search
                of the whole map.

        Returns:
            The estimate, or a failure with its reason; never a silent wrong pose when the
            evidence is weak (see ``LocaliserConfig``).

        Raises:
            ImageInputError: For images of the wrong size, type, or blank.
            KinematicsInputError: For a mis-shaped or non-finite ``q``.
        """
        cfg = self.config
        size = (self.calib.left.width_px, self.calib.left.height_px)
        left = check_image(left, "left", size)
        right = check_image(right, "right", size)
        q = as_joints(q, "q")
        t0 = time.perf_counter()
        fl, fr = detect_pair(left, right, cfg.features)
        t1 = time.perf_counter()
        if len(fl) + len(fr) < cfg.min_features:
            return self._fail(PoseStatus.TOO_FEW_FEATURES, fl, fr, (0, 0), 0, (t0, t1, t1, t1))
        T_base_left = fk(q, self.robot) @ self.calib.T_flange_left
        if prior_T_panel_base is not None:
            T_prior = np.linalg.inv(T_base_left) @ np.linalg.inv(prior_T_panel_base)
            r = cfg.prior_radius_px
            gl = self._guided(fl, T_prior, "left", r)
            gr = self._guided(fr, self.calib.T_right_left @ T_prior, "right", r)
            counts = (len(gl[0]), len(gr[0]))
            t2 = time.perf_counter()
            # RANSAC over the candidates: the prior only narrows the search, it is not a start.
            panel = estimate_panel_pose(
                undistort_px(fl.uv_px[gl[0]], self.calib, "left"), self.map.points_panel[gl[1]],
                undistort_px(fr.uv_px[gr[0]], self.calib, "right"), self.map.points_panel[gr[1]],
                self.calib, cfg.pose,
            )  # fmt: skip
            guided = self._finish(panel, fl, fr, counts, 0, T_base_left, p_check_panel,
                                  (t0, t1, t2))  # fmt: skip
            if guided.ok and _inliers(guided) >= cfg.prior_min_inliers:
                return guided
            # A prior too far off, or a pose few points support: search the whole map as well.
            whole = self._localise_whole(fl, fr, T_base_left, p_check_panel, rng, t0, t1)
            if guided.ok and (not whole.ok or _inliers(whole) <= _inliers(guided)):
                return guided
            return whole
        return self._localise_whole(fl, fr, T_base_left, p_check_panel, rng, t0, t1)

    def _localise_whole(self, fl, fr, T_base_left, p_check_panel, rng, t0, t1) -> Localisation:
        """``localise``'s search of the whole map, from the images' features ``fl``, ``fr``."""
        cfg = self.config
        ratio = cfg.features.ratio
        il, ml = self._index.match(fl.descriptors, ratio)
        # PnP needs the left image's map matches only: guided matching then finds the matches
        # in both images. The rigid 3-D start triangulates, so it needs left-right pairs too.
        ir = mr = np.zeros(0, dtype=int)
        T_init, n_stereo = None, 0
        if cfg.init is PoseInit.RIGID_3D:
            sl, sr = stereo_match(fl, fr, self.calib, cfg.features)
            n_stereo = len(sl)
            left_map = dict(zip(il.tolist(), ml.tolist(), strict=True))
            T_init = self._rigid_init(fl, fr, sl, sr, left_map, rng)
        t2 = time.perf_counter()
        uv_l = undistort_px(fl.uv_px[il], self.calib, "left")
        uv_r = undistort_px(fr.uv_px[ir], self.calib, "right")
        P_l, P_r = self.map.points_panel[ml], self.map.points_panel[mr]
        panel = estimate_panel_pose(uv_l, P_l, uv_r, P_r, self.calib, cfg.pose, T_init)
        return self._finish(panel, fl, fr, (len(il), len(ir)), n_stereo, T_base_left,
                            p_check_panel, (t0, t1, t2))  # fmt: skip

    def _finish(self, panel, fl, fr, counts, n_stereo, T_base_left, p_check_panel, times):
        """Guided matching from a first panel pose, the final fit, and the base estimate with
        its uncertainty test."""
        cfg = self.config
        t0, t1, t2 = times
        gl = None
        # A first pose that is only too uncertain still aims the guided matching well.
        if (
            panel.status in (PoseStatus.OK, PoseStatus.COVARIANCE_TOO_LARGE)
            and cfg.guided_radius_px > 0
        ):
            # Guided matching: with the pose known, every keypoint near a projected map point
            # with a close descriptor is a match, far more than the ratio test lets through.
            # A first pose a degree off finds matches only where it projects well, and the fit
            # to them can stay biased: match again from the new pose until it stops moving.
            for _ in range(cfg.guided_passes):
                T_from = panel.T_left_panel
                gl = self._guided(fl, T_from, "left")
                gr = self._guided(fr, self.calib.T_right_left @ T_from, "right")
                refined = estimate_panel_pose(
                    undistort_px(fl.uv_px[gl[0]], self.calib, "left"),
                    self.map.points_panel[gl[1]],
                    undistort_px(fr.uv_px[gr[0]], self.calib, "right"),
                    self.map.points_panel[gr[1]],
                    self.calib, cfg.pose, T_from,
                )  # fmt: skip
                panel = refined
                if panel.status not in (PoseStatus.OK, PoseStatus.COVARIANCE_TOO_LARGE) or (
                    self._shift_px(T_from, panel.T_left_panel, self.map.points_panel[gl[1]])
                    <= cfg.guided_converged_px
                ):
                    break
        t3 = time.perf_counter()
        # With a working point, the panel pose's own uncertainty is not the test: the point is.
        judged_at_point = (
            p_check_panel is not None and panel.status is PoseStatus.COVARIANCE_TOO_LARGE
        )
        if not (panel.ok or judged_at_point):
            return self._fail(panel.status, fl, fr, counts, n_stereo, (t0, t1, t2, t3), panel)
        status, T_panel_base, cov_base, sigma = base_from_panel(
            panel, T_base_left, p_check_panel, cfg.max_sigma_base_m
        )
        # The left image's inlier matches, for a tracker to follow from here.
        track = (
            TrackPoints.empty() if gl is None
            else inlier_track(panel.T_left_panel, fl.uv_px[gl[0]], gl[1], self.map, self.calib,
                              cfg.pose)
        )  # fmt: skip
        t4 = time.perf_counter()
        return Localisation(
            status, T_panel_base, cov_base, panel, (len(fl), len(fr)), counts, n_stereo,
            stage_timings((t0, t1, t2, t4)), track, sigma,
        )  # fmt: skip

    def localise_views(
        self,
        views: Sequence[tuple[np.ndarray, np.ndarray, np.ndarray]],
        p_check_panel: np.ndarray | None = None,
    ) -> Localisation:
        """Localise from several weak views of one survey, none of which localised alone.

        In turbid water or on a plain face a view may hold too few distinctive features for a
        search of the whole map, though a pose known to a few centimetres would let guided
        matching find a hundred. So the views are fused: each view's left-image matches to
        the map (ratio test) give a base hypothesis by PnP RANSAC with relaxed thresholds
        (``FUSED_MIN_INLIERS``); the encoders put every view's matches in the base frame, so
        each hypothesis is scored by the matches of all views it reprojects within
        ``FUSED_AGREE_PX``. The best one, if at least two views agree with it, seeds a
        localisation of each view around it (``prior_T_panel_base``), newest first, with the
        usual thresholds: a fused hypothesis is never returned as a fix on its own.

        Args:
            views: ``(left, right, q)`` of each view: images (H, W, 3) uint8 RGB and the
                encoder readings (6,), radians, at the capture; oldest first.
            p_check_panel: As for ``localise``.

        Returns:
            The first view's localisation that passes, or a failure (``TOO_FEW_MATCHES`` when
            no hypothesis has the views' agreement).
        """
        t0 = time.perf_counter()
        K = self.calib.left.K
        obs = []
        for left, _right, q in views:
            left = check_image(left, "left", (self.calib.left.width_px, self.calib.left.height_px))
            fl = detect(left, self.config.features)
            il, ml = self._index.match(fl.descriptors, self.config.features.ratio)
            uv = undistort_px(fl.uv_px[il], self.calib, "left")
            T_base_left = fk(as_joints(q, "q"), self.robot) @ self.calib.T_flange_left
            obs.append((uv, self.map.points_panel[ml], T_base_left))
        hypotheses = []
        for uv, P, T_base_left in obs:
            if len(uv) < FUSED_MIN_INLIERS:
                continue
            ok, rvec, tvec, inl = cv2.solvePnPRansac(
                P.astype(np.float64), uv.astype(np.float64), K, None, iterationsCount=1000,
                reprojectionError=FUSED_RANSAC_PX, flags=cv2.SOLVEPNP_EPNP,
            )  # fmt: skip
            if not ok or inl is None or len(inl) < FUSED_MIN_INLIERS:
                continue
            T_left_panel = np.eye(4)
            T_left_panel[:3, :3] = cv2.Rodrigues(rvec)[0]
            T_left_panel[:3, 3] = tvec.ravel()
            hypotheses.append(np.linalg.inv(T_left_panel) @ np.linalg.inv(T_base_left))
        best, best_votes = None, (0, 0)
        for T_panel_base in hypotheses:
            views_agreeing, inliers = 0, 0
            for uv, P, T_base_left in obs:
                if len(uv) == 0:
                    continue
                T_lp = np.linalg.inv(T_base_left) @ np.linalg.inv(T_panel_base)
                X = P @ T_lp[:3, :3].T + T_lp[:3, 3]
                front = X[:, 2] > 0.05
                err = np.full(len(uv), np.inf)
                err[front] = np.linalg.norm(self.calib.left.project(X[front]) - uv[front], axis=1)
                n = int(np.sum(err < FUSED_AGREE_PX))
                inliers += n
                views_agreeing += n >= FUSED_MIN_VIEW_INLIERS
            if (views_agreeing, inliers) > best_votes:
                best, best_votes = T_panel_base, (views_agreeing, inliers)
        if best is None or best_votes[0] < 2:
            t1 = time.perf_counter()
            empty = Features(np.zeros((0, 2)), np.zeros(0), np.zeros((0, 128), np.float32))
            n = sum(len(o[0]) for o in obs)
            return self._fail(PoseStatus.TOO_FEW_MATCHES, empty, empty, (n, 0), 0,
                              (t0, t1, t1, t1))  # fmt: skip
        res = None
        for left, right, q in reversed(views):
            res = self.localise(left, right, q, p_check_panel=p_check_panel,
                                prior_T_panel_base=best)  # fmt: skip
            if res.ok:
                break
        assert res is not None
        return res

    def left_matches(self, left: np.ndarray, T_left_panel: np.ndarray) -> TrackPoints:
        """The left image's features matched to the map around where a known panel pose
        projects it (guided matching only, no search): new points for a tracker.

        Args:
            left: Left image, (H, W, 3) uint8 RGB, of the calibrated size.
            T_left_panel: The panel in the left camera when it was taken, (4, 4), metres
                (from a track: good to a fraction of a pixel).

        Returns:
            The matches the pose reprojects within the inlier threshold.

        Raises:
            ImageInputError: For an image of the wrong size, type, or blank.
        """
        size = (self.calib.left.width_px, self.calib.left.height_px)
        fl = detect(check_image(left, "left", size), self.config.features)
        gl = self._guided(fl, T_left_panel, "left")
        return inlier_track(T_left_panel, fl.uv_px[gl[0]], gl[1], self.map, self.calib,
                            self.config.pose)  # fmt: skip

    def _shift_px(self, T_a: np.ndarray, T_b: np.ndarray, P_panel: np.ndarray) -> float:
        """Largest left-image shift of the panel points ``P_panel`` (N, 3) between two poses of
        the panel in the left camera, pixels."""
        if len(P_panel) == 0:
            return 0.0
        uv_a, uv_b = (self.calib.left.project(P_panel @ T[:3, :3].T + T[:3, 3]) for T in (T_a, T_b))
        return float(np.max(np.linalg.norm(uv_a - uv_b, axis=1)))

    def _guided(
        self, feats: Features, T_cam_panel: np.ndarray, side: str, radius_px: float | None = None
    ):
        cam = self.calib.left if side == "left" else self.calib.right
        P = self.map.points_panel @ T_cam_panel[:3, :3].T + T_cam_panel[:3, 3]
        front = P[:, 2] > 0.05
        uv = np.column_stack(
            [cam.fx * P[:, 0] / P[:, 2] + cam.cx, cam.fy * P[:, 1] / P[:, 2] + cam.cy]
        )
        idx_map = np.flatnonzero(front & (uv[:, 0] > -5) & (uv[:, 0] < cam.width_px + 5)
                                 & (uv[:, 1] > -5) & (uv[:, 1] < cam.height_px + 5))  # fmt: skip
        if idx_map.size == 0 or len(feats) == 0:
            return np.zeros(0, int), np.zeros(0, int)
        # Built afresh for every pose: the unbalanced tree builds twice as fast, queries as fast.
        tree = cKDTree(uv[idx_map], leafsize=32, balanced_tree=False, compact_nodes=False)
        kp = undistort_px(feats.uv_px, self.calib, side)
        r = self.config.guided_radius_px if radius_px is None else radius_px
        # The nearest projected points within the radius (a wide search keeps more of them).
        k_near = GUIDED_NEIGHBOURS_WIDE if r > self.config.guided_radius_px else GUIDED_NEIGHBOURS
        k_near = min(k_near, idx_map.size)
        _, near = tree.query(kp, k=k_near, distance_upper_bound=r)
        near = near.reshape(len(kp), k_near)
        # Only the (keypoint, map point) pairs within the radius: a few per keypoint at most.
        ki, slot = np.nonzero(near < idx_map.size)
        mi = idx_map[near[ki, slot]]
        d = np.sqrt(_pair_sq_distances(self.map.descriptors, mi, feats.descriptors, ki))
        pick = _first_minimum_per_run(ki, d)  # the closest map point of each keypoint
        best_d = np.full(len(kp), np.inf)
        best_m = np.zeros(len(kp), dtype=int)
        best_d[ki[pick]] = d[pick]
        best_m[ki[pick]] = mi[pick]
        qi_a = np.flatnonzero(best_d < self.config.guided_max_distance)
        mi_a = best_m[qi_a]
        if len(qi_a) > self.config.guided_max_matches:  # the closest descriptors carry the fit
            keep = np.argsort(best_d[qi_a], kind="stable")[: self.config.guided_max_matches]
            qi_a, mi_a = qi_a[keep], mi_a[keep]
        return qi_a, mi_a

    def _rigid_init(self, fl: Features, fr: Features, sl, sr, left_map, rng):
        from ta40_task.vision.triangulation import TriangulationMethod, triangulate

        pairs = [(a, b, left_map[a]) for a, b in zip(sl.tolist(), sr.tolist(), strict=True)
                 if a in left_map]  # fmt: skip
        if len(pairs) < 6:
            return None
        a, b, m = (np.array(v) for v in zip(*pairs, strict=True))
        tri = triangulate(fl.uv_px[a], fr.uv_px[b], self.calib, TriangulationMethod.OPTIMAL)
        ok = tri.valid
        gen = rng if rng is not None else np.random.default_rng(0)
        T_panel_left, inl = rigid_ransac(tri.points_left[ok], self.map.points_panel[m][ok],
                                         0.02, 300, gen)  # fmt: skip
        if inl.sum() < 6:
            return None
        return np.linalg.inv(T_panel_left)

    def _fail(self, status, fl, fr, counts, n_stereo, times, panel=None) -> Localisation:
        nan = np.full((4, 4), np.nan)
        return Localisation(
            status, nan, np.full((6, 6), np.nan), panel or PanelPose.failure(status),
            (len(fl), len(fr)), counts, n_stereo, stage_timings(times),
        )  # fmt: skip


def _inliers(fix: Localisation) -> int:
    """A localisation's inlier matches, both images together."""
    return fix.panel.inliers_left + fix.panel.inliers_right


def _first_minimum_per_run(key: np.ndarray, d: np.ndarray) -> np.ndarray:
    """Index of the smallest ``d`` in each run of equal ``key``, the first of ties: what the
    first of each key after ``np.lexsort((d, key))`` is, in linear time.

    Args:
        key: Non-decreasing keys (N,), int (``np.nonzero`` row indices are).
        d: Values (N,), not NaN.

    Returns:
        One index per run, in key order, (R,) int.
    """
    if len(key) == 0:
        return np.zeros(0, dtype=int)
    starts = np.flatnonzero(np.r_[True, key[1:] != key[:-1]])
    run = np.repeat(np.arange(len(starts)), np.diff(np.r_[starts, len(key)]))
    at_min = np.flatnonzero(d == np.minimum.reduceat(d, starts)[run])
    return at_min[np.r_[True, run[at_min][1:] != run[at_min][:-1]]]


PAIR_CHUNK = 2048
"""Descriptor pairs compared at a time: a wide prior search compares up to 70 000, whose
differences at once were 37 MB of fresh memory (page faults) and a pass out of cache."""


def _pair_sq_distances(
    desc_a: np.ndarray, ia: np.ndarray, desc_b: np.ndarray, ib: np.ndarray
) -> np.ndarray:
    """Squared distances ``|desc_a[ia] - desc_b[ib]|^2`` of paired rows, (N,), in chunks of
    ``PAIR_CHUNK`` pairs through one buffer: the same bits as all pairs at once.

    Args:
        desc_a: Descriptors, (Na, D) (float32 for SIFT).
        ia: Rows of ``desc_a``, (N,) int.
        desc_b: Descriptors, (Nb, D), of the same kind.
        ib: Rows of ``desc_b``, (N,) int.
    """
    dtype = np.result_type(desc_a, desc_b)
    out = np.empty(len(ia), dtype)
    buf = np.empty((min(PAIR_CHUNK, len(ia)), desc_a.shape[1]), dtype)
    for s in range(0, len(ia), PAIR_CHUNK):
        e = min(s + PAIR_CHUNK, len(ia))
        b = buf[: e - s]
        np.take(desc_a, ia[s:e], axis=0, out=b)
        b -= desc_b[ib[s:e]]
        out[s:e] = np.einsum("nd,nd->n", b, b)
    return out


def base_from_panel(
    panel: PanelPose,
    T_base_left: np.ndarray,
    p_check_panel: np.ndarray | None,
    max_sigma_m: float,
) -> tuple[PoseStatus, np.ndarray, np.ndarray, float]:
    """The base pose from the panel's pose in the left camera, with its covariance and the
    uncertainty test.

    Args:
        panel: The panel pose in the left camera (OK, or only too uncertain).
        T_base_left: The left camera in the base frame at the capture, from the encoders, (4, 4).
        p_check_panel: A working point, (3,), metres, panel frame, on which the uncertainty test
            is made instead of the base origin; or None.
        max_sigma_m: Largest accepted 1-sigma position uncertainty of the tested point, metres.

    Returns:
        ``(status, T_panel_base (4, 4) or NaN, covariance (6, 6) of (rotation vector rad,
        position m) of the base in the panel frame, the tested point's largest 1-sigma
        position uncertainty in metres)``.
    """
    x0 = vector_from_pose(panel.T_left_panel)

    def base_vec(x: np.ndarray) -> np.ndarray:
        return vector_from_pose(np.linalg.inv(pose_from_vector(x)) @ np.linalg.inv(T_base_left))

    J = np.empty((6, 6))
    for k in range(6):
        h = np.zeros(6)
        h[k] = 1e-6
        J[:, k] = (base_vec(x0 + h) - base_vec(x0 - h)) / 2e-6
    cov_base = J @ panel.covariance @ J.T
    T_panel_base = np.linalg.inv(panel.T_left_panel) @ np.linalg.inv(T_base_left)
    if p_check_panel is None:
        cov_check = cov_base[3:, 3:]
    else:
        p = np.append(np.asarray(p_check_panel, dtype=float), 1.0)
        Jp = np.empty((3, 6))
        for k in range(6):
            h = np.zeros(6)
            h[k] = 1e-6
            Jp[:, k] = (
                (T_base_left @ pose_from_vector(x0 + h) @ p)[:3]
                - (T_base_left @ pose_from_vector(x0 - h) @ p)[:3]
            ) / 2e-6
        cov_check = Jp @ panel.covariance @ Jp.T
    sigma = math.sqrt(max(np.linalg.eigvalsh(cov_check).max(), 0.0))
    if not sigma <= max_sigma_m:
        return PoseStatus.COVARIANCE_TOO_LARGE, np.full((4, 4), np.nan), cov_base, sigma
    return PoseStatus.OK, T_panel_base, cov_base, sigma


def inlier_track(
    T_left_panel: np.ndarray,
    uv_px: np.ndarray,
    map_index: np.ndarray,
    panel_map: PanelMap,
    calib: StereoCalibration,
    params: PoseParams,
) -> TrackPoints:
    """The left-image matches that a panel pose reprojects within the inlier threshold.

    Args:
        T_left_panel: The panel in the left camera, (4, 4), metres (NaN gives none).
        uv_px: Matched pixels as imaged (distorted), (N, 2).
        map_index: Their map points, (N,).
        panel_map: The map.
        calib: The rig.
        params: Its ``inlier_px`` is the threshold.
    """
    if not np.all(np.isfinite(T_left_panel)) or len(map_index) == 0:
        return TrackPoints.empty()
    T = T_left_panel
    uv_pred = calib.left.project(panel_map.points_panel[map_index] @ T[:3, :3].T + T[:3, 3])
    err = np.linalg.norm(undistort_px(uv_px, calib, "left") - uv_pred, axis=1)
    keep = err < params.inlier_px
    return TrackPoints(uv_px[keep].astype(np.float32), np.asarray(map_index)[keep])


def stage_timings(t: tuple[float, float, float, float]) -> dict[str, float]:
    """Milliseconds in each stage from the times (start, features, matching, end), seconds."""
    return {
        "features": 1e3 * (t[1] - t[0]),
        "matching": 1e3 * (t[2] - t[1]),
        "estimation": 1e3 * (t[3] - t[2]),
        "total": 1e3 * (t[3] - t[0]),
    }
