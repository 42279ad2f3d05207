"""Geometric Jacobian, manipulability and distances to the TA-40's singularities."""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from ta40_task.kinematics._arrays import as_joints
from ta40_task.kinematics.fk import fk_frames
from ta40_task.kinematics.robot import TA40, RobotDescription


def jacobian(q: np.ndarray, robot: RobotDescription = TA40, *, at_tool: bool = False) -> np.ndarray:
    """Geometric Jacobian of the flange (or tool) frame, expressed in the base frame.

    Rows are ``(v_x, v_y, v_z, w_x, w_y, w_z)``: the linear velocity of the frame origin in m/s and
    the angular velocity in rad/s, per unit joint rate in rad/s.

    Args:
        q: Joint positions, shape (..., 6), radians.
        robot: The arm.
        at_tool: Take the linear velocity at the tool origin instead of the flange origin.

    Returns:
        ``J``, shape (..., 6, 6).
    """
    frames = fk_frames(q, robot)
    z = frames[..., :6, :3, 2]  # joint i turns about z of DH frame i-1
    o = frames[..., :6, :3, 3]
    T_end = frames[..., 6, :, :]
    if at_tool:
        T_end = T_end @ robot.tool
    p = T_end[..., None, :3, 3]
    J = np.empty(frames.shape[:-3] + (6, 6))
    J[..., :3, :] = np.swapaxes(np.cross(z, p - o), -1, -2)
    J[..., 3:, :] = np.swapaxes(z, -1, -2)
    return J


def manipulability(q: np.ndarray, robot: RobotDescription = TA40) -> np.ndarray:
    """Yoshikawa's manipulability ``sqrt(det(J J^T)) = |det J|`` of the flange Jacobian.

    Args:
        q: Joint positions, shape (..., 6), radians.
        robot: The arm.

    Returns:
        Manipulability, shape (...), in m^3/rad^3 per (rad/s)^6 units of ``J``; zero at a
        singularity.
    """
    return np.abs(np.linalg.det(jacobian(q, robot)))


@dataclasses.dataclass(frozen=True)
class SingularityDistances:
    """How far a configuration is from each TA-40 singularity.

    Attributes:
        wrist_rad: Distance of ``q5`` from the nearest multiple of pi (axes 4 and 6 align), shape
            (...), radians.
        elbow_rad: Distance of ``q3`` from the stretched or folded elbow, ``atan2(d4, a3)`` or that
            minus pi, shape (...), radians.
        shoulder_m: Distance of the wrist centre from the joint-1 axis, shape (...), metres.
    """

    wrist_rad: np.ndarray
    elbow_rad: np.ndarray
    shoulder_m: np.ndarray


def _angle_to_multiple_of_pi(x: np.ndarray) -> np.ndarray:
    return np.abs(np.mod(x + 0.5 * math.pi, math.pi) - 0.5 * math.pi)


def singularity_distances(q: np.ndarray, robot: RobotDescription = TA40) -> SingularityDistances:
    """Distances of configurations from the wrist, elbow and shoulder singularities.

    Args:
        q: Joint positions, shape (..., 6), radians.
        robot: The arm.

    Returns:
        The three distances, each of shape (...).
    """
    q = as_joints(q)
    theta = q + robot.theta_offset
    frames = fk_frames(q, robot)
    wrist_centre = frames[..., 4, :3, 3]
    return SingularityDistances(
        wrist_rad=_angle_to_multiple_of_pi(theta[..., 4]),
        elbow_rad=_angle_to_multiple_of_pi(q[..., 2] - robot.elbow_singular_rad),
        shoulder_m=np.hypot(wrist_centre[..., 0], wrist_centre[..., 1]),
    )
