"""Survey viewpoints: where the wrist cameras can localise the base from, searched and ranked.

A survey view puts the stereo rig in front of the panel face, near enough to resolve its mapped
texture and far enough to see much of it, with the arm inside its limits and away from its
singularities. ``plan_survey`` searches candidate views over distance, aim point on the face,
tilt and roll about the optical axis, for a base estimate and the nominal model, and ranks the
feasible ones. Pure NumPy over the kinematics: the same plan serves the executor, ``ta40
validate``, ``ta40 localise`` and the simulator's start pose.

Frames: a view is ``T_panel_left``, the left camera in the panel frame (camera z along the
optical axis, into the face). The panel face is the panel frame's z = 0 plane, z towards the
vehicle.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable

import numpy as np

from ta40_task.errors import TA40Error
from ta40_task.kinematics import RobotDescription, fk, ik, singularity_distances
from ta40_task.vision.camera import PinholeCamera

Q_REF = np.radians([40.0, 40.0, 0.0, 0.0, 60.0, 0.0])
"""Reference configuration for the IK branch of survey views and program poses, (6,), rad: the
arm reaching forward with the wrist bent, elbow up."""


class SurveyPlanError(TA40Error, ValueError):
    """A survey search or rig given to the planner is invalid; the message names the field."""


@dataclasses.dataclass(frozen=True)
class SurveyRig:
    """The stereo rig as the planner needs it.

    Attributes:
        T_flange_left: The left camera on the flange, (4, 4), metres.
        T_left_right: The right camera in the left camera's frame, (4, 4), metres.
        left: The left camera.
        right: The right camera.
    """

    T_flange_left: np.ndarray
    T_left_right: np.ndarray
    left: PinholeCamera
    right: PinholeCamera

    @classmethod
    def from_cameras(
        cls, T_flange_left: np.ndarray, T_left_right: np.ndarray, left: PinholeCamera,
        right: PinholeCamera,
    ) -> SurveyRig:
        """From a calibrated (or simulated) rig's mount and cameras."""
        return cls(np.asarray(T_flange_left, float), np.asarray(T_left_right, float), left, right)

    @classmethod
    def design(cls, cameras) -> SurveyRig:
        """From an environment file's ``cameras`` section: the design mount, the right camera
        ``baseline_m`` along the left one's x, the datasheet intrinsics."""
        T_left_right = np.eye(4)
        T_left_right[0, 3] = cameras.baseline_m
        return cls.from_cameras(cameras.T_flange_left.T, T_left_right,
                                PinholeCamera(**cameras.left.model_dump()),
                                PinholeCamera(**cameras.right.model_dump()))  # fmt: skip


@dataclasses.dataclass(frozen=True)
class SurveySearch:
    """The candidate views searched, and what a feasible one needs.

    Attributes:
        distances_m: Distances of the rig's midpoint from its aim point along the optical axis.
        aim_fractions: Aim points on the face, as fractions of the face's half width and half
            height (each combination of two is an aim point).
        tilts_deg: Angles of the optical axis from the face normal, degrees.
        tilt_azimuths_deg: Directions in the face plane the axis tilts towards, degrees from
            the panel's x axis (used for tilts above zero).
        rolls_deg: Rotations of the rig about its optical axis, degrees.
        preferred_distance_m: The site file's survey distance: the square-on view of the face
            centre from it is tried first whenever it is feasible (then the rest by score).
        min_tool_standoff_m: Least distance of the tool's tip from the face plane in a
            feasible view, at the base estimate. The survey happens before the base is known:
            a vehicle docked off its nominal pose by the docking envelope (150 mm on the
            reference site), facing interfaces that stand out of the face (about 100 mm),
            must still leave the tool clear. Nearer views put the tip in the interfaces.
        min_features: Fewest mapped features predicted in both images of a feasible view.
        good_features: Predicted features at which the score's feature term saturates.
        min_limit_margin_rad: Least distance of a feasible view's joints from their limits.
        min_wrist_rad: Least distance from the wrist singularity (``q5`` at 0 or pi).
        min_elbow_rad: Least distance from the stretched or folded elbow.
        map_sample: Map points used for the prediction (an even stride through the map).
    """

    distances_m: tuple[float, ...] = (0.4, 0.5, 0.6, 0.75, 0.9, 1.0, 1.2, 1.5)
    aim_fractions: tuple[float, ...] = (-0.4, 0.0, 0.4)
    tilts_deg: tuple[float, ...] = (0.0, 12.5, 25.0)
    tilt_azimuths_deg: tuple[float, ...] = (0.0, 90.0, 180.0, 270.0)
    rolls_deg: tuple[float, ...] = (0.0, -20.0, 20.0)
    preferred_distance_m: float | None = None
    min_tool_standoff_m: float = 0.35
    min_features: int = 60
    good_features: int = 400
    min_limit_margin_rad: float = 0.05
    min_wrist_rad: float = 0.1
    min_elbow_rad: float = 0.1
    map_sample: int = 2000

    def __post_init__(self) -> None:
        for name in ("distances_m", "aim_fractions", "tilts_deg", "tilt_azimuths_deg",
                     "rolls_deg"):  # fmt: skip
            v = getattr(self, name)
            if not v or not all(isinstance(x, (int, float)) and math.isfinite(x) for x in v):
                raise SurveyPlanError(f"{name}: expected a non-empty tuple of finite numbers")
        if min(self.distances_m) <= 0.05:
            raise SurveyPlanError("distances_m: expected distances above 0.05 m")
        if any(abs(a) > 1.0 for a in self.aim_fractions):
            raise SurveyPlanError("aim_fractions: expected fractions in [-1, 1]")
        if any(not 0.0 <= t < 80.0 for t in self.tilts_deg):
            raise SurveyPlanError("tilts_deg: expected tilts in [0, 80) degrees")
        if self.preferred_distance_m is not None and not self.preferred_distance_m > 0.05:
            raise SurveyPlanError("preferred_distance_m: expected a distance above 0.05 m")
        if not 0 < self.min_features <= self.good_features:
            raise SurveyPlanError("min_features, good_features: expected 0 < min <= good")
        if not self.min_tool_standoff_m >= 0.0:
            raise SurveyPlanError("min_tool_standoff_m: expected a distance >= 0 m")
        if self.map_sample < 1:
            raise SurveyPlanError("map_sample: expected at least 1 point")


@dataclasses.dataclass(frozen=True)
class Viewpoint:
    """One feasible survey view.

    Attributes:
        q: The joints that take it, (6,), radians (nearest branch to the reference).
        T_panel_left: The left camera in the panel frame, (4, 4), metres.
        distance_m: Rig midpoint to aim point, metres.
        aim_m: Aim point on the face, (x, y), metres, panel frame.
        tilt_deg: Optical axis from the face normal, degrees.
        azimuth_deg: Direction of that tilt in the face plane, degrees.
        roll_deg: Roll about the optical axis, degrees.
        features: Mapped features predicted in both images at a matching scale.
        spread: How much of the face they span, 0 (a point) to 1 (the whole face).
        limit_margin_rad: Least distance of ``q`` from a joint limit.
        wrist_rad: Distance from the wrist singularity.
        elbow_rad: Distance from the elbow singularity.
        score: The ranking score, 0 to 1 (see ``plan_survey``).
    """

    q: np.ndarray
    T_panel_left: np.ndarray
    distance_m: float
    aim_m: tuple[float, float]
    tilt_deg: float
    azimuth_deg: float
    roll_deg: float
    features: int
    spread: float
    limit_margin_rad: float
    wrist_rad: float
    elbow_rad: float
    score: float

    @property
    def key(self) -> tuple[float, ...]:
        """``(distance, aim x, aim y, tilt, azimuth, roll)``: the same view in any plan."""
        return (self.distance_m, *self.aim_m, self.tilt_deg, self.azimuth_deg, self.roll_deg)

    def describe(self) -> str:
        """One line: distance, aim, tilt and roll, predicted features."""
        return (f"{self.distance_m:.2f} m at ({self.aim_m[0]:+.2f}, {self.aim_m[1]:+.2f}) m, "
                f"tilt {self.tilt_deg:.0f} deg, roll {self.roll_deg:+.0f} deg, "
                f"{self.features} features")  # fmt: skip


@dataclasses.dataclass(frozen=True)
class SurveyPlan:
    """The ranked survey views, and what ruled the others out.

    Attributes:
        viewpoints: The feasible views, best first (the preferred square-on view leads when it
            is feasible).
        candidates: Views searched.
        rejected: How many were ruled out, per reason (the first check each failed).
    """

    viewpoints: tuple[Viewpoint, ...]
    candidates: int
    rejected: dict[str, int]

    @property
    def ok(self) -> bool:
        return bool(self.viewpoints)

    def why_none(self) -> str:
        """Why no view is feasible, for an error message."""
        parts = ", ".join(f"{n} {why}" for why, n in sorted(self.rejected.items(),
                                                               key=lambda kv: -kv[1]))  # fmt: skip
        return f"no survey view is feasible: of {self.candidates} searched, {parts}"

    def closer_than(self, distance_m: float) -> tuple[Viewpoint, ...]:
        """The feasible views nearer the face than ``distance_m``, nearest first (ties by
        score): where to go when the images from a view were too poor to localise."""
        near = [v for v in self.viewpoints if v.distance_m < distance_m - 1e-9]
        return tuple(sorted(near, key=lambda v: (v.distance_m, -v.score)))


REJECT_REACH = "out of reach"
REJECT_LIMITS = "outside the joint limits"
REJECT_MARGIN = "too near a joint limit"
REJECT_SINGULAR = "too near a singularity"
REJECT_STANDOFF = "the tool too near the face"
REJECT_FEATURES = "too few mapped features in view"


def _rot(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Rotation matrices about unit ``axis`` (..., 3) by ``angle`` (...), radians: (..., 3, 3)."""
    x, y, z = axis[..., 0], axis[..., 1], axis[..., 2]
    c, s = np.cos(angle), np.sin(angle)
    C = 1.0 - c
    return np.stack([
        np.stack([c + x * x * C, x * y * C - z * s, x * z * C + y * s], -1),
        np.stack([y * x * C + z * s, c + y * y * C, y * z * C - x * s], -1),
        np.stack([z * x * C - y * s, z * y * C + x * s, c + z * z * C], -1),
    ], -2)  # fmt: skip


def candidate_views(
    face_size_m: tuple[float, float], T_left_right: np.ndarray, search: SurveySearch
) -> tuple[np.ndarray, np.ndarray]:
    """Every candidate view of the search.

    Args:
        face_size_m: Face width and height, metres.
        T_left_right: The right camera in the left one's frame, (4, 4): the rig's midpoint
            (half the baseline along the left camera's x), not the left camera, is put on the
            optical axis.
        search: The search.

    Returns:
        ``(T_panel_left (N, 4, 4), params (N, 6))``: each view, and its ``distance_m, aim x m,
        aim y m, tilt deg, azimuth deg, roll deg``. The preferred square-on view, if any, is
        first.
    """
    half = np.array(face_size_m, float) / 2.0
    dists = list(search.distances_m)
    if search.preferred_distance_m is not None and search.preferred_distance_m not in dists:
        dists.append(search.preferred_distance_m)
    tilts = [(0.0, 0.0)] + [
        (t, a) for t in search.tilts_deg if t > 0 for a in search.tilt_azimuths_deg
    ]
    rows = [
        (d, fx * half[0], fy * half[1], t, a, r)
        for d in dists
        for fx in search.aim_fractions
        for fy in search.aim_fractions
        for t, a in tilts
        for r in search.rolls_deg
    ]
    if search.preferred_distance_m is not None:
        square_on = (search.preferred_distance_m, 0.0, 0.0, 0.0, 0.0, 0.0)
        rows = [square_on] + [r for r in rows if r != square_on]
    params = np.array(rows)
    d, ax, ay, tilt, az, roll = (params[:, k] for k in range(6))
    R0 = np.diag([1.0, -1.0, -1.0])  # square on: camera x along panel x, looking into the face
    az_r = np.radians(az)
    tilt_axis = np.stack([np.cos(az_r), np.sin(az_r), np.zeros_like(az_r)], -1)
    R = _rot(tilt_axis, np.radians(tilt)) @ R0 @ _rot(np.array([0.0, 0.0, 1.0]), np.radians(roll))
    aim = np.stack([ax, ay, np.zeros_like(ax)], -1)
    mid = aim - d[:, None] * R[:, :, 2]
    T = np.tile(np.eye(4), (len(params), 1, 1))
    T[:, :3, :3] = R
    baseline_m = float(np.linalg.norm(np.asarray(T_left_right, float)[:3, 3]))
    T[:, :3, 3] = mid - R[:, :, 0] * (0.5 * baseline_m)  # the baseline along the left x
    return T, params


def predicted_features(
    T_panel_left: np.ndarray,
    rig: SurveyRig,
    points_panel: np.ndarray,
    scale_px_per_mm: np.ndarray | None,
    face_area_m2: float,
    near_m: float = 0.05,
) -> tuple[np.ndarray, np.ndarray]:
    """How many map points each view sees in both images, and how widely over the face.

    A point counts when it projects inside both images, in front of both cameras, and (with
    ``scale_px_per_mm``) when the map level it was found at is the level nearest the view's
    own resolution there: the same physical feature is in the map at every level, and only the
    nearest one matches well.

    Args:
        T_panel_left: Views, (N, 4, 4), panel frame.
        rig: The rig.
        points_panel: Map points, (M, 3), metres, panel frame.
        scale_px_per_mm: The texture scale of each point's map level, (M,), or None to count
            every point in view (a face sample with no levels).
        face_area_m2: The face's area: a spread of 1 covers as much as the whole face.
        near_m: Nearest depth a camera images, metres.

    Returns:
        ``(counts (N,), spread (N,))``: the spread is the area the seen points span on the face
        (from their standard deviations, as for a uniform cover), over the face's area.
    """
    P = np.asarray(points_panel, float)
    T_left_panel = np.linalg.inv(T_panel_left)  # (N, 4, 4)
    Xl = np.einsum("nij,mj->nmi", T_left_panel[:, :3, :3], P) + T_left_panel[:, None, :3, 3]
    T_right_left = np.linalg.inv(rig.T_left_right)
    Xr = np.einsum("ij,nmj->nmi", T_right_left[:3, :3], Xl) + T_right_left[:3, 3]

    def project(X: np.ndarray, c: PinholeCamera) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        z = X[..., 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            u = c.fx * X[..., 0] / z + c.cx
            v = c.fy * X[..., 1] / z + c.cy
        inside = (z > near_m) & (u >= 0) & (u < c.width_px) & (v >= 0) & (v < c.height_px)
        return u, v, inside

    _, _, in_l = project(Xl, rig.left)
    _, _, in_r = project(Xr, rig.right)
    seen = in_l & in_r
    if scale_px_per_mm is not None:
        s = np.asarray(scale_px_per_mm, float)
        levels = np.unique(s)
        with np.errstate(divide="ignore", invalid="ignore"):
            view_scale = rig.left.fx / (1e3 * Xl[..., 2])  # px per mm at each point's depth
        # The level nearest in log scale: split at the geometric means of neighbouring levels.
        edges = np.sqrt(levels[1:] * levels[:-1])
        nearest = levels[np.searchsorted(edges, view_scale)]
        seen &= nearest == s[None, :]
    counts = seen.sum(axis=1)
    n = np.maximum(counts, 1)
    # Spread on the face, not in the image: the base's rotation is fixed by the lever arm.
    x = np.where(seen, P[None, :, 0], 0.0)
    y = np.where(seen, P[None, :, 1], 0.0)
    var_x = (x * x).sum(1) / n - (x.sum(1) / n) ** 2
    var_y = (y * y).sum(1) / n - (y.sum(1) / n) ** 2
    spread = np.sqrt(np.sqrt(np.maximum(var_x, 0) * 12 * np.maximum(var_y, 0) * 12) / face_area_m2)
    return counts, np.where(counts > 0, np.clip(spread, 0.0, 1.0), 0.0)


def plan_survey(
    T_panel_base: np.ndarray,
    robot: RobotDescription,
    rig: SurveyRig,
    face_size_m: tuple[float, float],
    points_panel: np.ndarray,
    scale_px_per_mm: np.ndarray | None,
    q_ref: np.ndarray,
    search: SurveySearch,
) -> SurveyPlan:
    """Search the survey views for a base estimate, and rank the feasible ones.

    A view is feasible when the arm reaches it within its limits, with at least
    ``min_limit_margin_rad`` to spare, away from its singularities, with the tool's tip
    ``min_tool_standoff_m`` or more off the face, and when at least
    ``min_features`` mapped features are predicted in both images. Feasible views are ranked by

        score = 0.5 * min(1, features / good_features) + 0.3 * spread + 0.2 * margin,

    where ``margin`` is the least of the limit and singularity margins, each divided by 0.5 rad
    and capped at 1. Whether the path to a view is clear is for the caller to check, in this
    order, with its collision checker.

    Args:
        T_panel_base: The base estimate, (4, 4), panel frame.
        robot: The arm model (nominal, or calibrated).
        rig: The stereo rig.
        face_size_m: Face width and height, metres.
        points_panel: Map points, (M, 3), metres, panel frame (or a sample of the face).
        scale_px_per_mm: Their map levels, (M,), or None (see ``predicted_features``).
        q_ref: Reference configuration for the IK branch, (6,), radians.
        search: The views searched.

    Returns:
        The plan; never raises for a site where nothing is feasible (``SurveyPlan.ok``).
    """
    T_panel_left, params = candidate_views(face_size_m, rig.T_left_right, search)
    n = len(params)
    T_base_flange = (
        np.linalg.inv(T_panel_base) @ T_panel_left @ np.linalg.inv(rig.T_flange_left)
    )
    sol = ik(T_base_flange, q_ref, robot)
    q = np.asarray(sol.q)
    reason = np.full(n, "", dtype=object)
    reach = np.asarray(sol.ok)
    exact = np.any(sol.branches.exact, axis=-1)
    reason[~reach & ~exact] = REJECT_REACH
    reason[~reach & exact] = REJECT_LIMITS
    margin = np.minimum(q - robot.q_min, robot.q_max - q).min(axis=-1)
    sing = singularity_distances(q, robot)
    todo = reason == ""
    reason[todo & (margin < search.min_limit_margin_rad)] = REJECT_MARGIN
    todo = reason == ""
    singular = (sing.wrist_rad < search.min_wrist_rad) | (sing.elbow_rad < search.min_elbow_rad)
    reason[todo & singular] = REJECT_SINGULAR
    todo = reason == ""
    tip_z = (T_panel_base @ fk(q, robot) @ robot.tool)[:, 2, 3]
    reason[todo & (tip_z < search.min_tool_standoff_m)] = REJECT_STANDOFF
    todo = np.flatnonzero(reason == "")
    P = np.asarray(points_panel, float)
    stride = max(1, math.ceil(len(P) / search.map_sample))
    S = None if scale_px_per_mm is None else np.asarray(scale_px_per_mm, float)[::stride]
    counts = np.zeros(n, dtype=int)
    spread = np.zeros(n)
    if len(todo):
        c, s = predicted_features(T_panel_left[todo], rig, P[::stride], S,
                                  face_size_m[0] * face_size_m[1])
        counts[todo] = c * stride
        spread[todo] = s
    reason[(reason == "") & (counts < search.min_features)] = REJECT_FEATURES
    ok = np.flatnonzero(reason == "")
    m = np.minimum.reduce([margin, sing.wrist_rad, sing.elbow_rad]) / 0.5
    score = (0.5 * np.minimum(1.0, counts / search.good_features) + 0.3 * spread
             + 0.2 * np.clip(m, 0.0, 1.0))  # fmt: skip
    first = [0] if search.preferred_distance_m is not None and 0 in ok else []
    rest = sorted((i for i in ok if i not in first), key=lambda i: (-score[i], i))
    views = tuple(
        Viewpoint(
            q=q[i].copy(), T_panel_left=T_panel_left[i].copy(),
            distance_m=float(params[i, 0]), aim_m=(float(params[i, 1]), float(params[i, 2])),
            tilt_deg=float(params[i, 3]), azimuth_deg=float(params[i, 4]),
            roll_deg=float(params[i, 5]), features=int(counts[i]), spread=float(spread[i]),
            limit_margin_rad=float(margin[i]), wrist_rad=float(sing.wrist_rad[i]),
            elbow_rad=float(sing.elbow_rad[i]), score=float(score[i]),
        )
        for i in first + rest
    )  # fmt: skip
    rejected: dict[str, int] = {}
    for r in reason:
        if r:
            rejected[r] = rejected.get(r, 0) + 1
    return SurveyPlan(views, n, rejected)


@dataclasses.dataclass(frozen=True)
class SurveySite:
    """What survey planning needs of a site and an arm (the arguments of ``plan_survey``).

    Attributes:
        T_panel_base: The base estimate, (4, 4), panel frame.
        robot: The arm model.
        rig: The stereo rig.
        face_size_m: Face width and height, metres.
        points_panel: Map points, (M, 3), metres, panel frame (or a sample of the face).
        scale_px_per_mm: Their map levels, (M,), or None.
        q_ref: Reference configuration for the IK branch, (6,), radians.
    """

    T_panel_base: np.ndarray
    robot: RobotDescription
    rig: SurveyRig
    face_size_m: tuple[float, float]
    points_panel: np.ndarray
    scale_px_per_mm: np.ndarray | None
    q_ref: np.ndarray = dataclasses.field(default_factory=lambda: Q_REF.copy())

    def plan(self, search: SurveySearch) -> SurveyPlan:
        """``plan_survey`` for this site."""
        return plan_survey(self.T_panel_base, self.robot, self.rig, self.face_size_m,
                           self.points_panel, self.scale_px_per_mm, self.q_ref, search)  # fmt: skip


def square_on_only(search: SurveySearch, distance_m: float) -> SurveySearch:
    """``search`` cut down to the site's square-on view of the face centre at ``distance_m``."""
    return dataclasses.replace(search, distances_m=(distance_m,), aim_fractions=(0.0,),
                               tilts_deg=(0.0,), rolls_deg=(0.0,), preferred_distance_m=distance_m)


def survey_planner(
    site: SurveySite, search: SurveySearch, distance_m: float
) -> Callable[[bool], SurveyPlan]:
    """The planner a ``SurveyOrder`` calls: ``planner(True)`` plans the site's square-on view
    at ``distance_m`` alone, ``planner(False)`` the whole ``search`` with that view first."""
    preferred = dataclasses.replace(search, preferred_distance_m=distance_m)
    square_on = square_on_only(search, distance_m)

    def planner(square_on_view_only: bool) -> SurveyPlan:
        return site.plan(square_on if square_on_view_only else preferred)

    return planner


class SurveyOrder:
    """The order in which survey views are tried, as localisation succeeds or fails.

    The site's square-on view comes first when it is feasible (a single cheap check); the whole
    search is planned only when it is needed. After a view whose images gave no estimate, the
    views as near or nearer come next, nearest first (turbid water or a plain face: the texture
    must be seen larger); then the rest by score. Each view is offered once, and at most
    ``attempts`` are localised from. The executor and ``ta40 localise`` both survey in this
    order.

    Args:
        planner: Plans the views: ``planner(True)`` the square-on view alone, ``planner(False)``
            the whole search.
        attempts: Most views localised from.
    """

    def __init__(self, planner: Callable[[bool], SurveyPlan], attempts: int) -> None:
        if attempts < 1:
            raise SurveyPlanError(f"attempts: expected at least 1, got {attempts}")
        self._planner = planner
        self._full: SurveyPlan | None = None
        self._queue = list(planner(True).viewpoints)
        self._offered: set[tuple[float, ...]] = set()
        self.attempts = attempts
        self.localised_from = 0
        """Views localised from so far."""

    @property
    def plan(self) -> SurveyPlan:
        """The whole search (planned on first use)."""
        if self._full is None:
            self._full = self._planner(False)
        return self._full

    def next(self) -> Viewpoint | None:
        """The next view to try, or None when the attempts or the feasible views are used up."""
        if self.localised_from >= self.attempts:
            return None
        if not self._queue and self._full is None:
            self._queue = list(self.plan.viewpoints)
        while self._queue:
            view = self._queue.pop(0)
            if view.key not in self._offered:
                self._offered.add(view.key)
                return view
        return None

    def localised(self, view: Viewpoint, ok: bool) -> bool:
        """Record a localisation from ``view``; after a failure, nearer views go first.

        Returns:
            Whether views as near or nearer were queued.
        """
        self.localised_from += 1
        if ok:
            return False
        # Views as near as this one count too: when the nearest views are where the features
        # are, the next try stays there.
        nearer = self.plan.closer_than(view.distance_m + 1e-6)
        self._queue = [v for v in (*nearer, *self.plan.viewpoints) if v.key not in self._offered]
        return bool(nearer)


def face_sample(face_size_m: tuple[float, float], step_m: float = 0.02) -> np.ndarray:
    """A grid of points over the face, (M, 3), metres, panel frame: a stand-in for the map
    where only the face's extent matters (the simulator's start pose)."""
    w, h = face_size_m
    xs = np.arange(-w / 2 + step_m / 2, w / 2, step_m)
    ys = np.arange(-h / 2 + step_m / 2, h / 2, step_m)
    X, Y = np.meshgrid(xs, ys)
    return np.column_stack([X.ravel(), Y.ravel(), np.zeros(X.size)])


def survey_start(
    T_panel_base: np.ndarray,
    robot: RobotDescription,
    rig: SurveyRig,
    face_size_m: tuple[float, float],
    distance_m: float,
    q_ref: np.ndarray,
) -> np.ndarray:
    """Where a survey starts without a panel map: the site's square-on view of the face centre
    at ``distance_m`` when the arm reaches it, else the best-ranked view over a sample of the
    face (the simulator's start pose, ``ta40 validate``'s first pose).

    Args:
        T_panel_base: The base pose, (4, 4), panel frame.
        robot: The arm model.
        rig: The stereo rig.
        face_size_m: Face width and height, metres.
        distance_m: The site's survey distance, metres.
        q_ref: Reference configuration for the IK branch, (6,), radians.

    Returns:
        Joint positions, (6,), radians.

    Raises:
        SurveyPlanError: If no view is feasible; the message says what ruled them out.
    """
    search = SurveySearch(preferred_distance_m=distance_m)
    sample = face_sample(face_size_m)
    T, _ = candidate_views(face_size_m, rig.T_left_right, square_on_only(search, distance_m))
    sol = ik(np.linalg.inv(T_panel_base) @ T[0] @ np.linalg.inv(rig.T_flange_left), q_ref, robot)
    if sol.ok:
        return np.asarray(sol.q)
    plan = plan_survey(T_panel_base, robot, rig, face_size_m, sample, None, q_ref, search)
    if not plan.ok:
        raise SurveyPlanError(plan.why_none())
    return plan.viewpoints[0].q
