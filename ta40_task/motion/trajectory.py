"""Sampled joint trajectories and their limit checks."""

from __future__ import annotations

import dataclasses
import enum

import numpy as np

from ta40_task.kinematics import RobotDescription

LIMIT_SLACK = 1e-6
"""Relative slack on speed, acceleration and jerk limits (sampling and rounding)."""


class MotionStatus(enum.Enum):
    """Why a plan succeeded or failed."""

    OK = "ok"
    POSITION_LIMIT = "joint position limit"
    VELOCITY_LIMIT = "joint velocity limit"
    ACCELERATION_LIMIT = "joint acceleration limit"
    JERK_LIMIT = "joint jerk limit"
    UNREACHABLE = "unreachable"
    INVALID_INPUT = "invalid input"


@dataclasses.dataclass(frozen=True)
class JointTrajectory:
    """A trajectory sampled at a fixed period.

    Attributes:
        t_s: Sample times from the segment start, (n,), seconds.
        q: Joint positions, (n, 6), radians.
        qd: Joint velocities, (n, 6), rad/s.
        qdd: Joint accelerations, (n, 6), rad/s^2.
    """

    t_s: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray

    @property
    def duration_s(self) -> float:
        return float(self.t_s[-1]) if len(self.t_s) else 0.0

    def then(self, other: JointTrajectory) -> JointTrajectory:
        """This trajectory followed by ``other`` (whose first sample is this one's last)."""
        offset = self.duration_s
        return JointTrajectory(
            np.concatenate([self.t_s, other.t_s[1:] + offset]),
            np.concatenate([self.q, other.q[1:]]),
            np.concatenate([self.qd, other.qd[1:]]),
            np.concatenate([self.qdd, other.qdd[1:]]),
        )


@dataclasses.dataclass(frozen=True)
class LimitReport:
    """The worst use of each limit along a trajectory, as a fraction of the limit.

    Attributes:
        status: OK or the first limit exceeded.
        position_margin_rad: Smallest distance to a joint limit (negative: outside).
        velocity_ratio: Largest |qd| / qd_max.
        acceleration_ratio: Largest |qdd| / qdd_max.
        jerk_ratio: Largest |qddd| / qddd_max (finite differences of qdd).
        worst_joint: Joint (1..6) of the first violation, or 0.
    """

    status: MotionStatus
    position_margin_rad: float
    velocity_ratio: float
    acceleration_ratio: float
    jerk_ratio: float
    worst_joint: int = 0

    @property
    def ok(self) -> bool:
        return self.status is MotionStatus.OK


def check_limits(
    traj: JointTrajectory, robot: RobotDescription, margin_rad: float = 0.0
) -> LimitReport:
    """Check a sampled trajectory against position, speed, acceleration and jerk limits.

    Args:
        traj: The trajectory.
        robot: Its limits.
        margin_rad: Required clearance from the joint position limits.

    Returns:
        The report; ``status`` names the first limit broken, checked in that order.
    """
    q, qd, qdd = traj.q, traj.qd, traj.qdd
    margin = np.minimum(q - robot.q_min, robot.q_max - q) - margin_rad
    vr = np.abs(qd) / np.asarray(robot.qd_max_rad_s)
    ar = np.abs(qdd) / np.asarray(robot.qdd_max_rad_s2)
    if len(traj.t_s) > 1:
        jerk = np.abs(np.diff(qdd, axis=0)) / np.diff(traj.t_s)[:, None]
        jr = jerk / np.asarray(robot.qddd_max_rad_s3)
    else:
        jr = np.zeros((1, 6))
    checks = (
        (MotionStatus.POSITION_LIMIT, -margin, 0.0),
        (MotionStatus.VELOCITY_LIMIT, vr, 1.0 + LIMIT_SLACK),
        (MotionStatus.ACCELERATION_LIMIT, ar, 1.0 + LIMIT_SLACK),
        (MotionStatus.JERK_LIMIT, jr, 1.0 + LIMIT_SLACK),
    )
    status, joint = MotionStatus.OK, 0
    for st, value, bound in checks:
        bad = value > bound
        if bad.any():
            status, joint = st, int(np.argwhere(bad)[0][1]) + 1
            break
    return LimitReport(status, float(margin.min()), float(vr.max()), float(ar.max()),
                       float(jr.max()), joint)  # fmt: skip
