"""The hold before an entry (``ta40_task.control.entry``), driven without the simulator: a fake arm
that follows every command, a fake fix source, the real supervisor and monitor."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from ta40_task.control.entry import HOLD_FOLLOW_M, hold_for_entry
from ta40_task.control.execution import Attempt, ExecutorConfig
from ta40_task.control.executor import Executor
from ta40_task.control.fixes import FixKind, FixRecord
from ta40_task.control.sea_state import SeaState
from ta40_task.control.supervisor import Decision, EngagementMonitor, Phase, Supervisor, Verdict
from ta40_task.kinematics import fk
from ta40_task.kinematics.robot import TA40
from ta40_task.motion.compliance import FloatFollower
from ta40_task.motion.joint import plan_stop
from ta40_task.robot_interface import ToolReading
from ta40_task.tasks.survey_plan import Q_REF


class _Arm:
    """Follows every command exactly. From ``touch_step`` on (None: never), its float is pushed
    in 2 mm more every control step (a surge throwing the vehicle at the interface)."""

    def __init__(self, touch_step: int | None = None):
        self.time_s, self.steps, self.touch_step = 0.0, 0, touch_step
        self.q = Q_REF.copy()

    def command_joints(self, q, qd=None):
        self.q = np.array(q, dtype=float)

    def advance(self, dt_s):
        self.time_s += dt_s
        self.steps += round(dt_s / ExecutorConfig().control_dt_s)

    def read_joints(self):
        return self.q.copy()

    def read_tool(self):
        touch = self.touch_step
        pushed = 0.0 if touch is None else max(0, self.steps - touch) * 0.002
        return ToolReading(np.array([0.0, 0.0, -pushed]), np.zeros(6), self.time_s)


class _Fixes:
    """A fix source whose every on-the-fly fix puts the base at ``T_panel_base`` (4, 4)."""

    def __init__(self, robot: _Arm, T_panel_base: np.ndarray):
        self.robot, self.T = robot, T_panel_base
        self.log: list[FixRecord] = []
        self.last_sigma_m: float | None = None
        self.view_occluded = False

    def drift_at(self, p_work, window_s, min_fixes):
        return np.zeros(3) if len(self.log) >= 2 else None

    def on_the_fly(self, T_pb, p_work):
        fix = FixRecord(self.robot.time_s, self.T.copy(), FixKind.TRACKED, 30.0)
        self.log.append(fix)
        self.last_sigma_m = 0.0005
        return fix, 0.08, True

    def updated(self, T_pb, fix, p_work):
        return fix.T_panel_base

    def sea_state(self, p_work, config):
        return SeaState.unobserved()  # a still sea: these holds are about the estimate


def _context(robot: _Arm, fixes: _Fixes):
    ex = Executor(robot, TA40, None, None, None, np.eye(4), 0.5)
    cfg = ex.config
    ex._sup = Supervisor(cfg.supervisor, 0)  # as a run starts
    ex._attempt = Attempt(EngagementMonitor(cfg.supervisor, robot.read_tool()),
                          FloatFollower(cfg.follow, cfg.control_dt_s))  # fmt: skip
    return dataclasses.replace(ex._context(), fix_source=fixes), ex


def _hold_pose(T_panel_base: np.ndarray) -> np.ndarray:
    return T_panel_base @ fk(Q_REF, TA40) @ TA40.tool


def test_the_tool_waits_in_free_water_for_a_fresh_certain_estimate_then_goes_in():
    robot = _Arm()
    ctx, ex = _context(robot, _Fixes(robot, np.eye(4)))
    got = hold_for_entry(ctx, Q_REF, np.eye(4), _hold_pose(np.eye(4)), np.zeros(3))
    assert got.verdict.decision is Decision.GO and got.back is None
    np.testing.assert_array_equal(got.q, Q_REF)  # the estimate did not move: nor did the arm
    log = ex.supervisor_log
    assert log[0].decision is Decision.HOLD and "estimate too old" in log[0].reason
    assert log[-1].decision is Decision.GO and log[-1].reason.startswith("entering after")
    # Two fixes are needed for a drift speed; each costs a hold period and its processing.
    cfg = ex.config
    assert robot.time_s == pytest.approx(2 * (cfg.hold_period_s + 0.08), abs=cfg.control_dt_s)


def test_a_fix_that_moves_the_hold_pose_moves_the_arm_onto_it():
    robot = _Arm()
    T_moved = np.eye(4)
    T_moved[:3, 3] = (0.0, 2 * HOLD_FOLLOW_M, 0.0)  # the base found 10 mm off
    ctx, _ = _context(robot, _Fixes(robot, T_moved))
    T_panel_hold = _hold_pose(np.eye(4))
    got = hold_for_entry(ctx, Q_REF, np.eye(4), T_panel_hold, np.zeros(3))
    assert got.verdict.decision is Decision.GO and got.back is None
    np.testing.assert_array_equal(got.T_panel_base, T_moved)
    # Where the arm ended, the new estimate puts the tool on the hold pose.
    T_panel_tool = got.T_panel_base @ fk(got.q, TA40) @ TA40.tool
    np.testing.assert_allclose(T_panel_tool, T_panel_hold, atol=1e-6)
    np.testing.assert_array_equal(robot.q, got.q)


@pytest.mark.parametrize("touch_step", [3, 40])
def test_a_tool_thrown_onto_the_interface_while_holding_backs_off_at_once(touch_step):
    robot = _Arm(touch_step)
    ctx, ex = _context(robot, _Fixes(robot, np.eye(4)))
    got = hold_for_entry(ctx, Q_REF, np.eye(4), _hold_pose(np.eye(4)), np.zeros(3))
    assert got.back is not None and "touched in free water" in got.back.reason
    assert got.back.qd is None  # holding: the arm was at rest
    # 2 mm a step: the rate of the touch itself, for the retreat to outrun it.
    assert got.back.closing_m_s == pytest.approx(0.002 / ex.config.control_dt_s, rel=1e-6)
    # Left at the second step past the touch (the float over 3 mm), nothing held on after it.
    assert robot.steps == touch_step + 2
    (touched,) = [d for d in ex.supervisor_log if d.decision is Decision.BACK_OFF]
    assert touched.phase is Phase.HOLD


def test_no_interface_is_entered_once_a_seat_has_shown_the_camera_mount_knocked():
    """A seat the cameras put 3 mm off its stop: the next entry (a retry, or the program's next
    step) is refused where the arm is, in free water, naming why."""
    robot = _Arm()
    ctx, ex = _context(robot, _Fixes(robot, np.eye(4)))
    seat = ctx.supervisor.new_seat_check("HS-1", 0.1)
    for _ in range(2):
        seat.add(np.array([0.0, 0.0, -0.097]))
    got = hold_for_entry(ctx, Q_REF, np.eye(4), _hold_pose(np.eye(4)), np.zeros(3))
    assert got.verdict.decision is Decision.ABORT and got.back is None
    assert "recalibrate the cameras" in got.verdict.reason
    assert "3.0 mm short of its stop" in got.verdict.reason
    np.testing.assert_array_equal(got.q, Q_REF)
    assert robot.time_s == 0.0  # refused before anything moved or waited
    assert ex.supervisor_log[-1].decision is Decision.ABORT


class _Carried(_Arm):
    """Its tool held by an interface that the vehicle carries across at ``speed_m_s`` along the
    base's y axis: the float's stroke is where the interface holds the tool, from the arm's
    tool, in the tool frame."""

    def __init__(self, speed_m_s: float):
        super().__init__()
        self.speed_m_s = speed_m_s
        self.p0 = (fk(Q_REF, TA40) @ TA40.tool)[:3, 3]

    def read_tool(self):
        T_bt = fk(self.q, TA40) @ TA40.tool
        p_held = self.p0 + np.array([0.0, self.speed_m_s * self.time_s, 0.0])
        return ToolReading(T_bt[:3, :3].T @ (p_held - T_bt[:3, 3]), np.zeros(6), self.time_s)


@pytest.mark.parametrize("follow", [False, True])
def test_an_engaged_brake_goes_on_following_the_float(follow):
    """Braking a turn (the wrist at 1 rad/s) while a gust carries the interface across at
    0.15 m/s: engaged, the plan's motion is braked and the float still followed, so that it
    takes up less than the vehicle moved; not engaged, the brake is the plan's alone."""
    robot = _Carried(0.15)
    _, ex = _context(robot, _Fixes(robot, np.eye(4)))
    qd = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 1.0])
    q = ex._stop(Q_REF.copy(), qd, follow=follow)
    moved_m = robot.speed_m_s * robot.time_s
    assert moved_m > 0.03  # the brake takes long enough for the float to matter
    across = float(np.hypot(*robot.read_tool().stroke_m[:2]))
    np.testing.assert_array_equal(robot.q, q)
    p_tool = (fk(q, TA40) @ TA40.tool)[:3, 3]
    if follow:
        assert across < 0.5 * moved_m and p_tool[1] - robot.p0[1] > 0.5 * moved_m
    else:  # the arm ends where the plan's brake puts it, and the float took the gust up
        stop = plan_stop(Q_REF, qd, TA40, ex.config.control_dt_s).trajectory
        np.testing.assert_array_equal(q, stop.q[-1])
        assert across > 0.7 * moved_m


class _FollowsExactly:
    """Follows every command exactly from ``q0`` (6,) rad, keeping the commands it ran
    (``sent``, one per control step)."""

    def __init__(self, q0: np.ndarray):
        self.time_s, self.q = 0.0, q0.copy()
        self.sent: list[np.ndarray] = []

    def command_joints(self, q, qd=None):
        self.q = np.array(q, dtype=float)

    def advance(self, dt_s):
        self.time_s += dt_s
        self.sent.append(self.q.copy())

    def read_joints(self):
        return self.q.copy()


def _hot_stab_at(pose: str):
    """The reference site's hot stab, docked where designed, its tool at the program's
    ``pose``: ``(cad, program, model, T_panel_base, T_panel_pose, q)``."""
    from ta40_task.config import load_env
    from ta40_task.kinematics import ik
    from ta40_task.panel.cad import PanelCAD
    from ta40_task.panel.interfaces import ToolKind
    from ta40_task.sim.urdf import robot_with_tool
    from ta40_task.tasks.plan import pose_in_panel
    from ta40_task.tasks.schema import load_task

    env = load_env("subsea_panel")
    cad, program = PanelCAD.from_config(env), load_task("hot_stab")
    model = robot_with_tool(ToolKind.HOT_STAB)
    T_pb = np.linalg.inv(env.site.panel.T_world_panel.T) @ env.rov.T_world_dock.T
    T_panel_pose = pose_in_panel(program.poses[pose], cad)
    q = ik(np.linalg.inv(T_pb) @ T_panel_pose @ np.linalg.inv(model.tool), Q_REF, model).q
    return cad, program, model, T_pb, T_panel_pose, q


class _HeldAcross(_FollowsExactly):
    """Follows every command exactly; its tool is in a bore that the vehicle carries across at
    ``speed_m_s`` along the base's y axis from the start. The float reads where the bore holds
    the nose across, in the tool frame; along the axis the nose is free (it has not reached the
    bottom)."""

    def __init__(self, model, q0: np.ndarray, speed_m_s: float):
        super().__init__(q0)
        self.model, self.speed_m_s = model, speed_m_s
        self.p0 = (fk(q0, model) @ model.tool)[:3, 3]

    def read_tool(self):
        T_bt = fk(self.q, self.model) @ self.model.tool
        p_held = self.p0 + np.array([0.0, self.speed_m_s * self.time_s, 0.0])
        stroke = T_bt[:3, :3].T @ (p_held - T_bt[:3, 3])
        stroke[2] = 0.0
        return ToolReading(stroke, np.zeros(6), self.time_s)


class _BacksOffAt(EngagementMonitor):
    """The real monitor, that calls a back-off at ``t_s``."""

    def __init__(self, config, tare, t_s: float):
        super().__init__(config, tare)
        self.t_s = t_s

    def update(self, reading, expected_compression_m):
        if reading.time_s >= self.t_s:
            return Verdict(Decision.BACK_OFF, "called by the test")
        return super().update(reading, expected_compression_m)


def test_a_back_off_brakes_the_plans_motion_and_the_float_is_followed_on_through_the_stop():
    """A hot stab going in at 25 mm/s while a gust carries its bore across at 0.15 m/s: the
    follower carries the arm with the bore. A back-off brakes the plan's own motion, and the
    follower goes on through the stop: the follower's motion is not braked a second time on
    top of it, so the tool never moves much faster than the bore does."""
    from ta40_task.control.execution import Mode
    from ta40_task.control.segment import run_fine_segment

    cad, program, model, T_pb, _, q0 = _hot_stab_at("mouth")
    speed = 0.15
    robot = _HeldAcross(model, q0, speed)
    ex = Executor(robot, model, None, cad, None, np.eye(4), 0.5)
    cfg, dt = ex.config, ex.config.control_dt_s
    ex._sup = Supervisor(cfg.supervisor, 0)
    ex._attempt = Attempt(_BacksOffAt(cfg.supervisor, robot.read_tool(), 1.5),
                          FloatFollower(cfg.follow, dt))  # fmt: skip
    seg = program.segments[2]  # mouth to seated, pressed on
    back = run_fine_segment(ex._context(), 2, seg, program, q0, T_pb, Mode.OPEN, engaged=True)
    assert back.reason == "called by the test"

    def tool_speeds(q: np.ndarray) -> np.ndarray:
        p = (fk(q, model) @ model.tool)[..., :3, 3]
        return np.linalg.norm(np.diff(p, axis=0), axis=-1) / dt

    # Before the back-off the arm moved with the bore: the follower's motion, not the plan's.
    before = tool_speeds(np.stack(robot.sent[-31:]))
    assert before.mean() > 0.7 * speed
    # The brake starts from the plan's own velocity, about the line's speed (its joint
    # velocities, taken where the follower has moved the arm, are a little off its line's).
    braked = tool_speeds(np.stack([back.q, back.q + back.qd * dt]))[0]
    assert 0.5 * seg.speed_m_s < braked < 1.5 * seg.speed_m_s
    n = len(robot.sent)
    ex._stop(back.q, back.qd, follow=True)
    during = tool_speeds(np.stack(robot.sent[n - 1:]))
    assert during.max() < 1.2 * np.hypot(speed, seg.speed_m_s)
    assert float(np.hypot(*robot.read_tool().stroke_m[:2])) < 0.02


class _PushedAcrossFor(_FollowsExactly):
    """Follows every command exactly; its float reads ``across_m`` across (tool x) while
    ``t0_s <= t < t1_s``, and nothing otherwise (the interface holding the nose hard across
    for a while)."""

    def __init__(self, q0: np.ndarray, across_m: float, t0_s: float, t1_s: float):
        super().__init__(q0)
        self.across_m, self.t0_s, self.t1_s = across_m, t0_s, t1_s

    def read_tool(self):
        held = self.t0_s <= self.time_s < self.t1_s
        stroke = np.array([self.across_m if held else 0.0, 0.0, 0.0])
        return ToolReading(stroke, np.zeros(6), self.time_s)


def test_a_retreat_eases_into_its_wait_for_the_float_and_out_of_it():
    """A seated hot stab backing off at 0.2 m/s (slowed by the joints to 0.13 m/s) while its
    bore holds the nose 15 mm across for 0.5 s: the retreat waits (the nose is not pulled out
    loaded), and both its stop and its restart keep the tool's acceleration along the axis
    within the retreat's own (stopped dead, 7.7 m/s^2 at the wait's start). It still ends on
    its goal along the axis."""
    from ta40_task.control.execution import Mode
    from ta40_task.control.segment import run_fine_segment
    from ta40_task.tasks.plan import pose_in_panel
    from ta40_task.tasks.schema import Line

    cad, program, model, T_pb, T_panel_seated, q0 = _hot_stab_at("seated")
    robot = _PushedAcrossFor(q0, 0.015, 0.6, 1.1)
    ex = Executor(robot, model, None, cad, None, np.eye(4), 0.5)
    cfg, dt = ex.config, ex.config.control_dt_s
    ex._sup = Supervisor(cfg.supervisor, 0)
    ex._attempt = Attempt(EngagementMonitor(cfg.supervisor, robot.read_tool()),
                          FloatFollower(cfg.follow, dt))  # fmt: skip
    to = program.segments[0].to  # the stand-off, where the attempt started from
    seg = Line(type="line", to=to, speed_m_s=cfg.retreat_max_speed_m_s,
               accel_m_s2=cfg.retreat_accel_m_s2, jerk_m_s3=cfg.retreat_jerk_m_s3)  # fmt: skip
    T_goal = pose_in_panel(program.poses[to], cad)
    got = run_fine_segment(ex._context(), 1, seg, program, q0, T_pb, Mode.OPEN, retreat=True,
                           T_goal=T_goal)  # fmt: skip
    q_end, _ = got
    # Along the axis it ends on its goal (across, the follower took up the reading).
    axis_panel = T_panel_seated[:3, 2]
    T_panel_end = T_pb @ fk(q_end, model) @ model.tool
    assert abs((T_panel_end[:3, 3] - T_goal[:3, 3]) @ axis_panel) < 1e-3
    p = (fk(np.stack(robot.sent), model) @ model.tool)[:, :3, 3]
    axis = (fk(q0, model) @ model.tool)[:3, 2]
    along = p @ axis
    speed = np.diff(along) / dt
    accel = np.diff(speed) / dt
    t = dt * np.arange(1, len(speed) + 1)
    waiting = (t > 0.9) & (t < 1.1)
    assert np.abs(speed[waiting]).max() < 0.01  # it did wait
    assert np.abs(speed[t < 0.6]).max() > 0.1  # at speed before (the joints slow the line)
    assert np.abs(accel).max() < 1.25 * cfg.retreat_accel_m_s2
