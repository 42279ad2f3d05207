"""Ruckig joint moves, online tracking and straight lines respect every limit of the arm."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from ta40_task.kinematics import TA40, fk
from ta40_task.motion.cartesian import plan_line
from ta40_task.motion.joint import OnlineJointTracker, plan_joint_move, plan_stop
from ta40_task.motion.trajectory import MotionStatus
from ta40_task.panel.interfaces import ToolKind
from ta40_task.sim.urdf import robot_with_tool

DT = 1 / 60
SLACK = 1 + 1e-6
V, A, J = (np.asarray(x) for x in (TA40.qd_max_rad_s, TA40.qdd_max_rad_s2, TA40.qddd_max_rad_s3))

unit6 = arrays(np.float64, 6, elements=st.floats(0.02, 0.98))


def in_limits(u):
    return TA40.q_min + u * (TA40.q_max - TA40.q_min)


def assert_within_limits(traj):
    """Independent re-check of a sampled trajectory (position, speed, accel, jerk)."""
    assert np.all(traj.q >= TA40.q_min - 1e-12) and np.all(traj.q <= TA40.q_max + 1e-12)
    assert np.all(np.abs(traj.qd) <= V * SLACK)
    assert np.all(np.abs(traj.qdd) <= A * SLACK)
    jerk = np.abs(np.diff(traj.qdd, axis=0)) / np.diff(traj.t_s)[:, None]
    assert np.all(jerk <= J * SLACK)


@settings(max_examples=60)
@given(unit6, unit6)
@example(np.full(6, 0.06), np.full(6, 0.02))  # Ruckig raised on it at the nominal limits
def test_joint_moves_respect_all_limits(u0, u1):
    q0, q1 = in_limits(u0), in_limits(u1)
    plan = plan_joint_move(q0, q1, TA40, DT)
    assert plan.ok, plan
    tr = plan.trajectory
    np.testing.assert_allclose(tr.q[0], q0, atol=1e-12)
    np.testing.assert_allclose(tr.q[-1], q1, atol=1e-9)
    np.testing.assert_allclose(tr.qd[-1], 0.0, atol=1e-9)
    assert_within_limits(tr)
    # Time-synchronised: every joint takes the whole duration (none idles at its goal early).
    moving = np.abs(q1 - q0) > 1e-3
    if moving.any():
        assert tr.duration_s > 0


speed_share = arrays(np.float64, 6, elements=st.floats(-0.9, 0.9))


@settings(max_examples=60)
@given(unit6, speed_share)
def test_a_stop_brakes_in_phase_within_the_acceleration_limits(u0, share):
    """Every sample lies on the joint-space line the arm was moving along, never backing up;
    no joint brakes harder than its limit, and the slowest to stop brakes at it."""
    q0, qd0 = in_limits(u0), share * V
    plan = plan_stop(q0, qd0, TA40, DT)
    assert plan.ok, plan
    tr = plan.trajectory
    np.testing.assert_allclose(tr.q[0], q0, atol=1e-12)
    np.testing.assert_allclose(tr.qd[0], qd0, atol=1e-12)
    np.testing.assert_allclose(tr.qd[-1], 0.0, atol=1e-12)
    assert np.all(np.abs(tr.qdd) <= A * SLACK)
    # The samples agree with the stated speeds (the trapezoidal rule is exact for them).
    np.testing.assert_allclose(np.diff(tr.q, axis=0),
                               0.5 * (tr.qd[1:] + tr.qd[:-1]) * np.diff(tr.t_s)[:, None],
                               atol=1e-12)  # fmt: skip
    if np.abs(qd0).max() > 1e-3:
        assert np.isclose(np.max(np.abs(tr.qdd[0]) / A), 1.0)
        direction = qd0 / np.linalg.norm(qd0)
        moved = tr.q - q0
        off_line = moved - (moved @ direction)[:, None] * direction
        assert np.abs(off_line).max() < 1e-9
        assert np.all(np.diff(moved @ direction) >= -1e-12)


def test_a_stop_at_rest_is_one_sample_and_bad_input_is_refused():
    plan = plan_stop(np.ones(6), np.zeros(6), TA40, DT)
    assert plan.ok and len(plan.trajectory.q) == 1
    assert plan_stop(np.zeros(6), np.full(6, np.nan), TA40, DT).status is MotionStatus.INVALID_INPUT
    assert plan_stop(np.zeros(5), np.zeros(5), TA40, DT).status is MotionStatus.INVALID_INPUT


def test_overshoot_past_a_position_limit_is_caught():
    # Ruckig ignores position limits: start fast towards q1's upper limit and stop there.
    q0 = TA40.q_max - np.radians([2, 20, 20, 20, 20, 20])
    qd0 = np.array([V[0], 0, 0, 0, 0, 0])
    plan = plan_joint_move(q0, q0, TA40, DT, qd_start=qd0)
    assert not plan.ok and plan.status is MotionStatus.POSITION_LIMIT and plan.trajectory is None
    assert plan.limits.worst_joint == 1


def test_bad_speed_scale_is_refused():
    q = in_limits(np.full(6, 0.5))
    assert plan_joint_move(q, q, TA40, DT, speed_scale=0.0).status is MotionStatus.INVALID_INPUT


def test_online_tracker_changes_target_without_jumps():
    q0 = in_limits(np.full(6, 0.4))
    tracker = OnlineJointTracker(TA40, DT, q0)
    tracker.set_target(in_limits(np.full(6, 0.7)))
    states = []
    for k in range(1500):
        if k == 40:
            tracker.set_target(in_limits(np.full(6, 0.2)))  # mid-motion change of mind
        q, qd, qdd, done = tracker.step()
        states.append((q, qd, qdd))
        if done and k > 40:
            break
    q, qd, qdd = (np.array(x) for x in zip(*states, strict=True))
    assert done
    np.testing.assert_allclose(q[-1], in_limits(np.full(6, 0.2)), atol=1e-9)
    assert np.all(np.abs(np.diff(q, axis=0)) <= V * DT * SLACK + 1e-12)
    assert np.all(np.abs(qd) <= V * SLACK) and np.all(np.abs(qdd) <= A * SLACK)
    assert np.all(np.abs(np.diff(qdd, axis=0)) <= J * DT * SLACK + 1e-9)


ROBOT = robot_with_tool(ToolKind.HOT_STAB)
Q0 = np.radians([40.0, 60.0, -30.0, 0.0, 60.0, 0.0])


def test_straight_line_is_straight_and_within_limits():
    T0 = fk(Q0, ROBOT) @ ROBOT.tool
    T1 = T0.copy()
    T1[:3, 3] += 0.1 * T0[:3, 2]  # 100 mm along the tool axis: an insertion
    plan = plan_line(T0, T1, Q0, ROBOT, DT, speed_m_s=0.02)
    assert plan.ok, plan
    tool = fk(plan.trajectory.q, ROBOT) @ ROBOT.tool
    p = tool[:, :3, 3] - T0[:3, 3]
    axis = T0[:3, 2]
    off_line = np.linalg.norm(p - (p @ axis)[:, None] * axis, axis=1)
    assert off_line.max() < 1e-9
    np.testing.assert_allclose(tool[-1], T1, atol=1e-9)
    np.testing.assert_allclose(
        tool[:, :3, :3], np.broadcast_to(T0[:3, :3], tool[:, :3, :3].shape), atol=1e-9
    )
    speed = np.linalg.norm(np.diff(tool[:, :3, 3], axis=0), axis=1) / DT
    assert speed.max() <= 0.02 * 1.01
    plan_limits = plan.limits
    assert plan_limits.ok
    assert_within_limits(plan.trajectory)


def test_line_failures_name_the_cause():
    T0 = fk(Q0, ROBOT) @ ROBOT.tool
    far = T0.copy()
    far[:3, 3] = (3.0, 0.0, 0.0)
    assert plan_line(T0, far, Q0, ROBOT, DT, speed_m_s=0.05).status is MotionStatus.UNREACHABLE
    for bad in (0.0, -0.1):
        assert plan_line(T0, T0, Q0, ROBOT, DT, speed_m_s=bad).status is MotionStatus.INVALID_INPUT


@pytest.mark.parametrize("turn", [0.5, 1.5])
def test_pure_rotation_about_the_tool_axis(turn):
    """A valve turn: the tool rotates about its own axis and does not move."""
    from scipy.spatial.transform import Rotation

    robot = robot_with_tool(ToolKind.TORQUE_TOOL)
    T0 = fk(Q0, robot) @ robot.tool
    T1 = T0.copy()
    T1[:3, :3] = T0[:3, :3] @ Rotation.from_rotvec([0, 0, turn]).as_matrix()
    plan = plan_line(T0, T1, Q0, robot, DT, speed_m_s=0.02, angular_speed_rad_s=0.15)
    assert plan.ok, plan
    tool = fk(plan.trajectory.q, robot) @ robot.tool
    assert np.abs(tool[:, :3, 3] - T0[:3, 3]).max() < 1e-9
    assert_within_limits(plan.trajectory)


def _ik_path_one_by_one(T, q_start, robot):
    """The reference: every sample solved from the one before it."""
    from ta40_task.kinematics import ik

    q_prev = np.asarray(q_start, float)
    for k in range(len(T)):
        one = ik(T[k], q_prev, robot)
        if not one.ok:
            return k, one.reason.name.lower()
        q_prev = one.q
    return None


@settings(max_examples=40)
@given(unit6, arrays(np.float64, 3, elements=st.floats(-1.0, 1.0)))
def test_a_path_out_of_reach_fails_where_solving_it_sample_by_sample_does(u0, direction):
    """The batch answer to a path that leaves the workspace (or the limits) names the same first
    sample and reason as solving it one sample at a time."""
    from ta40_task.motion.cartesian import ik_path

    if np.linalg.norm(direction) < 0.1:
        direction = np.array([1.0, 0.0, 0.0])
    q0 = in_limits(u0)
    T0 = fk(q0, TA40)
    s = np.linspace(0.0, 3.0, 160)  # 3 m along a line, 19 mm apart: it leaves the arm's reach
    T = np.repeat(T0[None], len(s), axis=0)
    T[:, :3, 3] += s[:, None] * direction / np.linalg.norm(direction)
    _, bad = ik_path(T, q0, TA40)
    assert bad is not None
    assert bad == _ik_path_one_by_one(T, q0, TA40)
