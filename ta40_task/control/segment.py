"""Fine segments (lines, turns and tool paths), carried out under supervision.

A segment is planned for the current base estimate: a straight line or a turn in the panel
frame, or a tool path mapped with the estimate. It is then followed in joint space, one control
step at a time:

- on-the-fly fixes (at the distances ``Line.relocalise_at_m`` names, then at the tracker's
  period) re-solve the rest of the path once processed, and the arm moves onto it with a
  jerk-limited blend (``ta40_task.motion.blend``); in ORACLE mode the path is re-solved every
  step from the true base;
- engaged (in or entering an interface) or retreating from one, the arm follows the tool's
  float (``FloatFollower``);
- engaged, the attempt's ``EngagementMonitor`` judges the float and the wrist load every step
  and every fix, and the segment ends with a ``BackOff`` the moment it says so;
- pressing a tool on its stop, each fix is also checked against the stop (``SeatCheck``);
- every step, a joint that does not follow its command ends it (a back-off near or in an
  interface; a stop in free water).

``ta40_task.control.executor`` runs the program and decides what follows a back-off.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from scipy.spatial.transform import Rotation

from ta40_task.control.execution import BackOff, Cause, Failure, LoopContext, Mode
from ta40_task.control.supervisor import Decision, Phase, Verdict
from ta40_task.kinematics import RobotDescription, fk, ik
from ta40_task.motion.blend import (
    BLEND_CHECK_SHARE,
    BLEND_HORIZON_STEPS,
    blend_model,
    blend_weights,
    held,
)
from ta40_task.motion.cartesian import ik_path, plan_line
from ta40_task.motion.compliance import FloatFollower
from ta40_task.motion.trajectory import MotionStatus
from ta40_task.panel.cad import PanelCAD
from ta40_task.robot_interface import ToolReading
from ta40_task.tasks.plan import path_in_panel, plan_tool_path, pose_in_panel, tool_in_interface
from ta40_task.tasks.schema import Line, TaskProgram, ToolPath, Turn
from ta40_task.vision.localise import Localisation

MAX_BACKOFF = 4
"""After failed on-the-fly fixes, the wait before the next grows up to this many periods."""
TURN_FLOAT_ALLOWANCE_M = 0.018
"""While turning, the float may take up this much more than its line left before the stall
rule backs off (so 30 mm of its 40)."""
RETREAT_PRESSED_M = 0.003
"""Retreating, a float compressed further than this along the axis holds the nose on a stop;
on a face or a lip (not behind an interface's mouth), it is pulled straight off before anything
across is followed."""
RETREAT_WAIT_STROKE_M = 0.012
"""A retreat stops along its path while the float is pushed this far across ..."""
RETREAT_WAIT_MAX_S = 5.0
"""... for at most this long in all."""


def run_fine_segment(
    ctx: LoopContext,
    i: int,
    seg: Line | Turn | ToolPath,
    program: TaskProgram,
    q: np.ndarray,
    T_pb: np.ndarray,
    mode: Mode,
    *,
    engaged: bool = False,
    near: bool = False,
    retreat: bool = False,
    T_goal: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray] | BackOff | Failure:
    """Carry out segment ``i`` of ``program`` from the joints ``q`` (6,) rad at the estimate
    ``T_pb`` (``T_panel_base``, (4, 4)).

    Args:
        engaged: The tool is in or entering an interface: the float is followed and watched.
        near: The segment leads to an engagement (a back-off, not a stop, if a joint does not
            follow, or if the tool touches at its start).
        retreat: A back-off: the float is followed, nothing is watched, and an unclear plan
            is carried out anyway (leaving is still the best there is).
        T_goal: Replaces the line's pose, ``T_panel_tool`` (4, 4).

    Returns:
        ``(q, T_panel_base)`` where it ended, the back-off the supervisor called, or the
        failure.
    """
    planned = _plan(ctx, i, seg, program, q, T_pb, mode, engaged or near, retreat, T_goal,
                    shared=engaged and not retreat)
    if not isinstance(planned, _Planned):
        return planned
    return _Follow(ctx, i, seg, program, q, T_pb, mode, planned, engaged, near, retreat).run()


@dataclasses.dataclass
class _Pending:
    """An on-the-fly fix being processed: the step it is usable at, the fix (None for one the
    gate turned away, then how far it would have moved the working point, m), its capture
    time (s), the encoders at the capture (6,) rad, the press the plan made then (m), and the
    tool's reading at the capture (set in the capture's own step)."""

    due_at: int
    fix: Localisation | None
    t_capture_s: float
    turned_away_m: float | None = None
    q_capture: np.ndarray | None = None
    press_m: float = 0.0
    reading: ToolReading | None = None


@dataclasses.dataclass(frozen=True)
class _Planned:
    """A segment's plan for the estimate: joint samples ``q_ref`` (N, 6) rad, the path they
    give in the panel frame ``T_panel_path`` (N, 4, 4) and the distance travelled along it
    ``travelled`` (N,) m; the goal ``T_panel_goal`` (4, 4); the distance to the line's pose
    (m; inf for a path), where its press starts; the distances of its on-the-fly fixes (m)
    and the tracker's period (s; 0 for none)."""

    q_ref: np.ndarray
    T_panel_path: np.ndarray
    travelled: np.ndarray
    T_panel_goal: np.ndarray
    pose_dist_m: float
    fixes_at_m: list[float]
    track_s: float


def _plan(ctx, i, seg, program, q, T_pb, mode, touching_backs_off, retreat, T_goal, *,
          shared: bool):
    """The segment's ``_Planned``, checked against the site at the estimate; else the
    back-off (touching at its start) or the failure.

    An engaged segment (``shared``: the float follower rides on it) is checked within the
    blends' share of the joint limits (``blend_model``), so that the follower's corrections
    keep the sum within them; a line's jerk and acceleration are first taken down by that
    share (at an engagement's slow speeds the joints' jerk follows the tool's), so that it
    keeps its speed. A retreat uses the whole of the limits: getting out comes first."""
    cad, model, dt = ctx.cad, ctx.model, ctx.config.control_dt_s
    timing = blend_model(model) if shared else model
    T_base_tool0 = fk(q, model) @ model.tool
    T_panel_start = T_pb @ T_base_tool0
    if isinstance(seg, Line):
        T_panel_goal = T_goal if T_goal is not None else pose_in_panel(
            program.poses[seg.to], cad)  # fmt: skip
        pose_dist = float(np.linalg.norm(T_panel_goal[:3, 3] - T_panel_start[:3, 3]))
        if seg.press_m > 0:
            along = T_panel_goal[:3, 3] - T_panel_start[:3, 3]
            T_panel_goal[:3, 3] += seg.press_m * along / max(np.linalg.norm(along), 1e-9)
        share = BLEND_CHECK_SHARE if shared else 1.0
        speed = dict(speed_m_s=seg.speed_m_s, accel_m_s2=share * seg.accel_m_s2,
                     jerk_m_s3=share * seg.jerk_m_s3)  # fmt: skip
        fixes = sorted(seg.relocalise_at_m) if mode is Mode.CLOSED else []
    elif isinstance(seg, ToolPath):
        T_panel_goal = path_in_panel(seg, cad)[-1]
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
        plan = plan_tool_path(seg, cad, timing, np.linalg.inv(T_pb), q, dt)
    else:
        plan = plan_line(T_base_tool0, np.linalg.inv(T_pb) @ T_panel_goal, q, timing, dt,
                         **speed)  # fmt: skip
    if not plan.ok:
        cause = Cause.UNREACHABLE if plan.status is MotionStatus.UNREACHABLE else Cause.LIMITS
        return Failure(cause, f"segment {i}: {plan.status.value} {plan.detail}", T_pb)
    q_ref = plan.trajectory.q
    # The path in the panel frame: what every correction must still follow.
    T_panel_path = T_pb @ fk(q_ref, model) @ model.tool
    travelled = np.linalg.norm(T_panel_path[:, :3, 3] - T_panel_path[0, :3, 3], axis=-1)
    # Checked up to the pose: a press past it is meant to meet the stop.
    clear = travelled <= pose_dist + 1e-3 if isinstance(seg, Line) else np.ones(len(q_ref), bool)
    in_iface = isinstance(seg, Turn) or tool_in_interface(T_panel_start, cad)
    hit = ctx.first_hit(q_ref[clear], T_pb, in_iface)
    if hit is not None:
        if retreat:  # leaving is still the best there is
            why = f"retreating though the plan is not clear ({hit})"
            ctx.supervisor.note(ctx.robot.time_s, Phase.RETREAT, Verdict(Decision.GO, why))
        elif hit.sample == 0 and touching_backs_off:
            # Already touching the interface, as the estimate has it: leave, then retry.
            return BackOff(q, T_pb, f"segment {i}: touching at its start ({hit})")
        else:
            why = f"segment {i}: the plan for the current estimate is not clear ({hit})"
            return Failure(Cause.PLAN_COLLISION, why, T_pb, aborted=True, hit=hit)
    return _Planned(q_ref, T_panel_path, travelled, T_panel_goal, pose_dist, fixes, track)


class _Follow:
    """Following a planned segment, step by step: its corrections, the float, the checks."""

    def __init__(self, ctx: LoopContext, i, seg, program, q, T_pb, mode, plan: _Planned,
                 engaged: bool, near: bool, retreat: bool):  # fmt: skip
        cfg = ctx.config
        self.ctx, self.i, self.seg, self.mode, self.plan = ctx, i, seg, mode, plan
        self.engaged, self.near, self.retreat = engaged, near, retreat
        self.dt = dt = cfg.control_dt_s
        self.tool_inv = np.linalg.inv(ctx.model.tool)
        self.T_pb = T_pb
        frame = _end_frame(seg, program)
        iface = ctx.cad.interfaces.get(frame) if frame is not None else None
        self.T_iface_panel = np.linalg.inv(iface.T_panel_iface) if iface is not None else None
        self.att = ctx.attempt if (engaged or retreat) else None
        self.monitor = self.att.monitor if (self.att is not None and engaged) else None
        # A watched line that presses a tool on a stop the CAD knows (not a retreat leaving
        # it): its fixes there check the cameras.
        self.seat_iface = iface if (
            self.monitor is not None and not retreat and iface is not None
            and iface.stop_depth_m is not None
            and isinstance(seg, Line) and seg.press_m > 0 and mode is Mode.CLOSED
        ) else None  # fmt: skip
        self.follower = self.att.follower if self.att is not None else None
        follower = self.follower
        self.offset0 = follower.offset_base_m.copy() if follower is not None else np.zeros(3)
        # Where the float should first meet a stop: the pose of a line (its press goes on
        # past it); a turn keeps what its line left.
        self.meets_stop = plan.pose_dist_m - 0.005
        self.press_before = self.att.press_m if self.att is not None else 0.0
        # Approaching in free water, a fix that jumps is the gate's business, not a reason to
        # back off: only contact is.
        approaching = isinstance(seg, (Line, ToolPath)) and not engages(seg, program, ctx.cad)
        self.turning = isinstance(seg, Turn)
        # Fixes made while turning are used only at the working point and may be 10 mm off at
        # the interface: a jump there is no reason to back off.
        self.watch_jumps = self.monitor is not None and not approaching and not self.turning
        if retreat:
            self.phase = Phase.RETREAT
        elif self.turning:
            self.phase = Phase.TURN
        else:
            self.phase = Phase.APPROACH if approaching or not engaged else Phase.ENGAGE
        self.fixes = list(plan.fixes_at_m)
        self.q_from = self.q_ref = plan.q_ref
        self.weights = np.ones(1)
        self.blend_start = 0
        self.q_prev = q
        self.history = [q, q, q]  # the last commands: a correction must join them smoothly
        self.qd_sent = np.zeros(6)  # the velocity sent with the last command
        self.qd_plan = np.zeros(6)  # ... its plan's part (without the float follower's motion)
        self.pending: list[_Pending] = []  # fixes being processed, oldest first
        self.track_steps = max(1, round(plan.track_s / dt)) if plan.track_s > 0 else 0
        self.last_capture: int | None = None  # step of the last on-the-fly capture
        self.wait_steps = self.track_steps  # doubled after each failed fix (the view may be small)
        # At the end of the program, hold the end for the settle time (the tool is engaged); a
        # segment that another follows hands over as soon as any correction has blended in, so
        # that the next one starts from rest.
        last = i == len(program.segments) - 1
        self.hold = max(1, round(cfg.settle_s / dt)) if last else 1
        self.paused = 0  # control steps a retreat has waited for the float to centre
        self.q_read: np.ndarray | None = None  # the encoders after the last command
        self.q_plan_prev = q  # the plan's part of the last command (without the float's offset)
        self.hold_path = False
        # A retreat's progress along its path, in samples: its rate (samples per control step)
        # eases to 0 while it waits and back to 1, at the retreat's acceleration at the path's
        # top speed. Stopped and started dead, the servos overran the wait and lagged the
        # restart joint by joint, dragging a nose 30 mm in its bore across.
        self.progress, self.rate, self.frac = -1.0, 1.0, 0.0
        top_m_s = float(np.diff(plan.travelled).max(initial=0.0)) / dt
        self.rate_step = min(1.0, cfg.retreat_accel_m_s2 * dt / top_m_s) if top_m_s > 0 else 1.0
        self.last_reading: ToolReading | None = None  # the tool's sensors at the last step

    def run(self) -> tuple[np.ndarray, np.ndarray] | BackOff | Failure:
        n = len(self.plan.q_ref)
        step = -1
        while True:
            if self.retreat:
                goal = 0.0 if self.hold_path else 1.0
                self.rate += float(np.clip(goal - self.rate, -self.rate_step, self.rate_step))
                self.progress += self.rate
                step = int(np.floor(self.progress + 1e-9))
                self.frac = max(0.0, self.progress - step)
            else:
                step += 1
            blending = step - self.blend_start < len(self.weights) - 1
            if step >= n + self.hold and not blending:
                break
            k = min(step, n - 1)
            if self.mode is Mode.ORACLE:
                q_cmd = self._oracle_command(k)
            else:
                q_cmd = self._planned_command(step, k, ending=step >= n + self.hold)
            if not isinstance(q_cmd, np.ndarray):
                return q_cmd
            self.history = [*self.history[1:], q_cmd]  # the plan's commands: blends join them
            q_plan_now = q_cmd
            if self.follower is not None:
                q_cmd = self._follow_float(q_cmd, k)
                if not isinstance(q_cmd, np.ndarray):
                    return q_cmd
            stopped = self._send(q_cmd, q_plan_now)
            if stopped is not None:
                return stopped
        return self._end()

    def _oracle_command(self, k: int) -> np.ndarray | Failure:
        """The path's sample ``k`` re-solved from the true base."""
        ctx = self.ctx
        self.T_pb = ctx.measure(self.mode, self.T_pb)
        T = np.linalg.inv(self.T_pb) @ self.plan.T_panel_path[k] @ self.tool_inv
        sol = ik(T, self.q_prev, ctx.model)
        if not sol.ok:
            return Failure(Cause.UNREACHABLE, f"segment {self.i}: {sol.reason}", self.T_pb)
        return sol.q

    def _planned_command(self, step: int, k: int, ending: bool):
        """The plan's command at ``step`` (path sample ``k``), with the blend under way and any
        fix processed by now; or the back-off a fix called, or the failure. ``ending``: only
        letting a blend finish (no new fixes)."""
        self._capture_if_due(step, k, ending)
        fix = None
        if self.pending and step >= self.pending[0].due_at and not ending:
            judged = self._judged()
            if isinstance(judged, BackOff):
                return judged
            fix, t_capture = judged
        if fix is not None:
            failed = self._correct(fix, t_capture, step, k)
            if failed is not None:
                return failed
        q = self._commanded_at(step)
        if self.frac > 1e-9:  # a retreat easing into or out of a wait: between two samples
            q = q + self.frac * (self._commanded_at(step + 1) - q)
        return q

    def _commanded_at(self, step: int) -> np.ndarray:
        """The plan's command (6,) rad at ``step``, with the blend under way."""
        w = self.weights[min(step - self.blend_start, len(self.weights) - 1)]
        at = min(step, len(self.q_ref) - 1)  # corrected plans run on past the path's end
        return self.q_from[at] + w * (self.q_ref[at] - self.q_from[at])

    def _capture_if_due(self, step: int, k: int, ending: bool) -> None:
        """Start an on-the-fly fix at the distances the line names, then at the tracker's
        period (longer after failures); it joins ``pending`` until processed."""
        fixes = self.fixes
        due = bool(fixes) and self.plan.travelled[k] >= fixes[0] and not ending
        if due:
            fixes.pop(0)
        elif (
            self.track_steps
            and not fixes
            and not ending
            and (self.last_capture is None or step - self.last_capture >= self.wait_steps)
        ):
            due = True
        if not due:
            return
        fs = self.ctx.fix_source
        self.last_capture = step
        fix, latency_s, gated = fs.on_the_fly(self.T_pb, self.plan.T_panel_goal[:3, 3])
        # Usable once processed; the arm goes on meanwhile. A fix that the gate turned away is
        # still a jump to judge, once processed, when engaged.
        due_at = step + round(latency_s / self.dt)
        now = self.ctx.robot.time_s
        if fix is not None:
            press = self.att.press_m if self.att is not None else 0.0
            self.pending.append(_Pending(due_at, fix, now, None, fs.capture_q, press))
            self.wait_steps = self.track_steps
        else:
            if self.watch_jumps and fs.turned_away_m is not None:
                self.pending.append(_Pending(due_at, None, now, fs.turned_away_m))
            if not gated:
                self.wait_steps = min(MAX_BACKOFF * self.track_steps, 2 * self.wait_steps)

    def _judged(self) -> tuple[Localisation | None, float] | BackOff:
        """The oldest processed fix (None for one the gate turned away) and its capture time
        (s), once the monitor has judged how far it moves the working point; the back-off if it
        jumps."""
        pending = self.pending.pop(0)
        fix, t_capture, turned_away_m = pending.fix, pending.t_capture_s, pending.turned_away_m
        if fix is not None and self.seat_iface is not None:
            self._check_seat(pending)
        if self.monitor is not None and self.mode is Mode.CLOSED:
            # A gust beyond what the float and a back-off can take: out, before it arrives.
            c = self.ctx.config.supervisor
            sea = self.ctx.fix_source.sea_state(self.plan.T_panel_goal[:3, 3], c)
            verdict = self.ctx.supervisor.engaged_sea(sea)
            if verdict.decision is Decision.BACK_OFF:
                self.ctx.supervisor.note(self.ctx.robot.time_s, self.phase, verdict)
                return BackOff(self.q_prev, self.T_pb, verdict.reason, self._braked_qd())
        if not self.watch_jumps:
            return fix, t_capture
        if fix is None:
            jump = turned_away_m
        else:
            p_w = np.append(self.plan.T_panel_goal[:3, 3], 1.0)
            d = np.linalg.inv(self.T_pb) @ p_w - np.linalg.inv(fix.T_panel_base) @ p_w
            jump = float(np.linalg.norm(d[:3]))
        verdict = self.monitor.fix(jump, turned_away=fix is None)
        if verdict.decision is Decision.BACK_OFF:
            self.ctx.supervisor.note(self.ctx.robot.time_s, self.phase, verdict)
            return BackOff(self.q_prev, self.T_pb, verdict.reason, self._braked_qd())
        return fix, t_capture

    def _check_seat(self, pending: _Pending) -> None:
        """Where the fix puts the nose, if it was captured with the tool pressed on its stop,
        judged against the stop (``SeatCheck``); a disagreement is logged once."""
        reading, q, c = pending.reading, pending.q_capture, self.ctx.config.supervisor
        if reading is None or q is None or pending.press_m <= 0.0:
            return
        if -float(reading.stroke_m[2]) < c.seated_min_compression_m:
            return  # not (yet) on the stop
        ctx, att, iface = self.ctx, self.att, self.seat_iface
        if att.seat is None:
            att.seat = ctx.supervisor.new_seat_check(iface.name, iface.stop_depth_m)
        # Fix, encoders and calibration at the same instant: the vehicle's drift cancels out.
        T_panel_tool = pending.fix.T_panel_base @ fk(q, ctx.model) @ ctx.model.tool
        p_panel_nose = T_panel_tool @ np.append(np.asarray(reading.stroke_m, dtype=float), 1.0)
        verdict = att.seat.add((self.T_iface_panel @ p_panel_nose)[:3])
        ctx.supervisor.note(ctx.robot.time_s, self.phase, verdict)

    def _correct(self, fix: Localisation, t_capture: float, step: int, k: int) -> Failure | None:
        """Take in a processed fix: the estimate extrapolated from its capture, the rest of
        the path re-solved, and a blend onto it from what is being commanded."""
        ctx, fs = self.ctx, self.ctx.fix_source
        p_goal = self.plan.T_panel_goal[:3, 3]
        T_upd = fs.updated(self.T_pb, fix, p_goal)
        z_base_in = None  # watched (the approach on): no drift carried on into the interface
        if self.monitor is not None and self.T_iface_panel is not None:
            z_base_in = _inward_axis(T_upd, self.T_iface_panel)
        T_pb = fs.extrapolated(T_upd, t_capture, p_goal, z_base_in)
        if self.turning:
            # A turn does not advance: along the axis the tool's own load tells the seat, and
            # the follower holds it. A fix, a drift's latency old, would push the tool in or
            # out by millimetres, its body onto the bucket's rim, whose friction loads the
            # turn across.
            z_base_tool = (fk(self.q_prev, ctx.model) @ ctx.model.tool)[:3, 2]
            T_pb = _held_along(T_pb, self.T_pb, p_goal, z_base_tool)
        self.T_pb = T_pb
        q_new, bad = ik_path(
            np.linalg.inv(self.T_pb) @ self.plan.T_panel_path[k:] @ self.tool_inv, self.q_prev,
            ctx.model,
        )  # fmt: skip
        if bad is not None:
            why = f"segment {self.i}: sample {bad[0]} {bad[1]}"
            return Failure(Cause.UNREACHABLE, why, self.T_pb)
        # What is being commanded, step by step (the path's end held after it), with the blend
        # under way running on: the new blend starts from it.
        weights, blend_start = self.weights, self.blend_start
        length = max(len(self.q_ref), step + BLEND_HORIZON_STEPS)
        q_from_s, q_ref_s = held(self.q_from, length), held(self.q_ref, length)
        j = np.arange(length)
        w_on = weights[np.clip(j - blend_start, 0, len(weights) - 1)][:, None]
        q_blended = q_from_s + w_on * (q_ref_s - q_from_s)
        q_target = q_ref_s.copy()
        q_target[step:] = held(q_new, length - step)
        w_new = blend_weights(q_blended, q_target, step, np.stack(self.history), ctx.model,
                              self.dt, ctx.config.correction_time_s)  # fmt: skip
        if w_new is not None:
            self.q_from, self.q_ref, self.weights, self.blend_start = (
                q_blended, q_target, w_new, step)  # fmt: skip
        return None

    def _follow_float(self, q_cmd: np.ndarray, k: int) -> np.ndarray | BackOff:
        """The command moved towards where the interface holds the tool (the float follower),
        a retreat held while the float is pushed hard across; engaged, the monitor's
        back-off if the reading breaks a rule."""
        ctx, model, seg = self.ctx, self.ctx.model, self.seg
        travelled, pose_dist = self.plan.travelled, self.plan.pose_dist_m
        reading = self.last_reading = ctx.robot.read_tool()
        for pending in self.pending:  # captured this step: the reading at the capture
            if pending.reading is None:
                pending.reading = reading
        if self.retreat:
            press = 0.0  # take back any push along the axis: the arm is leaving
        elif isinstance(seg, Turn):
            press = self.press_before
        elif travelled[k] >= self.meets_stop:
            press = max(0.0, float(travelled[k]) - pose_dist)
        else:
            press = None
        T_bt = fk(q_cmd, model) @ model.tool
        realised = None
        if self.q_read is not None and ctx.supervisor.encoders_trusted:
            realised = realised_offset(model, self.q_read, self.q_plan_prev, self.offset0)
        stroke = np.array(reading.stroke_m, dtype=float)
        pressed = abs(stroke[2]) > RETREAT_PRESSED_M
        if self.retreat and pressed and not _in_interface(
            self.T_pb @ T_bt, self.T_iface_panel, ctx.fix_source.doubt_m
        ):
            # Leaving a nose pressed on a face: friction, not a bore, holds it across; nothing
            # to follow until it lifts off. In a bore or a funnel, the walls hold it: followed,
            # or the vehicle drags the float to its stops.
            stroke[:2] = 0.0
        push = None
        if self.turning and self.monitor is not None:
            # A turn pushes on nothing along the axis: a load there is the tool bottoming.
            push = -float(self.monitor.load(reading)[2])
        q_cmd = shifted_by_float(model, self.tool_inv, self.follower, stroke, T_bt, q_cmd,
                                 self.q_prev, self.offset0, press, realised, push)  # fmt: skip
        # A retreat waits, the float follower working, while the interface holds the tool hard
        # across: pulling it out loaded is what jams it.
        across = float(np.hypot(*reading.stroke_m[:2]))
        self.hold_path = (self.retreat and not pressed and across > RETREAT_WAIT_STROKE_M
                          and self.paused < RETREAT_WAIT_MAX_S / self.dt)  # fmt: skip
        self.paused += self.hold_path
        monitor = self.monitor
        if monitor is not None:
            self.att.press_m = press or 0.0
            # A turn does not advance: the paddle may push the tool back into its float.
            allowance = TURN_FLOAT_ALLOWANCE_M if self.turning else 0.0
            verdict = monitor.update(reading, self.att.press_m + allowance)
            if verdict.decision is Decision.BACK_OFF:
                ctx.supervisor.note(ctx.robot.time_s, self.phase, verdict)
                return BackOff(self.q_prev, self.T_pb, verdict.reason, self._braked_qd(),
                               monitor.closing_m_s)  # fmt: skip
        return q_cmd

    def _send(self, q_cmd: np.ndarray, q_plan_now: np.ndarray) -> BackOff | Failure | None:
        """Command ``q_cmd`` for a control step; the back-off or the stop if a joint does not
        follow it (not watched while retreating)."""
        ctx, sup = self.ctx, self.ctx.supervisor
        self.qd_sent = (q_cmd - self.q_prev) / self.dt
        self.qd_plan = (q_plan_now - self.q_plan_prev) / self.dt
        ctx.robot.command_joints(q_cmd, self.qd_sent)
        ctx.robot.advance(self.dt)
        self.q_prev = q_cmd
        self.q_plan_prev = q_plan_now
        q_before, self.q_read = self.q_read, ctx.robot.read_joints()
        if self.retreat:
            return None
        verdict = sup.tracking(q_cmd, self.q_read, q_before)
        if verdict.decision is Decision.GO:
            return None
        sup.note(ctx.robot.time_s, self.phase, verdict)
        if self.engaged or self.near:
            return BackOff(self.q_prev, self.T_pb, verdict.reason, self._braked_qd())
        ctx.stop(self.q_prev, self.qd_sent)
        return Failure.stopped(self.i, verdict.reason, self.T_pb)

    def _braked_qd(self) -> np.ndarray:
        """The joint velocities (6,) rad/s a back-off brakes from: with the float followed
        through the stop (``Executor._stop``), only the plan's, since the follower's own
        motion goes on there; else the command's."""
        return self.qd_plan if self.follower is not None else self.qd_sent

    def _end(self) -> tuple[np.ndarray, np.ndarray] | BackOff:
        """At the end of a line that presses past its pose, the tool must be seated."""
        seg, monitor = self.seg, self.monitor
        if monitor is not None and isinstance(seg, Line) and seg.press_m > 0:
            # The last reading, not a new one: a seated tool's episode is left as it was.
            verdict = monitor.seated(self.last_reading, seg.press_m)
            if verdict.decision is Decision.BACK_OFF:
                self.ctx.supervisor.note(self.ctx.robot.time_s, self.phase, verdict)
                return BackOff(self.q_prev, self.T_pb, verdict.reason, self._braked_qd())
        return self.q_prev, self.T_pb


def realised_offset(
    model: RobotDescription, q_read: np.ndarray, q_plan: np.ndarray, offset0_m: np.ndarray
) -> np.ndarray:
    """How far the encoders ``q_read`` (6,) rad have the tool from the plan's ``q_plan`` (6,)
    rad, as a float follower's offset (3,) m, base frame, counted from ``offset0_m`` (3,) m:
    ``FloatFollower.update``'s ``realised_m``."""
    p_read = (fk(q_read, model) @ model.tool)[:3, 3]
    p_plan = (fk(q_plan, model) @ model.tool)[:3, 3]
    return p_read - p_plan + offset0_m


def shifted_by_float(
    model: RobotDescription,
    tool_inv: np.ndarray,
    follower: FloatFollower,
    stroke_m: np.ndarray,
    T_base_tool: np.ndarray,
    q_cmd: np.ndarray,
    q_prev: np.ndarray,
    offset0_m: np.ndarray,
    press_m: float | None,
    realised_m: np.ndarray | None,
    push_n: float | None = None,
) -> np.ndarray:
    """The command ``q_cmd`` (6,) rad moved by what the float follower has taken up since
    ``offset0_m`` (3,) m, base frame: its tool pose ``T_base_tool`` (4, 4) shifted by it and
    solved near ``q_prev`` (6,) rad; ``q_cmd`` itself (the same object) if nothing was taken
    up or the shifted pose has no solution. ``tool_inv`` (4, 4) is ``inv(model.tool)``;
    ``stroke_m`` (3,) m, tool frame, ``press_m``, ``realised_m`` and ``push_n`` are
    ``FloatFollower.update``'s."""
    shift = follower.update(stroke_m, T_base_tool[:3, :3], press_m, realised_m, push_n) - offset0_m
    if np.linalg.norm(shift) > 1e-6:
        T = T_base_tool.copy()
        T[:3, 3] += shift
        sol = ik(T @ tool_inv, q_prev, model)
        if sol.ok:
            return sol.q
    return q_cmd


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


def _held_along(
    T_panel_base: np.ndarray, T_panel_base_was: np.ndarray, p_panel: np.ndarray,
    z_base: np.ndarray,
) -> np.ndarray:
    """The estimate ``T_panel_base`` (4, 4), translated in the base frame so that the point
    ``p_panel`` (3,) m, panel frame, has not moved along the unit axis ``z_base`` (3,), base
    frame, from where ``T_panel_base_was`` (4, 4) has it."""
    p = np.append(np.asarray(p_panel, dtype=float), 1.0)
    T_base_panel = np.linalg.inv(T_panel_base)
    moved = (T_base_panel @ p)[:3] - (np.linalg.inv(T_panel_base_was) @ p)[:3]
    T_base_panel[:3, 3] -= float(moved @ z_base) * z_base
    return np.linalg.inv(T_base_panel)


def _inward_axis(T_panel_base: np.ndarray, T_iface_panel: np.ndarray) -> np.ndarray:
    """The unit direction (3,), base frame, from an interface's mouth into it, for the base
    estimate ``T_panel_base`` (4, 4) and the interface's inverse pose ``T_iface_panel`` (4, 4)
    (its z axis points out of the panel)."""
    return -(np.linalg.inv(T_panel_base) @ np.linalg.inv(T_iface_panel))[:3, 2]


def engages(seg, program: TaskProgram, cad: PanelCAD) -> bool:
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
