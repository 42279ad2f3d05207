"""``TA40Arm``: the TA-40's URDF in a PyBullet world, addressed by joint and link names, and
checked against the DH model it was generated from."""

from __future__ import annotations

import os
from collections.abc import Sequence

import numpy as np

from ta40_task.assets import urdf_path
from ta40_task.errors import RobotDescriptionError
from ta40_task.kinematics.fk import fk_frames
from ta40_task.kinematics.robot import N_JOINTS, TA40, RobotDescription
from ta40_task.kinematics.se3 import rigid_inverse
from ta40_task.sim.bullet import BulletClient, BulletError

_PER_JOINT_IK_ARGS = (
    "lower_limits",
    "upper_limits",
    "joint_ranges",
    "rest_poses",
    "joint_damping",
    "current_positions",
)

FRAME_CHECK_TOL = 1e-9
"""Largest allowed difference between URDF link frames and ``fk_frames``, metres / unitless."""


class TA40Arm:
    """The TA-40 URDF loaded into a ``BulletClient``, addressed by joint and link names.

    On construction the URDF is checked against the robot description: joint limits, and the
    link frames against ``fk_frames`` at one configuration. The arm is left at ``q = 0`` clipped
    into the limits.

    Args:
        client: The physics server; the arm does not own it (closing is the caller's job).
        robot: The description the URDF was generated from.
        urdf: URDF file; ``None`` is the packaged ``ta40.urdf``.
        base_T_world: Pose of DH frame 0 (``base_link``) in the world, shape (4, 4), metres;
            ``None`` is the identity.
        check_frames: Check the URDF's link frames against ``robot``'s DH frames (off for a
            "true" arm built with generalized errors, which differs on purpose).

    Raises:
        BulletError: If the URDF lacks a joint or link named here.
        RobotDescriptionError: If the URDF does not match ``robot``.
    """

    JOINT_NAMES = tuple(f"joint_{i}" for i in range(1, N_JOINTS + 1))
    LINK_NAMES = ("base_link", *(f"link_{i}" for i in range(1, N_JOINTS + 1)))
    TOOL_LINK = "tool"
    COMPLIANCE_PREFIX = "compliance_"

    def __init__(
        self,
        client: BulletClient,
        robot: RobotDescription = TA40,
        *,
        urdf: str | os.PathLike[str] | None = None,
        base_T_world: np.ndarray | None = None,
        check_frames: bool = True,
    ) -> None:
        self.client = client
        self.robot = robot
        self.base_T_world = np.eye(4) if base_T_world is None else np.array(base_T_world, float)
        self.body = client.load_urdf(urdf_path() if urdf is None else urdf, self.base_T_world)
        joints = client.joint_indices_by_name(self.body)
        links = client.link_indices_by_name(self.body)
        missing = [n for n in self.JOINT_NAMES if n not in joints]
        missing += [n for n in (*self.LINK_NAMES, self.TOOL_LINK) if n not in links]
        if missing:
            raise BulletError(f"URDF lacks joints/links named {missing}")
        self.joint_indices = tuple(joints[n] for n in self.JOINT_NAMES)
        self.link_indices = tuple(links[n] for n in self.LINK_NAMES)
        self.tool_index = links[self.TOOL_LINK]
        self.compliance_indices = tuple(
            j for n, j in sorted(joints.items(), key=lambda item: item[1])
            if n.startswith(self.COMPLIANCE_PREFIX)
        )  # fmt: skip
        """Joints of the tool's compliance unit (URDF order), released from the default motors."""
        movable = client.movable_joint_indices(self.body)
        if sorted(movable) != sorted(self.joint_indices + self.compliance_indices):
            raise BulletError(
                f"URDF has movable joints {movable}, expected only joint_1..6 and compliance_*"
            )
        # Position of each of joint_1..6 and of the compliance joints in PyBullet's IK vector.
        self._ik_order = [movable.index(j) for j in self.joint_indices]
        self._ik_free = [movable.index(j) for j in self.compliance_indices]
        self._n_movable = len(movable)
        self._check_against(robot, check_frames)
        client.release_joints(self.body, self.compliance_indices)
        self.set_q(np.clip(np.zeros(N_JOINTS), robot.q_min, robot.q_max))

    def _check_against(self, robot: RobotDescription, check_frames: bool) -> None:
        for i, j in enumerate(self.joint_indices):
            info = self.client.joint_info(self.body, j)
            if (
                abs(info["lower"] - robot.q_min_rad[i]) > 1e-12
                or abs(info["upper"] - robot.q_max_rad[i]) > 1e-12
            ):
                raise RobotDescriptionError(
                    f"URDF joint_{i + 1} limits [{info['lower']}, {info['upper']}] differ from "
                    f"{robot.name}'s [{robot.q_min_rad[i]}, {robot.q_max_rad[i]}]"
                )
        if not check_frames:
            return
        # A generic configuration: every DH parameter shows in the frames.
        q = robot.q_min + (robot.q_max - robot.q_min) * np.linspace(0.3, 0.7, N_JOINTS)
        err = np.abs(self.base_frames(q) - fk_frames(q, robot)).max()
        if err > FRAME_CHECK_TOL:
            raise RobotDescriptionError(
                f"URDF link frames differ from {robot.name}'s DH frames by {err:.3g}"
            )

    def set_q(self, q: Sequence[float] | np.ndarray) -> None:
        """Teleport the arm to joint positions ``q``, shape (6,), radians; the compliance unit
        (if any) is reset to its centre."""
        self.client.reset_joints(self.body, self.joint_indices, q)
        if self.compliance_indices:
            n = len(self.compliance_indices)
            self.client.reset_joints(self.body, self.compliance_indices, np.zeros(n))

    def q(self) -> np.ndarray:
        """Current joint positions, shape (6,), radians."""
        return self.client.joint_positions(self.body, self.joint_indices)

    def link_frames(self, q: Sequence[float] | np.ndarray) -> np.ndarray:
        """World poses of ``base_link, link_1..link_6`` at ``q`` (the arm is left at ``q``).

        Args:
            q: Joint positions, shape (6,), radians.

        Returns:
            ``T_world_link``, shape (7, 4, 4), metres; equals ``base_T_world @ fk_frames(q)``.
        """
        self.set_q(q)
        return np.stack([self.client.link_pose(self.body, k) for k in self.link_indices])

    def base_frames(self, q: Sequence[float] | np.ndarray) -> np.ndarray:
        """Like ``link_frames`` but in the base frame: comparable with ``fk_frames(q)`` directly.

        Returns:
            ``T_base_link``, shape (7, 4, 4), metres.
        """
        return rigid_inverse(self.base_T_world) @ self.link_frames(q)

    def tool_pose(self) -> np.ndarray:
        """World pose of the ``tool`` link at the current joint positions, shape (4, 4)."""
        return self.client.link_pose(self.body, self.tool_index)

    def flange_ik(
        self,
        T_base_flange: np.ndarray,
        *,
        q_seed: Sequence[float] | np.ndarray | None = None,
        **kw: object,
    ) -> np.ndarray:
        """PyBullet's numerical IK for the flange (DH frame 6, URDF ``link_6``).

        Args:
            T_base_flange: Target pose of the flange in the base frame, shape (4, 4), metres.
            q_seed: Start of the iteration, shape (6,), radians; ``None`` uses the current joint
                state. The arm's state is not changed either way.
            **kw: Passed to ``BulletClient.inverse_kinematics`` (``max_iterations``,
                ``residual_threshold``, ...); per-joint sequences (null-space limits, damping)
                are given in joint_1..6 order here.

        Returns:
            Joint positions, shape (6,), radians; not checked for accuracy or limits.
        """
        if q_seed is not None:
            kw["current_positions"] = q_seed
        for key in _PER_JOINT_IK_ARGS:
            if kw.get(key) is not None:
                # The compliance joints are held at their centre: zero rest pose, zero range.
                movable_order = np.zeros(self._n_movable)
                movable_order[self._ik_order] = np.asarray(kw[key], dtype=float)
                kw[key] = movable_order
        T_world = self.base_T_world @ np.asarray(T_base_flange, dtype=float)
        q_all = self.client.inverse_kinematics(self.body, self.link_indices[-1], T_world, **kw)
        return q_all[self._ik_order]
