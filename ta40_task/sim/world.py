"""The simulated work site: a TA-40 on a drifting ROV in front of a subsea panel.

``SubseaWorld`` owns one PyBullet client (DIRECT by default) and everything in it: the sea floor,
the ROV, the arm with its tool, the panel with its interfaces, and the wrist cameras. It exposes
two faces:

- the robot's: ``read_joints`` (encoders), ``read_tool`` (float stroke, wrist force/torque),
  ``command_joints``, ``capture_stereo`` and ``step``, the only things a controller may use
  (through ``ta40_task.env.EnvRobot``);
- the simulator's ground truth, for scoring and diagnostics only: methods and properties named
  ``true_...``, the task outcomes, the contact record, the PyBullet adapter and the arm's body.
  While a controller runs on the world (``sealed``), every one of them raises, except for the
  holder of the seal's key (``ta40_task.sim.truth``).

The environment's ``faults:`` (``ta40_task.sim.faults``) act on the robot's face only: the
delivered images, the encoder readings, the servos, the base motion and the cameras' true mount.
``true_fault_log`` says which were on and when, for scoring.

The arm's reaction forces on the vehicle are ignored: the ROV's motion is prescribed by the drift
model and the arm's base is moved with it at every physics step.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import math
import os
import time
from pathlib import Path

import numpy as np

from ta40_task.assets import urdf_path
from ta40_task.config import EnvConfig, TaskName
from ta40_task.errors import TA40Error
from ta40_task.fileio import write_atomic
from ta40_task.kinematics import TA40
from ta40_task.kinematics.se3 import offset_to_transform, translate
from ta40_task.panel.as_built import AsBuiltSpec, ensure_as_built_png
from ta40_task.panel.cad import PanelCAD
from ta40_task.panel.interfaces import Box, InterfaceKind, ToolKind
from ta40_task.panel.texture import ensure_texture_png
from ta40_task.robot_interface import ToolReading
from ta40_task.sim import drift as drift_mod
from ta40_task.sim.arm import TA40Arm
from ta40_task.sim.arm_errors import true_error_set
from ta40_task.sim.bullet import AMBIENT_LIGHT, BASE_LINK_INDEX, DIFFUSE_LIGHT, BulletClient
from ta40_task.sim.cameras import (
    CameraImage,
    TexturedPlane,
    gl_projection_from_K,
    gl_view_from_pose,
    linearise_depth,
)
from ta40_task.sim.faults import FaultSchedule
from ta40_task.sim.scoring import HotStabOutcome, ValveOutcome, score_hot_stab, score_valve
from ta40_task.sim.servo import IdealServo
from ta40_task.sim.truth import TruthKey, TruthSeal
from ta40_task.sim.urdf import TOOL_URDF_NAMES, make_urdf_for_tool, robot_with_tool, tool_spec
from ta40_task.tasks.docking import DockingEnvelope
from ta40_task.tasks.survey_plan import Q_REF, SurveyPlanError, SurveyRig, survey_start
from ta40_task.vision.camera import PinholeCamera
from ta40_task.vision.underwater import WaterModel, WaterType, degrade

MOVING_SPEED_RAD_S = 1e-3
"""A valve paddle turning slower than this is at rest (static friction applies)."""


TOOL_STREAM = 7001
"""Entropy word of the tool sensors' noise stream (beside the episode seed)."""


class SimulationError(TA40Error, RuntimeError):
    """The world was used wrongly (e.g. after close) or could not be built."""


def default_cache_dir() -> Path:
    """Where generated textures are cached: ``$XDG_CACHE_HOME/ta40_task`` or ``~/.cache``."""
    root = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(root) / "ta40_task"


@dataclasses.dataclass(frozen=True)
class StereoRig:
    """The wrist stereo pair: left camera on the flange, right one ``baseline_m`` along its x.

    Attributes:
        left: Left camera intrinsics.
        right: Right camera intrinsics.
        T_flange_left: Pose of the left camera (OpenCV axes) in the flange frame, (4, 4), metres.
        baseline_m: Distance between the optical centres, along the left camera's x.
        near_m: Near clipping distance for rendering.
        far_m: Far clipping distance (open water beyond).
    """

    left: PinholeCamera
    right: PinholeCamera
    T_flange_left: np.ndarray
    baseline_m: float
    near_m: float = 0.05
    far_m: float = 20.0

    @property
    def T_left_right(self) -> np.ndarray:
        """Pose of the right camera in the left camera's frame (parallel axes), (4, 4)."""
        return translate(x=self.baseline_m)

    @property
    def T_flange_right(self) -> np.ndarray:
        """Pose of the right camera in the flange frame, (4, 4), metres."""
        return self.T_flange_left @ self.T_left_right

    @classmethod
    def from_config(cls, cfg: EnvConfig) -> StereoRig:
        """The true rig of an environment."""
        c = cfg.cameras
        return cls(
            left=PinholeCamera(**c.left.model_dump()),
            right=PinholeCamera(**c.right.model_dump()),
            T_flange_left=c.T_flange_left.T,
            baseline_m=c.baseline_m,
            near_m=c.near_m,
            far_m=c.far_m,
        )


@dataclasses.dataclass(frozen=True)
class StereoFrame:
    """A stereo capture.

    Attributes:
        left: Left image (after the water model).
        right: Right image.
        time_s: Simulation time of the capture.
    """

    left: CameraImage
    right: CameraImage
    time_s: float


@dataclasses.dataclass
class WallTimes:
    """Wall time a world has spent on the simulator's own work, by kind, seconds: for
    benchmarks' breakdowns, never for an episode's behaviour.

    Attributes:
        physics_s: PyBullet's physics steps.
        render_s: TinyRenderer images.
        composite_s: Textured faces composited into the images.
        water_s: The underwater image model.
    """

    physics_s: float = 0.0
    render_s: float = 0.0
    composite_s: float = 0.0
    water_s: float = 0.0


class SubseaWorld:
    """The work site of one episode.

    Args:
        config: The environment.
        seed: Seeds the docking offset, the drift, the encoder noise, the image noise and the
            drawn schedule of the environment's injected faults (``ta40_task.sim.faults``).
        tool: Tool on the flange; ``None`` takes the one the environment's task needs.
        gui: Open PyBullet's GUI instead of running headless.
        q0: Initial joint positions, shape (6,), radians; ``None`` is the survey pose.
        cache_dir: Where generated textures are kept; ``None`` is ``default_cache_dir()``.
        true_frame_errors: Generalized errors of DH frames 0..6, shape (7, 6), metres and
            radians (``ta40_task.kinematics.gec``): the simulated arm's true geometry. ``None``
            is the environment's (``arm.true_errors_seed``), by default the nominal arm. A
            controller still knows only ``robot``, the nominal model.

    The world is a context manager; ``close()`` is idempotent.
    """

    def __init__(
        self,
        config: EnvConfig,
        seed: int,
        *,
        tool: ToolKind | None = None,
        gui: bool = False,
        q0: np.ndarray | None = None,
        cache_dir: Path | None = None,
        true_frame_errors: np.ndarray | None = None,
    ) -> None:
        self.config = config
        self.seed = int(seed)
        if tool is None:
            tool = ToolKind.HOT_STAB if config.task is TaskName.HOT_STAB else ToolKind.TORQUE_TOOL
        self.tool = tool
        self.robot = robot_with_tool(tool, TA40)
        """The arm model a controller knows (nominal DH, this tool)."""
        self.rig = StereoRig.from_config(config)
        if true_frame_errors is None and config.arm.true_errors_seed is not None:
            true_frame_errors = true_error_set(np.random.default_rng(config.arm.true_errors_seed))
        self.true_frame_errors = (
            None if true_frame_errors is None else np.array(true_frame_errors, dtype=float)
        )
        self.dt_s = config.physics.time_step_s
        root = np.random.default_rng(self.seed)
        self._rng_base, self._rng_encoder, self._rng_image = root.spawn(3)
        # Its own stream, so that adding the tool's sensors changed no other draw.
        self._rng_tool = np.random.default_rng(np.random.SeedSequence([self.seed, TOOL_STREAM]))
        # A fourth stream, spawned after the others, so that they (and so every episode without
        # faults) are unchanged by it.
        (rng_faults,) = root.spawn(1)
        left = self.rig.left
        self._faults = FaultSchedule(config.faults, rng_faults, (left.width_px, left.height_px))
        self._truth = TruthSeal()
        self._client = BulletClient(gui=gui)
        try:
            self._build(q0, cache_dir or default_cache_dir(), gui)
        except BaseException:
            self._client.close()
            raise

    # --- construction ---------------------------------------------------------------------------

    def _build(self, q0: np.ndarray | None, cache_dir: Path, gui: bool) -> None:
        cfg = self.config
        c = self._client
        c.configure(self.dt_s, cfg.physics.gravity_m_s2)
        self._time_s = 0.0
        self._steps = 0
        self.wall_times = WallTimes()
        """Wall time spent so far on physics, rendering and the water model."""

        d = cfg.drift
        self.envelope = DockingEnvelope.from_config(d.envelope)
        profile = drift_mod.DriftProfile(d.profile.value)
        self.drift_params = drift_mod.DriftParams(
            profile=profile,
            sigma_mm=d.sigma_mm,
            sigma_deg=d.sigma_deg,
            tau_s=d.tau_s,
            gust_rate_per_min=d.gust_rate_per_min,
            gust_amplitude_mm=d.gust_amplitude_mm,
            gust_duration_s=d.gust_duration_s,
        )
        self.T_world_dock = cfg.rov.T_world_dock.T
        self._motion = drift_mod.BaseMotion(
            self.T_world_dock, self.envelope, self.drift_params, self.dt_s, self._rng_base
        )
        self._docking_offset = self._motion.docking_offset
        self._base_log_t: list[float] = []
        self._base_log_T: list[np.ndarray] = []

        # Tiles, not one huge box: the GUI's renderer is slow on triangles far larger than the
        # view. Headless, the floor's top is composited (TexturedPlane) rather than drawn: the
        # CPU renderer spent 15-20 ms an image on it, mostly where the panel hides it.
        floor_rgba = (0.32, 0.3, 0.24, 1.0)
        floor = [
            Box(translate(x, y, -0.05), (1.0, 1.0, 0.05), floor_rgba)
            for x in np.arange(-3.0, 5.0, 2.0) + 1.0
            for y in np.arange(-4.0, 4.0, 2.0) + 1.0
        ]
        T_world_floor = translate(z=cfg.site.seafloor_z_m)
        (self.floor_body,) = c.create_static_body(floor, T_world_floor, drawn=gui)

        p = cfg.site.panel
        self.T_world_panel = p.T_world_panel.T
        self.cad = PanelCAD.from_config(cfg)
        """The panel's CAD (what a controller may know of the panel)."""
        self.texture_spec = self.cad.texture_spec
        if self.cad.texture_file is not None:
            texture_png = self.cad.texture_file
        else:
            texture_png = ensure_texture_png(self.cad.texture_spec, cache_dir / "textures")
        # The cameras see the panel as built; the controller's map comes from the CAD alone.
        texture_png = ensure_as_built_png(
            texture_png, AsBuiltSpec(p.as_built.level, p.as_built.seed), p.size_m,
            np.array(self.cad.map_exclusions(margin_m=0.0)), cache_dir / "textures",
        )  # fmt: skip
        self.as_built_png = texture_png
        """The face image the cameras see (ground truth: the CAD's texture plus the wear)."""
        self.interfaces: dict[str, dict] = {
            name: {"spec": i.spec, "center_m": i.center_m}
            for name, i in self.cad.interfaces.items()
        }
        # Headless, the face is composited by warping (TexturedPlane); the GUI draws it too.
        self.panel_body = c.create_plate(
            self.T_world_panel, p.size_m, p.thickness_m, texture_png if gui else None
        )
        normal_z = float(self.T_world_panel[2, 2])
        self._planes = [
            TexturedPlane.from_png(
                texture_png, p.size_m, self.T_world_panel,
                shade=AMBIENT_LIGHT + DIFFUSE_LIGHT * max(0.0, normal_z), body_id=self.panel_body,
            ),
            TexturedPlane(
                np.full((4, 4, 3), np.round(255 * np.array(floor_rgba[:3])), np.uint8),
                (8.0, 8.0), T_world_floor @ translate(x=1.0), shade=AMBIENT_LIGHT + DIFFUSE_LIGHT,
                body_id=self.floor_body,
            ),
        ]  # fmt: skip
        self.site_bodies = [self.panel_body]
        for name, entry in self.interfaces.items():
            iface = self.cad.interfaces[name]
            T_world_iface = self.T_world_panel @ iface.T_panel_iface
            entry.update(
                kind=iface.kind, T_world_iface=T_world_iface,
                T_iface_world=np.linalg.inv(T_world_iface),
            )  # fmt: skip
            if iface.kind is InterfaceKind.HOT_STAB:
                self.site_bodies += c.create_static_body(
                    iface.spec.receptacle_solids(), T_world_iface, iface.spec.receptacle_mesh()
                )
            else:
                self.site_bodies += c.create_static_body(
                    iface.spec.bucket_solids(), T_world_iface, iface.spec.bucket_mesh()
                )
                entry["paddle"] = c.create_revolute_body(
                    T_world_iface @ iface.spec.T_iface_paddle_joint, iface.spec.paddle_solids(), 2.0
                )
                self.site_bodies.append(entry["paddle"])

        T_world_base = self._motion.T_world_base
        self._arm = TA40Arm(
            c, self.robot, urdf=self._urdf_file(cache_dir), base_T_world=T_world_base,
            check_frames=self.true_frame_errors is None,
        )  # fmt: skip
        rov = cfg.rov
        half = tuple(s / 2 for s in rov.body_size_m)
        self._T_base_body = rov.T_base_body.T
        (self.rov_body,) = c.create_static_body(
            [Box(np.eye(4), half, (0.9, 0.9, 0.85, 1.0))], T_world_base @ self._T_base_body
        )
        # The arm's mount sits in the vehicle's frame; the links that move may still hit it.
        for link in (BASE_LINK_INDEX, self._arm.link_indices[1]):
            c.disable_collision(self._arm.body, link, self.rov_body, BASE_LINK_INDEX)
        spec = tool_spec(self.tool)
        compliance = spec.compliance if self._arm.compliance_indices else None
        a = cfg.arm
        self._servo_gains = (a.position_gain, a.velocity_gain, self.robot.torque_max_nm)
        if compliance is not None:
            # Force-limited centring motors: rigid below the breakaway force, yielding above.
            # Their targets never change and PyBullet keeps a motor's setting: set once.
            n = len(self._arm.compliance_indices)
            c.servo_joints(
                self._arm.body, self._arm.compliance_indices, np.zeros(n), np.zeros(n),
                self.dt_s / compliance.recentre_time_s, 1.0, [axis[3] for axis in compliance.axes],
            )  # fmt: skip
        self._valves = [e for e in self.interfaces.values() if "paddle" in e]
        self.q_survey = self.survey_configuration()
        start = self.q_survey if q0 is None else np.asarray(q0, dtype=float)
        self._arm.set_q(start)
        self._servo = IdealServo(self.robot, self.dt_s, start)
        self._servo_vmax, self._servo_amax = self._servo.vmax.copy(), self._servo.amax.copy()
        self._servo_changes = list(self._faults.servo_change_times_s())
        self._next_servo_change_s = self._servo_changes.pop(0) if self._servo_changes else math.inf
        self._max_force = {b: 0.0 for b in self.site_bodies + [self.rov_body, self.floor_body]}
        self._record_base(T_world_base)
        # The wrist F/T sensor carries everything past the flange: the float's links and the tool.
        flange = self._arm.link_indices[-1]
        self._tool_links = [i for i in c.link_indices_by_name(self._arm.body).values()
                            if i > flange]  # fmt: skip
        self._wrench_filtered = np.zeros(6)

    def _urdf_file(self, cache_dir: Path) -> Path:
        if self.true_frame_errors is None:
            return urdf_path(TOOL_URDF_NAMES[self.tool])
        text = make_urdf_for_tool(self.tool, TA40, self.true_frame_errors)
        name = hashlib.sha256(text.encode()).hexdigest()[:20]
        path = cache_dir / "urdf" / f"ta40_true_{name}.urdf"
        if not path.is_file():
            write_atomic(path, lambda p: p.write_text(text))
        return path

    # --- the base -----------------------------------------------------------------------------

    def _record_base(self, T_world_base: np.ndarray) -> None:
        self._base_log_t.append(self._time_s)
        self._base_log_T.append(T_world_base)

    # --- the robot's face ---------------------------------------------------------------------

    @property
    def time_s(self) -> float:
        """Simulation time since the episode started, seconds."""
        return self._time_s

    def step(self, n: int = 1) -> None:
        """Advance ``n`` physics steps: drift the base, servo, integrate and watch contacts."""
        c = self._check_open()
        arm = self._arm
        gains = self._servo_gains
        T_world_bases = self._motion.sample(n)  # (n, 4, 4): one draw for all the steps
        forces: dict[int, float] | None = None  # the contacts at the last step
        if self._faults.has_gusts:
            T_world_bases = self._add_gusts(T_world_bases)
        arm_poses = c.base_poses(arm.body, T_world_bases)
        rov_poses = c.base_poses(self.rov_body, T_world_bases @ self._T_base_body)
        for T_world_base, arm_pose, rov_pose in zip(T_world_bases, arm_poses, rov_poses,
                                                    strict=True):  # fmt: skip
            self._time_s += self.dt_s
            self._steps += 1
            if self._time_s >= self._next_servo_change_s:
                self._update_servo_limits()
            c.reset_base_pose(arm.body, arm_pose)
            c.reset_base_pose(self.rov_body, rov_pose)
            self._record_base(T_world_base)
            self._servo.advance()
            c.servo_joints(arm.body, arm.joint_indices, *self._servo.reference, *gains)
            for entry in self._valves:
                spec = entry["spec"]
                _, w = c.joint_state(entry["paddle"], 0)
                static = abs(w) < MOVING_SPEED_RAD_S
                torque = spec.breakout_torque_nm if static else spec.running_torque_nm
                if torque != entry.get("friction_nm"):  # likewise kept until it changes
                    c.set_joint_friction(entry["paddle"], 0, torque)
                    entry["friction_nm"] = torque
            t0 = time.perf_counter()
            c.step()
            self.wall_times.physics_s += time.perf_counter() - t0
            forces = c.contact_forces(arm.body)
            for body, f in forces.items():
                if f > self._max_force.get(body, 0.0):
                    self._max_force[body] = f
        self._filter_wrench(n * self.dt_s, touching=forces is None or bool(forces))

    def _filter_wrench(self, dt_s: float, touching: bool) -> None:
        """The F/T sensor's anti-alias filter, sampled once a control step; ``touching``: the
        arm has a contact at the last step (else the wrench is zero, and not asked for)."""
        tau = self.config.arm.tool_sensors.filter_time_s
        wrench = np.zeros(6)
        if touching:
            wrench = self._client.contact_wrench(self._arm.body, self._tool_links,
                                                 self._T_world_tool())  # fmt: skip
        alpha = 1.0 if tau <= 0 else 1.0 - math.exp(-dt_s / tau)
        self._wrench_filtered = self._wrench_filtered + alpha * (wrench - self._wrench_filtered)

    def read_tool(self) -> ToolReading:
        """The tool's sensors now, as a controller reads them: the float's stroke (its
        displacement transducers) and the wrist force/torque sensor (filtered), with noise and
        quantisation. A rigid tool reads zero stroke."""
        s = self.config.arm.tool_sensors
        rng = self._rng_tool
        stroke = np.zeros(3)
        if self._arm.compliance_indices:
            stroke = self._compliance_deflection()[:3] + rng.normal(0.0, s.stroke_noise_m, 3)
        if s.stroke_resolution_m > 0:
            stroke = np.round(stroke / s.stroke_resolution_m) * s.stroke_resolution_m
        noise = np.concatenate([rng.normal(0.0, s.force_noise_n, 3),
                                rng.normal(0.0, s.torque_noise_nm, 3)])  # fmt: skip
        wrench = self._wrench_filtered + noise
        if s.force_resolution_n > 0:
            wrench[:3] = np.round(wrench[:3] / s.force_resolution_n) * s.force_resolution_n
        return ToolReading(stroke, wrench, self._time_s)

    def _add_gusts(self, T_world_bases: np.ndarray) -> np.ndarray:
        """The base poses of the next steps (n, 4, 4) with the gust fault's motion added: each
        gust offset is applied in the docked frame, on top of the drift."""
        n = T_world_bases.shape[0]
        t = self._time_s + self.dt_s * np.arange(1, n + 1)
        offsets = self._faults.gust_offsets(t)
        if offsets is None:
            return T_world_bases
        T_world_dock = self._motion.T_world_dock
        T_dock_world = np.linalg.inv(T_world_dock)
        return T_world_dock @ offset_to_transform(offsets) @ T_dock_world @ T_world_bases

    def _update_servo_limits(self) -> None:
        """Apply the servo-degradation fault's limits from now on (at a window's start or end)."""
        scale = self._faults.servo_scale(self._time_s)
        self._servo.vmax = self._servo_vmax * scale
        self._servo.amax = self._servo_amax * scale
        self._next_servo_change_s = self._servo_changes.pop(0) if self._servo_changes else math.inf

    def read_joints(self) -> np.ndarray:
        """Joint encoder readings: true positions plus noise, quantised, shape (6,), radians."""
        q, _ = self._check_open().joint_states(self._arm.body, self._arm.joint_indices)
        a = self.config.arm
        q = q + self._rng_encoder.normal(0.0, a.encoder_noise_rad, 6)
        if a.encoder_resolution_rad > 0:
            q = np.round(q / a.encoder_resolution_rad) * a.encoder_resolution_rad
        if self._faults.has_encoder_fault:
            q = self._faults.encoder_reading(q, self._time_s)
        return q

    def command_joints(self, q: np.ndarray, qd: np.ndarray | None = None) -> None:
        """Set the servo goal; the servos move towards it within the speed and accel limits.

        Args:
            q: Goal joint positions, shape (6,), radians (clipped to the limits).
            qd: Joint velocities at the goal, shape (6,), rad/s, for streaming a trajectory;
                ``None`` is zero (come to rest at the goal).
        """
        self._check_open()
        self._servo.set_goal(q, qd)

    def command_velocities(self, qd: np.ndarray) -> None:
        """Track joint velocities, within the speed and accel limits, braking at joint limits.

        Args:
            qd: Joint velocities, shape (6,), rad/s.
        """
        self._check_open()
        qd = np.asarray(qd, dtype=float)
        if qd.shape != (6,) or not np.all(np.isfinite(qd)):
            raise SimulationError(f"qd: expected 6 finite joint velocities, got shape {qd.shape}")
        self._servo.set_velocity(qd)

    def capture_stereo(self, *, water: bool = True, segmentation: bool = False) -> StereoFrame:
        """Render both wrist cameras at the arm's true pose and apply the water model.

        Args:
            water: Apply the environment's underwater image model.
            segmentation: Also return per-pixel body ids.

        Returns:
            The stereo frame (depth and segmentation are simulator truth, for diagnostics).
        """
        T_world_left, T_world_right = self._T_world_cameras()
        rig = self.rig
        left = self._capture("left", rig.left, T_world_left, water, segmentation)
        right = self._capture("right", rig.right, T_world_right, water, segmentation)
        return StereoFrame(left, right, self._time_s)

    def capture_left(self, *, water: bool = True) -> CameraImage:
        """Render the left wrist camera alone at the arm's true pose (a tracking frame).

        Args:
            water: Apply the environment's underwater image model.
        """
        T_world_left, _ = self._T_world_cameras()
        return self._capture("left", self.rig.left, T_world_left, water, False)

    def _capture(
        self, camera: str, cam: PinholeCamera, T_world_cam: np.ndarray, water: bool, seg: bool
    ) -> CameraImage:
        """One wrist camera's image as the robot receives it: rendered, then the faults on."""
        faults = self._faults
        if not faults.affects_images:
            return self._render(cam, T_world_cam, water, seg, self.water_model)
        t = self._time_s
        base = self.water_model
        model = faults.water_model(base, t)
        img = self._render(cam, T_world_cam, water, seg, model)
        gain = faults.image_gain(base, t)
        if gain != 1.0 and (not water or model.water is WaterType.NONE):
            rgb = np.rint(img.rgb * np.float32(gain)).astype(np.uint8)
            img = CameraImage(rgb, img.depth_m, img.segmentation)
        disparity_px = cam.fx * self.rig.baseline_m / self._occlusion_range_m
        return faults.process_image(camera, img, t, disparity_px if camera == "right" else 0.0)

    @property
    def _occlusion_range_m(self) -> float:
        occ = self.config.faults.occlusion
        return 1.0 if occ is None else occ.range_m

    def render_view(
        self, cam: PinholeCamera, T_world_cam: np.ndarray, water: bool = True, seg: bool = False
    ) -> CameraImage:
        """Render any camera pose (diagnostics and tests; not part of the robot's face).

        Args:
            cam: Intrinsics.
            T_world_cam: Camera pose in the world, OpenCV axes, (4, 4), metres.
            water: Apply the underwater image model.
            seg: Also return per-pixel body ids.
        """
        self._truth.check("render_view")
        return self._render(cam, T_world_cam, water, seg, self.water_model)

    def _render(
        self, cam: PinholeCamera, T_world_cam: np.ndarray, water: bool, seg: bool,
        model: WaterModel,
    ) -> CameraImage:  # fmt: skip
        """``render_view`` with a given water model."""
        c = self._check_open()
        times = self.wall_times
        t0 = time.perf_counter()
        proj = gl_projection_from_K(cam, self.rig.near_m, self.rig.far_m)
        rgb, buf, seg_ids = c.render(
            gl_view_from_pose(T_world_cam), proj, cam.width_px, cam.height_px, segmentation=seg
        )
        depth = linearise_depth(buf, self.rig.near_m, self.rig.far_m)
        t1 = time.perf_counter()
        for plane in self._planes:
            plane.composite(cam, T_world_cam, rgb, depth, seg_ids)
        t2 = time.perf_counter()
        if water:
            rgb = degrade(rgb, depth, cam.K, model, self._rng_image)
        t3 = time.perf_counter()
        times.render_s += t1 - t0
        times.composite_s += t2 - t1
        times.water_s += t3 - t2
        return CameraImage(rgb, depth, seg_ids)

    def external_view(self, target: str, size_px: tuple[int, int] = (640, 480)) -> np.ndarray:
        """An onlooker's view of the site (diagnostics, videos, ``render``): from 1.6 m back
        towards the ROV, off to port and up, looking at an interface; no water.

        Args:
            target: Interface name to look at.
            size_px: Image width and height.

        Returns:
            RGB image, (height, width, 3) uint8.
        """
        self._truth.check("external_view")
        w, h = size_px
        cam = PinholeCamera(fx=0.8 * w, fy=0.8 * w, cx=w / 2, cy=h / 2, width_px=w, height_px=h)
        aim = self.T_world_interface(target)[:3, 3]
        back = self.T_world_dock[:3, 3] - aim
        back[2] = 0.0
        back /= np.linalg.norm(back)
        side = np.cross([0.0, 0.0, 1.0], back)
        eye = aim + 1.6 * back + 0.7 * side + np.array([0.0, 0.0, 0.6])
        forward = (aim - eye) / np.linalg.norm(aim - eye)
        right = np.cross(forward, [0.0, 0.0, 1.0])
        right /= np.linalg.norm(right)
        T_world_cam = np.eye(4)  # OpenCV axes: x right, y down, z forward
        T_world_cam[:3, :3] = np.column_stack([right, np.cross(forward, right), forward])
        T_world_cam[:3, 3] = eye
        return self.render_view(cam, T_world_cam, water=False).rgb

    @property
    def water_model(self) -> WaterModel:
        """The environment's underwater image model."""
        w = self.config.water
        return WaterModel(water=WaterType(w.type.value), turbidity=w.turbidity)

    def add_textured_plate(
        self,
        texture: np.ndarray,
        size_m: tuple[float, float],
        T_world_face: np.ndarray,
        thickness_m: float = 0.01,
    ) -> int:
        """Put a flat textured plate in the world (e.g. a calibration target), seen by the cameras.

        Args:
            texture: Face image, (H, W, 3) uint8 RGB; row 0 is the face's +y edge, column 0 its
                -x edge, seen from the front (+z).
            size_m: Face width (x) and height (y), metres.
            T_world_face: Pose of the face centre, z out of the face, (4, 4), metres.
            thickness_m: Plate thickness behind the face.

        Returns:
            The plate's body id.
        """
        c = self._check_open()
        body = c.create_plate(T_world_face, size_m, thickness_m, None)
        shade = AMBIENT_LIGHT + DIFFUSE_LIGHT * max(0.0, float(np.asarray(T_world_face)[2, 2]))
        self._planes.append(TexturedPlane(texture, size_m, T_world_face, shade, body))
        return body

    def move_textured_plate(self, body: int, T_world_face: np.ndarray) -> None:
        """Move a plate made by ``add_textured_plate``."""
        c = self._check_open()
        for plane in self._planes:
            if plane.body_id == body:
                plane.T_world_face = np.asarray(T_world_face, dtype=float)
                c.set_base_pose(body, plane.T_world_face)
                return
        raise SimulationError(f"no textured plate with body id {body}")

    # --- geometry a controller may know (from the panel CAD and the nominal model) -------------

    def survey_configuration(self) -> np.ndarray:
        """Joint positions that put the stereo rig square in front of the panel centre, at the
        configured survey distance, when the ROV sits at its nominal dock (nominal model); if
        the arm cannot reach that view, the best-ranked survey view (``survey_start``).

        Returns:
            Joint positions, shape (6,), radians.

        Raises:
            SimulationError: If no survey view is feasible, saying what ruled them out.
        """
        cams = self.config.cameras
        rig = SurveyRig.from_cameras(self.rig.T_flange_left, self.rig.T_left_right,
                                     self.rig.left, self.rig.right)  # fmt: skip
        try:
            return survey_start(
                np.linalg.inv(self.T_world_panel) @ self.T_world_dock, self.robot, rig,
                tuple(self.config.site.panel.size_m), cams.survey_distance_m,
                Q_REF,
            )  # fmt: skip
        except SurveyPlanError as e:
            raise SimulationError(f"{self.config.source}: {e}") from None

    # --- ground truth (scoring and diagnostics only) ------------------------------------------
    # Every accessor here raises while the seal is engaged (``sealed``), outside its key's
    # ``open``. The sensor models read the same truth through the private forms below.

    def sealed(self) -> contextlib.AbstractContextManager[TruthKey]:
        """Seal the ground truth for a ``with`` block, while a controller runs on this world:
        every truth accessor raises ``GroundTruthSealedError`` meanwhile, except inside the
        block's key's ``open`` (``ta40_task.sim.truth``)."""
        return self._truth.engaged()

    @property
    def true_docking_offset(self) -> np.ndarray:
        """Where the vehicle docked: the offset of the docked base frame in the nominal one,
        ``(x, y, z, roll, pitch, yaw)``, shape (6,), metres and radians."""
        self._truth.check("true_docking_offset")
        return self._docking_offset.copy()

    def true_T_world_base(self) -> np.ndarray:
        """True pose of the arm base (DH frame 0) in the world now, (4, 4), metres."""
        self._truth.check("true_T_world_base")
        return self._base_log_T[-1].copy()

    def true_base_trajectory(self) -> tuple[np.ndarray, np.ndarray]:
        """The true base pose over the episode: times (n,) s and poses (n, 4, 4) m."""
        self._truth.check("true_base_trajectory")
        return np.array(self._base_log_t), np.array(self._base_log_T)

    def true_q(self) -> np.ndarray:
        """True joint positions, shape (6,), radians."""
        self._truth.check("true_q")
        return self._check_open().joint_states(self._arm.body, self._arm.joint_indices)[0]

    def true_T_world_flange(self) -> np.ndarray:
        """True pose of the flange (URDF link_6) in the world, (4, 4), metres."""
        self._truth.check("true_T_world_flange")
        return self._T_world_flange()

    def _T_world_flange(self) -> np.ndarray:
        return self._check_open().link_pose(self._arm.body, self._arm.link_indices[-1])

    def true_T_world_tool(self) -> np.ndarray:
        """True pose of the tool TCP in the world, (4, 4), metres."""
        self._truth.check("true_T_world_tool")
        return self._T_world_tool()

    def _T_world_tool(self) -> np.ndarray:
        return self._check_open().link_pose(self._arm.body, self._arm.tool_index)

    def true_compliance_deflection(self) -> np.ndarray:
        """Deflection of the tool's compliance unit, shape (5,): x, y, z (m) and tilt about x,
        y (rad) in the tool frame (``ToolCompliance.axes``); empty for a rigid tool."""
        self._truth.check("true_compliance_deflection")
        return self._compliance_deflection()

    def _compliance_deflection(self) -> np.ndarray:
        if not self._arm.compliance_indices:
            return np.zeros(0)
        x, _ = self._check_open().joint_states(self._arm.body, self._arm.compliance_indices)
        return x

    def true_T_world_cameras(self) -> tuple[np.ndarray, np.ndarray]:
        """True poses of the left and right cameras (OpenCV axes) in the world, (4, 4) each
        (after a mount-shift fault, where the knocked mount put them)."""
        self._truth.check("true_T_world_cameras")
        return self._T_world_cameras()

    def _T_world_cameras(self) -> tuple[np.ndarray, np.ndarray]:
        T = self._T_world_flange()
        if not self._faults.has_mount_shift:
            return T @ self.rig.T_flange_left, T @ self.rig.T_flange_right
        T_flange_left = self._T_flange_left()
        return T @ T_flange_left, T @ (T_flange_left @ self.rig.T_left_right)

    def true_T_flange_left(self) -> np.ndarray:
        """True pose of the left camera on the flange now, (4, 4), metres: the rig's, or where
        a mount-shift fault knocked it."""
        self._truth.check("true_T_flange_left")
        return self._T_flange_left()

    def _T_flange_left(self) -> np.ndarray:
        T_knock = self._faults.T_left_knocked(self._time_s)
        if T_knock is None:
            return self.rig.T_flange_left
        return self.rig.T_flange_left @ T_knock

    def true_fault_log(self) -> list[dict]:
        """The faults injected in this episode (the drawn schedule), JSON-ready, for scoring
        only: one dict per configured fault with ``kind``, ``start_s``, ``end_s`` (``None``: to
        the end of the episode), its parameters and its drawn details (``ta40_task.sim.faults``).
        Empty without faults."""
        self._truth.check("true_fault_log")
        return self._faults.true_log()

    def T_world_interface(self, name: str) -> np.ndarray:
        """Pose of an interface frame (mouth centre, z out of the panel) in the world."""
        self._truth.check("T_world_interface")
        return self.interfaces[self._iface(name)]["T_world_iface"].copy()

    def _iface(self, name: str) -> str:
        if name not in self.interfaces:
            raise SimulationError(f"no interface named {name!r}; have {sorted(self.interfaces)}")
        return name

    def touching_site(self) -> bool:
        """Ground truth: the arm or its tool touches the panel, an interface or the sea floor."""
        self._truth.check("touching_site")
        c = self._check_open()
        forces = c.contact_forces(self._arm.body)
        return any(
            c.penetration_m(self._arm.body, b) > 0.0 or bool(forces.get(b))
            for b in [*self.site_bodies, self.floor_body]
        )

    @property
    def max_contact_force_n(self) -> float:
        """Largest contact force between the arm (with its tool) and anything, this episode."""
        self._truth.check("max_contact_force_n")
        return max(self._max_force.values())

    def hot_stab_outcome(
        self, name: str, T_world_tool: np.ndarray | None = None
    ) -> HotStabOutcome:
        """Score a hot-stab insertion from simulator state.

        Args:
            name: The receptacle.
            T_world_tool: ``true_T_world_tool()`` if the caller has just read it, (4, 4), m;
                None reads it.
        """
        self._truth.check("hot_stab_outcome")
        entry = self.interfaces[self._iface(name)]
        if T_world_tool is None:
            T_world_tool = self._T_world_tool()
        T_iface_tool = entry["T_iface_world"] @ T_world_tool
        return score_hot_stab(name, entry["spec"], T_iface_tool, self.max_contact_force_n,
                              self.config.site.damage_force_n)  # fmt: skip

    def valve_outcome(self, name: str, commanded_rad: float) -> ValveOutcome:
        """Score a valve turn from simulator state."""
        self._truth.check("valve_outcome")
        entry = self.interfaces[self._iface(name)]
        if "paddle" not in entry:
            raise SimulationError(f"interface {name!r} is not a valve")
        angle, _ = self._check_open().joint_state(entry["paddle"], 0)
        return score_valve(name, angle, commanded_rad, self.max_contact_force_n,
                           self.config.site.damage_force_n)  # fmt: skip

    # --- lifetime -----------------------------------------------------------------------------

    def _check_open(self) -> BulletClient:
        if self._client.closed:
            raise SimulationError("the world is closed")
        return self._client

    @property
    def arm(self) -> TA40Arm:
        """The arm's body in the physics world (simulator side only; sealed like the truth)."""
        self._truth.check("arm")
        return self._arm

    @property
    def client(self) -> BulletClient:
        """The PyBullet adapter (simulator side only; sealed like the truth)."""
        self._truth.check("client")
        return self._check_open()

    def close(self) -> None:
        """Release the physics client; safe to call twice."""
        self._client.close()

    def __enter__(self) -> SubseaWorld:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
