"""Forward kinematics of a standard-DH arm, vectorised over any leading batch shape."""

from __future__ import annotations

import math

import numpy as np

from ta40_task.kinematics._arrays import SoAFrame, as_joints, snap
from ta40_task.kinematics.error_chain import fk_with_errors
from ta40_task.kinematics.robot import TA40, RobotDescription


def dh_chain(c, s, robot: RobotDescription, n: int = 6, keep: bool = False):
    """Compose the DH transforms of joints ``1..n`` from precomputed cos/sin of ``theta``.

    Args:
        c: ``cos(theta_i)`` for ``i = 1..n``, a sequence of n arrays of one shape.
        s: ``sin(theta_i)``, likewise.
        robot: The arm.
        n: Number of joints to compose.
        keep: Also return every intermediate frame.

    Returns:
        The ``SoAFrame`` of DH frame n in the base frame, or the list of frames 0..n if ``keep``.
    """
    frame = SoAFrame.identity()
    frames = [frame]
    for i in range(n):
        alpha = robot.alpha_rad[i]
        frame = frame.dh_step(
            c[i], s[i], robot.a_m[i], robot.d_m[i], snap(math.cos(alpha)), snap(math.sin(alpha))
        )
        frames.append(frame)
    return frames if keep else frame


def _theta_cs(q: np.ndarray, robot: RobotDescription):
    theta = q + robot.theta_offset
    if theta.ndim == 1:  # one configuration: Python floats cost a fraction of 0-d arrays
        t = theta.tolist()
        return [math.cos(x) for x in t], [math.sin(x) for x in t]
    return [np.cos(theta[..., i]) for i in range(6)], [np.sin(theta[..., i]) for i in range(6)]


def fk(q: np.ndarray, robot: RobotDescription = TA40) -> np.ndarray:
    """Pose of DH frame 6 (the flange) in the base frame.

    This is the frame whose origin the dissertation's end-point equations (Appendix A) give.
    A calibrated ``robot`` (``frame_errors``) follows its error chain.

    Args:
        q: Joint positions, shape (..., 6), radians.
        robot: The arm.

    Returns:
        ``T_base_flange``, shape (..., 4, 4), metres.

    Raises:
        KinematicsInputError: If ``q`` is mis-shaped or not finite.
    """
    q = as_joints(q)
    if robot.frame_errors is not None:
        return fk_with_errors(q, robot.errors, robot)
    c, s = _theta_cs(q, robot)
    return dh_chain(c, s, robot).to_matrix(q.shape[:-1])


def fk_frames(q: np.ndarray, robot: RobotDescription = TA40) -> np.ndarray:
    """Poses of all DH frames 0..6 in the base frame.

    Args:
        q: Joint positions, shape (..., 6), radians.
        robot: The arm.

    Returns:
        ``T_base_frame``, shape (..., 7, 4, 4), metres; index i is DH frame i (index 0 is the
        identity).
    """
    q = as_joints(q)
    c, s = _theta_cs(q, robot)
    frames = dh_chain(c, s, robot, keep=True)
    return np.stack([f.to_matrix(q.shape[:-1]) for f in frames], axis=-3)


def fk_tool(q: np.ndarray, robot: RobotDescription = TA40) -> np.ndarray:
    """Pose of the tool frame in the base frame: ``fk(q) @ robot.tool``.

    Args:
        q: Joint positions, shape (..., 6), radians.
        robot: The arm, with its ``T_flange_tool``.

    Returns:
        ``T_base_tool``, shape (..., 4, 4), metres.
    """
    return fk(q, robot) @ robot.tool
