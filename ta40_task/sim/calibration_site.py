"""Calibrating the wrist stereo rig in the simulator, as a team does it on deck or in the tank.

A ChArUco board is bolted to a bracket on the ROV, ahead of and below the arm base, face up: it is
fixed in the arm's BASE frame while the vehicle drifts. The arm is driven through a seeded set of
poses from which the cameras see the board from 0.4 to 0.9 m at varied tilts and rolls; at each,
once the encoders show the arm at rest, the joint encoders are read and both cameras capture.

The calibrator (``calibrate_from_captures``) then uses only what a real team has:

- the images (ChArUco corners, sub-pixel),
- the encoder readings and the controller's kinematic model (``fk(q, world.robot)``: nominal,
  or calibrated with the arm's identified errors),
- the board's known geometry (``CharucoBoardSpec``).

Intrinsics and stereo extrinsics come from ``calibrate_stereo``; the hand-eye transform from the
closed-form solvers (the one that best explains the images starts), then a joint refinement of the
hand-eye transform and the board pose in the base on the reprojection error of every corner in
both cameras.

What the simulator reads of its own truth, and why, is kept apart:

- ``true_T_world_base()`` places the board plate (a physical object bolted to the vehicle), and
  ``true_T_world_cameras()`` with the true intrinsics ``world.rig.left/right`` renders the
  pictures (``capture_views``): the simulator making the world and its images;
- otherwise ``world.rig`` (true intrinsics, mount and baseline) is read only by ``_score``, after
  the calibration is complete, to measure it for the report.

View planning (aiming the cameras) uses design values only: the drawing's camera mount
(``config.cameras.T_flange_left``, which in this simulator happens to be exact, but is used only to
choose where to point), a datasheet pinhole (``DATASHEET_CAMERA``), the bracket drawing
(``BoardMount``) and the vehicle's CAD box; the estimates come from the images and encoders alone.
"""

from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
import math
from pathlib import Path

import cv2
import numpy as np
from scipy.spatial.transform import Rotation

from ta40_task.config import EnvConfig, load_env, related_env_path
from ta40_task.errors import TA40Error
from ta40_task.faults import FaultsConfig
from ta40_task.fileio import write_atomic
from ta40_task.kinematics import RobotDescription, fk, fk_frames, ik
from ta40_task.kinematics.se3 import rotation_angle_rad, transform_points
from ta40_task.sim.world import SubseaWorld, default_cache_dir
from ta40_task.vision.calibration import (
    MIN_CORNERS_PER_VIEW,
    CalibrationFailedError,
    CalibrationInputError,
    CharucoBoardSpec,
    CharucoDetection,
    DistortionModel,
    HandEyeMethod,
    StereoRefinement,
    board_image,
    board_pose,
    calibrate_hand_eye_all,
    calibrate_stereo,
    detect_charuco,
    hand_eye_reprojection_rms_px,
    refine_hand_eye,
    stereo_yaw_rad,
)
from ta40_task.vision.calibration.gate import CalibrationLimits, DesignRig, GateReport, gate_report
from ta40_task.vision.camera import PinholeCamera
from ta40_task.vision.rig import CalibrationFileError, StereoCalibration

CALIBRATION_VERSION = 2
"""Bump when the procedure changes, so that cached calibrations are recomputed (2: the gate;
a session cached before it may hold a rig that fails it)."""

DEFAULT_N_VIEWS = 30
"""Arm poses of a calibration session."""

DATASHEET_CAMERA = PinholeCamera(fx=620.0, fy=620.0, cx=320.0, cy=240.0)
"""The cameras' datasheet pinhole (nominal lens on a 640x480 sensor): for aiming views only."""


class CalibrationSiteError(TA40Error, RuntimeError):
    """The calibration session could not be run (too few reachable views, the arm would not
    settle, too few usable images)."""


class CalibrationRefusedError(CalibrationSiteError):
    """The session ran, but its rig failed the gate (``vision.calibration.gate``) even after
    its repairs: the message names the figure and its limit. Such a rig is neither cached nor
    used.

    Attributes:
        gate: The last solution's figures against the limits (``GateReport.to_json``), or None
            if the solver gave no solution.
        repairs: The repairs tried, in words.
    """

    def __init__(self, message: str, gate: dict | None = None,
                 repairs: tuple[str, ...] = ()) -> None:  # fmt: skip
        super().__init__(message)
        self.gate = gate
        self.repairs = repairs


@dataclasses.dataclass(frozen=True)
class BoardMount:
    """The calibration board as fitted to the vehicle: the bracket drawing and the print.

    Offsets are from the arm base (DH frame 0) along the vehicle's axes (forward, port, up: the
    ROV body's axes, ``config.rov.T_base_body``). The board lies face up, its x to starboard and
    its y (towards texture row 0) forward, then pitched by ``tilt_deg`` about its x axis.

    The default, 1.0 m ahead of the base on the centre line and 0.8 m below it, face up, is where
    the TA-40 reaches best while looking down at a board from 0.4-0.9 m with tilts up to 40 deg
    (about 90 % of random such views have an in-limits IK solution; boards closer to the base or
    facing the arm are mostly out of reach for an arm whose joint 1 spans -10..90 deg and whose
    elbow stays up). It is 0.8 m short of the panel and 0.9 m above the sea floor, and the
    cameras look down at it, so neither the panel nor the floor come between.

    Attributes:
        forward_m: Distance ahead of the base, metres.
        port_m: Distance to port, metres.
        down_m: Distance below the base, metres.
        tilt_deg: Face pitched towards the arm, degrees.
        px_per_mm: Resolution of the board texture given to the simulator.
        white: Grey level of the light squares: a matt mid-grey board keeps the lamps, at 0.4 m,
            from saturating the cameras (clipped whites bias the corners).
        print_blur_mm: Gaussian blur (sigma) of the texture, millimetres. The simulator warps the
            texture with point sampling (no pixel-area integration, no optics blur); without
            this, texture aliasing at about 2x minification puts 0.2 px noise on the corners.
    """

    forward_m: float = 1.0
    port_m: float = 0.0
    down_m: float = 0.8
    tilt_deg: float = 0.0
    px_per_mm: float = 4.0
    white: int = 128
    print_blur_mm: float = 0.5

    def T_base_face(self, config: EnvConfig) -> np.ndarray:
        """Pose of the board face (centre, z out of the face) in the base, (4, 4), metres."""
        T_base_vehicle = np.eye(4)
        T_base_vehicle[:3, :3] = config.rov.T_base_body.T[:3, :3]
        T_vehicle_face = np.eye(4)
        # Face x to starboard (-y), face y forward (+x), face z up; then the tilt about face x,
        # which turns the normal backwards, towards the arm.
        R = np.column_stack([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
        T_vehicle_face[:3, :3] = (
            R @ Rotation.from_euler("x", self.tilt_deg, degrees=True).as_matrix()
        )
        T_vehicle_face[:3, 3] = (self.forward_m, self.port_m, -self.down_m)
        return T_base_vehicle @ T_vehicle_face

    def texture(self, spec: CharucoBoardSpec) -> np.ndarray:
        """The board texture for ``SubseaWorld.add_textured_plate``, (H, W, 3) uint8 RGB."""
        img = board_image(spec, self.px_per_mm, white=self.white)
        if self.print_blur_mm > 0:
            img = cv2.GaussianBlur(img, (0, 0), self.print_blur_mm * self.px_per_mm)
        return img


@dataclasses.dataclass(frozen=True)
class ViewPlanParams:
    """How the calibration views are drawn.

    Attributes:
        distance_m: Range of camera-to-aim-point distances, metres.
        max_tilt_deg: Largest angle between the camera's direction from the aim point and the
            board normal. 40 deg rather than 30: the steeper views halve the focal-length error.
        max_aim_offset_m: Largest offset of the aim point from the board centre, in the face
            plane, metres (boards off centre and partly out of view cover the image edges).
        min_visible_fraction: Fewest board corners (fraction) that must fall in both images.
        joint_margin_rad: Clearance from the joint limits.
        min_abs_sin_q5: Distance from the wrist singularity.
        clearance_m: Least height of the arm, tool and cameras above the board plane, metres.
        max_tries: Candidate poses drawn before giving up.
        extra_candidates: When the first ``2 * n_views`` candidates cannot be chained into
            ``n_views``, up to this many times ``n_views`` more are drawn, aimed with the rig's
            own lenses and baseline, and the chain goes on from them.
        min_views: The session runs with fewer views than asked down to this many (or
            ``n_views``, if fewer are asked), and refuses below it.
    """

    distance_m: tuple[float, float] = (0.4, 0.9)
    max_tilt_deg: float = 40.0
    max_aim_offset_m: float = 0.15
    min_visible_fraction: float = 0.5
    joint_margin_rad: float = math.radians(5.0)
    min_abs_sin_q5: float = 0.2
    clearance_m: float = 0.12
    max_tries: int = 20000
    extra_candidates: int = 8
    min_views: int = 15


# --- planning (design values only) ------------------------------------------------------------


def _look_at(p_cam: np.ndarray, p_target: np.ndarray, up: np.ndarray, roll_rad: float):
    """Camera pose (OpenCV axes) at ``p_cam`` looking at ``p_target``, rolled about its axis.

    A view-planning construction in the cameras' axes, so it stays here rather than in
    ``kinematics.se3``."""
    z = p_target - p_cam
    z = z / np.linalg.norm(z)
    x = np.cross(z, up)
    x = x / np.linalg.norm(x)
    y = np.cross(z, x)
    T = np.eye(4)
    T[:3, :3] = np.column_stack([x, y, z]) @ Rotation.from_euler("z", roll_rad).as_matrix()
    T[:3, 3] = p_cam
    return T


def _visible_fraction(cam: PinholeCamera, T_cam_face: np.ndarray, spec: CharucoBoardSpec) -> float:
    p_cam = transform_points(T_cam_face @ spec.T_face_board, spec.object_points())
    if np.any(p_cam[:, 2] <= 0.05):
        return 0.0
    uv = cam.project(p_cam)
    m = 12.0
    inside = (
        (uv[:, 0] > m) & (uv[:, 0] < cam.width_px - m) & (uv[:, 1] > m)
        & (uv[:, 1] < cam.height_px - m)
    )  # fmt: skip
    return float(inside.mean())


def _arm_points(q: np.ndarray, robot: RobotDescription, T_flange_left: np.ndarray) -> np.ndarray:
    """Points along the arm's links from DH frame 1 out, the tool and the camera, base frame."""
    frames = fk_frames(q, robot)
    origins = frames[:, :3, 3]
    s = np.linspace(0.0, 1.0, 6)[:, None]
    pts = [a + s * (b - a) for a, b in itertools.pairwise(origins[1:])]
    T_flange = frames[-1]
    tip = (T_flange @ robot.tool)[:3, 3]
    pts.append(T_flange[:3, 3] + s * (tip - T_flange[:3, 3]))
    pts.append((T_flange @ T_flange_left)[:3, 3][None])
    return np.concatenate(pts)


@dataclasses.dataclass(frozen=True)
class _Box:
    """An inflated box obstacle: pose of the base in the box frame and half extents."""

    T_box_base: np.ndarray
    half_m: np.ndarray

    def hit(self, pts_base: np.ndarray) -> bool:
        inside = np.abs(transform_points(self.T_box_base, pts_base)) < self.half_m
        return bool(np.any(np.all(inside, 1)))


@dataclasses.dataclass(frozen=True)
class _Obstacles:
    """What the arm must keep clear of, from the drawings: the board (the arm stays above its
    plane), the vehicle body and the panel (at the nominal dock, inflated by the docking
    envelope), in the base frame."""

    T_face_base: np.ndarray
    board_half_m: tuple[float, float]
    clearance_m: float
    boxes: tuple[_Box, ...]

    @classmethod
    def from_config(
        cls, config: EnvConfig, T_base_face: np.ndarray, spec: CharucoBoardSpec, clearance_m: float
    ) -> _Obstacles:
        w, h = spec.size_m
        body = _Box(
            np.linalg.inv(config.rov.T_base_body.T), np.asarray(config.rov.body_size_m) / 2 + 0.1
        )
        p = config.site.panel
        env = config.drift.envelope
        margin = 0.1 + max(env.pos_mm) / 1000.0 + 2.0 * math.radians(env.yaw_deg)
        # The panel box: its face at z = 0, the plate behind it; receptacles stand out in front.
        T_panel_box = np.eye(4)
        T_panel_box[2, 3] = 0.1 - p.thickness_m / 2
        T_base_panel = np.linalg.inv(config.rov.T_world_dock.T) @ p.T_world_panel.T
        panel = _Box(
            np.linalg.inv(T_base_panel @ T_panel_box),
            np.array([p.size_m[0] / 2, p.size_m[1] / 2, 0.1 + p.thickness_m / 2]) + margin,
        )
        return cls(np.linalg.inv(T_base_face), (w / 2, h / 2), clearance_m, (body, panel))

    def clear(self, q: np.ndarray, robot: RobotDescription, X: np.ndarray) -> bool:
        """Whether the arm at ``q`` stays above the board and out of the boxes."""
        pts = _arm_points(q, robot, X)
        p = transform_points(self.T_face_base, pts)
        w2, h2 = self.board_half_m
        over = (np.abs(p[:, 0]) < w2 + 0.3) & (np.abs(p[:, 1]) < h2 + 0.3)
        if np.any(over & (p[:, 2] < self.clearance_m)):
            return False
        # The arm's own mount sits on the vehicle: ignore the points next to the base.
        away = pts[np.linalg.norm(pts, axis=1) > 0.35]
        return not any(box.hit(away) for box in self.boxes)

    def path_clear(
        self, q_a: np.ndarray, q_b: np.ndarray, robot: RobotDescription, X: np.ndarray
    ) -> bool:
        """Whether the joint-space straight line from ``q_a`` to ``q_b`` is clear (sampled).

        A start inside the inflated boxes (the arm is where it is: a survey pose near a panel
        that stands closer than the reference's) may be left: the line is clear if, once out,
        it stays out."""
        n = max(2, int(np.ceil(np.abs(q_b - q_a).max() / math.radians(2.0))) + 1)
        clear = [self.clear(q_a + s * (q_b - q_a), robot, X) for s in np.linspace(0, 1, n)]
        if not clear[0]:
            first_out = clear.index(True) if True in clear else n
            clear = clear[first_out:] or [False]
        return all(clear)


def _camera_targets(
    config: EnvConfig,
    robot: RobotDescription,
    q_start: np.ndarray,
    n: int,
    rng: np.random.Generator,
    spec: CharucoBoardSpec,
    T_base_face: np.ndarray,
    params: ViewPlanParams,
    aiming: tuple[PinholeCamera, PinholeCamera] = (DATASHEET_CAMERA, DATASHEET_CAMERA),
) -> tuple[np.ndarray, dict[str, int]]:
    """Up to ``n`` flange targets ``T_base_flange`` (k, 4, 4) that show the board to both cameras
    (as the ``aiming`` pinholes, left and right, see it) and are reachable from ``q_start``'s
    branch; with how many draws were turned down, per reason."""
    X_inv = np.linalg.inv(config.cameras.T_flange_left.T)
    T_right_left_design = np.eye(4)
    T_right_left_design[0, 3] = -config.cameras.baseline_m
    lo, hi = params.distance_m
    out: list[np.ndarray] = []
    unseen = unreachable = 0
    for _ in range(params.max_tries):
        if len(out) == n:
            break
        d = rng.uniform(lo, hi)
        tilt = math.radians(params.max_tilt_deg) * math.sqrt(rng.uniform())
        azim = rng.uniform(-math.pi, math.pi)
        direction = np.array(
            [math.sin(tilt) * math.cos(azim), math.sin(tilt) * math.sin(azim), math.cos(tilt)]
        )
        aim = np.r_[rng.uniform(-1.0, 1.0, 2) * params.max_aim_offset_m, 0.0]
        roll = rng.uniform(-math.pi, math.pi)
        T_face_left = _look_at(aim + d * direction, aim, np.array([0.0, 1.0, 0.0]), roll)
        T_left_face = np.linalg.inv(T_face_left)
        seen = min(
            _visible_fraction(aiming[0], T_left_face, spec),
            _visible_fraction(aiming[1], T_right_left_design @ T_left_face, spec),
        )
        if seen < params.min_visible_fraction:
            unseen += 1
            continue
        T_base_flange = T_base_face @ T_face_left @ X_inv
        if ik(T_base_flange, q_start, robot).ok:
            out.append(T_base_flange)
        else:
            unreachable += 1
    turned_down = {REASON_UNSEEN: unseen, REASON_UNREACHABLE: unreachable}
    return np.array(out).reshape(-1, 4, 4), turned_down


def plan_views(
    config: EnvConfig,
    robot: RobotDescription,
    q_start: np.ndarray,
    n_views: int,
    rng: np.random.Generator,
    *,
    spec: CharucoBoardSpec | None = None,
    mount: BoardMount | None = None,
    params: ViewPlanParams | None = None,
) -> np.ndarray:
    """Joint configurations from which the cameras see the board, in visiting order.

    Camera poses are drawn around the board (distance, tilt from the normal in a random
    direction, aim offset, roll about the optical axis) and kept if both cameras (datasheet
    pinhole, design mount) would see ``min_visible_fraction`` of the board; the flange pose
    follows from the DESIGN camera mount. The views are then chained nearest first: from the
    current configuration, each remaining target is solved by the nominal IK (nearest branch, so
    the wrist does not wind up), and the nearest in joint distance whose solution keeps clear of
    the joint limits, the wrist singularity, the board, the vehicle and the panel, along the whole
    straight joint path, comes next.

    Args:
        config: The environment (camera mount drawing, vehicle box, panel and dock).
        robot: The nominal arm model with its tool.
        q_start: Where the arm is, shape (6,), radians.
        n_views: Poses wanted.
        rng: The only source of randomness.
        spec: The board (default ``CharucoBoardSpec()``).
        mount: Where it is (default ``BoardMount()``).
        params: Sampling and acceptance (default ``ViewPlanParams()``).

    Returns:
        Joint positions, shape (k, 6), radians, ``min_views <= k <= n_views``.

    When fewer than ``n_views`` can be chained from the first ``2 * n_views`` candidates,
    ``extra_candidates * n_views`` more are drawn, aimed with the rig's own lenses (a rig unlike
    the datasheet's), and the chain goes on. Fewer than ``n_views`` are returned only down to
    ``params.min_views``.

    Raises:
        CalibrationSiteError: If fewer than ``min(params.min_views, n_views)`` poses can be
            chained; the message says what ruled out the rest.
    """
    spec = spec or CharucoBoardSpec()
    mount = mount or BoardMount()
    params = params or ViewPlanParams()
    T_base_face = mount.T_base_face(config)
    X_design = config.cameras.T_flange_left.T
    obstacles = _Obstacles.from_config(config, T_base_face, spec, params.clearance_m)
    q_now = np.asarray(q_start, dtype=float)
    targets, drawn = _camera_targets(config, robot, q_now, 2 * n_views, rng, spec, T_base_face,
                                     params)  # fmt: skip
    order, tally = _chain(targets, q_now, n_views, robot, obstacles, params, X_design)
    kept = len(targets)
    if len(order) < n_views:
        # Another rig: aim with its own lenses, and draw more, chaining on from the last view.
        c = config.cameras
        aiming = (PinholeCamera(**c.left.model_dump()), PinholeCamera(**c.right.model_dump()))
        q_last = order[-1] if order else q_now
        more, drawn_more = _camera_targets(config, robot, q_last, params.extra_candidates * n_views,
                                           rng, spec, T_base_face, params, aiming)  # fmt: skip
        kept += len(more)
        drawn = {k: drawn[k] + drawn_more[k] for k in drawn}
        extra, tally = _chain(more, q_last, n_views - len(order), robot, obstacles, params,
                              X_design)  # fmt: skip
        order += extra
    least = min(params.min_views, n_views)
    if len(order) < least:
        def counts(d: dict[str, int]) -> str:
            return ", ".join(f"{k} {r}" for r, k in sorted(d.items(), key=lambda t: -t[1]) if k)

        raise CalibrationSiteError(
            f"n_views: only {len(order)} calibration views ({least} at least) are reachable "
            f"along clear paths. Of {kept + sum(drawn.values())} views drawn, "
            f"{counts(drawn) or 'none turned down'}; of the {kept} kept, {len(order)} chained, "
            f"and of the rest {counts(tally) or 'none are left'}"
        )
    return np.array(order)


REASON_UNSEEN = "do not show enough of the board to both cameras"
REASON_UNREACHABLE = "are out of the arm's reach"
REASON_LIMITS = "have no IK branch inside the joint limits' margin"
REASON_WRIST = "are too near the wrist singularity"
REASON_BLOCKED = "are blocked by the vehicle, the panel or the board"


def _chain(
    targets: np.ndarray,
    q_now: np.ndarray,
    want: int,
    robot: RobotDescription,
    obstacles: _Obstacles,
    params: ViewPlanParams,
    X_design: np.ndarray,
) -> tuple[list[np.ndarray], dict[str, int]]:
    """Chain up to ``want`` of ``targets`` (k, 4, 4) nearest first from ``q_now`` (see
    ``plan_views``): ``(joint positions in visiting order, why the targets left unused were
    ruled out at the last step, per reason)``."""
    order: list[np.ndarray] = []
    left = np.ones(len(targets), dtype=bool)
    blocked = 0
    tally: dict[str, int] = {}
    while len(order) < want and left.any():
        idx = np.flatnonzero(left)
        sol = ik(targets[idx], q_now, robot)
        q = np.asarray(sol.q).reshape(-1, 6)
        in_limits = np.asarray(sol.ok).reshape(-1) & robot.within_limits(q, params.joint_margin_rad)
        wrist_ok = np.abs(np.sin(q[:, 4])) >= params.min_abs_sin_q5
        ok = in_limits & wrist_ok
        dist = np.where(ok, np.abs(q - q_now).max(axis=1), np.inf)
        chosen = None
        for j in np.argsort(dist):
            if not np.isfinite(dist[j]):
                break
            if obstacles.clear(q[j], robot, X_design) and obstacles.path_clear(
                q_now, q[j], robot, X_design
            ):
                chosen = j
                break
            left[idx[j]] = False  # blocked from here: do not try it again
            blocked += 1
        if chosen is None:
            tally = {REASON_LIMITS: int((~in_limits).sum()),
                     REASON_WRIST: int((in_limits & ~wrist_ok).sum())}  # fmt: skip
            break
        left[idx[chosen]] = False
        order.append(q[chosen])
        q_now = q[chosen]
    tally[REASON_BLOCKED] = blocked
    return order, {k: v for k, v in tally.items() if v}


# --- driving the arm (encoders only) ----------------------------------------------------------

SETTLE_TOL_RAD = 5e-5
"""The arm is at rest when the mean encoder reading over 0.1 s moves less than this."""


def _move_and_settle(
    world: SubseaWorld, q_goal: np.ndarray, sync_board, *, speed_fraction: float = 0.5
) -> None:
    """Joint-space straight line to ``q_goal`` (synchronised joints, smooth profile, streamed at
    60 Hz), then wait until the encoders show the arm at rest."""
    q0 = world.read_joints()
    dq = q_goal - q0
    vmax = np.asarray(world.robot.qd_max_rad_s) * speed_fraction
    duration = max(0.5, 1.5 * float(np.max(np.abs(dq) / vmax)))
    hz = 60.0
    sub = max(1, round(1.0 / (hz * world.dt_s)))
    n = max(1, int(duration * hz))
    for k in range(1, n + 1):
        s = k / n
        blend = s * s * (3.0 - 2.0 * s)
        rate = 6.0 * s * (1.0 - s) / duration
        world.command_joints(q0 + blend * dq, rate * dq if k < n else None)
        world.step(sub)
        sync_board()
    world.command_joints(q_goal)
    block = max(1, round(0.1 / world.dt_s))
    prev = None
    for _ in range(100):
        mean = _read_encoders_at_rest(world, block)
        sync_board()
        if prev is not None and np.abs(mean - prev).max() < SETTLE_TOL_RAD:
            return
        prev = mean
    raise CalibrationSiteError("the arm did not come to rest at a calibration pose")


def _read_encoders_at_rest(world: SubseaWorld, n: int = 48) -> np.ndarray:
    """Mean of ``n`` encoder readings, one per physics step (0.2 s at 240 Hz), radians."""
    reads = []
    for _ in range(n):
        world.step(1)
        reads.append(world.read_joints())
    return np.mean(reads, axis=0)


@dataclasses.dataclass(frozen=True)
class CalibrationCapture:
    """One calibration pose: what the calibrator gets.

    Attributes:
        q_rad: Encoder reading at rest (mean over 0.2 s), shape (6,), radians.
        left: ChArUco corners in the left image.
        right: ChArUco corners in the right image.
        image_size: ``(width_px, height_px)`` of the images.
        images: The (left, right) RGB images, if kept.
    """

    q_rad: np.ndarray
    left: CharucoDetection
    right: CharucoDetection
    image_size: tuple[int, int]
    images: tuple[np.ndarray, np.ndarray] | None = None


def capture_views(
    world: SubseaWorld,
    board_body: int,
    T_base_face: np.ndarray,
    qs: np.ndarray,
    spec: CharucoBoardSpec,
    *,
    water: bool = True,
    keep_images: bool = False,
) -> list[CalibrationCapture]:
    """Visit each configuration, let the arm settle, read the encoders and capture both cameras.

    The board plate stays bolted to the vehicle: it is moved with the (true) base before every
    render. That is the simulator placing a physical object, not knowledge given to the
    calibrator.

    Args:
        world: The simulated site.
        board_body: The board plate (``add_textured_plate``).
        T_base_face: Where the plate is bolted, in the base, (4, 4), metres.
        qs: Configurations to visit, (n, 6), radians.
        spec: The board, for detection.
        water: Apply the underwater image model.
        keep_images: Keep the images in the captures (memory: 1.8 MB a pose).

    Returns:
        One capture per configuration.
    """

    def sync_board() -> None:
        world.move_textured_plate(board_body, world.true_T_world_base() @ T_base_face)

    out = []
    for q in qs:
        _move_and_settle(world, q, sync_board)
        q_enc = _read_encoders_at_rest(world)
        sync_board()
        # Rendering needs the true camera poses: that is the simulator making the picture.
        T_world_left, T_world_right = world.true_T_world_cameras()
        img_l = world.render_view(world.rig.left, T_world_left, water=water).rgb
        img_r = world.render_view(world.rig.right, T_world_right, water=water).rgb
        out.append(
            CalibrationCapture(
                q_rad=q_enc,
                left=detect_charuco(img_l, spec),
                right=detect_charuco(img_r, spec),
                image_size=(img_l.shape[1], img_l.shape[0]),
                images=(img_l, img_r) if keep_images else None,
            )
        )
    return out


# --- the calibrator -----------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class CalibrationSettings:
    """Choices of the calibration procedure.

    Attributes:
        spec: The board.
        mount: Where it is bolted on the vehicle, and its print.
        plan: How views are drawn.
        distortion: Distortion coefficients estimated.
        refinement: Stereo step: hold each camera's intrinsics, or refine jointly.
        handeye_init: Closed-form method that starts the refinement; ``None`` picks the one that
            best explains the images (lowest reprojection RMS with one fixed board).
        refine_handeye: Refine hand-eye and board pose on the reprojection error (both cameras).
        limits: The gate the session's own figures must pass.
        max_repairs: Repairs tried before a failed session is refused: re-solving the stereo
            pair by bundle adjustment, dropping outlier views, taking replacement views.
        replacement_views: Views taken by a repair that needs more (besides one per view
            dropped).
    """

    spec: CharucoBoardSpec = dataclasses.field(default_factory=CharucoBoardSpec)
    mount: BoardMount = dataclasses.field(default_factory=BoardMount)
    plan: ViewPlanParams = dataclasses.field(default_factory=ViewPlanParams)
    distortion: DistortionModel = DistortionModel.RADIAL_2
    refinement: StereoRefinement = StereoRefinement.JOINT
    handeye_init: HandEyeMethod | None = None
    refine_handeye: bool = True
    limits: CalibrationLimits = dataclasses.field(default_factory=CalibrationLimits)
    max_repairs: int = 3
    replacement_views: int = 10


@dataclasses.dataclass(frozen=True)
class CalibrationOutcome:
    """What ``calibrate_from_captures`` found.

    Attributes:
        calibration: The rig file content.
        handeye: ``T_flange_left`` of every closed-form method (by ``HandEyeMethod`` name) and,
            if it ran, ``"refined"``.
        handeye_used: The key of ``handeye`` that went into ``calibration``.
        n_views_used: Poses whose left view entered the hand-eye solution.
        n_stereo_views: Poses used by the stereo step.
        handeye_rms_px: Reprojection RMS of the hand-eye refinement (NaN if not run).
        gate: The session's figures against the limits (None without a design rig).
        refinement: How the stereo pair was solved.
    """

    calibration: StereoCalibration
    handeye: dict[str, np.ndarray]
    handeye_used: str
    n_views_used: int
    n_stereo_views: int
    handeye_rms_px: float
    gate: GateReport | None = None
    refinement: StereoRefinement = StereoRefinement.JOINT


def calibrate_from_captures(
    captures: list[CalibrationCapture],
    robot: RobotDescription,
    settings: CalibrationSettings | None = None,
    design: DesignRig | None = None,
) -> CalibrationOutcome:
    """The calibrator proper: images, encoders, the arm model and the board geometry only.

    Args:
        captures: The calibration poses (encoder readings and detected corners).
        robot: The controller's arm model (its forward kinematics gives the flange poses).
        settings: Procedure choices (default ``CalibrationSettings()``).
        design: The rig's drawings and datasheets; with them the outcome carries its gate
            report (``settings.limits``).

    Returns:
        The calibration and how it was reached.

    Raises:
        CalibrationInputError: Too few usable views.
        CalibrationFailedError: A solver failed.
    """
    settings = settings or CalibrationSettings()
    spec = settings.spec
    if not captures:
        raise CalibrationInputError("captures: expected at least one capture")
    stereo = calibrate_stereo(
        [c.left for c in captures], [c.right for c in captures], spec, captures[0].image_size,
        distortion=settings.distortion, refinement=settings.refinement,
    )  # fmt: skip
    # The views with the outlier corners the stereo step found removed.
    views_l = stereo.left_result.views
    views_r = stereo.right_result.views
    use = [i for i, v in enumerate(views_l) if v.ids.size >= MIN_CORNERS_PER_VIEW]
    if len(use) < 3:
        raise CalibrationInputError(
            f"captures: need 3+ left views with {MIN_CORNERS_PER_VIEW}+ corners, got {len(use)}"
        )
    A = np.array([fk(captures[i].q_rad, robot) for i in use])
    vl = [views_l[i] for i in use]
    B = np.array([board_pose(v, spec, stereo.left, stereo.dist_left) for v in vl])
    closed = calibrate_hand_eye_all(A, B)
    handeye: dict[str, np.ndarray] = {m.name: X for m, X in closed.items()}
    if settings.handeye_init in closed:
        init = settings.handeye_init
    else:
        rms = {m: hand_eye_reprojection_rms_px(A, vl, spec, stereo, X) for m, X in closed.items()}
        init = min(rms, key=rms.__getitem__)
    used, he_rms = init.name, math.nan
    how = f"closed form {init.name} (best reprojection of the closed forms)"
    if settings.refine_handeye:
        try:
            ref = refine_hand_eye(
                A, vl, spec, stereo, closed[init], views_right=[views_r[i] for i in use]
            )
        except CalibrationFailedError:
            ref = None
        if ref is not None and ref.success:
            handeye["refined"] = ref.T_flange_left
            used, he_rms = "refined", ref.rms_px
            how = (
                f"{init.name}, then refined with the board pose in the base on both cameras' "
                f"corner reprojection ({ref.rms_px:.3f} px rms)"
            )
    fk_kind = "nominal" if robot.frame_errors is None else "calibrated"
    pair = ("a bundle adjustment of both cameras" if stereo.refinement is StereoRefinement.BUNDLE
            else f"cv2.stereoCalibrate ({settings.refinement.value})")  # fmt: skip
    source = (
        f"ChArUco {spec.squares_x}x{spec.squares_y} x {spec.square_length_m * 1000:g} mm "
        f"{spec.dictionary.value} fixed on the vehicle; {len(captures)} arm poses "
        f"({len(stereo.view_indices)} stereo views); cv2.calibrateCamera "
        f"({settings.distortion.value}) + {pair}, "
        f"{stereo.rms_px:.3f} px rms; hand-eye from encoder readings ({fk_kind} FK) and board PnP: "
        f"{how}"
    )
    gate = None
    if design is not None:
        gate = gate_report(stereo, handeye[used], he_rms, len(use), design, settings.limits)
    return CalibrationOutcome(
        calibration=stereo.to_stereo_calibration(handeye[used], source),
        handeye=handeye,
        handeye_used=used,
        n_views_used=len(use),
        n_stereo_views=len(stereo.view_indices),
        handeye_rms_px=he_rms,
        gate=gate,
        refinement=stereo.refinement,
    )


STEREO_FIGURES = frozenset({
    "stereo_rms_px", "stereo_spread_mm", "stereo_spread_deg", "focal_rel", "principal_px",
    "baseline_mm", "stereo_rotation_deg",
})  # fmt: skip
"""Gate figures that the stereo step decides (re-solving the pair may mend them)."""


def design_rig(config: EnvConfig) -> DesignRig:
    """The rig of an environment file as drawn: its datasheet intrinsics, baseline and mount."""
    c = config.cameras
    return DesignRig(PinholeCamera(**c.left.model_dump()), PinholeCamera(**c.right.model_dump()),
                     c.baseline_m, c.T_flange_left.T)  # fmt: skip


@dataclasses.dataclass(frozen=True)
class _Attempt:
    """One solution of a session's captures: the outcome, or why there is none."""

    outcome: CalibrationOutcome | None
    error: str = ""
    stereo_failed: bool = False

    @property
    def passed(self) -> bool:
        return self.outcome is not None and self.outcome.gate.passed

    def why(self) -> str:
        """The first figure past its limit, or the solver's failure."""
        if self.outcome is None:
            return self.error
        return str(self.outcome.gate.failures[0])


def _solve(captures, robot, settings, design) -> _Attempt:
    try:
        return _Attempt(calibrate_from_captures(captures, robot, settings, design))
    except CalibrationFailedError as exc:
        return _Attempt(None, str(exc), stereo_failed=True)
    except CalibrationInputError as exc:
        return _Attempt(None, str(exc))


def calibrate_gated(
    world: SubseaWorld,
    board: int,
    T_base_face: np.ndarray,
    captures: list[CalibrationCapture],
    robot: RobotDescription,
    settings: CalibrationSettings,
    design: DesignRig,
    rng: np.random.Generator,
    water: bool = True,
) -> tuple[CalibrationOutcome, list[str]]:
    """Solve a session's captures, gate the rig on its own figures, and repair what can be
    repaired before refusing it.

    Repairs, one a round, up to ``settings.max_repairs``: a stereo step that fails the gate
    (or OpenCV's refinement that gives unphysical intrinsics) while each camera alone
    calibrates is solved again by bundle adjustment (``StereoRefinement.BUNDLE``); outlier
    views are dropped and as many replacement views taken; too few views, or a hand-eye
    solution that fails, get ``settings.replacement_views`` more views.

    Args:
        world: The session's world (the arm takes the replacement views in it).
        board: The board plate's body.
        T_base_face: Where it is bolted, (4, 4), metres.
        captures: The session's captures so far.
        robot: The controller's arm model.
        settings: The procedure and its gate.
        design: The rig as drawn.
        rng: Draws the replacement views.
        water: The captures go through the underwater image model.

    Returns:
        The outcome that passed the gate, and the repairs made (words, in order).

    Raises:
        CalibrationRefusedError: If the rig still fails the gate; the message names the
            figure and its limit (or the solver's failure) and the repairs tried.
    """
    spec = settings.spec
    repairs: list[str] = []
    current = settings
    attempt = _solve(captures, robot, current, design)
    for _ in range(settings.max_repairs):
        if attempt.passed:
            break
        gate = attempt.outcome.gate if attempt.outcome is not None else None
        failing = {f.name for f in gate.failures} if gate is not None else set()
        stereo_only = gate is not None and "camera_rms_px" not in failing and failing <= (
            STEREO_FIGURES | {"mount_mm", "mount_deg", "handeye_rms_px"})  # fmt: skip
        if current.refinement is not StereoRefinement.BUNDLE and (
            attempt.stereo_failed or (stereo_only and failing & STEREO_FIGURES)
        ):
            current = dataclasses.replace(current, refinement=StereoRefinement.BUNDLE)
            repairs.append(f"stereo pair re-solved by bundle adjustment ({attempt.why()})")
        else:
            drop = set(gate.outlier_views) if gate is not None else set()
            want = len(drop) + (settings.replacement_views if not drop else 0)
            captures = [c for k, c in enumerate(captures) if k not in drop]
            try:
                qs = plan_views(world.config, world.robot, world.read_joints(), want, rng,
                                spec=spec, mount=settings.mount, params=settings.plan)  # fmt: skip
            except CalibrationSiteError:
                qs = np.zeros((0, 6))
            captures = captures + capture_views(world, board, T_base_face, qs, spec,
                                                water=water)  # fmt: skip
            what = f"dropped {len(drop)} outlier views, " if drop else ""
            repairs.append(f"{what}took {len(qs)} replacement views ({attempt.why()})")
        attempt = _solve(captures, robot, current, design)
    if not attempt.passed:
        tried = "; ".join(repairs) if repairs else "no repair applies"
        gate = attempt.outcome.gate.to_json() if attempt.outcome is not None else None
        raise CalibrationRefusedError(
            f"calibration refused: {attempt.why()}, after {len(repairs)} repairs ({tried})",
            gate, tuple(repairs),
        )
    return attempt.outcome, repairs



# --- the session ----------------------------------------------------------------------------


def _pose_errors(T_est: np.ndarray, T_true: np.ndarray) -> tuple[float, float]:
    """Translation distance (mm) and rotation angle (deg) between two poses."""
    d_mm = 1000.0 * float(np.linalg.norm(T_est[:3, 3] - T_true[:3, 3]))
    ang_deg = math.degrees(rotation_angle_rad(T_est[:3, :3].T @ T_true[:3, :3]))
    return d_mm, ang_deg


def _score(world: SubseaWorld, outcome: CalibrationOutcome) -> dict:
    """Compare with the simulator's true rig: THE ONLY PLACE that reads ``world.rig``."""
    calib, rig = outcome.calibration, world.rig
    cams = ((calib.left, rig.left), (calib.right, rig.right))
    he_mm, he_deg = _pose_errors(calib.T_flange_left, rig.T_flange_left)
    yaw_err = stereo_yaw_rad(calib.T_left_right) - stereo_yaw_rad(rig.T_left_right)
    return {
        "fx_err_px": float(max(abs(e.fx - t.fx) for e, t in cams)),
        "cx_err_px": float(max(abs(e.cx - t.cx) for e, t in cams)),
        "baseline_err_mm": 1000.0 * abs(calib.baseline_m - rig.baseline_m),
        "stereo_yaw_err_deg": abs(math.degrees(yaw_err)),
        "handeye_err_mm": he_mm,
        "handeye_err_deg": he_deg,
        "handeye_method_errors": {
            name: dict(zip(("mm", "deg"), _pose_errors(X, rig.T_flange_left), strict=True))
            for name, X in outcome.handeye.items()
        },
    }


def calibration_session_config(config: EnvConfig) -> EnvConfig:
    """The world a rig's calibration session runs in: the environment's own, or the site it
    names in ``cameras.calibrated_at``, with this environment's rig, arm and water. The
    environment's injected faults are the dive's, not the session's.

    Args:
        config: The environment whose rig is calibrated.

    Returns:
        The session's environment: the same for every environment that names the same site
        with the same rig, arm and water, so their calibration is shared.

    Raises:
        EnvConfigError: If the named site does not load.
    """
    name = config.cameras.calibrated_at
    if name is None:
        return config.model_copy(update={"faults": FaultsConfig()})
    site = load_env(related_env_path(name, Path(config.source or ".")))
    cameras = config.cameras.model_copy(update={"calibrated_at": None})
    return site.model_copy(update={
        "cameras": cameras, "arm": config.arm, "water": config.water, "faults": FaultsConfig(),
    })  # fmt: skip


def run_calibration(
    config: EnvConfig,
    seed: int,
    n_views: int = DEFAULT_N_VIEWS,
    water: bool = True,
    *,
    settings: CalibrationSettings | None = None,
    cache_dir: Path | None = None,
    frame_errors: np.ndarray | None = None,
) -> tuple[StereoCalibration, dict]:
    """A full calibration session in the simulator, then scored against the true rig.

    Args:
        config: The environment (its cameras, vehicle, water and drift); the session runs at
            ``calibration_session_config(config)``.
        seed: Seeds the world (docking, drift, encoder and image noise) and the view plan.
        n_views: Arm poses to visit.
        water: Apply the underwater image model to the captures.
        settings: Procedure choices (default ``CalibrationSettings()``).
        cache_dir: Texture cache root of the world (``None``: ``default_cache_dir()``).
        frame_errors: The controller's identified arm errors (``ta40 calibrate``), (7, 6),
            metres and radians: the hand-eye is then solved with the calibrated forward
            kinematics, as the controller will use it. None is the nominal model.

    Returns:
        The calibration (what a localiser loads) and a JSON-ready report with the keys
        ``reprojection_rms_px`` (stereo solution, pixels), ``fx_err_px`` and ``cx_err_px`` (max
        over both cameras), ``baseline_err_mm``, ``stereo_yaw_err_deg`` (rotation of the right
        camera about the left camera's y axis, estimate vs truth), ``handeye_err_mm`` and
        ``handeye_err_deg`` (``T_flange_left``), ``n_views`` (asked), ``n_views_planned`` (reachable
        along clear paths, ``ViewPlanParams.min_views`` or more), ``n_views_used``, ``seed``,
        ``handeye_method_errors`` (``{"mm", "deg"}`` per closed-form method and ``refined``)
        and ``water``.

    Raises:
        CalibrationSiteError: If too few views are reachable or usable, or a solver fails.
    """
    if isinstance(n_views, bool) or int(n_views) != n_views or n_views < 4:
        raise CalibrationSiteError(f"n_views: expected an integer of at least 4, got {n_views!r}")
    settings = settings or CalibrationSettings()
    spec = settings.spec
    config = calibration_session_config(config)
    T_base_face = settings.mount.T_base_face(config)
    with SubseaWorld(config, seed, cache_dir=cache_dir) as world:
        board = world.add_textured_plate(
            settings.mount.texture(spec), spec.size_m, world.true_T_world_base() @ T_base_face
        )
        rng = np.random.default_rng(seed)
        qs = plan_views(
            config, world.robot, world.read_joints(), int(n_views), rng,
            spec=spec, mount=settings.mount, params=settings.plan,
        )  # fmt: skip
        captures = capture_views(world, board, T_base_face, qs, spec, water=water)
        # The gate sees the session's own figures and the rig's drawings, never the truth.
        outcome, repairs = calibrate_gated(
            world, board, T_base_face, captures, world.robot.with_frame_errors(frame_errors),
            settings, design_rig(config), rng, water,
        )  # fmt: skip
        # --- scoring against the simulator's truth: report only, after the calibration ---
        scores = _score(world, outcome)
    calib = outcome.calibration
    report = {
        "accepted": True,
        "reprojection_rms_px": calib.reprojection_rms_px,
        "fx_err_px": scores["fx_err_px"],
        "cx_err_px": scores["cx_err_px"],
        "baseline_err_mm": scores["baseline_err_mm"],
        "stereo_yaw_err_deg": scores["stereo_yaw_err_deg"],
        "handeye_err_mm": scores["handeye_err_mm"],
        "handeye_err_deg": scores["handeye_err_deg"],
        "n_views": int(n_views),
        "n_views_planned": len(qs),
        "n_views_used": outcome.n_views_used,
        "seed": int(seed),
        "handeye_method_errors": scores["handeye_method_errors"],
        "water": bool(water),
        "gate": outcome.gate.to_json(),
        "repairs": repairs,
        "stereo_refinement": outcome.refinement.value,
    }
    return calib, json.loads(json.dumps(report))


def calibration_cache_key(
    config: EnvConfig,
    seed: int,
    n_views: int = DEFAULT_N_VIEWS,
    water: bool = True,
    frame_errors: np.ndarray | None = None,
) -> str:
    """Name of a cached calibration: the environment's config hash, seed, view count, water,
    the controller's arm errors (if any) and ``CALIBRATION_VERSION``, hashed."""
    key = {
        "config": config.config_hash(),
        "seed": int(seed),
        "n_views": int(n_views),
        "water": bool(water),
        "version": CALIBRATION_VERSION,
    }
    if frame_errors is not None:  # keys of nominal-model calibrations stay as they were
        key["frame_errors"] = hashlib.sha256(
            np.ascontiguousarray(frame_errors, dtype=np.float64).tobytes()
        ).hexdigest()
    text = json.dumps(key, sort_keys=True)
    return f"{config.id}_{hashlib.sha256(text.encode()).hexdigest()[:16]}"


def _cache_paths(config: EnvConfig, seed: int, cache_dir: Path | None, n_views: int, water: bool,
                 frame_errors: np.ndarray | None) -> tuple[Path, Path]:  # fmt: skip
    root = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    key = calibration_cache_key(config, seed, n_views, water, frame_errors)
    path = root / "calibration" / f"{key}.json"
    return path, path.with_name(path.stem + "_refused.json")


def cached_calibration(
    env_name_or_config: str | Path | EnvConfig,
    seed: int = 0,
    cache_dir: Path | None = None,
    *,
    n_views: int = DEFAULT_N_VIEWS,
    water: bool = True,
    frame_errors: np.ndarray | None = None,
) -> StereoCalibration | None:
    """The rig calibration of an environment if its session has run (``calibration_for_env``),
    without running one: None if it has not.

    Raises:
        CalibrationRefusedError: If the session ran and its rig failed the gate.
    """
    config = _session(env_name_or_config)
    path, refused = _cache_paths(config, seed, cache_dir, n_views, water, frame_errors)
    _raise_if_refused(refused)
    if path.is_file():
        try:
            return StereoCalibration.load(path)
        except CalibrationFileError:
            return None
    return None


def _raise_if_refused(refused: Path) -> None:
    if refused.is_file():
        got = json.loads(refused.read_text())
        raise CalibrationRefusedError(got["reason"], got.get("gate"),
                                      tuple(got.get("repairs", ())))  # fmt: skip


def session_report(
    env_name_or_config: str | Path | EnvConfig, seed: int = 0, cache_dir: Path | None = None
) -> tuple[StereoCalibration, dict]:
    """The rig's calibration (``calibration_for_env``: cached, or a session now) and its
    session's report (``run_calibration``'s, kept beside it).

    Raises:
        CalibrationRefusedError: If the rig fails the gate (with its figures).
    """
    calib = calibration_for_env(env_name_or_config, seed, cache_dir)
    path, _ = _cache_paths(_session(env_name_or_config), seed, cache_dir, DEFAULT_N_VIEWS, True,
                           None)  # fmt: skip
    report_path = path.with_name(path.stem + "_report.json")
    report = json.loads(report_path.read_text()) if report_path.is_file() else {}
    return calib, report


def _session(env_name_or_config: str | Path | EnvConfig) -> EnvConfig:
    config = (
        env_name_or_config
        if isinstance(env_name_or_config, EnvConfig)
        else load_env(env_name_or_config)
    )
    return calibration_session_config(config)


def calibration_for_env(
    env_name_or_config: str | Path | EnvConfig,
    seed: int = 0,
    cache_dir: Path | None = None,
    *,
    n_views: int = DEFAULT_N_VIEWS,
    water: bool = True,
    frame_errors: np.ndarray | None = None,
) -> StereoCalibration:
    """The rig calibration of an environment, from the on-disk cache or a fresh session.

    Files live in ``<cache root>/calibration/<env id>_<key>.json`` (``StereoCalibration.save``),
    with the session's report beside them (``..._report.json``); the key hashes the config, the
    seed, ``n_views``, ``water`` and ``CALIBRATION_VERSION``. An unreadable cache file is
    recomputed. The config hashed is the session's (``calibration_session_config``), so the
    environments calibrated at one site with one rig, arm and water find one file. Only a rig
    that passed the gate is cached; a refusal is remembered (``..._refused.json``, its reason),
    so that it is not run again.

    Args:
        env_name_or_config: An environment name or path (``load_env``), or a loaded config.
        seed: Session seed.
        cache_dir: Cache root; ``None`` is ``ta40_task.sim.world.default_cache_dir()``.
        n_views: Arm poses of the session.
        water: Calibrate with the underwater image model on.
        frame_errors: The controller's identified arm errors (see ``run_calibration``).

    Returns:
        The calibration.

    Raises:
        CalibrationRefusedError: If the rig fails the gate (now, or when its session ran).
        CalibrationSiteError: If the session cannot run.
    """
    config = _session(env_name_or_config)
    root = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    path, refused = _cache_paths(config, seed, root, n_views, water, frame_errors)
    _raise_if_refused(refused)
    if path.is_file():
        try:
            return StereoCalibration.load(path)
        except CalibrationFileError:
            pass
    try:
        calib, report = run_calibration(
            config, seed, n_views, water, cache_dir=root, frame_errors=frame_errors
        )
    except CalibrationRefusedError as exc:
        text = json.dumps({"reason": str(exc), "gate": exc.gate, "repairs": list(exc.repairs)})
        write_atomic(refused, lambda p: p.write_text(text))
        raise
    calib.save(path)
    text = json.dumps(report, indent=2)
    write_atomic(path.with_name(path.stem + "_report.json"), lambda p: p.write_text(text))
    return calib
