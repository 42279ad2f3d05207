"""The closed loop: localise, map the program into the base frame, plan, execute, re-localise.

The executor talks to the arm only through ``RobotInterface`` (encoders, servo goals, images,
time) and knows only what a real system knows: the kinematic model, the calibrated rig, the
localiser built from the panel CAD, and the nominal docking plan. It imports nothing from the
simulator. In ``ORACLE`` mode a caller-supplied function gives it the true base pose; that mode
is for diagnostics only.

Free-space joint moves are planned with Ruckig and streamed. Fine segments (lines and turns) are
planned as straight lines in the panel frame for the current estimate. In ``CLOSED`` mode the
base is re-localised at checkpoints (at rest) and on the fly at the distances a line names; a
fresh estimate re-solves the rest of the path, and the arm moves onto it with a jerk-limited
blend, so that it never jumps. The tool's compliance takes up what drift remains.

What is here is the program loop and its supervision. The base estimate's front end (stereo
and tracked fixes, the image checks, the innovation gate, the fix log and the drift
extrapolation) is ``ta40_task.fixes.FixSource``; the correction blend is
``ta40_task.motion.blend``.
"""

from __future__ import annotations

import dataclasses
import enum
import math
from collections.abc import Callable

import numpy as np
from scipy.spatial.transform import Rotation

from ta40_task.fixes import FixRecord, FixSource
from ta40_task.kinematics import RobotDescription, fk, ik
from ta40_task.motion.blend import BLEND_HORIZON_STEPS, blend_weights, held
from ta40_task.motion.cartesian import ik_path, plan_line
from ta40_task.motion.compliance import FloatFollowConfig, FloatFollower
from ta40_task.motion.joint import plan_joint_move, plan_stop
from ta40_task.motion.trajectory import JointTrajectory, MotionStatus
from ta40_task.panel.cad import PanelCAD
from ta40_task.plan_check import Collision, PlanChecker
from ta40_task.robot_interface import RobotInterface
from ta40_task.supervisor import (
    Decision,
    EngagementMonitor,
    LoggedDecision,
    Phase,
    Supervisor,
    SupervisorConfig,
    Verdict,
)
from ta40_task.tasks.plan import path_in_panel, plan_tool_path, pose_in_panel, tool_in_interface
from ta40_task.tasks.schema import JointMove, Line, TaskProgram, ToolPath, Turn
from ta40_task.tasks.survey_plan import (
    Q_REF,
    SurveyOrder,
    SurveyRig,
    SurveySearch,
    SurveySite,
    survey_planner,
)
from ta40_task.vision.localise import Localisation, Localiser
from ta40_task.vision.rig import StereoCalibration
from ta40_task.vision.track import PanelTracker

MAX_BACKOFF = 4
"""After failed on-the-fly fixes, the wait before the next grows up to this many periods."""
TURN_FLOAT_ALLOWANCE_M = 0.018
"""While turning, the float may take up this much more than its line left before the stall
rule backs off (so 30 mm of its 40)."""
RETREAT_FROM_READ_RAD = 0.2
"""A stop brakes lagging joints from the encoders' reading when all are within this of their
command (further, the encoders are not believed)."""
LAGGING_RAD = 0.01
"""A joint further than this from its command lags it (healthy joints stay within it)."""
RETREAT_PRESSED_M = 0.003
"""Retreating, a float compressed further than this along the axis holds the nose on a stop;
on a face or a lip (not behind an interface's mouth), it is pulled straight off before anything
across is followed."""
RETREAT_WAIT_STROKE_M = 0.012
"""A retreat stops along its path while the float is pushed this far across ..."""
RETREAT_WAIT_MAX_S = 5.0
"""... for at most this long in all."""
HOLD_FOLLOW_M = 0.005
"""While holding before an entry, the arm is moved back onto its pose once the estimate puts
it this far off."""
ALIGN_M = 0.0005
"""Before an entry, the arm is moved onto the axis if the estimate puts it further off."""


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
    BACK_OFF = "back_off"
    """The supervisor backed off an engagement and had no retries left (arm at the stand-off)."""
    HOLD = "hold"
    """The conditions for entering never came within the hold budget (arm at the stand-off)."""
    JOINT_TRACKING = "joint_tracking"
    """A joint did not follow its command (a lagging servo, a jumping or stuck encoder)."""
    PLAN_COLLISION = "plan_collision"
    """A planned motion would hit the site, as the CAD puts it at the current estimate."""


@dataclasses.dataclass(frozen=True)
class ExecutorConfig:
    """Executor settings.

    Attributes:
        control_dt_s: Control period.
        settle_s: Hold before a capture, so that the arm is still.
        correction_time_s: Shortest blend onto a path corrected by an on-the-fly
            re-localisation (the joint limits may need a longer one).
        full_update_max_deg: An on-the-fly fix whose base rotation is known to this (1 sigma)
            replaces the estimate; a less certain one only moves the working point.
        localisation_latency_s: Time from a capture to its estimate (the processing; the
            simulation does not run while the executor computes, so this is where the time
            goes). At rest the arm waits; on the fly it goes on along the old path meanwhile,
            and the estimate, of the base at the capture, arrives late. The three latencies
            cover every fix of 50 episodes run one at a time on the reference machine (2
            cores; ``ta40 bench episode``): stereo p99 381 to 405 ms, at most 439.
        survey_latency_s: The same for a survey fix, made with no estimate to start from
            (the whole map searched; the arm waits at rest): p99 341 to 378 ms, at most 388.
        survey_search: The survey views searched when the site's square-on view is not
            feasible or gives no estimate (``tasks.survey_plan``).
        survey_attempts: Most survey views localised from before the run aborts. A plain face
            in turbid water may need six (two of three such generated sites that gave up
            after four views localised by their sixth); each costs a few seconds in free water.
        gate_m: A re-localisation further than this from the current estimate is rejected (the
            base cannot have moved that far; close to the panel, few features can give a
            confident but wrong pose).
        gate_deg: Likewise for rotation.
        gate_growth_m_s: The gate widens by this for every second since the last accepted
            estimate (the base keeps drifting meanwhile; at 10 mm/s a good track 34 mm from
            an estimate 2 s old was turned away).
        drift_lead_s: On-the-fly fixes are extrapolated along the base's drift (its velocity
            from the last two fixes at the working point) to this long after they take effect:
            about a blend plus half a fix period, the middle of the time the estimate is used.
            0 turns the extrapolation off.
        drift_window_s: Two fixes further apart than this give no drift velocity.
        drift_max_m_s: Drift velocities above this are taken as this (a bad pair of fixes must
            not throw the arm).
        track_latency_s: Time from a capture to the estimate for an on-the-fly fix made by
            the tracker (one image, no feature search): p99 36 to 52 ms, at most 72. A refresh
            of the tracker's points (``track_min_points``) runs after the estimate, p99 91 to
            111 ms, well within the track period before the next capture.
        track_min_points: A track that leaves the tracker fewer points than this is followed by
            a feature search of the same image around the tracked pose, which gives it new ones
            (the view closes in as the tool nears the interface, and points leave it).
        supervisor: The supervisor's rules (go, hold, back off, retry, abort).
        follow: How the arm follows the tool's float while engaged.
        hold_period_s: While holding before an entry, the wait between fixes (besides their
            processing).
        retreat_speed_m_s: Speed of a back-off along the interface axis.
        retreat_margin: A back-off from a float being compressed (the vehicle closing in)
            leaves at this many times the compression's rate, if that is faster: slower, the
            float runs out of stroke before the arm gets away (a 115 mm/s surge bottomed a
            hot stab backing off at 50 mm/s, at 10 kN).
        retreat_max_speed_m_s: ... up to this.
        retreat_accel_m_s2: A back-off's acceleration along the axis (its line is slowed if
            that breaks a joint limit): a back-off from a surge must be at speed in a fraction
            of the float's stroke.
        retreat_jerk_m_s3: ... and its jerk.
    """

    control_dt_s: float = 1.0 / 60.0
    settle_s: float = 0.5
    correction_time_s: float = 0.3
    full_update_max_deg: float = 0.1
    localisation_latency_s: float = 0.45
    survey_latency_s: float = 0.4
    survey_search: SurveySearch = dataclasses.field(default_factory=SurveySearch)
    survey_attempts: int = 8
    gate_m: float = 0.010
    gate_deg: float = 0.5
    gate_growth_m_s: float = 0.020
    drift_lead_s: float = 0.5
    drift_window_s: float = 1.5
    drift_max_m_s: float = 0.05
    track_latency_s: float = 0.08
    track_min_points: int = 100
    supervisor: SupervisorConfig = dataclasses.field(default_factory=SupervisorConfig)
    follow: FloatFollowConfig = dataclasses.field(default_factory=FloatFollowConfig)
    hold_period_s: float = 0.3
    retreat_speed_m_s: float = 0.05
    retreat_margin: float = 1.5
    retreat_max_speed_m_s: float = 0.2
    retreat_accel_m_s2: float = 1.0
    retreat_jerk_m_s3: float = 10.0

    def retreat_speed(self, closing_m_s: float) -> float:
        """The speed of a back-off (m/s) from a float compressed at ``closing_m_s`` (m/s)."""
        fast = min(self.retreat_margin * max(closing_m_s, 0.0), self.retreat_max_speed_m_s)
        return max(self.retreat_speed_m_s, fast)


@dataclasses.dataclass(frozen=True)
class ExecutionResult:
    """What the executor did.

    Attributes:
        completed: Every segment was carried out.
        cause: Why it stopped early, or ``NONE``.
        detail: An explanation.
        T_panel_base: The last base estimate, (4, 4) (NaN if there was none).
        relocalisations: Successful localisations made (tracked ones included).
        localisation_failures: Failed attempts: fixes turned away by the gate, and stereo
            localisations that failed (a failed track is followed by one, and counts only
            through it).
        segments_done: Segments carried out.
        fixes: Every accepted localisation (``FixRecord``: its processing times are the
            localiser's or tracker's own, without the image capture).
        tracked: Accepted on-the-fly fixes that came from the tracker.
        aborted: The supervisor stopped the task on purpose, with the arm backed off to the
            stand-off (or never sent in).
        retries: Engagements tried again after a back-off.
        retry_time_s: Time from each back-off to the retried engagement's start, summed.
        decisions: The supervisor's log: ``{t_s, phase, decision, reason}`` each.
    """

    completed: bool
    cause: Cause
    detail: str
    T_panel_base: np.ndarray
    relocalisations: int
    localisation_failures: int
    segments_done: int
    fixes: tuple[FixRecord, ...] = ()
    tracked: int = 0
    aborted: bool = False
    retries: int = 0
    retry_time_s: float = 0.0
    decisions: tuple[dict, ...] = ()


@dataclasses.dataclass(frozen=True)
class _BackOff:
    """A fine segment stopped by the supervisor: the last command (positions (6,) rad, and
    velocities (6,) rad/s, None at rest), the estimate, why, and how fast the float was being
    compressed (m/s: the interface closing in on the tool)."""

    q: np.ndarray
    T_panel_base: np.ndarray
    reason: str
    qd: np.ndarray | None = None
    closing_m_s: float = 0.0


@dataclasses.dataclass(frozen=True)
class _Streamed:
    """How a streamed move ended: GO (done), or why it stopped; the last command (positions
    (6,) rad) and, if the arm was left moving, its velocities (6,) rad/s."""

    verdict: Verdict
    q: np.ndarray
    qd: np.ndarray | None = None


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
        tracker: Follows the panel between full localisations on the fly (left camera only);
            None makes every fix a full localisation.
        plan_checker: Checks every planned motion against the site's CAD at the current
            estimate before it is carried out; None checks nothing.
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
        tracker: PanelTracker | None = None,
        plan_checker: PlanChecker | None = None,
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
        self.tracker = tracker
        self.plan_checker = plan_checker
        self._sup = Supervisor(self.config.supervisor, 0)
        views = {} if cad is None else {
            n: (i.T_panel_iface, i.spec.outer_radius_m) for n, i in cad.interfaces.items()}
        self.fix_source = FixSource(robot, localiser, self.config, tracker, self._camera_fault,
                                    interfaces=views)  # fmt: skip

    @property
    def supervisor_log(self) -> tuple[LoggedDecision, ...]:
        """The supervisor's decisions so far in this run, oldest first."""
        return tuple(self._sup.log)

    def _camera_fault(self, why: str) -> None:
        """Log a bad camera frame (``FixSource`` reports it, once until it changes)."""
        self._sup.note(self.robot.time_s, Phase.CAMERAS, Verdict(Decision.HOLD, why))

    # --- the base estimate ----------------------------------------------------------------

    def _measure(self, mode: Mode, current: np.ndarray) -> np.ndarray | None:
        """The base estimate ``T_panel_base`` (4, 4) in ``mode``, from ``current``: itself
        (OPEN), the oracle's (ORACLE), or a gated stereo fix at rest (CLOSED; None if none)."""
        if mode is Mode.OPEN:
            return current
        if mode is Mode.ORACLE:
            if self.base_oracle is None:
                raise ValueError("base_oracle: Mode.ORACLE needs a base_oracle function")
            return self.base_oracle()
        fix = self.fix_source.localise(current)
        return None if fix is None else fix.T_panel_base

    # --- motion -----------------------------------------------------------------------------

    def _stream(self, traj: JointTrajectory, monitor: EngagementMonitor | None = None) -> _Streamed:
        """Stream a planned move; it stops (``_stop``) as soon as a joint does not follow.
        With ``monitor``, the tool is watched as in free water every step, and the move left
        the moment it touches (moving: the retreat that follows brakes it)."""
        dt = self.config.control_dt_s
        q_read = None
        for k in range(len(traj.q)):
            self.robot.command_joints(traj.q[k], traj.qd[k])
            self.robot.advance(dt)
            q_before, q_read = q_read, self.robot.read_joints()
            verdict = self._sup.tracking(traj.q[k], q_read, q_before)
            if verdict.decision is not Decision.GO:
                return _Streamed(verdict, self._stop(traj.q[k], traj.qd[k]))
            if monitor is not None:
                verdict = monitor.free_water(self.robot.read_tool())
                if verdict.decision is Decision.BACK_OFF:
                    return _Streamed(verdict, traj.q[k], traj.qd[k])
        return _Streamed(Verdict(Decision.GO), traj.q[-1])

    def _stop(self, q: np.ndarray, qd: np.ndarray | None) -> np.ndarray:
        """Brake from the last command (positions (6,) rad, velocities (6,) rad/s; None is at
        rest) to rest, the joints in phase and within the servos' acceleration (``plan_stop``),
        so that the servos follow it and are at rest when it ends: a motion planned from rest
        while the arm still moves is one they cannot follow joint for joint (a gust back-off
        swung the tool 77 mm off its line). The joints' goal where it ends.

        A joint that lags its command brakes from where its encoder has it (unless the
        encoders have jumped): it would otherwise go on pushing the tool into what stopped it.
        The others brake from their command, where their servos are. Not collision-checked:
        nothing stops sooner."""
        dt = self.config.control_dt_s
        q_read = self.robot.read_joints()
        lag = np.abs(q_read - q)
        if self._sup.encoders_trusted and lag.max() < RETREAT_FROM_READ_RAD:
            q = np.where(lag > LAGGING_RAD, q_read, q)
        if qd is not None:
            plan = plan_stop(q, qd, self.model, dt)
            if plan.ok:
                traj = plan.trajectory
                for k in range(1, len(traj.q)):
                    self.robot.command_joints(traj.q[k], traj.qd[k])
                    self.robot.advance(dt)
                q = traj.q[-1]
        self.robot.command_joints(q)
        return q

    def _hold(self, q: np.ndarray, seconds: float) -> None:
        self.robot.command_joints(q)
        self.robot.advance(seconds)

    def _joint_move(
        self, q0: np.ndarray, q1: np.ndarray, scale: float, T_pb: np.ndarray, i: int
    ) -> MotionStatus | ExecutionResult:
        """A Ruckig move, checked against the site at the estimate ``T_pb`` before it starts."""
        plan = plan_joint_move(q0, q1, self.model, self.config.control_dt_s, speed_scale=scale)
        if plan.ok:
            hit = self._first_hit(plan.trajectory.q, T_pb)
            if hit is not None:
                return self._refused(hit, T_pb, i)
            stopped = self._run_move(plan.trajectory, T_pb, i)
            if stopped is not None:
                return stopped
        return plan.status

    def _run_move(
        self, traj: JointTrajectory, T_pb: np.ndarray, i: int
    ) -> ExecutionResult | None:
        """Stream a checked move; the result of the abort if a joint does not follow."""
        verdict = self._stream(traj).verdict
        if verdict.decision is Decision.GO:
            return None
        self._sup.note(self.robot.time_s, Phase.TRANSIT, verdict)
        why = f"segment {i}: {verdict.reason}; arm stopped in free water"
        return self._result(Cause.JOINT_TRACKING, why, T_pb, max(i, 0), aborted=True)

    # --- the survey -----------------------------------------------------------------------

    def _survey(
        self, q: np.ndarray, q_ref: np.ndarray
    ) -> tuple[np.ndarray | None, np.ndarray] | ExecutionResult:
        """Localise from the survey views, in ``SurveyOrder``; a view whose path is blocked is
        skipped, and logged. Once two views have given no estimate, they are fused
        (``FixSource.localise_views``) after each further failure.

        Returns:
            ``(T_panel_base or None, the joints the arm is at)``, or the result of a motion
            that failed on the way.
        """
        cfg = self.config
        c, m = self.calib, self.localiser.map
        site = SurveySite(
            self.T_panel_dock, self.model,
            SurveyRig.from_cameras(c.T_flange_left, c.T_left_right, c.left, c.right),
            self.cad.size_m, m.points_panel, m.scale_px_per_mm, q_ref,
        )  # fmt: skip
        planner = survey_planner(site, cfg.survey_search, self.survey_distance_m)
        order = SurveyOrder(planner, cfg.survey_attempts)
        weak: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []  # views that gave no fix
        while (view := order.next()) is not None:
            move = plan_joint_move(q, view.q, self.model, cfg.control_dt_s, speed_scale=0.5)
            hit = self._first_hit(move.trajectory.q, self.T_panel_dock) if move.ok else None
            if not move.ok or hit is not None:
                why = f"survey view {view.describe()}: path {hit or move.status.value}; skipped"
                self._sup.note(self.robot.time_s, Phase.SURVEY, Verdict(Decision.HOLD, why))
                continue
            stopped = self._run_move(move.trajectory, self.T_panel_dock, 0)  # planned, checked
            if stopped is not None:
                return stopped
            q = view.q
            self._hold(q, cfg.settle_s)
            fs = self.fix_source
            fs.last_pair = None
            fix = fs.localise()
            self._hold(q, cfg.survey_latency_s)  # processing the pair
            nearer = order.localised(view, fix is not None)
            if fix is not None:
                return fix.T_panel_base, q
            if fs.last_pair is not None:
                weak.append(fs.last_pair)
            then = "views as near or nearer next" if nearer else "the next view by score"
            why = f"survey view {view.describe()} gave no estimate; {then}"
            self._sup.note(self.robot.time_s, Phase.SURVEY, Verdict(Decision.HOLD, why))
            if len(weak) >= 2:
                fused = fs.localise_views(weak)
                self._hold(q, cfg.survey_latency_s * len(weak))  # processing them all
                if fused is not None:
                    why = f"{len(weak)} weak survey views fused: the base from the last"
                    self._sup.note(self.robot.time_s, Phase.SURVEY, Verdict(Decision.GO, why))
                    return fused.T_panel_base, q
        if not order.plan.ok:
            self._sup.note(self.robot.time_s, Phase.SURVEY,
                           Verdict(Decision.HOLD, order.plan.why_none()))  # fmt: skip
        return None, q

    # --- the program ----------------------------------------------------------------------

    def run(self, program: TaskProgram, mode: Mode) -> ExecutionResult:
        """Carry out a program.

        Returns:
            The result; on failure the arm is left holding its last commanded position.
        """
        self.fix_source.new_run()
        self._sup = Supervisor(self.config.supervisor, program.retries)
        self._retry_s = 0.0
        self._attempt = _Attempt(
            EngagementMonitor(self.config.supervisor, self.robot.read_tool()),
            FloatFollower(self.config.follow, self.config.control_dt_s),
        )
        cfg = self.config
        q = self.robot.read_joints()
        T_pb = self.T_panel_dock.copy()
        q_ref = Q_REF

        def fail(cause: Cause, detail: str, done: int) -> ExecutionResult:
            return self._result(cause, detail, T_pb, done)

        # 0. Pre-flight, before the arm moves: every pose must be reachable from the nominal dock.
        for name, ref in program.poses.items():
            T_goal = np.linalg.inv(self.T_panel_dock) @ pose_in_panel(ref, self.cad)
            sol = ik(T_goal @ np.linalg.inv(self.model.tool), q_ref, self.model)
            if not sol.ok:
                # A refusal, not a failure: nothing has moved.
                why = f"pose {name!r} {sol.reason} from the nominal dock (arm not moved)"
                self._sup.note(self.robot.time_s, Phase.SURVEY, Verdict(Decision.ABORT, why))
                return self._result(Cause.UNREACHABLE, why, T_pb, 0, aborted=True)

        # 1. Find the base.
        if mode is Mode.CLOSED:
            surveyed = self._survey(q, q_ref)
            if isinstance(surveyed, ExecutionResult):
                return surveyed
            found, q = surveyed
            if found is None:
                # An honest stop: the arm is at a survey pose in free water, nothing moved in.
                why = "no survey pose gave a base estimate"
                self._sup.note(self.robot.time_s, Phase.SURVEY, Verdict(Decision.ABORT, why))
                return self._result(Cause.LOCALISATION, why, T_pb, 0, aborted=True)
            T_pb = found
        else:
            T_pb = self._measure(mode, T_pb)

        # 2. The segments, step by step, under the supervisor.
        spans = program.spans
        k, stop = -1, 0
        first = retry_from = watch = None
        t_back_off: float | None = None
        i = 0
        while i < len(program.segments):
            if i == stop:  # a step begins: its own engagement, stand-off and retries
                k += 1
                stop = spans[k].stop
                first, retry_from = _engagement(program, self.cad, spans[k].first, stop)
                # The sensors are watched from the line that approaches the interface on: a
                # gust can throw the vehicle at the panel before the tool is in.
                watch = first
                if first is not None and retry_from is not None and first - 1 > retry_from:
                    watch = first - 1
                t_back_off = None
                self._sup.new_step()
            seg = program.segments[i]
            if i == watch:
                self.fix_source.watch_views = True  # the way in is watched again
                self._attempt = _Attempt(
                    EngagementMonitor(cfg.supervisor, self.robot.read_tool()),
                    FloatFollower(cfg.follow, cfg.control_dt_s),
                )
            if i == first:
                if t_back_off is not None:
                    self._retry_s += self.robot.time_s - t_back_off
                if mode is Mode.CLOSED:
                    q, T_pb, verdict, back = self._hold_for_entry(q, T_pb, program, i)
                    if back is not None:
                        t_back_off = self.robot.time_s
                        got = self._back_off_and_decide(back, program, retry_from, mode, i)
                        if isinstance(got, ExecutionResult):
                            return got
                        q, T_pb = got
                        i = retry_from + 1
                        continue
                    if verdict.decision is Decision.ABORT:
                        got = self._retreat(q, T_pb, program, retry_from, mode, i)
                        if isinstance(got, ExecutionResult):
                            return got
                        return self._result(Cause.HOLD, verdict.reason, got[1], i, aborted=True)
                    self.fix_source.watch_views = False  # the tool changes the view from here
                    # The tare: at rest in free water, just before going in.
                    self._attempt = dataclasses.replace(
                        self._attempt,
                        monitor=EngagementMonitor(cfg.supervisor, self.robot.read_tool()),
                    )
            if isinstance(seg, JointMove):
                T_goal = np.linalg.inv(T_pb) @ pose_in_panel(program.poses[seg.to], self.cad)
                sol = ik(T_goal @ np.linalg.inv(self.model.tool), q, self.model)
                if not sol.ok:
                    return fail(Cause.UNREACHABLE, f"segment {i}: pose {seg.to!r} {sol.reason}", i)
                status = self._joint_move(q, sol.q, seg.speed_scale, T_pb, i)
                if isinstance(status, ExecutionResult):
                    return status
                if status is not MotionStatus.OK:
                    return fail(Cause.LIMITS, f"segment {i}: {status.value}", i)
                q = sol.q
            else:
                engaged = watch is not None and i >= watch
                near = first is not None and i >= first - 1 and retry_from is not None
                result = self._fine_segment(
                    i, seg, program, q, T_pb, mode, engaged=engaged, near=near
                )
                if isinstance(result, ExecutionResult):
                    return result
                if isinstance(result, _BackOff):
                    t_back_off = self.robot.time_s
                    got = self._back_off_and_decide(
                        result, program, retry_from, mode, i, turned=isinstance(seg, Turn)
                    )
                    if isinstance(got, ExecutionResult):
                        return got
                    q, T_pb = got
                    i = retry_from + 1
                    continue
                q, T_pb = result
            if getattr(seg, "checkpoint", False) and mode is not Mode.OPEN:
                q, T_pb = self._checkpoint(q, T_pb, _end_in_panel(seg, program, self.cad), mode)
            i += 1
        return self._result(Cause.NONE, "", T_pb, len(program.segments))

    def _back_off_and_decide(
        self, back: _BackOff, program: TaskProgram, retry_from: int | None, mode: Mode, i: int,
        turned: bool = False,
    ):  # fmt: skip
        """Retreat to the stand-off, then retry or abort: ``(q, T_pb)`` re-localised at the
        stand-off for a retry from ``retry_from + 1``, or the aborted result."""
        got = self._retreat(back.q, back.T_panel_base, program, retry_from, mode, i,
                            keep_rotation=turned, qd=back.qd,
                            closing_m_s=back.closing_m_s)  # fmt: skip
        if isinstance(got, ExecutionResult):
            return got
        q, T_pb = got
        if turned or retry_from is None:
            why = f"{back.reason} (not retried: the interface may have moved)"
            verdict = Verdict(Decision.ABORT, why)
        else:
            verdict = self._sup.after_back_off(back.reason)
        self._sup.note(self.robot.time_s, Phase.RETREAT, verdict)
        if verdict.decision is not Decision.RETRY:
            return self._result(Cause.BACK_OFF, verdict.reason, T_pb, i, aborted=True)
        ref = program.poses[program.segments[retry_from].to]
        return self._checkpoint(q, T_pb, pose_in_panel(ref, self.cad), mode)

    def _result(
        self, cause: Cause, detail: str, T_pb: np.ndarray, done: int, *, aborted: bool = False
    ) -> ExecutionResult:
        sup, fs = self._sup, self.fix_source
        return ExecutionResult(
            cause is Cause.NONE, cause, detail, T_pb, fs.relocs, fs.reloc_fails, done,
            tuple(fs.log), fs.tracked, aborted, sup.retries_used, self._retry_s,
            tuple(d.to_json() for d in sup.log),
        )  # fmt: skip

    # --- supervision ----------------------------------------------------------------------

    def _hold_for_entry(self, q, T_pb, program: TaskProgram, i: int):
        """Hold in free water until the supervisor lets the tool in: ``(q, T_pb, verdict,
        back-off or None)``, the back-off when the tool touched while holding.

        While holding, the base is re-localised every ``hold_period_s`` (tracked when the
        tracker holds the panel) and the arm kept on its pose as each fix puts it."""
        cfg = self.config
        sup, fs = self._sup, self.fix_source
        ref = _pose_before(program, i, self.cad)
        p_work = _end_in_panel(program.segments[i], program, self.cad)[:3, 3]
        t0 = self.robot.time_s
        last_reason = None
        while True:
            now = self.robot.time_s
            last = fs.log[-1].time_s if fs.log else None
            verdict = sup.entry(now, last, fs.last_sigma_m, fs.drift_at(p_work), now - t0,
                                view_occluded=bool(fs.view_occluded))  # fmt: skip
            if verdict.decision is Decision.GO:
                if now > t0:
                    why = f"entering after {now - t0:.1f} s"
                    sup.note(now, Phase.HOLD, Verdict(Decision.GO, why))
                # The line in starts on the interface axis as the latest estimate puts it.
                q, back = self._onto(q, T_pb, ref, ALIGN_M)
                return q, T_pb, verdict, back
            if verdict.reason != last_reason or verdict.decision is Decision.ABORT:
                sup.note(now, Phase.HOLD, verdict)
                last_reason = verdict.reason
            if verdict.decision is Decision.ABORT:
                return q, T_pb, verdict, None
            back = self._watched_hold(q, T_pb, cfg.hold_period_s)
            if back is None:
                fix, latency_s, _ = fs.on_the_fly(T_pb, p_work)
                back = self._watched_hold(q, T_pb, latency_s)  # processing
            if back is not None:
                return q, T_pb, verdict, back
            if fix is None:
                continue
            T_pb = fs.updated(T_pb, fix, p_work)
            # In free water a few mm off the hold pose cost nothing: the line in is planned
            # from the estimate; a larger drift is followed, so as not to leave the axis.
            q, back = self._onto(q, T_pb, ref, HOLD_FOLLOW_M)
            if back is not None:
                return q, T_pb, verdict, back

    def _onto(
        self, q: np.ndarray, T_pb: np.ndarray, T_panel_tool: np.ndarray, tol_m: float
    ) -> tuple[np.ndarray, _BackOff | None]:
        """At the hold, move (slowly, checked, the tool watched as in free water) onto the
        pose ``T_panel_tool`` as the estimate ``T_pb`` puts it, if the tool is further than
        ``tol_m`` from it: the joints the arm ends at, and the back-off if the tool touched on
        the way (a surge can throw the vehicle at the interface while the arm moves)."""
        T_goal = np.linalg.inv(T_pb) @ T_panel_tool
        T_now = fk(q, self.model) @ self.model.tool
        if np.linalg.norm(T_goal[:3, 3] - T_now[:3, 3]) <= tol_m:
            return q, None
        sol = ik(T_goal @ np.linalg.inv(self.model.tool), q, self.model)
        if not sol.ok:
            return q, None
        plan = plan_joint_move(q, sol.q, self.model, self.config.control_dt_s, speed_scale=0.2)
        if not plan.ok or self._first_hit(plan.trajectory.q, T_pb) is not None:
            return q, None  # a correction in free water is only left out
        monitor = self._attempt.monitor
        got = self._stream(plan.trajectory, monitor)
        if got.verdict.decision is Decision.GO:
            return sol.q, None
        self._sup.note(self.robot.time_s, Phase.HOLD, got.verdict)
        # Left moving, the tool touched; stopped, a joint did not follow (nothing closes in).
        closing = monitor.closing_m_s if got.qd is not None else 0.0
        return got.q, _BackOff(got.q, T_pb, got.verdict.reason, got.qd, closing)

    def _watched_hold(self, q: np.ndarray, T_pb: np.ndarray, seconds: float) -> _BackOff | None:
        """Hold ``q`` for ``seconds`` in free water, watching the tool: the back-off (from the
        estimate ``T_pb``) if it touches anything, else None."""
        dt = self.config.control_dt_s
        monitor = self._attempt.monitor
        self.robot.command_joints(q)
        for _ in range(max(0, round(seconds / dt))):
            self.robot.advance(dt)
            verdict = monitor.free_water(self.robot.read_tool())
            if verdict.decision is Decision.BACK_OFF:
                self._sup.note(self.robot.time_s, Phase.HOLD, verdict)
                return _BackOff(q, T_pb, verdict.reason, None, monitor.closing_m_s)
        return None

    def _retreat(self, q, T_pb, program: TaskProgram, retry_from: int | None, mode: Mode,
                 i: int, keep_rotation: bool = False, qd=None,
                 closing_m_s: float = 0.0):  # fmt: skip
        """Stop (from the last command ``q``, ``qd``; see ``_stop``), then back off
        along the interface axis to the stand-off (the pose the attempt started from),
        jerk-limited, following the float, faster than the interface closes in
        (``closing_m_s``): ``(q, T_pb)`` or a failed result."""
        cfg = self.config
        q = self._stop(q, qd)
        self._hold(q, 2 * cfg.control_dt_s)
        to = program.segments[retry_from].to if retry_from is not None else None
        if to is None:
            return q, T_pb
        T_goal = pose_in_panel(program.poses[to], self.cad)
        if keep_rotation:  # a turned tool leaves as it is: turning back would turn the valve
            T_goal[:3, :3] = (T_pb @ fk(q, self.model) @ self.model.tool)[:3, :3]
        seg = Line(type="line", to=to, speed_m_s=cfg.retreat_speed(closing_m_s),
                   accel_m_s2=cfg.retreat_accel_m_s2, jerk_m_s3=cfg.retreat_jerk_m_s3,
                   track_period_s=0.6 if mode is Mode.CLOSED else 0.0)  # fmt: skip
        got = self._fine_segment(i, seg, program, q, T_pb, mode, retreat=True, T_goal=T_goal)
        if isinstance(got, _BackOff):  # nothing better to do than go on out
            return got.q, got.T_panel_base
        return got

    def _first_hit(
        self, q_samples: np.ndarray, T_pb: np.ndarray, in_interface: bool = False
    ) -> Collision | None:
        """Where the planned motion first hits the site as the CAD puts it at the estimate
        ``T_pb``; None if it is clear (or there is no checker)."""
        if self.plan_checker is None:
            return None
        return self.plan_checker.first_collision(q_samples, T_pb, in_interface=in_interface)

    def _refused(self, hit: Collision, T_pb: np.ndarray, i: int) -> ExecutionResult:
        """The result of a motion refused before it started (the arm stopped where it is)."""
        why = f"segment {i}: the plan for the current estimate is not clear ({hit}); arm stopped"
        if i >= 0:  # a small correction at a hold or checkpoint (i < 0) is only left out
            self._sup.note(self.robot.time_s, Phase.TRANSIT, Verdict(Decision.ABORT, why))
        return self._result(Cause.PLAN_COLLISION, why, T_pb, max(i, 0), aborted=True)

    def _checkpoint(self, q, T_pb, T_panel_tool, mode):
        """Re-localise at rest and move onto the pose just reached (``T_panel_tool``, (4, 4),
        panel frame) as the new estimate puts it."""
        cfg = self.config
        self._hold(q, cfg.settle_s)
        new = self._measure(mode, T_pb)
        if mode is Mode.CLOSED:
            self._hold(q, cfg.localisation_latency_s)  # processing the pair
        if new is None:
            return q, T_pb
        T_goal = np.linalg.inv(new) @ T_panel_tool
        sol = ik(T_goal @ np.linalg.inv(self.model.tool), q, self.model)
        if sol.ok and self._joint_move(q, sol.q, 0.2, new, -1) is MotionStatus.OK:
            q = sol.q
        return q, new

    def _fine_segment(self, i, seg, program, q, T_pb, mode, *, engaged=False, near=False,
                      retreat=False, T_goal=None):  # fmt: skip
        """A line or turn: planned for the current estimate, then followed in joint space. An
        on-the-fly re-localisation (``Line.relocalise_at_m``) re-solves the rest of the path and
        moves onto it with a jerk-limited blend; in ORACLE mode the path is re-solved every
        step from the true base.

        Engaged (in or entering an interface) or retreating from one, the arm follows the
        tool's float; engaged, the supervisor watches the float and the wrist load every step
        and every fix, and a ``_BackOff`` is returned the moment it says so. ``T_goal``
        replaces the line's pose (panel frame)."""
        cfg = self.config
        dt = cfg.control_dt_s
        fs = self.fix_source
        tool_inv = np.linalg.inv(self.model.tool)
        T_base_tool0 = fk(q, self.model) @ self.model.tool
        T_panel_start = T_pb @ T_base_tool0
        if isinstance(seg, Line):
            T_panel_goal = T_goal if T_goal is not None else pose_in_panel(
                program.poses[seg.to], self.cad)  # fmt: skip
            pose_dist = float(np.linalg.norm(T_panel_goal[:3, 3] - T_panel_start[:3, 3]))
            if seg.press_m > 0:
                along = T_panel_goal[:3, 3] - T_panel_start[:3, 3]
                T_panel_goal[:3, 3] += seg.press_m * along / max(np.linalg.norm(along), 1e-9)
            speed = dict(
                speed_m_s=seg.speed_m_s, accel_m_s2=seg.accel_m_s2, jerk_m_s3=seg.jerk_m_s3
            )
            fixes = sorted(seg.relocalise_at_m) if mode is Mode.CLOSED else []
        elif isinstance(seg, ToolPath):
            T_panel_goal = path_in_panel(seg, self.cad)[-1]
            pose_dist = math.inf  # a path meets no stop: checked whole, never pressed
            fixes = []
        else:
            assert isinstance(seg, Turn)
            T_panel_goal = T_panel_start.copy()
            T_panel_goal[:3, :3] = T_panel_start[:3, :3] @ Rotation.from_rotvec(
                [0.0, 0.0, -math.radians(seg.angle_deg)]).as_matrix()  # fmt: skip
            speed = dict(speed_m_s=0.01, angular_speed_rad_s=math.radians(seg.speed_deg_s))
            fixes = []
            pose_dist = 0.0
        track = seg.track_period_s if mode is Mode.CLOSED else 0.0
        if isinstance(seg, ToolPath):  # re-mapped with this estimate, re-timed in the limits
            plan = plan_tool_path(seg, self.cad, self.model, np.linalg.inv(T_pb), q, dt)
        else:
            plan = plan_line(T_base_tool0, np.linalg.inv(T_pb) @ T_panel_goal, q, self.model,
                             dt, **speed)  # fmt: skip
        if not plan.ok:
            cause = Cause.UNREACHABLE if plan.status is MotionStatus.UNREACHABLE else Cause.LIMITS
            return self._result(cause, f"segment {i}: {plan.status.value} {plan.detail}", T_pb, i)
        q_ref = plan.trajectory.q
        # The path in the panel frame: what every correction must still follow.
        T_panel_path = T_pb @ fk(q_ref, self.model) @ self.model.tool
        travelled = np.linalg.norm(T_panel_path[:, :3, 3] - T_panel_path[0, :3, 3], axis=-1)
        n = len(q_ref)
        # Checked up to the pose: a press past it is meant to meet the stop.
        clear = travelled <= pose_dist + 1e-3 if isinstance(seg, Line) else np.ones(n, bool)
        in_iface = isinstance(seg, Turn) or tool_in_interface(T_panel_start, self.cad)
        hit = self._first_hit(q_ref[clear], T_pb, in_interface=in_iface)
        if hit is not None:
            if retreat:  # leaving is still the best there is
                why = f"retreating though the plan is not clear ({hit})"
                self._sup.note(self.robot.time_s, Phase.RETREAT, Verdict(Decision.GO, why))
            elif hit.sample == 0 and (engaged or near):
                # Already touching the interface, as the estimate has it: leave, then retry.
                return _BackOff(q, T_pb, f"segment {i}: touching at its start ({hit})")
            else:
                return self._refused(hit, T_pb, i)
        frame = _end_frame(seg, program)
        iface = self.cad.interfaces.get(frame) if frame is not None else None
        T_iface_panel = np.linalg.inv(iface.T_panel_iface) if iface is not None else None
        att = self._attempt if (engaged or retreat) else None
        monitor = att.monitor if (att is not None and engaged) else None
        follower = att.follower if att is not None else None
        offset0 = follower.offset_base_m.copy() if follower is not None else np.zeros(3)
        # Where the float should first meet a stop: the pose of a line (its press goes on
        # past it); a turn keeps what its line left.
        meets_stop = pose_dist - 0.005
        press_before = att.press_m if att is not None else 0.0
        # Approaching in free water, a fix that jumps is the gate's business, not a reason to
        # back off: only contact is.
        approaching = isinstance(seg, (Line, ToolPath)) and not _engages(seg, program, self.cad)
        turning = isinstance(seg, Turn)
        # Fixes made while turning are used only at the working point and may be 10 mm off at
        # the interface: a jump there is no reason to back off.
        watch_jumps = monitor is not None and not approaching and not turning
        if retreat:
            phase = Phase.RETREAT
        elif isinstance(seg, Turn):
            phase = Phase.TURN
        else:
            phase = Phase.APPROACH if approaching or not engaged else Phase.ENGAGE
        q_from = q_ref
        weights = np.ones(1)
        blend_start = 0
        q_prev = q
        history = [q, q, q]  # the last commands: a correction must join them smoothly
        qd_sent = np.zeros(6)  # the velocity sent with the last command
        pending: list[tuple[int, Localisation, float]] = []  # fixes being processed
        track_steps = max(1, round(track / dt)) if track > 0 else 0
        last_capture = None  # step of the last on-the-fly capture
        wait_steps = track_steps  # doubled after each failed fix (the view may be too small)
        # At the end of the program, hold the end for the settle time (the tool is engaged); a
        # segment that another follows hands over as soon as any correction has blended in, so
        # that the next one starts from rest.
        last = i == len(program.segments) - 1
        hold = max(1, round(cfg.settle_s / dt)) if last else 1
        step = -1
        paused = 0  # control steps a retreat has waited for the float to centre
        q_read = None  # the encoders after the last command
        q_plan_prev = q  # the plan's part of the last command (without the float's offset)
        hold_path = False
        last_reading = None  # the tool's sensors at the last step
        while True:
            step += 0 if hold_path else 1
            blending = step - blend_start < len(weights) - 1
            if step >= n + hold and not blending:
                break
            k = min(step, n - 1)
            if mode is Mode.ORACLE:
                T_pb = self._measure(mode, T_pb)
                sol = ik(np.linalg.inv(T_pb) @ T_panel_path[k] @ tool_inv, q_prev, self.model)
                if not sol.ok:
                    return self._result(Cause.UNREACHABLE, f"segment {i}: {sol.reason}", T_pb, i)
                q_cmd = sol.q
            else:
                ending = step >= n + hold  # only letting a blend finish: no new fixes
                due = bool(fixes) and travelled[k] >= fixes[0] and not ending
                if due:
                    fixes.pop(0)
                elif (
                    track_steps
                    and not fixes
                    and not ending
                    and (last_capture is None or step - last_capture >= wait_steps)
                ):
                    due = True
                if due:
                    last_capture = step
                    fix, latency_s, gated = fs.on_the_fly(T_pb, T_panel_goal[:3, 3])
                    # Usable once processed; the arm goes on meanwhile. A fix that the gate
                    # turned away is still a jump to judge, once processed, when engaged.
                    due_at = step + round(latency_s / dt)
                    if fix is not None:
                        pending.append((due_at, fix, self.robot.time_s, None))
                        wait_steps = track_steps
                    else:
                        if watch_jumps and fs.turned_away_m is not None:
                            pending.append((due_at, None, self.robot.time_s, fs.turned_away_m))
                        if not gated:
                            wait_steps = min(MAX_BACKOFF * track_steps, 2 * wait_steps)
                if pending and step >= pending[0][0] and not ending:
                    _, fix, t_capture, turned_away_m = pending.pop(0)
                    if watch_jumps:
                        if fix is None:
                            jump = turned_away_m
                        else:
                            p_w = np.append(T_panel_goal[:3, 3], 1.0)
                            d = np.linalg.inv(T_pb) @ p_w - np.linalg.inv(fix.T_panel_base) @ p_w
                            jump = float(np.linalg.norm(d[:3]))
                        verdict = monitor.fix(jump, turned_away=fix is None)
                        if verdict.decision is Decision.BACK_OFF:
                            self._sup.note(self.robot.time_s, phase, verdict)
                            return _BackOff(q_prev, T_pb, verdict.reason, qd_sent)
                else:
                    fix = None
                if fix is not None:
                    T_pb = fs.extrapolated(
                        fs.updated(T_pb, fix, T_panel_goal[:3, 3]), t_capture,
                        T_panel_goal[:3, 3],
                    )  # fmt: skip
                    q_new, bad = ik_path(
                        np.linalg.inv(T_pb) @ T_panel_path[k:] @ tool_inv, q_prev, self.model
                    )
                    if bad is not None:
                        why = f"segment {i}: sample {bad[0]} {bad[1]}"
                        return self._result(Cause.UNREACHABLE, why, T_pb, i)
                    # What is being commanded, step by step (the path's end held after it),
                    # with the blend under way running on: the new blend starts from it.
                    length = max(len(q_ref), step + BLEND_HORIZON_STEPS)
                    q_from_s, q_ref_s = held(q_from, length), held(q_ref, length)
                    j = np.arange(length)
                    w_on = weights[np.clip(j - blend_start, 0, len(weights) - 1)][:, None]
                    q_blended = q_from_s + w_on * (q_ref_s - q_from_s)
                    q_target = q_ref_s.copy()
                    q_target[step:] = held(q_new, length - step)
                    w_new = blend_weights(
                        q_blended, q_target, step, np.stack(history), self.model, dt,
                        cfg.correction_time_s,
                    )  # fmt: skip
                    if w_new is not None:
                        q_from, q_ref, weights, blend_start = q_blended, q_target, w_new, step
                w = weights[min(step - blend_start, len(weights) - 1)]
                at = min(step, len(q_ref) - 1)  # corrected plans run on past the path's end
                q_cmd = q_from[at] + w * (q_ref[at] - q_from[at])
            history = [*history[1:], q_cmd]  # the plan's commands: blends join them
            q_plan_now = q_cmd
            if follower is not None:
                reading = last_reading = self.robot.read_tool()
                if retreat:
                    press = 0.0  # take back any push along the axis: the arm is leaving
                elif isinstance(seg, Turn):
                    press = press_before
                elif travelled[k] >= meets_stop:
                    press = max(0.0, float(travelled[k]) - pose_dist)
                else:
                    press = None
                T_bt = fk(q_cmd, self.model) @ self.model.tool
                realised = None
                if q_read is not None and self._sup.encoders_trusted:
                    p_read = (fk(q_read, self.model) @ self.model.tool)[:3, 3]
                    p_plan = (fk(q_plan_prev, self.model) @ self.model.tool)[:3, 3]
                    realised = p_read - p_plan + offset0
                stroke = np.array(reading.stroke_m, dtype=float)
                pressed = abs(stroke[2]) > RETREAT_PRESSED_M
                if retreat and pressed and not _in_interface(T_pb @ T_bt, T_iface_panel,
                                                             fs.doubt_m):  # fmt: skip
                    # Leaving a nose pressed on a face: friction, not a bore, holds it across;
                    # nothing to follow until it lifts off. In a bore or a funnel, the walls
                    # hold it: followed, or the vehicle drags the float to its stops.
                    stroke[:2] = 0.0
                shift = follower.update(stroke, T_bt[:3, :3], press, realised) - offset0
                if np.linalg.norm(shift) > 1e-6:
                    T_bt[:3, 3] += shift
                    sol = ik(T_bt @ tool_inv, q_prev, self.model)
                    if sol.ok:
                        q_cmd = sol.q
                # A retreat waits, the float follower working, while the interface holds the
                # tool hard across: pulling it out loaded is what jams it.
                across = float(np.hypot(*reading.stroke_m[:2]))
                hold_path = (retreat and not pressed and across > RETREAT_WAIT_STROKE_M
                             and paused < RETREAT_WAIT_MAX_S / dt)  # fmt: skip
                paused += hold_path
                if monitor is not None:
                    att.press_m = press or 0.0
                    # A turn does not advance: the paddle may push the tool back into its float.
                    allowance = TURN_FLOAT_ALLOWANCE_M if turning else 0.0
                    verdict = monitor.update(reading, att.press_m + allowance)
                    if verdict.decision is Decision.BACK_OFF:
                        self._sup.note(self.robot.time_s, phase, verdict)
                        return _BackOff(q_prev, T_pb, verdict.reason, qd_sent,
                                                monitor.closing_m_s)
            qd_sent = (q_cmd - q_prev) / dt
            self.robot.command_joints(q_cmd, qd_sent)
            self.robot.advance(dt)
            q_prev = q_cmd
            q_plan_prev = q_plan_now
            q_before, q_read = q_read, self.robot.read_joints()
            if not retreat:
                verdict = self._sup.tracking(q_cmd, q_read, q_before)
                if verdict.decision is not Decision.GO:
                    self._sup.note(self.robot.time_s, phase, verdict)
                    if engaged or near:
                        return _BackOff(q_prev, T_pb, verdict.reason, qd_sent)
                    self._stop(q_prev, qd_sent)
                    why = f"segment {i}: {verdict.reason}; arm stopped in free water"
                    return self._result(Cause.JOINT_TRACKING, why, T_pb, i, aborted=True)
        if monitor is not None and isinstance(seg, Line) and seg.press_m > 0:
            # The last reading, not a new one: a seated tool's episode is left as it was.
            verdict = monitor.seated(last_reading, seg.press_m)
            if verdict.decision is Decision.BACK_OFF:
                self._sup.note(self.robot.time_s, phase, verdict)
                return _BackOff(q_prev, T_pb, verdict.reason, qd_sent)
        return q_prev, T_pb


@dataclasses.dataclass
class _Attempt:
    """What one engagement carries from segment to segment: its monitor (with the tare taken
    before it), the float follower's offset, and the press its line left."""

    monitor: EngagementMonitor
    follower: FloatFollower
    press_m: float = 0.0


def _in_interface(
    T_panel_tool: np.ndarray, T_iface_panel: np.ndarray | None, doubt_m: float = 0.0
) -> bool:
    """Whether the tool's TCP (pose (4, 4) in the panel frame) may be behind the mouth of the
    interface whose inverse pose is ``T_iface_panel`` (4, 4), as the estimate has them, give or
    take ``doubt_m`` (m: how far the estimate may be off, ``FixSource.doubt_m``); False without
    one. (In a surge the gate turns every fix away: the stab of 8778 of the gusty campaign was
    35 mm deeper than the estimate had it, and leaving it pulled straight, unfollowed across,
    the vehicle dragged it sideways at 2.6 kN.)"""
    if T_iface_panel is None:
        return False
    return bool((T_iface_panel @ T_panel_tool)[2, 3] < doubt_m)


def _engages(seg, program: TaskProgram, cad: PanelCAD) -> bool:
    """A segment that goes into an interface: a line or a tool path to a pose behind its
    mouth, or a turn."""
    if isinstance(seg, Turn):
        return True
    if isinstance(seg, ToolPath):
        return seg.frame in cad.interfaces and seg.points[-1][2] < 0.0
    if not isinstance(seg, Line):
        return False
    ref = program.poses[seg.to]
    return ref.frame in cad.interfaces and ref.xyz_m[2] < 0.0


def _end_frame(seg, program: TaskProgram) -> str | None:
    """The frame a line's or a path's end is given in (None for a turn)."""
    if isinstance(seg, ToolPath):
        return seg.frame
    return program.poses[seg.to].frame if isinstance(seg, Line) else None


def _end_in_panel(seg, program: TaskProgram, cad: PanelCAD) -> np.ndarray:
    """``T_panel_tool`` where a move or path ends, (4, 4), metres."""
    if isinstance(seg, ToolPath):
        return path_in_panel(seg, cad)[-1]
    return pose_in_panel(program.poses[seg.to], cad)


def _engagement(
    program: TaskProgram, cad: PanelCAD, lo: int, hi: int
) -> tuple[int | None, int | None]:
    """``(first, retry_from)`` of the step made of segments ``lo`` to ``hi - 1``: its first
    segment that engages (None if none does), and the last checkpoint of the step before it,
    where a retry starts from (None if there is none)."""
    first = next((i for i in range(lo, hi) if _engages(program.segments[i], program, cad)), None)
    if first is None:
        return None, None
    checkpoints = [i for i in range(lo, first) if getattr(program.segments[i], "checkpoint", False)]
    return first, (checkpoints[-1] if checkpoints else None)


def _pose_before(program: TaskProgram, i: int, cad: PanelCAD) -> np.ndarray:
    """``T_panel_tool`` where the arm is when segment ``i`` starts (the end of the last move
    or path before it), (4, 4), metres."""
    for prev in reversed(program.segments[:i]):
        if getattr(prev, "to", None) is not None or isinstance(prev, ToolPath):
            return _end_in_panel(prev, program, cad)
    raise ValueError(f"segments.{i}: no pose before it")

