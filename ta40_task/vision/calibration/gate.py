"""The gate every calibration session passes before its rig is used: its own figures against
stated limits.

A session knows when it failed from what it computed itself: how well the solution explains
the corners (over all, per camera and per view), whether the views agree on the pair's relative
pose, how well the hand-eye solution explains the images, and whether the result lies where the
rig's drawings and datasheets say it must. Nothing here reads the true rig. A rig that fails
one figure is not used; ``failures`` names each figure with its value and its limit, worst
first, so that a refusal can say why in one line.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from ta40_task.kinematics.se3 import mean_pose, rotation_angle_rad
from ta40_task.vision.calibration.stereo import StereoResult
from ta40_task.vision.camera import PinholeCamera


@dataclasses.dataclass(frozen=True)
class DesignRig:
    """The rig as drawn and specified, which a calibration must agree with.

    Attributes:
        left: The left camera's datasheet intrinsics (in the medium).
        right: The right camera's.
        baseline_m: The drawing's distance between the optical centres, metres.
        T_flange_left: The drawing's camera mount, (4, 4), metres.
    """

    left: PinholeCamera
    right: PinholeCamera
    baseline_m: float
    T_flange_left: np.ndarray


@dataclasses.dataclass(frozen=True)
class CalibrationLimits:
    """What a calibration session must meet to be used.

    The residual limits follow practice: a stereo rig calibrates to 0.1-0.5 px rms, and over
    1 px the session has failed, whatever its parameters look like. The design tolerances are
    what a built rig may differ from its drawings by (a lens's focal length by a few per cent,
    its principal point by some pixels, a machined bracket by millimetres); beyond them the
    solution, not the rig, is wrong.

    Attributes:
        stereo_rms_px: Reprojection RMS of the stereo solution over both cameras.
        camera_rms_px: Reprojection RMS of each camera's own calibration.
        view_rms_px: Reprojection RMS of any one view in either camera (a view beyond it is an
            outlier, dropped by a repair).
        stereo_spread_mm: How far a view's own relative pose (from the two cameras' board
            poses alone) may lie from the solution's. Its depth is least certain, so a sound
            session's views scatter by up to about 13 mm in turbid water and 3 mm in clear;
            a pair solved wrongly lies tens of millimetres from them.
        stereo_spread_deg: ... and its rotation.
        handeye_rms_px: Reprojection RMS of the hand-eye solution (both cameras, one board
            pose in the base for every view).
        min_views: Fewest views in the hand-eye solution.
        focal_rel: Largest relative difference of a focal length from the datasheet's.
        principal_px: Largest distance of a principal point coordinate from the datasheet's.
        baseline_mm: Largest difference of the baseline from the drawing's.
        stereo_rotation_deg: Largest rotation between the two cameras (the drawing has them
            parallel).
        mount_mm: Largest distance of the camera-to-flange transform from the drawing's mount.
        mount_deg: ... and its rotation.
    """

    stereo_rms_px: float = 1.0
    camera_rms_px: float = 1.0
    view_rms_px: float = 1.5
    stereo_spread_mm: float = 25.0
    stereo_spread_deg: float = 2.0
    handeye_rms_px: float = 1.0
    min_views: int = 12
    focal_rel: float = 0.05
    principal_px: float = 20.0
    baseline_mm: float = 5.0
    stereo_rotation_deg: float = 3.0
    mount_mm: float = 20.0
    mount_deg: float = 5.0

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise ValueError(f"{f.name}: expected a positive number, got {v!r}")


@dataclasses.dataclass(frozen=True)
class GateFigure:
    """One figure of a session against its limit.

    Attributes:
        name: The figure (a ``CalibrationLimits`` field; ``min_views`` is a floor).
        value: What the session computed (NaN if it could not).
        limit: The limit.
        floor: The value must be at least the limit (else at most).
    """

    name: str
    value: float
    limit: float
    floor: bool = False

    @property
    def ok(self) -> bool:
        """Within the limit (a NaN never is)."""
        if not math.isfinite(self.value):
            return False
        return self.value >= self.limit if self.floor else self.value <= self.limit

    @property
    def excess(self) -> float:
        """How far past the limit, as a share of it (inf for NaN): to rank the failures."""
        if not math.isfinite(self.value):
            return math.inf
        return (self.limit - self.value if self.floor else self.value - self.limit) / self.limit

    def __str__(self) -> str:
        rel = "at least" if self.floor else "at most"
        return f"{self.name} {self.value:.4g} ({rel} {self.limit:g})"


@dataclasses.dataclass(frozen=True)
class GateReport:
    """A session's figures against the limits.

    Attributes:
        figures: Every figure, in ``CalibrationLimits`` order.
        outlier_views: Capture indices of the views beyond ``view_rms_px`` in either camera,
            or whose relative pose disagrees beyond the stereo spread limits.
    """

    figures: tuple[GateFigure, ...]
    outlier_views: tuple[int, ...] = ()

    @property
    def passed(self) -> bool:
        """Every figure within its limit."""
        return all(f.ok for f in self.figures)

    @property
    def failures(self) -> tuple[GateFigure, ...]:
        """The figures past their limits, the worst first."""
        return tuple(sorted((f for f in self.figures if not f.ok), key=lambda f: -f.excess))

    def figure(self, name: str) -> GateFigure:
        """The figure named ``name``."""
        return next(f for f in self.figures if f.name == name)

    def to_json(self) -> dict:
        """``{name: {"value", "limit", "ok"}}`` and the outlier views, JSON-ready."""
        return {
            "passed": self.passed,
            "figures": {f.name: {"value": f.value if math.isfinite(f.value) else None,
                                 "limit": f.limit, "ok": f.ok} for f in self.figures},
            "outlier_views": list(self.outlier_views),
        }  # fmt: skip


def gate_report(
    stereo: StereoResult,
    T_flange_left: np.ndarray,
    handeye_rms_px: float,
    views_used: int,
    design: DesignRig,
    limits: CalibrationLimits,
) -> GateReport:
    """A session's own figures against ``limits``.

    Args:
        stereo: The stereo solution (with both cameras' own calibrations).
        T_flange_left: The hand-eye solution, (4, 4), metres.
        handeye_rms_px: Its reprojection RMS, pixels (NaN if it was not refined).
        views_used: Views in the hand-eye solution.
        design: The rig's drawings and datasheets.
        limits: The limits.
    """
    L, R = stereo.left_result, stereo.right_result
    view_rms = {}
    for res in (L, R):
        for i, e in zip(res.view_indices, res.per_view_rms_px, strict=True):
            view_rms[i] = max(view_rms.get(i, 0.0), float(e))
    spread_views, spread_mm, spread_deg = stereo.relative_pose_spread()
    # An outlier view is one far from the views' median, not from the solution: one bad view
    # drags the solution away from every view.
    outliers = {i for i, e in view_rms.items() if e > limits.view_rms_px}
    if len(spread_views) >= 3:
        _, rel = stereo.view_relative_poses()
        T_median = mean_pose(rel)
        T_median[:3, 3] = np.median(rel[:, :3, 3], axis=0)
        _, mm_m, deg_m = stereo.relative_pose_spread(T_median)
        outliers |= {i for i, mm, deg in zip(spread_views, mm_m, deg_m, strict=True)
                     if mm > limits.stereo_spread_mm or deg > limits.stereo_spread_deg}  # fmt: skip
    outliers = sorted(outliers)
    focal = max(
        abs(est - des) / des
        for cam, ref in ((stereo.left, design.left), (stereo.right, design.right))
        for est, des in ((cam.fx, ref.fx), (cam.fy, ref.fy))
    )
    principal = max(
        abs(est - des)
        for cam, ref in ((stereo.left, design.left), (stereo.right, design.right))
        for est, des in ((cam.cx, ref.cx), (cam.cy, ref.cy))
    )
    baseline = 1e3 * abs(float(np.linalg.norm(stereo.T_left_right[:3, 3])) - design.baseline_m)
    rotation = math.degrees(rotation_angle_rad(stereo.T_left_right[:3, :3]))
    mount_mm = 1e3 * float(np.linalg.norm(T_flange_left[:3, 3] - design.T_flange_left[:3, 3]))
    mount_deg = math.degrees(rotation_angle_rad(
        np.asarray(T_flange_left)[:3, :3].T @ design.T_flange_left[:3, :3]))  # fmt: skip
    lim = limits
    figures = (
        GateFigure("stereo_rms_px", stereo.rms_px, lim.stereo_rms_px),
        GateFigure("camera_rms_px", max(L.rms_px, R.rms_px), lim.camera_rms_px),
        GateFigure("view_rms_px", max(view_rms.values(), default=math.nan), lim.view_rms_px),
        GateFigure("stereo_spread_mm", float(spread_mm.max()) if spread_mm.size else math.nan,
                   lim.stereo_spread_mm),
        GateFigure("stereo_spread_deg", float(spread_deg.max()) if spread_deg.size else math.nan,
                   lim.stereo_spread_deg),
        GateFigure("handeye_rms_px", float(handeye_rms_px), lim.handeye_rms_px),
        GateFigure("min_views", float(views_used), float(lim.min_views), floor=True),
        GateFigure("focal_rel", focal, lim.focal_rel),
        GateFigure("principal_px", principal, lim.principal_px),
        GateFigure("baseline_mm", baseline, lim.baseline_mm),
        GateFigure("stereo_rotation_deg", rotation, lim.stereo_rotation_deg),
        GateFigure("mount_mm", mount_mm, lim.mount_mm),
        GateFigure("mount_deg", mount_deg, lim.mount_deg),
    )  # fmt: skip
    return GateReport(figures, tuple(outliers))
