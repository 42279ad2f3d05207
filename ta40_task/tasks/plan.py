"""From a task program and a base pose estimate to timed joint trajectories (no simulator)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from scipy.spatial.transform import Rotation

from ta40_task.kinematics import RobotDescription, fk, ik, singularity_distances
from ta40_task.motion.cartesian import plan_line, plan_path
from ta40_task.motion.joint import MotionPlan, plan_joint_move
from ta40_task.motion.trajectory import JointTrajectory, MotionStatus
from ta40_task.panel.cad import PanelCAD
from ta40_task.tasks.schema import (
    JointMove,
    Line,
    PoseRef,
    TaskFileError,
    TaskProgram,
    ToolPath,
    Turn,
)

LEAD_IN_STEP_M = 0.005
"""Spacing of the poses put on a tool path's straight lead-in from where the tool is."""


def frame_in_panel(frame: str, cad: PanelCAD) -> np.ndarray:
    """``T_panel_frame`` of a program frame (``panel`` or an interface's name), (4, 4), metres.

    Raises:
        TaskFileError: If the frame is not an interface of this panel.
    """
    if frame == "panel":
        return np.eye(4)
    if frame not in cad.interfaces:
        raise TaskFileError(f"frame {frame!r}: not an interface of this panel "
                            f"(have {sorted(cad.interfaces)})")  # fmt: skip
    return cad.interfaces[frame].T_panel_iface


def pose_in_panel(ref: PoseRef, cad: PanelCAD) -> np.ndarray:
    """``T_panel_tool`` of a program pose, (4, 4), metres.

    Raises:
        TaskFileError: If the pose's frame is not an interface of this panel.
    """
    if ref.frame == "panel":
        return ref.T
    return frame_in_panel(ref.frame, cad) @ ref.T


def path_in_panel(seg: ToolPath, cad: PanelCAD) -> np.ndarray:
    """``T_panel_tool`` of every pose of a tool path, (m, 4, 4), metres."""
    return frame_in_panel(seg.frame, cad) @ seg.T_frame_tool()


def plan_tool_path(
    seg: ToolPath, cad: PanelCAD, robot: RobotDescription, T_base_panel: np.ndarray,
    q: np.ndarray, dt_s: float,
) -> MotionPlan:  # fmt: skip
    """A tool path mapped into the base frame with a base estimate, from where the tool is.

    Args:
        seg: The path segment.
        cad: The panel CAD.
        robot: The arm with its tool.
        T_base_panel: The (estimated) panel pose in the base frame, (4, 4).
        q: Joint positions now, (6,), radians.
        dt_s: Sampling period.
    """
    T_path = T_base_panel @ path_in_panel(seg, cad)
    T_now = fk(q, robot) @ robot.tool
    # Onto the first pose in a straight line: sampled every 5 mm, so the spline keeps to it.
    gap = float(np.linalg.norm(T_path[0, :3, 3] - T_now[:3, 3]))
    n = int(np.clip(math.ceil(gap / LEAD_IN_STEP_M), 1, 40))
    u = np.arange(n) / n
    rot = Rotation.from_matrix(T_now[:3, :3].T @ T_path[0, :3, :3]).as_rotvec()
    lead = np.broadcast_to(np.eye(4), (n, 4, 4)).copy()
    lead[:, :3, :3] = T_now[:3, :3] @ Rotation.from_rotvec(u[:, None] * rot).as_matrix()
    lead[:, :3, 3] = T_now[:3, 3] + u[:, None] * (T_path[0, :3, 3] - T_now[:3, 3])
    times = seg.times_s()
    if times is not None:  # the lead-in at the path's speed, or one row's time if longer
        t_lead = max(float(times[1] - times[0]), gap / seg.speed_m_s)
        times = np.concatenate([times[0] - t_lead * (1.0 - u), times])
    return plan_path(
        np.concatenate([lead, T_path]), q, robot, dt_s, speed_m_s=seg.speed_m_s,
        accel_m_s2=seg.accel_m_s2, jerk_m_s3=seg.jerk_m_s3,
        angular_speed_rad_s=math.radians(seg.angular_speed_deg_s), times_s=times,
    )  # fmt: skip


def check_frames(program: TaskProgram, cad: PanelCAD) -> None:
    """Check that every program pose is given in a frame this panel has, and that the success
    criterion names one of its interfaces (before any planning or simulation: the schema
    cannot know the panel).

    Raises:
        TaskFileError: Naming the task file, the pose's ``frame`` field and the frames there are.
    """
    frames = ["panel", *sorted(cad.interfaces)]
    named = [(f"poses.{name}.frame", ref.frame) for name, ref in program.poses.items()]
    named += [(f"segments.{i}.frame", seg.frame) for i, seg in enumerate(program.segments)
              if isinstance(seg, ToolPath)]  # fmt: skip
    for where, frame in named:
        if frame not in frames:
            raise TaskFileError(f"{program.source or program.name}: {where}: "
                                f"{frame!r} is not a frame of this panel; expected one of "
                                f"{frames}")  # fmt: skip
    for k, span in enumerate(program.spans):
        if span.interface not in cad.interfaces:
            at = f"steps.{k}.success.interface" if program.steps else "success.interface"
            raise TaskFileError(f"{program.source or program.name}: {at}: "
                                f"{span.interface!r} is not an interface of this panel; "
                                f"expected one of {sorted(cad.interfaces)}")  # fmt: skip


def tool_in_interface(T_panel_tool: np.ndarray, cad: PanelCAD) -> bool:
    """True if the tool's tip is behind an interface's mouth, within its outer radius: a
    motion from there works in the interface (it may touch it, and only it).

    Args:
        T_panel_tool: The tool pose, (4, 4), panel frame, metres.
        cad: The panel CAD.
    """
    for iface in cad.interfaces.values():
        p = np.linalg.inv(iface.T_panel_iface) @ np.asarray(T_panel_tool)[:, 3]
        if p[2] < 0.0 and math.hypot(p[0], p[1]) < iface.spec.outer_radius_m:
            return True
    return False


@dataclasses.dataclass(frozen=True)
class SegmentPlan:
    """One planned segment.

    Attributes:
        index: Position in the program.
        kind: ``joint_move``, ``line`` or ``turn``.
        status: OK or why it cannot be done.
        trajectory: Its joint trajectory (None on failure).
        detail: Explanation of a failure.
        checkpoint: Re-localise after this segment.
    """

    index: int
    kind: str
    status: MotionStatus
    trajectory: JointTrajectory | None
    detail: str = ""
    checkpoint: bool = False


@dataclasses.dataclass(frozen=True)
class WaypointCheck:
    """Reachability and margins of one program pose for one base pose.

    Attributes:
        name: Pose name.
        reachable: An exact, within-limits IK branch exists.
        limit_margin_rad: Smallest distance of that branch from a joint limit.
        wrist_margin_rad: Its distance from the wrist singularity.
        elbow_margin_rad: Its distance from the elbow singularity.
    """

    name: str
    reachable: bool
    limit_margin_rad: float
    wrist_margin_rad: float
    elbow_margin_rad: float


def check_waypoints(
    program: TaskProgram, cad: PanelCAD, robot: RobotDescription, T_panel_base: np.ndarray,
    q_ref: np.ndarray,
) -> list[WaypointCheck]:  # fmt: skip
    """IK reachability and margins of every program pose, seen from a base pose."""
    out = []
    T_base_panel = np.linalg.inv(T_panel_base)
    tool_inv = np.linalg.inv(robot.tool)
    for name, ref in program.poses.items():
        sol = ik(T_base_panel @ pose_in_panel(ref, cad) @ tool_inv, q_ref, robot)
        if not sol.ok:
            out.append(WaypointCheck(name, False, -math.inf, 0.0, 0.0))
            continue
        d = singularity_distances(sol.q, robot)
        margin = float(np.min(np.minimum(sol.q - robot.q_min, robot.q_max - sol.q)))
        out.append(WaypointCheck(name, True, margin, float(d.wrist_rad), float(d.elbow_rad)))
    return out


def plan_program(
    program: TaskProgram,
    cad: PanelCAD,
    robot: RobotDescription,
    T_panel_base: np.ndarray,
    q_start: np.ndarray,
    dt_s: float,
    first_segment: int = 0,
) -> list[SegmentPlan]:
    """Plan the program's segments in order, from ``q_start``, for a base pose.

    Planning stops at the first segment that fails (what follows would start from nowhere).

    Args:
        program: The task.
        cad: The panel CAD.
        robot: The arm with the program's tool.
        T_panel_base: The (estimated) base pose in the panel frame, (4, 4).
        q_start: Joint positions at the start, (6,), radians.
        dt_s: Sampling period.
        first_segment: Plan from this segment on (after a re-localisation).

    Returns:
        One plan per segment planned.
    """
    T_base_panel = np.linalg.inv(T_panel_base)
    q = np.asarray(q_start, dtype=float)
    plans: list[SegmentPlan] = []
    for i, seg in enumerate(program.segments[first_segment:], start=first_segment):
        T_cur = fk(q, robot) @ robot.tool
        if isinstance(seg, JointMove):
            T_goal = T_base_panel @ pose_in_panel(program.poses[seg.to], cad)
            sol = ik(T_goal @ np.linalg.inv(robot.tool), q, robot)
            if not sol.ok:
                plans.append(SegmentPlan(i, seg.type, MotionStatus.UNREACHABLE, None,
                                         f"pose {seg.to!r}: {sol.reason}"))  # fmt: skip
                break
            mp = plan_joint_move(q, sol.q, robot, dt_s, speed_scale=seg.speed_scale)
        elif isinstance(seg, Line):
            T_goal = T_base_panel @ pose_in_panel(program.poses[seg.to], cad)
            mp = plan_line(T_cur, T_goal, q, robot, dt_s, speed_m_s=seg.speed_m_s,
                           accel_m_s2=seg.accel_m_s2, jerk_m_s3=seg.jerk_m_s3)  # fmt: skip
        elif isinstance(seg, ToolPath):
            mp = plan_tool_path(seg, cad, robot, T_base_panel, q, dt_s)
        elif isinstance(seg, Turn):
            T_goal = T_cur.copy()
            # Positive is counter-clockwise seen from the ROV: about -z of the tool.
            T_goal[:3, :3] = (
                T_cur[:3, :3]
                @ Rotation.from_rotvec([0.0, 0.0, -math.radians(seg.angle_deg)]).as_matrix()
            )
            mp = plan_line(T_cur, T_goal, q, robot, dt_s, speed_m_s=0.01,
                           angular_speed_rad_s=math.radians(seg.speed_deg_s))  # fmt: skip
        else:  # pragma: no cover - the schema admits no other segment
            raise TypeError(seg)
        plans.append(SegmentPlan(i, seg.type, mp.status, mp.trajectory, mp.detail,
                                 bool(getattr(seg, "checkpoint", False))))  # fmt: skip
        if not mp.ok:
            break
        q = mp.trajectory.q[-1]
    return plans
