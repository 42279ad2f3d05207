"""The closed loop: localise, map the program into the base frame, plan, execute, re-localise.

The executor talks to the arm only through ``RobotInterface`` (encoders, servo goals, images,
time) and knows only what a real system knows: the kinematic model, the calibrated rig, the
localiser built from the panel CAD, and the nominal docking plan. It imports nothing from the
simulator. In ``ORACLE`` mode a caller-supplied function gives it the true base pose; that mode
is for diagnostics only.

Free-space joint moves are planned with Ruckig and streamed. Fine segments (lines and turns) are
tracked in the panel frame: every control step, the path's current tool pose is mapped through
the latest base estimate, smoothed so that a new estimate never makes the arm jump, and solved by
IK. In ``CLOSED`` mode the base is re-localised at checkpoints and periodically during fine
segments.
"""

from __future__ import annotations

import dataclasses
import enum
import math
from collections.abc import Callable

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from ta40_task.kinematics import RobotDescription, fk, ik
from ta40_task.motion.cartesian import plan_line
from ta40_task.motion.joint import plan_joint_move
from ta40_task.motion.trajectory import MotionStatus
from ta40_task.panel.cad import PanelCAD
from ta40_task.robot_interface import RobotInterface
from ta40_task.tasks.plan import pose_in_panel, survey_joints
from ta40_task.tasks.schema import JointMove, Line, TaskProgram, Turn
from ta40_task.vision.localise import Localiser
from ta40_task.vision.rig import StereoCalibration


class Mode(enum.Enum):
    """Where the executor's base pose comes from."""

    CLOSED = "closed"
    """Localised by the wrist cameras (the product)."""
    OPEN = "open"
    """The nominal docking pose: the offline program replayed as if docked as planned."""
    ORACLE = "oracle"
    """The simulator's true base pose (diagnostics only)."""


class Cause(enum.Enum):
    """Why an execution stopped early (``NONE``: it ran to the end)."""

    NONE = "none"
    LOCALISATION = "localisation"
    UNREACHABLE = "unreachable"
    LIMITS = "limits"
    COLLISION = "collision"
    TOLERANCE = "tolerance"
    TIMEOUT = "timeout"


@dataclasses.dataclass(frozen=True)
class ExecutorConfig:
    """Executor settings.

    Attributes:
        control_dt_s: Control period.
        settle_s: Hold before a capture, so that the arm is still.
        relocalise_period_s: Re-localisation period during fine segments (CLOSED); 0 only at
            checkpoints.
        estimate_time_constant_s: Smoothing of base estimate updates during motion.
        survey_shifts_m: Alternative survey aims (panel x, y offsets) tried when localisation
            fails at the first one.
        gate_m: A re-localisation further than this from the current estimate is rejected (the
            base cannot have moved that far; close to the panel, few features can give a
            confident but wrong pose).
        gate_deg: Likewise for rotation.
        gate_growth_m_s: The gate widens by this for every second since the last accepted
            estimate (the base keeps drifting meanwhile).
    """

    control_dt_s: float = 1.0 / 60.0
    settle_s: float = 0.5
    relocalise_period_s: float = 0.5
    estimate_time_constant_s: float = 0.3
    survey_shifts_m: tuple[tuple[float, float], ...] = ((0.0, 0.0), (0.15, 0.0), (-0.15, 0.0))
    gate_m: float = 0.010
    gate_deg: float = 0.5
    gate_growth_m_s: float = 0.010


@dataclasses.dataclass(frozen=True)
class ExecutionResult:
    """What the executor did.

    Attributes:
        completed: Every segment was carried out.
        cause: Why it stopped early, or ``NONE``.
        detail: An explanation.
        T_panel_base: The last base estimate, (4, 4) (NaN if there was none).
        relocalisations: Successful localisations made.
        localisation_failures: Failed attempts.
        segments_done: Segments carried out.
    """

    completed: bool
    cause: Cause
    detail: str
    T_panel_base: np.ndarray
    relocalisations: int
    localisation_failures: int
    segments_done: int


def _blend(T_a: np.ndarray, T_b: np.ndarray, w: float) -> np.ndarray:
    """Pose part-way from ``T_a`` to ``T_b`` (``w`` in [0, 1])."""
    rots = Rotation.from_matrix(np.stack([T_a[:3, :3], T_b[:3, :3]]))
    T = np.eye(4)
    T[:3, :3] = Slerp([0.0, 1.0], rots)(w).as_matrix()
    T[:3, 3] = (1 - w) * T_a[:3, 3] + w * T_b[:3, 3]
    return T


class Executor:
    """Runs task programs on an arm through the robot interface.

    Args:
        robot: The arm (encoders, servo goals, images, time).
        model: The kinematic model the controller knows, with the program's tool.
        localiser: The base localiser (calibrated rig, panel map).
        cad: The panel CAD.
        calib: The calibrated rig (for the survey pose).
        T_panel_dock: The nominal docking pose of the base in the panel frame, (4, 4).
        survey_distance_m: Camera distance of the survey pose.
        config: Settings.
        base_oracle: For ``Mode.ORACLE`` only: returns the true ``T_panel_base``.
    """

    def __init__(
        self,
        robot: RobotInterface,
        model: RobotDescription,
        localiser: Localiser,
        cad: PanelCAD,
        calib: StereoCalibration,
        T_panel_dock: np.ndarray,
        survey_distance_m: float,
        config: ExecutorConfig | None = None,
        base_oracle: Callable[[], np.ndarray] | None = None,
    ) -> None:
        self.robot = robot
        self.model = model
        self.localiser = localiser
        self.cad = cad
        self.calib = calib
        self.T_panel_dock = np.asarray(T_panel_dock, dtype=float)
        self.survey_distance_m = survey_distance_m
        self.config = config or ExecutorConfig()
        self.base_oracle = base_oracle
        self._relocs = 0
        self._reloc_fails = 0
        self._last_fix_s = 0.0

    # --- the base estimate ----------------------------------------------------------------

    def _localise(self, current: np.ndarray | None = None) -> np.ndarray | None:
        """Capture and localise; with ``current``, accept only an estimate consistent with it
        (an innovation gate that widens with the time since the last accepted fix)."""
        pair = self.robot.capture_stereo()
        q = self.robot.read_joints()
        res = self.localiser.localise(pair.left, pair.right, q)
        ok = res.ok
        if ok and current is not None:
            d = np.linalg.inv(current) @ res.T_panel_base
            angle = math.degrees(Rotation.from_matrix(d[:3, :3]).magnitude())
            age = self.robot.time_s - self._last_fix_s
            gate = self.config.gate_m + self.config.gate_growth_m_s * age
            rot_gate = self.config.gate_deg * gate / self.config.gate_m
            ok = np.linalg.norm(d[:3, 3]) <= gate and angle <= rot_gate
        if not ok:
            self._reloc_fails += 1
            return None
        self._relocs += 1
        self._last_fix_s = self.robot.time_s
        return res.T_panel_base

    def _measure(self, mode: Mode, current: np.ndarray) -> np.ndarray | None:
        if mode is Mode.OPEN:
            return current
        if mode is Mode.ORACLE:
            if self.base_oracle is None:
                raise ValueError("base_oracle: Mode.ORACLE needs a base_oracle function")
            return self.base_oracle()
        return self._localise(current)

    # --- motion -----------------------------------------------------------------------------

    def _stream(self, q: np.ndarray, qd: np.ndarray) -> None:
        dt = self.config.control_dt_s
        for k in range(len(q)):
            self.robot.command_joints(q[k], qd[k])
            self.robot.advance(dt)

    def _hold(self, q: np.ndarray, seconds: float) -> None:
        self.robot.command_joints(q)
        self.robot.advance(seconds)

    def _joint_move(self, q0: np.ndarray, q1: np.ndarray, scale: float) -> MotionStatus:
        plan = plan_joint_move(q0, q1, self.model, self.config.control_dt_s, speed_scale=scale)
        if plan.ok:
            self._stream(plan.trajectory.q, plan.trajectory.qd)
        return plan.status

    # --- the program ----------------------------------------------------------------------

    def run(self, program: TaskProgram, mode: Mode) -> ExecutionResult:
        """Carry out a program.

        Returns:
            The result; on failure the arm is left holding its last commanded position.
        """
        self._relocs = self._reloc_fails = 0
        cfg = self.config
        q = self.robot.read_joints()
        T_pb = self.T_panel_dock.copy()
        q_ref = np.radians([40.0, 40.0, 0.0, 0.0, 60.0, 0.0])

        def fail(cause: Cause, detail: str, done: int) -> ExecutionResult:
            return ExecutionResult(
                False, cause, detail, T_pb, self._relocs, self._reloc_fails, done
            )

        # 1. Find the base.
        if mode is Mode.CLOSED:
            found = None
            for dx, dy in cfg.survey_shifts_m:
                T_aim = self.T_panel_dock.copy()
                T_aim[:3, 3] -= (dx, dy, 0.0)  # aim elsewhere on the panel
                c = self.calib
                q_s = survey_joints(
                    T_aim, self.model, c.T_flange_left, c.baseline_m, self.survey_distance_m, q_ref
                )
                if q_s is None:
                    continue
                if self._joint_move(q, q_s, 0.5) is not MotionStatus.OK:
                    continue
                q = q_s
                self._hold(q, cfg.settle_s)
                found = self._localise()
                if found is not None:
                    break
            if found is None:
                return fail(Cause.LOCALISATION, "no survey pose gave a base estimate", 0)
            T_pb = found
        else:
            T_pb = self._measure(mode, T_pb)

        # 2. The segments.
        for i, seg in enumerate(program.segments):
            if isinstance(seg, JointMove):
                T_goal = np.linalg.inv(T_pb) @ pose_in_panel(program.poses[seg.to], self.cad)
                sol = ik(T_goal @ np.linalg.inv(self.model.tool), q, self.model)
                if not sol.ok:
                    return fail(Cause.UNREACHABLE, f"segment {i}: pose {seg.to!r} {sol.reason}", i)
                status = self._joint_move(q, sol.q, seg.speed_scale)
                if status is not MotionStatus.OK:
                    return fail(Cause.LIMITS, f"segment {i}: {status.value}", i)
                q = sol.q
                if seg.checkpoint and mode is not Mode.OPEN:
                    self._hold(q, cfg.settle_s)
                    new = self._measure(mode, T_pb)
                    if new is not None:
                        T_pb = new
                        # Correct the pose just reached with the fresh estimate.
                        T_goal = np.linalg.inv(T_pb) @ pose_in_panel(
                            program.poses[seg.to], self.cad
                        )
                        sol = ik(T_goal @ np.linalg.inv(self.model.tool), q, self.model)
                        if sol.ok and self._joint_move(q, sol.q, 0.2) is MotionStatus.OK:
                            q = sol.q
                            self._hold(q, cfg.settle_s)
                continue
            result = self._fine_segment(i, seg, program, q, T_pb, mode)
            if isinstance(result, ExecutionResult):
                return result
            q, T_pb = result
        return ExecutionResult(True, Cause.NONE, "", T_pb, self._relocs, self._reloc_fails,
                               len(program.segments))  # fmt: skip

    def _fine_segment(self, i, seg, program, q, T_pb, mode):
        """A line or turn, tracked in the panel frame with live base estimates."""
        cfg = self.config
        T_base_tool0 = fk(q, self.model) @ self.model.tool
        T_panel_start = T_pb @ T_base_tool0
        if isinstance(seg, Line):
            T_panel_goal = pose_in_panel(program.poses[seg.to], self.cad)
            speed = dict(
                speed_m_s=seg.speed_m_s, accel_m_s2=seg.accel_m_s2, jerk_m_s3=seg.jerk_m_s3
            )
        else:
            assert isinstance(seg, Turn)
            T_panel_goal = T_panel_start.copy()
            T_panel_goal[:3, :3] = T_panel_start[:3, :3] @ Rotation.from_rotvec(
                [0.0, 0.0, -math.radians(seg.angle_deg)]).as_matrix()  # fmt: skip
            speed = dict(speed_m_s=0.01, angular_speed_rad_s=math.radians(seg.speed_deg_s))
        # The timing comes from a plan of the segment for the current estimate.
        plan = plan_line(T_base_tool0, np.linalg.inv(T_pb) @ T_panel_goal, q, self.model,
                         cfg.control_dt_s, **speed)  # fmt: skip
        if not plan.ok:
            cause = Cause.UNREACHABLE if plan.status is MotionStatus.UNREACHABLE else Cause.LIMITS
            return ExecutionResult(False, cause, f"segment {i}: {plan.status.value} {plan.detail}",
                                   T_pb, self._relocs, self._reloc_fails, i)  # fmt: skip
        # The path in the panel frame, at the planned samples.
        T_panel_path = [T_pb @ fk(qk, self.model) @ self.model.tool for qk in plan.trajectory.q]
        n = len(T_panel_path)
        period = max(1, round(cfg.relocalise_period_s / cfg.control_dt_s))
        alpha = 1.0 - math.exp(-cfg.control_dt_s / cfg.estimate_time_constant_s)
        T_est, T_target = T_pb, T_pb
        tool_inv = np.linalg.inv(self.model.tool)
        q_prev = q
        # After the path, keep tracking its end for the settle time: holding joint angles while
        # the tool is engaged would let the drifting base push it into the receptacle.
        n_settle = max(1, round(cfg.settle_s / cfg.control_dt_s))
        for step in range(n + n_settle):
            k = min(step, n - 1)
            if mode is Mode.ORACLE:
                T_target = self._measure(mode, T_target)
            elif (
                mode is Mode.CLOSED
                and cfg.relocalise_period_s > 0
                and step > 0
                and step % period == 0
            ):
                new = self._localise(T_target)
                if new is not None:
                    T_target = new
            T_est = T_target if mode is Mode.ORACLE else _blend(T_est, T_target, alpha)
            sol = ik(np.linalg.inv(T_est) @ T_panel_path[k] @ tool_inv, q_prev, self.model)
            if not sol.ok:
                return ExecutionResult(False, Cause.UNREACHABLE, f"segment {i}: {sol.reason}",
                                       T_est, self._relocs, self._reloc_fails, i)  # fmt: skip
            qd = (sol.q - q_prev) / cfg.control_dt_s
            self.robot.command_joints(sol.q, qd)
            self.robot.advance(cfg.control_dt_s)
            q_prev = sol.q
        return q_prev, T_est
