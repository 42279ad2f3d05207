"""Cartesian tool motion: a straight line, or a path through given poses, on a jerk-limited 1-D
profile along it, IK at every sample."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from ruckig import InputParameter, Result, Ruckig, RuckigError, Trajectory
from scipy.interpolate import CubicSpline, PchipInterpolator
from scipy.spatial.transform import Rotation, RotationSpline

from ta40_task.kinematics import IKReason, RobotDescription, ik
from ta40_task.motion.joint import MotionPlan
from ta40_task.motion.trajectory import JointTrajectory, MotionStatus, check_limits

STRETCH = 0.8
"""Speed factor applied each time a segment breaks a joint limit and is re-planned."""
MAX_STRETCHES = 16


def _profile(
    length: float, v: float, a: float, j: float, dt_s: float, even: bool = False
) -> np.ndarray:
    """Path parameter s in [0, 1] at each sample of a rest-to-rest jerk-limited profile.

    ``even`` spreads the samples evenly over the profile, a little slower than it (by less
    than one sample over its duration), so that the last step is a whole one: a short last
    step taken as a whole one puts a kink in the velocity there."""
    if length <= 0:
        return np.array([0.0, 1.0])
    inp = InputParameter(1)
    inp.current_position, inp.target_position = [0.0], [length]
    inp.max_velocity, inp.max_acceleration, inp.max_jerk = [v], [a], [j]
    traj = Trajectory(1)
    result = Ruckig(1).calculate(inp, traj)
    if result not in (Result.Working, Result.Finished):
        raise RuckigError(f"path profile: {result}")
    n = max(2, math.ceil(traj.duration / dt_s) + 1)
    if even:
        t = np.linspace(0.0, traj.duration, n)
    else:
        t = np.minimum(np.arange(n) * dt_s, traj.duration)
    return np.array([traj.at_time(float(x))[0][0] for x in t]) / length


SAME_POSE_M = 1e-6
"""Path poses nearer than this (rotations counted at the path's speed) are taken as one."""

MAX_PATH_STEP_RAD = 0.05
"""Largest joint change between path samples taken as continuous (a batch IK that exceeds it
is redone sample by sample, each from the previous one)."""


def ik_path(
    T_base_flange: np.ndarray, q_start: np.ndarray, robot: RobotDescription
) -> tuple[np.ndarray, tuple[int, str] | None]:
    """IK along a densely sampled path, staying on one continuous branch.

    Args:
        T_base_flange: Flange poses along the path, (n, 4, 4), metres, base frame.
        q_start: The configuration the path starts from, (6,), radians.
        robot: The arm.

    Returns:
        ``(q, failure)``: joint positions (n, 6), radians, and None; or, on failure, the first
        sample that has no solution with the IK reason (``q`` then holds nothing of use).
    """
    q_start = np.asarray(q_start, float)
    sol = ik(T_base_flange, q_start, robot)  # one batch: every sample nearest the start
    q = np.asarray(sol.q)
    ok = np.asarray(sol.ok)
    if robot.frame_errors is None and not ok.all():
        # Whether a sample has a valid branch does not depend on the reference for the nominal
        # arm: solved one by one from the start, the path fails at this same first sample.
        k = int(np.argmin(ok))
        return q, (k, IKReason(int(sol.reason[k])).name.lower())
    steps = np.abs(np.diff(np.vstack([q_start, q]), axis=0))
    if ok.all() and steps.max(initial=0.0) <= MAX_PATH_STEP_RAD:
        return q, None
    q = np.empty((len(T_base_flange), 6))
    q_prev = q_start
    for k in range(len(T_base_flange)):
        one = ik(T_base_flange[k], q_prev, robot)
        if not one.ok:
            return q, (k, one.reason.name.lower())
        q[k] = q_prev = one.q
    return q, None


def blend_profile(duration_s: float, dt_s: float) -> np.ndarray:
    """A jerk-limited rise from 0 to 1 in about ``duration_s`` (Ruckig), sampled every
    ``dt_s``: the weight that moves a running trajectory onto a corrected one without a jump
    in position, velocity or acceleration. Shape (n,), ending at 1."""
    T = max(duration_s, 2 * dt_s)
    return _profile(1.0, 2.0 / T, 8.0 / T**2, 64.0 / T**3, dt_s)


def plan_line(
    T_base_start: np.ndarray,
    T_base_goal: np.ndarray,
    q_start: np.ndarray,
    robot: RobotDescription,
    dt_s: float,
    *,
    speed_m_s: float,
    accel_m_s2: float = 0.1,
    jerk_m_s3: float = 0.5,
    angular_speed_rad_s: float = 0.2,
    margin_rad: float = 0.0,
) -> MotionPlan:
    """A straight line of the tool (position linear, orientation by the shortest rotation).

    The motion along the line follows a rest-to-rest jerk-limited profile; IK solves every sample
    from the previous one, and the sampled joint trajectory is checked against every limit. A
    segment that breaks a joint limit is slowed down and re-planned.

    Args:
        T_base_start: Start pose of the tool, (4, 4), metres, base frame.
        T_base_goal: Goal pose of the tool, (4, 4).
        q_start: Joint positions at the start, (6,), radians.
        robot: The arm with its tool.
        dt_s: Sampling period, seconds.
        speed_m_s: Largest tool speed along the line, m/s (> 0).
        accel_m_s2: Largest acceleration along the line.
        jerk_m_s3: Largest jerk along the line.
        angular_speed_rad_s: Largest rotation speed, used when the line is mostly a rotation.
        margin_rad: Clearance required from the joint position limits.

    Returns:
        The plan, or a failure naming the cause (unreachable, or the limit broken).
    """
    if not (speed_m_s > 0 and accel_m_s2 > 0 and jerk_m_s3 > 0 and angular_speed_rad_s > 0):
        return MotionPlan(MotionStatus.INVALID_INPUT, None, detail="speeds must be positive")
    T0, T1 = np.asarray(T_base_start, float), np.asarray(T_base_goal, float)
    length = float(np.linalg.norm(T1[:3, 3] - T0[:3, 3]))
    rotvec = Rotation.from_matrix(T0[:3, :3].T @ T1[:3, :3]).as_rotvec()
    angle = float(np.linalg.norm(rotvec))

    def poses_at(s: np.ndarray) -> np.ndarray:
        T = np.broadcast_to(np.eye(4), (len(s), 4, 4)).copy()
        T[:, :3, :3] = T0[:3, :3] @ Rotation.from_rotvec(s[:, None] * rotvec).as_matrix()
        T[:, :3, 3] = T0[:3, 3] + s[:, None] * (T1[:3, 3] - T0[:3, 3])
        return T

    # Parametrise by whichever of distance and rotation takes longer.
    d_equiv = max(length, angle * speed_m_s / angular_speed_rad_s)

    def profile(scale: float) -> np.ndarray:
        return _profile(d_equiv, speed_m_s * scale, accel_m_s2 * scale**2,
                        jerk_m_s3 * scale**3, dt_s)  # fmt: skip

    return _plan_sampled(poses_at, profile, q_start, robot, dt_s, margin_rad)


def _plan_sampled(
    poses_at: Callable[[np.ndarray], np.ndarray],
    profile: Callable[[float], np.ndarray],
    q_start: np.ndarray,
    robot: RobotDescription,
    dt_s: float,
    margin_rad: float,
) -> MotionPlan:
    """Sample a tool path on a timing, solve IK, check every limit, slow down and retry.

    Args:
        poses_at: Tool poses, (n, 4, 4) base frame, at path parameters s (n,) in [0, 1].
        profile: The path parameter at each sample, (n,), for a speed scale (1 is nominal).
        q_start: Joint positions at the start, (6,), radians.
        robot: The arm with its tool.
        dt_s: Sampling period, seconds.
        margin_rad: Clearance required from the joint position limits.
    """
    tool = np.linalg.inv(robot.tool)
    scale = 1.0
    last = None
    for _ in range(MAX_STRETCHES):
        s = profile(scale)
        q, bad = ik_path(poses_at(s) @ tool, q_start, robot)
        if bad is not None:
            return MotionPlan(MotionStatus.UNREACHABLE, None,
                              detail=f"sample {bad[0]} of {len(s)}: {bad[1]}")  # fmt: skip
        t = np.arange(len(s)) * dt_s
        qd = np.gradient(q, dt_s, axis=0)
        qd[0] = qd[-1] = 0.0
        qdd = np.gradient(qd, dt_s, axis=0)
        traj = JointTrajectory(t, q, qd, qdd)
        last = check_limits(traj, robot, margin_rad)
        if last.ok:
            return MotionPlan(MotionStatus.OK, traj, last)
        if last.status is MotionStatus.POSITION_LIMIT:
            break  # slowing down cannot help
        scale *= STRETCH
    return MotionPlan(last.status, None, last, f"joint {last.worst_joint}")


def plan_path(
    T_base_poses: np.ndarray,
    q_start: np.ndarray,
    robot: RobotDescription,
    dt_s: float,
    *,
    speed_m_s: float,
    accel_m_s2: float = 0.1,
    jerk_m_s3: float = 0.5,
    angular_speed_rad_s: float = 0.2,
    times_s: np.ndarray | None = None,
    margin_rad: float = 0.0,
) -> MotionPlan:
    """A tool path through given poses, re-timed within the arm's limits.

    The path passes through every pose, interpolated by a natural cubic spline in position and
    a rotation spline in orientation (both continuous to the second derivative), over a
    parameter that grows with each piece's length.

    Untimed, the path follows one rest-to-rest jerk-limited profile over its length (each piece
    counted as the longer of its distance and its rotation at ``speed_m_s`` over
    ``angular_speed_rad_s``). Timed, it keeps the given times, except that it starts and stops
    at rest within ``accel_m_s2`` and ``jerk_m_s3``, and is stretched as a whole until every
    joint limit holds. Either way the sampled joint trajectory is checked as ``plan_line``'s.

    Args:
        T_base_poses: The path's tool poses, (m, 4, 4), metres, base frame, m >= 2; the first is
            where the tool starts.
        q_start: Joint positions at the first pose, (6,), radians.
        robot: The arm with its tool.
        dt_s: Sampling period, seconds.
        speed_m_s: Largest tool speed along the path, m/s (> 0).
        accel_m_s2: Largest acceleration along the path.
        jerk_m_s3: Largest jerk along the path.
        angular_speed_rad_s: Largest rotation speed, for pieces that are mostly a rotation.
        times_s: Times of the poses, (m,), seconds, strictly increasing; None re-times the path.
        margin_rad: Clearance required from the joint position limits.

    Returns:
        The plan, or a failure naming the cause.
    """
    if not (speed_m_s > 0 and accel_m_s2 > 0 and jerk_m_s3 > 0 and angular_speed_rad_s > 0):
        return MotionPlan(MotionStatus.INVALID_INPUT, None, detail="speeds must be positive")
    T = np.asarray(T_base_poses, float)
    if T.ndim != 3 or T.shape[1:] != (4, 4) or len(T) < 2:
        return MotionPlan(MotionStatus.INVALID_INPUT, None,
                          detail=f"expected (m >= 2, 4, 4) poses, got {T.shape}")  # fmt: skip
    times = None if times_s is None else np.asarray(times_s, float)
    if times is not None and (times.shape != (len(T),) or not np.all(np.diff(times) > 0)):
        why = "times_s must be strictly increasing, one per pose"
        return MotionPlan(MotionStatus.INVALID_INPUT, None, detail=why)

    def pieces(T: np.ndarray) -> np.ndarray:
        rel = Rotation.from_matrix(np.swapaxes(T[:-1, :3, :3], -1, -2) @ T[1:, :3, :3])
        dist = np.linalg.norm(np.diff(T[:, :3, 3], axis=0), axis=-1)
        return np.maximum(dist, rel.magnitude() * speed_m_s / angular_speed_rad_s)

    keep = np.concatenate([[True], pieces(T) > SAME_POSE_M])  # repeated poses add nothing
    T = T[keep]
    times = None if times is None else times[keep]
    if len(T) < 2:
        T, times = np.stack([T[0], T[0]]), None if times is None else np.array([0.0, 1.0])
    d = np.concatenate([[0.0], np.cumsum(pieces(T))])
    total = float(d[-1])
    knots = d / total if total > 0 else np.linspace(0.0, 1.0, len(T))
    if times is not None:
        v_export = max(float(np.max(np.diff(d) / np.diff(times))), 1e-6)  # its fastest piece
        # The export's parameter against its time, smooth to the second derivative (a
        # piecewise-linear one steps its speed at every row); monotone, or the shape-keeping
        # one (smooth to the first).
        export_s = CubicSpline(times, knots, bc_type="natural")
        fine = np.linspace(times[0], times[-1], 20 * len(times))
        if np.any(np.diff(export_s(fine)) < 0):
            export_s = PchipInterpolator(times, knots)
    # Through every pose, smooth to the second derivative: a polyline's corners would ask the
    # joints for steps in velocity.
    position = CubicSpline(knots, T[:, :3, 3], axis=0, bc_type="natural")
    rotation = RotationSpline(knots, Rotation.from_matrix(T[:, :3, :3]))

    def poses_at(s: np.ndarray) -> np.ndarray:
        s = np.clip(s, 0.0, 1.0)
        out = np.broadcast_to(np.eye(4), (len(s), 4, 4)).copy()
        out[:, :3, :3] = rotation(s).as_matrix()
        out[:, :3, 3] = position(s)
        return out

    def profile(scale: float) -> np.ndarray:
        if times is None:
            return _profile(total, speed_m_s * scale, accel_m_s2 * scale**2,
                            jerk_m_s3 * scale**3, dt_s, even=True)  # fmt: skip
        # The export's own clock, run at most at its speed (times ``scale``), starting and
        # stopping at rest within the path's acceleration and jerk: jerk-limited in it.
        span = float(times[-1] - times[0])
        a, j = accel_m_s2 / v_export, jerk_m_s3 / v_export
        clock = _profile(span, scale, a * scale**2, j * scale**3, dt_s, even=True)
        return np.clip(export_s(times[0] + span * clock), 0.0, 1.0)

    return _plan_sampled(poses_at, profile, q_start, robot, dt_s, margin_rad)
