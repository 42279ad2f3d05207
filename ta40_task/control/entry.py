"""Holding before an entry: the tool kept in free water, on its pose and watched, until the
supervisor lets it into a funnel or a bucket.

The rule is ``Supervisor.entry``: the estimate fresh and certain, the drift of the working
point slow, the interface's view clear. Until then the arm holds where the line in starts,
short of the mouth:

- the base is re-localised every ``hold_period_s`` (tracked where the tracker holds the panel),
  and the arm is moved back onto its pose once a fix puts it ``HOLD_FOLLOW_M`` off;
- every control step, while the arm holds and while it moves, the tool must touch nothing
  (``EngagementMonitor.free_water``): a surge can throw the vehicle at the receptacle, and a
  touch ends the hold with a ``BackOff`` from the state the arm is in;
- once the rule says go, the arm moves onto the interface axis as the latest estimate puts it
  (``ALIGN_M``), watched the same way;
- after ``hold_budget_s`` the rule says abort, and the executor backs out to the stand-off.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ta40_task.control.execution import BackOff, LoopContext
from ta40_task.control.supervisor import Decision, Phase, Verdict
from ta40_task.kinematics import fk, ik
from ta40_task.motion.joint import plan_joint_move

HOLD_FOLLOW_M = 0.005
"""While holding before an entry, the arm is moved back onto its pose once the estimate puts
it this far off."""
ALIGN_M = 0.0005
"""Before an entry, the arm is moved onto the axis if the estimate puts it further off."""


@dataclasses.dataclass(frozen=True)
class Entry:
    """How a hold ended: the joints (6,) rad and the estimate ``T_panel_base`` (4, 4) it ended
    at, the supervisor's last verdict (GO: go in; ABORT: the hold's time is up), and the
    back-off if the tool touched while holding (None otherwise)."""

    q: np.ndarray
    T_panel_base: np.ndarray
    verdict: Verdict
    back: BackOff | None = None


def hold_for_entry(
    ctx: LoopContext, q: np.ndarray, T_pb: np.ndarray, T_panel_hold: np.ndarray,
    p_panel_work: np.ndarray,
) -> Entry:  # fmt: skip
    """Hold at ``T_panel_hold`` (``T_panel_tool`` (4, 4), where the line in starts) from the
    joints ``q`` (6,) rad and the estimate ``T_pb`` (``T_panel_base``, (4, 4)), until the
    supervisor lets the tool in towards the working point ``p_panel_work`` (3,) m."""
    cfg, sup, fs, robot = ctx.config, ctx.supervisor, ctx.fix_source, ctx.robot
    sc = cfg.supervisor
    t0 = robot.time_s
    last_reason = None
    while True:
        now = robot.time_s
        last = fs.log[-1].time_s if fs.log else None
        drift = fs.drift_at(p_panel_work, sc.drift_window_s, sc.drift_min_fixes)
        verdict = sup.entry(now, last, fs.last_sigma_m, drift, now - t0,
                            view_occluded=bool(fs.view_occluded))  # fmt: skip
        if verdict.decision is Decision.GO:
            if now > t0:
                why = f"entering after {now - t0:.1f} s"
                sup.note(now, Phase.HOLD, Verdict(Decision.GO, why))
            # The line in starts on the interface axis as the latest estimate puts it.
            q, back = _onto(ctx, q, T_pb, T_panel_hold, ALIGN_M)
            return Entry(q, T_pb, verdict, back)
        if verdict.reason != last_reason or verdict.decision is Decision.ABORT:
            sup.note(now, Phase.HOLD, verdict)
            last_reason = verdict.reason
        if verdict.decision is Decision.ABORT:
            return Entry(q, T_pb, verdict)
        back = _watched_hold(ctx, q, T_pb, cfg.hold_period_s)
        if back is None:
            fix, latency_s, _ = fs.on_the_fly(T_pb, p_panel_work)
            back = _watched_hold(ctx, q, T_pb, latency_s)  # processing
        if back is not None:
            return Entry(q, T_pb, verdict, back)
        sea = fs.sea_state(p_panel_work, sc)
        beyond = sup.engaged_sea(sea)
        if beyond.decision is Decision.BACK_OFF:
            sup.note(robot.time_s, Phase.HOLD, beyond)
            return Entry(q, T_pb, verdict, BackOff(q, T_pb, beyond.reason))
        if fix is None:
            continue
        T_pb = fs.updated(T_pb, fix, p_panel_work)
        # In free water a few mm off the hold pose cost nothing: the line in is planned from
        # the estimate; a larger drift is followed, so as not to leave the axis.
        q, back = _onto(ctx, q, T_pb, T_panel_hold, HOLD_FOLLOW_M)
        if back is not None:
            return Entry(q, T_pb, verdict, back)


def _onto(
    ctx: LoopContext, q: np.ndarray, T_pb: np.ndarray, T_panel_tool: np.ndarray, tol_m: float
) -> tuple[np.ndarray, BackOff | None]:
    """Move (slowly, checked, the tool watched as in free water) onto the pose
    ``T_panel_tool`` as the estimate ``T_pb`` puts it, if the tool is further than ``tol_m``
    from it: the joints the arm ends at, and the back-off if the tool touched on the way (a
    surge can throw the vehicle at the interface while the arm moves)."""
    model = ctx.model
    T_goal = np.linalg.inv(T_pb) @ T_panel_tool
    T_now = fk(q, model) @ model.tool
    if np.linalg.norm(T_goal[:3, 3] - T_now[:3, 3]) <= tol_m:
        return q, None
    sol = ik(T_goal @ np.linalg.inv(model.tool), q, model)
    if not sol.ok:
        return q, None
    plan = plan_joint_move(q, sol.q, model, ctx.config.control_dt_s, speed_scale=0.2)
    if not plan.ok or ctx.first_hit(plan.trajectory.q, T_pb, False) is not None:
        return q, None  # a correction in free water is only left out
    monitor = ctx.attempt.monitor
    got = ctx.stream(plan.trajectory, monitor)
    if got.verdict.decision is Decision.GO:
        return sol.q, None
    ctx.supervisor.note(ctx.robot.time_s, Phase.HOLD, got.verdict)
    # Left moving, the tool touched; stopped, a joint did not follow (nothing closes in).
    closing = monitor.closing_m_s if got.qd is not None else 0.0
    return got.q, BackOff(got.q, T_pb, got.verdict.reason, got.qd, closing)


def _watched_hold(
    ctx: LoopContext, q: np.ndarray, T_pb: np.ndarray, seconds: float
) -> BackOff | None:
    """Hold ``q`` for ``seconds`` in free water, watching the tool: the back-off (from the
    estimate ``T_pb``) if it touches anything, else None."""
    robot, dt = ctx.robot, ctx.config.control_dt_s
    monitor = ctx.attempt.monitor
    robot.command_joints(q)
    for _ in range(max(0, round(seconds / dt))):
        robot.advance(dt)
        verdict = monitor.free_water(robot.read_tool())
        if verdict.decision is Decision.BACK_OFF:
            ctx.supervisor.note(robot.time_s, Phase.HOLD, verdict)
            return BackOff(q, T_pb, verdict.reason, None, monitor.closing_m_s)
    return None
