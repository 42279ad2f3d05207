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

What is here is the program loop: its steps, engagements, back-offs, retries and checkpoints.
The parts it delegates to, each over a ``LoopContext``:

- ``ta40_task.control.survey``: the base found from the planned survey views;
- ``ta40_task.control.entry``: the hold before an entry, until the supervisor lets the tool in;
- ``ta40_task.control.segment``: a line, turn or tool path, corrected on the fly and watched;
- ``ta40_task.control.fixes.FixSource``: the base estimate's front end (stereo and tracked fixes,
  the image checks, the innovation gate, the fix log and the drift extrapolation);
- ``ta40_task.control.supervisor``: the rules (go, hold, back off, retry, abort).

Its vocabulary (``Mode``, ``Cause``, ``ExecutorConfig``, ``ExecutionResult``) is
``ta40_task.control.execution``, re-exported here.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import numpy as np

from ta40_task.control.entry import hold_for_entry
from ta40_task.control.execution import (
    Attempt,
    BackOff,
    Cause,
    ExecutionResult,
    ExecutorConfig,
    Failure,
    LoopContext,
    Mode,
    Streamed,
    hold,
)
from ta40_task.control.fixes import FixSource
from ta40_task.control.plan_check import Collision, PlanChecker
from ta40_task.control.segment import (
    engages,
    realised_offset,
    run_fine_segment,
    shifted_by_float,
)
from ta40_task.control.supervisor import (
    Decision,
    EngagementMonitor,
    LoggedDecision,
    Phase,
    Supervisor,
    Verdict,
)
from ta40_task.control.survey import SurveyOutcome, survey
from ta40_task.kinematics import RobotDescription, fk, ik
from ta40_task.motion.compliance import FloatFollower
from ta40_task.motion.joint import plan_joint_move, plan_stop
from ta40_task.motion.trajectory import JointTrajectory, MotionStatus
from ta40_task.panel.cad import PanelCAD
from ta40_task.robot_interface import RobotInterface, confined
from ta40_task.tasks.plan import path_in_panel, pose_in_panel
from ta40_task.tasks.schema import JointMove, Line, TaskProgram, ToolPath, Turn
from ta40_task.tasks.survey_plan import (
    Q_REF,
    SurveyOrder,
    SurveyRig,
    SurveySite,
    survey_planner,
)
from ta40_task.vision.localise import Localiser
from ta40_task.vision.rig import StereoCalibration
from ta40_task.vision.track import PanelTracker

__all__ = ["Cause", "ExecutionResult", "Executor", "ExecutorConfig", "Mode"]

RETREAT_FROM_READ_RAD = 0.2
"""A stop brakes lagging joints from the encoders' reading when all are within this of their
command (further, the encoders are not believed)."""
LAGGING_RAD = 0.01
"""A joint further than this from its command lags it (healthy joints stay within it)."""


class Executor:
    """Runs task programs on an arm through the robot interface.

    Args:
        robot: The arm (encoders, servo goals, images, time); the executor and everything it
            calls reach it only through ``robot_interface.confined``.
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
        self.robot = confined(robot)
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
        self.fix_source = FixSource(self.robot, localiser, self.config.fixes, tracker,
                                    self._camera_fault, interfaces=views)  # fmt: skip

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

    def _stream(self, traj: JointTrajectory, monitor: EngagementMonitor | None = None) -> Streamed:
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
                return Streamed(verdict, self._stop(traj.q[k], traj.qd[k]))
            if monitor is not None:
                verdict = monitor.free_water(self.robot.read_tool())
                if verdict.decision is Decision.BACK_OFF:
                    return Streamed(verdict, traj.q[k], traj.qd[k])
        return Streamed(Verdict(Decision.GO), traj.q[-1])

    def _stop(self, q: np.ndarray, qd: np.ndarray | None, follow: bool = False) -> np.ndarray:
        """Brake from the last command (positions (6,) rad, velocities (6,) rad/s; None is at
        rest) to rest, the joints in phase and within the servos' acceleration (``plan_stop``),
        so that the servos follow it and are at rest when it ends: a motion planned from rest
        while the arm still moves is one they cannot follow joint for joint (a gust back-off
        swung the tool 77 mm off its line). The joints' goal where it ends.

        With ``follow`` (engaged: the attempt's float follower is working), what is braked is
        the plan's motion; the float goes on being followed at every step, holding the press
        the attempt left, since a vehicle that carries the interface across does not stop
        with the arm.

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
                att = self._attempt if follow else None
                offset0 = att.follower.offset_base_m.copy() if att is not None else None
                tool_inv = np.linalg.inv(self.model.tool)
                q_prev = traj.q[0]
                for k in range(1, len(traj.q)):
                    q_k, qd_k = traj.q[k], traj.qd[k]
                    if att is not None:
                        T_bt = fk(q_k, self.model) @ self.model.tool
                        stroke = np.asarray(self.robot.read_tool().stroke_m, dtype=float)
                        # Where the arm has the tool from the braking plan, as in a segment:
                        # the follower aims at the interface from there.
                        realised = None
                        if self._sup.encoders_trusted:
                            realised = realised_offset(self.model, self.robot.read_joints(),
                                                       traj.q[k - 1], offset0)  # fmt: skip
                        shifted = shifted_by_float(self.model, tool_inv, att.follower, stroke,
                                                   T_bt, q_k, q_prev, offset0, att.press_m,
                                                   realised)  # fmt: skip
                        if shifted is not q_k:
                            q_k, qd_k = shifted, (shifted - q_prev) / dt
                    self.robot.command_joints(q_k, qd_k)
                    self.robot.advance(dt)
                    q_prev = q_k
                q = q_prev
        self.robot.command_joints(q)
        return q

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
        return self._failed(Failure.stopped(i, verdict.reason, T_pb), max(i, 0))

    # --- the survey -----------------------------------------------------------------------

    def survey(self) -> SurveyOutcome:
        """Find the base from the planned survey views, as ``run`` does first in ``CLOSED``
        mode, and stop there (the arm stays at the last view). ``ta40 localise`` and
        ``ta40 validate``'s survey preview are this survey."""
        self._new_run(0)
        return self._survey(self.robot.read_joints(), Q_REF)

    def _new_run(self, retries: int) -> None:
        """Clear what a run keeps: the fix log, the supervisor (with the program's retries),
        the retry time and the engagement, tared now."""
        self.fix_source.new_run()
        self._sup = Supervisor(self.config.supervisor, retries)
        self._retry_s = 0.0
        self._attempt = Attempt(
            EngagementMonitor(self.config.supervisor, self.robot.read_tool()),
            FloatFollower(self.config.follow, self.config.control_dt_s),
        )

    def _survey(self, q: np.ndarray, q_ref: np.ndarray) -> SurveyOutcome:
        """Localise from the survey views planned for this site and rig (``control.survey``)."""
        c, m = self.calib, self.localiser.map
        site = SurveySite(
            self.T_panel_dock, self.model,
            SurveyRig.from_cameras(c.T_flange_left, c.T_left_right, c.left, c.right),
            self.cad.size_m, m.points_panel, m.scale_px_per_mm, q_ref,
        )  # fmt: skip
        planner = survey_planner(site, self.config.survey_search, self.survey_distance_m)
        order = SurveyOrder(planner, self.config.survey_attempts)
        return survey(self._context(), q, order, self.T_panel_dock)

    # --- the program ----------------------------------------------------------------------

    def run(self, program: TaskProgram, mode: Mode) -> ExecutionResult:
        """Carry out a program.

        Returns:
            The result; on failure the arm is left holding its last commanded position.
        """
        self._new_run(program.retries)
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
            if surveyed.failure is not None:
                return self._failed(surveyed.failure, 0)
            found, q = surveyed.T_panel_base, surveyed.q
            if found is None:
                # An honest stop: the arm is at a survey pose in free water, nothing moved in.
                why = "no survey pose gave a base estimate"
                self._sup.note(self.robot.time_s, Phase.SURVEY, Verdict(Decision.ABORT, why))
                return self._result(Cause.LOCALISATION, why, T_pb, 0, aborted=True)
            T_pb = found
        else:
            T_pb = self._measure(mode, T_pb)
        q_clear = q  # in free water, far from the panel: where a sea too fast is waited out

        # 2. The segments, step by step, under the supervisor.
        spans = program.spans
        k, stop = -1, 0
        first = retry_from = watch = None
        t_back_off: float | None = None
        p_work = None
        watched = False  # the sea watched this run (from the survey pose, or a stand-off)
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
                if first is not None:
                    p_work = _end_in_panel(program.segments[first], program, self.cad)[:3, 3]
                t_back_off = None
                self._sup.new_step()
                if i == 0 and first is not None and retry_from is not None and (
                    mode is Mode.CLOSED
                ):
                    # Before the arm first moves towards the panel, from the survey pose: a
                    # gust of an unknown sea can throw the vehicle further than a stand-off.
                    got = self._watch_sea(q, T_pb, p_work, True, i, q_clear, program,
                                          retry_from, mode, at_clear=True)  # fmt: skip
                    if isinstance(got, ExecutionResult):
                        return got
                    q, T_pb = got
                    watched = True
            seg = program.segments[i]
            if i == watch and mode is Mode.CLOSED and retry_from is not None:
                # From the stand-off: not before the sea allows it.
                got = self._watch_sea(q, T_pb, p_work, not watched, i, q_clear, program,
                                      retry_from, mode)  # fmt: skip
                if isinstance(got, ExecutionResult):
                    return got
                q, T_pb = got
                watched = True
            if i == watch:
                self.fix_source.watch_views = True  # the way in is watched again
                self._attempt = Attempt(
                    EngagementMonitor(cfg.supervisor, self.robot.read_tool()),
                    FloatFollower(cfg.follow, cfg.control_dt_s),
                )
            if i == first:
                if t_back_off is not None:
                    self._retry_s += self.robot.time_s - t_back_off
                if mode is Mode.CLOSED:
                    entry = hold_for_entry(
                        self._context(), q, T_pb, _pose_before(program, i, self.cad),
                        _end_in_panel(seg, program, self.cad)[:3, 3],
                    )  # fmt: skip
                    q, T_pb, verdict, back = entry.q, entry.T_panel_base, entry.verdict, entry.back
                    if back is not None:
                        t_back_off = self.robot.time_s
                        got = self._back_off_and_decide(back, program, retry_from, mode, i,
                                                        p_work)  # fmt: skip
                        if isinstance(got, ExecutionResult):
                            return got
                        q, T_pb = got
                        i = retry_from + 1
                        continue
                    if verdict.decision is Decision.ABORT:
                        got = self._retreat(q, T_pb, program, retry_from, mode, i)
                        if isinstance(got, ExecutionResult):
                            return got
                        cause = Cause.CALIBRATION if self._sup.calibration_doubt else Cause.HOLD
                        return self._result(cause, verdict.reason, got[1], i, aborted=True)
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
                if isinstance(result, BackOff):
                    t_back_off = self.robot.time_s
                    got = self._back_off_and_decide(
                        result, program, retry_from, mode, i, p_work,
                        turned=isinstance(seg, Turn), engaged=engaged,
                    )  # fmt: skip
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

    def _watch_sea(
        self, q: np.ndarray, T_pb: np.ndarray, p_work: np.ndarray, first: bool, i: int,
        q_clear: np.ndarray, program: TaskProgram, retry_from: int, mode: Mode,
        at_clear: bool = False,
    ) -> tuple[np.ndarray, np.ndarray] | ExecutionResult:  # fmt: skip
        """Hold, re-localising, until the sea state allows an approach
        (``Supervisor.sea_watch``): ``(q, T_pb)`` to go on from, or the aborted result (cause
        ``SEA_STATE``) once the watch's budget is spent.

        While the gusts are faster than an engagement survives, the arm waits at ``q_clear``
        (joints, rad: the survey pose, in free water), since a gust that strong can throw the
        vehicle further than the stand-off's clearance; it comes back to the stand-off
        (``program.segments[retry_from]``), re-localised, when the sea allows an approach.
        ``at_clear``: the arm is at ``q_clear`` already and the program's own move takes it to
        the stand-off once the sea allows (the first watch, before any move towards the panel).
        """
        cfg, fs, sup, robot = self.config, self.fix_source, self._sup, self.robot
        c = cfg.supervisor
        t0 = robot.time_s
        last_reason = None
        withdrawn = at_clear
        while True:
            sea = fs.sea_state(p_work, c)
            verdict = sup.sea_watch(sea, robot.time_s - t0, first)
            too_fast = verdict.reason.startswith("sea state")
            if too_fast and not withdrawn and verdict.decision is not Decision.GO:
                status = self._joint_move(q, q_clear, 0.5, T_pb, i)
                if isinstance(status, ExecutionResult):
                    return status
                if status is MotionStatus.OK:
                    why = "withdrawn to the survey pose while the sea is too fast"
                    sup.note(robot.time_s, Phase.HOLD, Verdict(Decision.HOLD, why))
                    q, withdrawn = q_clear, True
            if verdict.decision is Decision.GO and withdrawn and not at_clear:
                ref = program.poses[program.segments[retry_from].to]
                T_panel_standoff = pose_in_panel(ref, self.cad)
                T_goal = np.linalg.inv(T_pb) @ T_panel_standoff
                sol = ik(T_goal @ np.linalg.inv(self.model.tool), q, self.model)
                if not sol.ok:
                    why = f"back to the stand-off: {sol.reason}"
                    return self._result(Cause.UNREACHABLE, why, T_pb, i)
                status = self._joint_move(q, sol.q, 0.5, T_pb, i)
                if isinstance(status, ExecutionResult):
                    return status
                if status is not MotionStatus.OK:
                    return self._result(Cause.LIMITS, f"back to the stand-off: {status.value}",
                                        T_pb, i)  # fmt: skip
                q, T_pb = self._checkpoint(sol.q, T_pb, T_panel_standoff, mode)
                withdrawn = False
            if verdict.decision is Decision.GO:
                if robot.time_s > t0:
                    why = (f"sea watched {robot.time_s - t0:.1f} s: gusts of "
                           f"{1e3 * sea.gust_speed_m_s:.0f} mm/s ({sea.gusts} seen in "
                           f"{sea.observed_s:.0f} s)")  # fmt: skip
                    sup.note(robot.time_s, Phase.HOLD, Verdict(Decision.GO, why))
                return q, T_pb
            if verdict.reason != last_reason or verdict.decision is Decision.ABORT:
                sup.note(robot.time_s, Phase.HOLD, verdict)
                last_reason = verdict.reason
            if verdict.decision is Decision.ABORT:
                return self._result(Cause.SEA_STATE, verdict.reason, T_pb, i, aborted=True)
            calm = sea.peak_speed_m_s <= c.sea_calm_m_s
            hold(robot, q, cfg.sea_calm_period_s if calm else cfg.sea_watch_period_s)
            fix, latency_s, _ = fs.on_the_fly(T_pb, p_work)
            hold(robot, q, latency_s)  # processing
            if fix is not None:
                T_pb = fs.updated(T_pb, fix, p_work)

    def _back_off_and_decide(
        self, back: BackOff, program: TaskProgram, retry_from: int | None, mode: Mode, i: int,
        p_work: np.ndarray, turned: bool = False, engaged: bool = False,
    ):  # fmt: skip
        """Retreat to the stand-off, then retry or abort: ``(q, T_pb)`` re-localised at the
        stand-off for a retry from ``retry_from + 1``, or the aborted result. ``p_work`` (3,),
        panel frame, m, is the step's working point, where the sea state is judged;
        ``engaged``: the back-off came from an engaged segment (see ``_retreat``)."""
        c = self.config.supervisor
        closing_m_s = back.closing_m_s
        if not engaged:
            # Out of the interface, nothing follows the vehicle: the tool leaves faster than
            # the gusts seen can bring the interface after it, though the float read no rate.
            before = self.fix_source.sea_state(p_work, c)
            closing_m_s = max(closing_m_s, before.current_m_s, before.gust_speed_m_s)
        got = self._retreat(back.q, back.T_panel_base, program, retry_from, mode, i,
                            keep_rotation=turned, qd=back.qd,
                            closing_m_s=closing_m_s, engaged=engaged)  # fmt: skip
        if isinstance(got, ExecutionResult):
            return got
        q, T_pb = got
        sea = self.fix_source.sea_state(p_work, c)
        if turned or retry_from is None:
            why = f"{back.reason} (not retried: the interface may have moved)"
            verdict = Verdict(Decision.ABORT, why)
        else:
            verdict = self._sup.after_back_off(back.reason, sea)
        self._sup.note(self.robot.time_s, Phase.RETREAT, verdict)
        if verdict.decision is not Decision.RETRY:
            cause = Cause.SEA_STATE if back.reason.startswith("sea state") else Cause.BACK_OFF
            return self._result(cause, verdict.reason, T_pb, i, aborted=True)
        ref = program.poses[program.segments[retry_from].to]
        return self._checkpoint(q, T_pb, pose_in_panel(ref, self.cad), mode)

    def _result(
        self, cause: Cause, detail: str, T_pb: np.ndarray, done: int, *, aborted: bool = False
    ) -> ExecutionResult:
        sup, fs = self._sup, self.fix_source
        return ExecutionResult(
            cause is Cause.NONE, cause, detail, T_pb, fs.relocs, fs.reloc_fails, done,
            tuple(fs.log), fs.tracked, aborted, sup.retries_used, self._retry_s,
            tuple(d.to_json() for d in sup.log), tuple(c.to_json() for c in sup.seat_checks),
        )  # fmt: skip

    # --- supervision ----------------------------------------------------------------------

    def _retreat(self, q, T_pb, program: TaskProgram, retry_from: int | None, mode: Mode,
                 i: int, keep_rotation: bool = False, qd=None,
                 closing_m_s: float = 0.0, engaged: bool = False):  # fmt: skip
        """Stop (from the last command ``q``, ``qd``; see ``_stop``), then back off
        along the interface axis to the stand-off (the pose the attempt started from),
        jerk-limited, following the float, faster than the interface closes in
        (``closing_m_s``, m/s; out of the interface, the caller counts the gusts seen in it):
        ``(q, T_pb)`` or a failed result. ``engaged``: the back-off came
        from an engaged segment, whose float is followed while the arm brakes; if a gust has
        pushed that float far across (``FloatFollower.surged``), the retreat goes at
        ``retreat_max_speed_m_s``."""
        cfg = self.config
        q = self._stop(q, qd, follow=engaged)
        hold(self.robot, q, 2 * cfg.control_dt_s)
        to = program.segments[retry_from].to if retry_from is not None else None
        if to is None:
            return q, T_pb
        T_goal = pose_in_panel(program.poses[to], self.cad)
        if keep_rotation:  # a turned tool leaves as it is: turning back would turn the valve
            T_goal[:3, :3] = (T_pb @ fk(q, self.model) @ self.model.tool)[:3, :3]
        speed = cfg.retreat_speed(closing_m_s)
        if engaged and self._attempt.follower.surged:
            # A gust has carried the interface across: out before the next one comes.
            speed = cfg.retreat_max_speed_m_s
        seg = Line(type="line", to=to, speed_m_s=speed,
                   accel_m_s2=cfg.retreat_accel_m_s2, jerk_m_s3=cfg.retreat_jerk_m_s3,
                   track_period_s=0.6 if mode is Mode.CLOSED else 0.0)  # fmt: skip
        got = self._fine_segment(i, seg, program, q, T_pb, mode, retreat=True, T_goal=T_goal)
        if isinstance(got, BackOff):  # nothing better to do than go on out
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
        hold(self.robot, q, cfg.settle_s)
        new = self._measure(mode, T_pb)
        if mode is Mode.CLOSED:
            hold(self.robot, q, cfg.fixes.localisation_latency_s)  # processing the pair
        if new is None:
            return q, T_pb
        T_goal = np.linalg.inv(new) @ T_panel_tool
        sol = ik(T_goal @ np.linalg.inv(self.model.tool), q, self.model)
        if sol.ok and self._joint_move(q, sol.q, 0.2, new, -1) is MotionStatus.OK:
            q = sol.q
        return q, new

    def _context(self) -> LoopContext:
        """What the parts of the loop run with, for the run and attempt under way."""
        return LoopContext(
            self.robot, self.model, self.cad, self.config, self.fix_source, self._sup,
            self._attempt, self._first_hit, self._stream, self._stop, self._measure,
        )  # fmt: skip

    def _fine_segment(self, i, seg, program, q, T_pb, mode, **how):
        """A line, turn or tool path under supervision (``segment.run_fine_segment``, whose
        keywords ``how`` takes): ``(q, T_pb)``, the ``BackOff`` the supervisor called, or the
        failed result."""
        got = run_fine_segment(self._context(), i, seg, program, q, T_pb, mode, **how)
        return self._failed(got, i) if isinstance(got, Failure) else got

    def _failed(self, failure: Failure, i: int) -> ExecutionResult:
        """The result of a part of the loop that failed at segment ``i``."""
        if failure.hit is not None:
            return self._refused(failure.hit, failure.T_panel_base, i)
        return self._result(failure.cause, failure.detail, failure.T_panel_base, i,
                            aborted=failure.aborted)  # fmt: skip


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
    first = next((i for i in range(lo, hi) if engages(program.segments[i], program, cad)), None)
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

