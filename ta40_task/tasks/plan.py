"""From a task program and a base pose estimate to timed joint trajectories (no simulator)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from scipy.spatial.transform import Rotation

from ta40_task.kinematics import RobotDescription, fk, ik, singularity_distances
from ta40_task.motion.cartesian import plan_line
from ta40_task.motion.joint import plan_joint_move
from ta40_task.motion.trajectory import JointTrajectory, MotionStatus
from ta40_task.panel.cad import PanelCAD
from ta40_task.tasks.schema import JointMove, Line, PoseRef, TaskFileError, TaskProgram, Turn


def pose_in_panel(ref: PoseRef, cad: PanelCAD) -> np.ndarray:
    """``T_panel_tool`` of a program pose, (4, 4), metres.

    Raises:
        TaskFileError: If the pose's frame is not an interface of this panel.
    """
    if ref.frame == "panel":
        return ref.T
    if ref.frame not in cad.interfaces:
        raise TaskFileError(f"frame {ref.frame!r}: not an interface of this panel "
                            f"(have {sorted(cad.interfaces)})")  # fmt: skip
    return cad.interfaces[ref.frame].T_panel_iface @ ref.T


def check_frames(program: TaskProgram, cad: PanelCAD) -> None:
    """Check that every program pose is given in a frame this panel has, and that the success
    criterion names one of its interfaces (before any planning or simulation: the schema
    cannot know the panel).

    Raises:
        TaskFileError: Naming the task file, the pose's ``frame`` field and the frames there are.
    """
    frames = ["panel", *sorted(cad.interfaces)]
    for name, ref in program.poses.items():
        if ref.frame not in frames:
            raise TaskFileError(f"{program.source or program.name}: poses.{name}.frame: "
                                f"{ref.frame!r} is not a frame of this panel; expected one of "
                                f"{frames}")  # fmt: skip
    if program.success.interface not in cad.interfaces:
        raise TaskFileError(f"{program.source or program.name}: success.interface: "
                            f"{program.success.interface!r} is not an interface of this panel; "
                            f"expected one of {sorted(cad.interfaces)}")  # fmt: skip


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
