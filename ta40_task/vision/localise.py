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

import numpy as np
from scipy.spatial import cKDTree

from ta40_task.kinematics import RobotDescription, fk
from ta40_task.kinematics._arrays import as_joints
from ta40_task.vision.features import (
    DescriptorIndex,
    FeatureParams,
    Features,
    check_image,
    detect,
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
    pose_from_vector,
    rigid_ransac,
    vector_from_pose,
)
from ta40_task.vision.rig import StereoCalibration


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
    """

    features: FeatureParams = dataclasses.field(default_factory=FeatureParams)
    pose: PoseParams = dataclasses.field(default_factory=PoseParams)
    init: PoseInit = PoseInit.PNP
    min_features: int = 100
    max_sigma_base_m: float = 0.004
    guided_radius_px: float = 4.0
    guided_max_distance: float = 0.45
    guided_max_matches: int = 700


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
    """

    status: PoseStatus
    T_panel_base: np.ndarray
    covariance_base: np.ndarray
    panel: PanelPose
    features: tuple[int, int]
    map_matches: tuple[int, int]
    stereo_matches: int
    timings_ms: dict[str, float]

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
    ) -> Localisation:
        """Estimate the base pose from a stereo pair taken at encoder reading ``q``.

        Args:
            left: Left image, (H, W, 3) uint8 RGB, of the calibrated size.
            right: Right image, likewise.
            q: Joint encoder readings when the pair was taken, (6,), radians.
            rng: Samples for the rigid 3-D RANSAC (``PoseInit.RIGID_3D`` only).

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
        # One after the other: OpenCV already spreads SIFT over the cores.
        fl, fr = detect(left, cfg.features), detect(right, cfg.features)
        t1 = time.perf_counter()
        if len(fl) + len(fr) < cfg.min_features:
            return self._fail(PoseStatus.TOO_FEW_FEATURES, fl, fr, (0, 0), 0, (t0, t1, t1, t1))
        ratio = cfg.features.ratio
        il, ml = self._index.match(fl.descriptors, ratio)
        sl, sr = stereo_match(fl, fr, self.calib, cfg.features)
        # The right image gets its first map matches through its left partners; guided matching
        # then finds the rest in both images.
        left_map = dict(zip(il.tolist(), ml.tolist(), strict=True))
        right_map = {b: left_map[a] for a, b in zip(sl.tolist(), sr.tolist(), strict=True)
                     if a in left_map}  # fmt: skip
        ir = np.array(list(right_map.keys()), dtype=int)
        mr = np.array(list(right_map.values()), dtype=int)
        t2 = time.perf_counter()
        uv_l = undistort_px(fl.uv_px[il], self.calib, "left")
        uv_r = undistort_px(fr.uv_px[ir], self.calib, "right")
        P_l, P_r = self.map.points_panel[ml], self.map.points_panel[mr]
        T_init = None
        if cfg.init is PoseInit.RIGID_3D:
            T_init = self._rigid_init(fl, fr, sl, sr, left_map, rng)
        panel = estimate_panel_pose(uv_l, P_l, uv_r, P_r, self.calib, cfg.pose, T_init)
        # A first pose that is only too uncertain still aims the guided matching well.
        if (
            panel.status in (PoseStatus.OK, PoseStatus.COVARIANCE_TOO_LARGE)
            and cfg.guided_radius_px > 0
        ):
            # Guided matching: with the pose known, every keypoint near a projected map point
            # with a close descriptor is a match, far more than the ratio test lets through.
            gl = self._guided(fl, panel.T_left_panel, "left")
            gr = self._guided(fr, self.calib.T_right_left @ panel.T_left_panel, "right")
            panel = estimate_panel_pose(
                undistort_px(fl.uv_px[gl[0]], self.calib, "left"), self.map.points_panel[gl[1]],
                undistort_px(fr.uv_px[gr[0]], self.calib, "right"), self.map.points_panel[gr[1]],
                self.calib, cfg.pose, panel.T_left_panel,
            )  # fmt: skip
        t3 = time.perf_counter()
        counts = (len(il), len(ir))
        if not panel.ok:
            return self._fail(panel.status, fl, fr, counts, len(sl), (t0, t1, t2, t3), panel)
        T_base_left = fk(q, self.robot) @ self.calib.T_flange_left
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
        status = PoseStatus.OK
        sigma = math.sqrt(max(np.linalg.eigvalsh(cov_base[3:, 3:]).max(), 0.0))
        if not sigma <= cfg.max_sigma_base_m:
            status = PoseStatus.COVARIANCE_TOO_LARGE
        t4 = time.perf_counter()
        return Localisation(
            status, T_panel_base if status is PoseStatus.OK else np.full((4, 4), np.nan),
            cov_base, panel, (len(fl), len(fr)), counts, len(sl),
            _timings((t0, t1, t2, t4)),
        )  # fmt: skip

    def _guided(self, feats: Features, T_cam_panel: np.ndarray, side: str):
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
        tree = cKDTree(uv[idx_map])
        kp = undistort_px(feats.uv_px, self.calib, side)
        cands = tree.query_ball_point(kp, r=self.config.guided_radius_px)
        qi, mi, dist = [], [], []
        for k, c in enumerate(cands):
            if not c:
                continue
            m = idx_map[np.asarray(c)]
            d = np.linalg.norm(self.map.descriptors[m] - feats.descriptors[k], axis=1)
            j = int(np.argmin(d))
            if d[j] < self.config.guided_max_distance:
                qi.append(k)
                mi.append(int(m[j]))
                dist.append(float(d[j]))
        qi_a, mi_a = np.array(qi, dtype=int), np.array(mi, dtype=int)
        if len(qi_a) > self.config.guided_max_matches:  # the closest descriptors carry the fit
            keep = np.argsort(dist)[: self.config.guided_max_matches]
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
            (len(fl), len(fr)), counts, n_stereo, _timings(times),
        )  # fmt: skip


def _timings(t: tuple[float, float, float, float]) -> dict[str, float]:
    return {
        "features": 1e3 * (t[1] - t[0]),
        "matching": 1e3 * (t[2] - t[1]),
        "estimation": 1e3 * (t[3] - t[2]),
        "total": 1e3 * (t[3] - t[0]),
    }
