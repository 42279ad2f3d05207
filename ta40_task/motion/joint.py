"""Jerk-limited joint-space moves with Ruckig, offline and online."""

from __future__ import annotations

import dataclasses

import numpy as np
from ruckig import InputParameter, OutputParameter, Result, Ruckig, RuckigError, Trajectory

from ta40_task.kinematics import RobotDescription
from ta40_task.motion.trajectory import JointTrajectory, LimitReport, MotionStatus, check_limits


@dataclasses.dataclass(frozen=True)
class MotionPlan:
    """A planned segment, or why there is none.

    Attributes:
        status: OK or the reason of failure.
        trajectory: The sampled trajectory (None on failure).
        limits: Its limit check (None when nothing was planned).
        detail: A human-readable explanation.
    """

    status: MotionStatus
    trajectory: JointTrajectory | None
    limits: LimitReport | None = None
    detail: str = ""

    @property
    def ok(self) -> bool:
        return self.status is MotionStatus.OK


def _input(robot: RobotDescription, scale: float) -> InputParameter:
    inp = InputParameter(6)
    inp.max_velocity = (np.asarray(robot.qd_max_rad_s) * scale).tolist()
    inp.max_acceleration = (np.asarray(robot.qdd_max_rad_s2) * scale).tolist()
    inp.max_jerk = (np.asarray(robot.qddd_max_rad_s3) * scale).tolist()
    return inp


def sample(traj: Trajectory, dt_s: float) -> JointTrajectory:
    """Sample a Ruckig trajectory every ``dt_s`` seconds, ending exactly at its end."""
    n = int(np.ceil(traj.duration / dt_s))  # 0 for a move to where the arm already is
    t = np.minimum(np.arange(n + 1) * dt_s, traj.duration)
    if n >= 2 and t[-1] - t[-2] < 0.5 * dt_s:
        # A sliver of a last interval turns rounding in the samples into huge finite-difference
        # jerks: end on the exact goal one sample earlier instead.
        t = np.append(t[:-2], traj.duration)
    pos, vel, acc = zip(*(traj.at_time(float(x)) for x in t), strict=True)
    return JointTrajectory(t, np.array(pos), np.array(vel), np.array(acc))


RUCKIG_RETRY_SCALES = (1.0, 0.999, 0.99)
"""Limit scales a joint move is tried at, in turn, while Ruckig raises."""


def plan_joint_move(
    q_start: np.ndarray,
    q_goal: np.ndarray,
    robot: RobotDescription,
    dt_s: float,
    *,
    qd_start: np.ndarray | None = None,
    qdd_start: np.ndarray | None = None,
    speed_scale: float = 1.0,
    margin_rad: float = 0.0,
) -> MotionPlan:
    """A time-synchronised, jerk-limited move from rest (or a given state) to rest at a goal.

    Args:
        q_start: Start positions, (6,), radians.
        q_goal: Goal positions, (6,), radians.
        robot: The limits.
        dt_s: Sampling period, seconds.
        qd_start: Start velocities, (6,), rad/s; None is rest.
        qdd_start: Start accelerations, (6,), rad/s^2; None is zero.
        speed_scale: Fraction (0, 1] of the robot's speed, acceleration and jerk limits.
        margin_rad: Clearance required from the joint position limits.

    Returns:
        The plan; it fails (and nothing should move) if the goal or the sampled path breaks a
        limit.
    """
    q_start, q_goal = np.asarray(q_start, float), np.asarray(q_goal, float)
    if not 0 < speed_scale <= 1 or q_start.shape != (6,) or q_goal.shape != (6,):
        return MotionPlan(MotionStatus.INVALID_INPUT, None, detail="speed_scale or shapes")
    # Ruckig 0.19 now and then fails to synchronise a feasible move (a numerical edge case in
    # its step 1); the same move at limits a hair lower plans.
    for retry, shave in enumerate(RUCKIG_RETRY_SCALES):
        inp = _input(robot, speed_scale * shave)
        inp.current_position = q_start.tolist()
        inp.current_velocity = (np.zeros(6) if qd_start is None else np.asarray(qd_start)).tolist()
        inp.current_acceleration = (
            np.zeros(6) if qdd_start is None else np.asarray(qdd_start)
        ).tolist()
        inp.target_position = q_goal.tolist()
        traj = Trajectory(6)
        try:
            result = Ruckig(6).calculate(inp, traj)
            break
        except RuckigError as exc:
            if retry == len(RUCKIG_RETRY_SCALES) - 1:
                return MotionPlan(MotionStatus.INVALID_INPUT, None, detail=str(exc))
    if result not in (Result.Working, Result.Finished):
        return MotionPlan(MotionStatus.INVALID_INPUT, None, detail=f"Ruckig: {result}")
    sampled = sample(traj, dt_s)
    report = check_limits(sampled, robot, margin_rad)
    if not report.ok:
        return MotionPlan(report.status, None, report, f"joint {report.worst_joint}")
    return MotionPlan(MotionStatus.OK, sampled, report)


def plan_stop(
    q: np.ndarray,
    qd: np.ndarray,
    robot: RobotDescription,
    dt_s: float,
) -> MotionPlan:
    """The quickest stop from a moving state with the joints in phase: every joint brakes at
    the same constant share of its speed, so that the slowest to stop (at its acceleration
    limit) sets the time and the joints stay on the line in joint space they were moving along.

    An emergency stop: it is not jerk-limited. A jerk-limited stop (Ruckig, at the arm's
    limits) runs 2 to 3 times as far, and that is travel into whatever stopped the tool: a
    hot stab backed off with its float already compressed 30 mm of 40 reached the float's
    hard stop at 9.8 kN. Joints that brake each on their own (what a servo does when its goal
    is frozen) swing the tool off its line.

    Args:
        q: Positions now, (6,), radians.
        qd: Velocities now, (6,), rad/s.
        robot: The acceleration limits.
        dt_s: Sampling period, seconds.

    Returns:
        The stop, from the given state to rest, sampled every ``dt_s`` (a single sample if
        already at rest); ``INVALID_INPUT`` for non-finite or mis-shaped input.
    """
    q, qd = np.asarray(q, dtype=float), np.asarray(qd, dtype=float)
    if q.shape != (6,) or qd.shape != (6,) or not np.all(np.isfinite(q) & np.isfinite(qd)):
        return MotionPlan(MotionStatus.INVALID_INPUT, None, detail="expected 6 finite values each")
    duration = float(np.max(np.abs(qd) / np.asarray(robot.qdd_max_rad_s2)))
    if duration == 0.0:
        rest = np.zeros((1, 6))
        return MotionPlan(MotionStatus.OK, JointTrajectory(np.zeros(1), q[None], rest, rest))
    n = int(np.ceil(duration / dt_s))
    t = np.minimum(np.arange(n + 1) * dt_s, duration)[:, None]
    pos = q + qd * (t - 0.5 * t**2 / duration)
    vel = qd * (1.0 - t / duration)
    acc = np.repeat(-qd[None] / duration, n + 1, axis=0)
    acc[-1] = 0.0
    return MotionPlan(MotionStatus.OK, JointTrajectory(t[:, 0], pos, vel, acc))


class OnlineJointTracker:
    """Ruckig in the control loop: from the current state towards a target that may change.

    Changing the target mid-motion gives no jump in position, velocity or acceleration.

    Args:
        robot: The limits.
        dt_s: Control period, seconds.
        q0: Initial positions, (6,), radians (at rest).
        speed_scale: Fraction of the robot's limits.
    """

    def __init__(
        self, robot: RobotDescription, dt_s: float, q0: np.ndarray, speed_scale: float = 1.0
    ) -> None:
        self._otg = Ruckig(6, dt_s)
        self._inp = _input(robot, speed_scale)
        self._out = OutputParameter(6)
        self._inp.current_position = np.asarray(q0, float).tolist()
        self._inp.current_velocity = [0.0] * 6
        self._inp.current_acceleration = [0.0] * 6
        self._inp.target_position = np.asarray(q0, float).tolist()
        self._inp.target_velocity = [0.0] * 6

    def set_target(self, q: np.ndarray, qd: np.ndarray | None = None) -> None:
        """New target positions (6,) and velocities at the target (6,), from the current state."""
        self._inp.target_position = np.asarray(q, float).tolist()
        self._inp.target_velocity = (np.zeros(6) if qd is None else np.asarray(qd, float)).tolist()

    def step(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, bool]:
        """Advance one control period.

        Returns:
            ``(q, qd, qdd, finished)`` for the new control step.
        """
        result = self._otg.update(self._inp, self._out)
        if result not in (Result.Working, Result.Finished):
            raise RuckigError(f"online update failed: {result}")
        self._out.pass_to_input(self._inp)  # without it the state never advances
        return (np.array(self._out.new_position), np.array(self._out.new_velocity),
                np.array(self._out.new_acceleration), result == Result.Finished)  # fmt: skip
