"""Thin PyBullet adapter: the only module of ta40_task that imports ``pybullet``.

Every call goes to this object's own physics server (``physicsClientId``), so several clients can
live in one process. Poses cross this boundary as (4, 4) homogeneous matrices in metres;
PyBullet's ``(position, quaternion (x, y, z, w))`` pairs stay inside this module. Joints and links
are looked up by their URDF names, never by hard-coded index.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from pathlib import Path
from types import TracebackType

import numpy as np
import pybullet

from ta40_task.assets import urdf_path
from ta40_task.errors import RobotDescriptionError, TA40Error
from ta40_task.kinematics.fk import fk_frames
from ta40_task.kinematics.robot import N_JOINTS, TA40, RobotDescription

# Fields of PyBullet's result tuples, by name.
_JOINT_INDEX, _JOINT_NAME, _JOINT_TYPE = 0, 1, 2
_JOINT_LOWER, _JOINT_UPPER, _JOINT_MAX_FORCE, _JOINT_MAX_VELOCITY = 8, 9, 10, 11
_JOINT_CHILD_LINK_NAME = 12
_BODY_BASE_NAME = 0
_JOINT_STATE_POSITION = 0
_LINK_COM_POSITION, _LINK_COM_ORIENTATION = 0, 1
_LINK_LOCAL_INERTIAL_POSITION, _LINK_LOCAL_INERTIAL_ORIENTATION = 2, 3
_DYNAMICS_MASS = 0
_DYNAMICS_LOCAL_INERTIAL_POSITION, _DYNAMICS_LOCAL_INERTIAL_ORIENTATION = 3, 4

_PER_JOINT_IK_ARGS = (
    "lower_limits",
    "upper_limits",
    "joint_ranges",
    "rest_poses",
    "joint_damping",
    "current_positions",
)

BASE_LINK_INDEX = -1
"""PyBullet's index of a body's base link."""

FRAME_CHECK_TOL = 1e-9
"""Largest allowed difference between URDF link frames and ``fk_frames``, metres / unitless."""


class BulletError(TA40Error, RuntimeError):
    """PyBullet refused a request (connection, file loading) or a body lacks a named part."""


class BulletClientClosedError(BulletError):
    """A ``BulletClient`` was used after ``close()``."""


def quat_xyzw_to_matrix(quat: Sequence[float] | np.ndarray) -> np.ndarray:
    """Unit quaternion(s) in PyBullet's (x, y, z, w) order to rotation matrices.

    Args:
        quat: Quaternions, shape (..., 4), (x, y, z, w); normalised here.

    Returns:
        Rotation matrices, shape (..., 3, 3).
    """
    q = np.asarray(quat, dtype=float)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    x, y, z, w = (q[..., k] for k in range(4))
    rows = [
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ]
    return np.stack([np.stack(r, axis=-1) for r in rows], axis=-2)


def matrix_to_quat_xyzw(T: np.ndarray) -> np.ndarray:
    """Rotation matrix to a unit quaternion in (x, y, z, w) order (Shepperd's method).

    Args:
        T: Rotation, shape (3, 3), or pose, shape (4, 4).

    Returns:
        Quaternion, shape (4,), (x, y, z, w), with ``w >= 0``.
    """
    R = np.asarray(T, dtype=float)[:3, :3]
    trace = R[0, 0] + R[1, 1] + R[2, 2]
    # Divide by the largest of the four candidate magnitudes: never by a small number.
    k = int(np.argmax([trace, R[0, 0], R[1, 1], R[2, 2]]))
    if k == 0:
        s = 2.0 * math.sqrt(1.0 + trace)
        q = [(R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s, s / 4]
    elif k == 1:
        s = 2.0 * math.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2])
        q = [s / 4, (R[0, 1] + R[1, 0]) / s, (R[0, 2] + R[2, 0]) / s, (R[2, 1] - R[1, 2]) / s]
    elif k == 2:
        s = 2.0 * math.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2])
        q = [(R[0, 1] + R[1, 0]) / s, s / 4, (R[1, 2] + R[2, 1]) / s, (R[0, 2] - R[2, 0]) / s]
    else:
        s = 2.0 * math.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1])
        q = [(R[0, 2] + R[2, 0]) / s, (R[1, 2] + R[2, 1]) / s, s / 4, (R[1, 0] - R[0, 1]) / s]
    quat = np.array(q)
    quat /= np.linalg.norm(quat)
    return -quat if quat[3] < 0 else quat


def pose_to_matrix(position: Sequence[float], quat_xyzw: Sequence[float]) -> np.ndarray:
    """PyBullet ``(position, orientation)`` to a homogeneous pose.

    Args:
        position: Translation, shape (3,), metres.
        quat_xyzw: Orientation, shape (4,), (x, y, z, w).

    Returns:
        Pose, shape (4, 4).
    """
    T = np.eye(4)
    T[:3, :3] = quat_xyzw_to_matrix(quat_xyzw)
    T[:3, 3] = position
    return T


def matrix_to_pose(T: np.ndarray) -> tuple[list[float], list[float]]:
    """Homogeneous pose to PyBullet ``(position, orientation)``.

    Args:
        T: Pose, shape (4, 4), metres.

    Returns:
        ``(position (3,), quaternion (4,) in (x, y, z, w))`` as lists of floats.
    """
    T = np.asarray(T, dtype=float)
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        raise ValueError(f"expected a finite (4, 4) pose, got shape {T.shape}")
    return T[:3, 3].tolist(), matrix_to_quat_xyzw(T).tolist()


def _inverse_pose(T: np.ndarray) -> np.ndarray:
    inv = np.eye(4)
    inv[:3, :3] = T[:3, :3].T
    inv[:3, 3] = -T[:3, :3].T @ T[:3, 3]
    return inv


class BulletClient:
    """One PyBullet physics server, owned by this object.

    Use it as a context manager, or call ``close()``; closing twice is harmless, and any other
    call after closing raises ``BulletClientClosedError``.

    Args:
        gui: Open the GUI (one per process) instead of the headless DIRECT server.

    Raises:
        BulletError: If PyBullet cannot start the server.
    """

    def __init__(self, gui: bool = False) -> None:
        self._id: int | None = None
        client_id = pybullet.connect(pybullet.GUI if gui else pybullet.DIRECT)
        if client_id < 0:
            raise BulletError(f"pybullet.connect failed ({'GUI' if gui else 'DIRECT'})")
        self._id = client_id

    @property
    def id(self) -> int:
        """PyBullet's ``physicsClientId`` of this server.

        Raises:
            BulletClientClosedError: If the client is closed.
        """
        if self._id is None:
            raise BulletClientClosedError("BulletClient used after close()")
        return self._id

    @property
    def closed(self) -> bool:
        """Whether ``close()`` has been called."""
        return self._id is None

    def close(self) -> None:
        """Disconnect from the server; does nothing if already closed."""
        client_id, self._id = self._id, None
        if client_id is not None and pybullet.isConnected(physicsClientId=client_id):
            pybullet.disconnect(physicsClientId=client_id)

    def __enter__(self) -> BulletClient:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"BulletClient(id={self._id})" if self._id is not None else "BulletClient(closed)"

    # --- bodies -----------------------------------------------------------------------------

    def load_urdf(
        self,
        path: str | os.PathLike[str],
        base_T_world: np.ndarray | None = None,
        fixed_base: bool = True,
    ) -> int:
        """Load a URDF, using the inertias written in it.

        Args:
            path: URDF file.
            base_T_world: Pose of the URDF base link frame in the world, shape (4, 4), metres
                (maps base coordinates to world coordinates); ``None`` is the identity.
            fixed_base: Weld the base link to the world.

        Returns:
            The body id.

        Raises:
            FileNotFoundError: If the file does not exist.
            BulletError: If PyBullet cannot load it.
        """
        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"URDF file not found: {path}")
        position, orientation = matrix_to_pose(np.eye(4) if base_T_world is None else base_T_world)
        try:
            # Without this flag PyBullet recomputes inertias from the collision shapes.
            return pybullet.loadURDF(
                str(path),
                basePosition=position,
                baseOrientation=orientation,
                useFixedBase=fixed_base,
                flags=pybullet.URDF_USE_INERTIA_FROM_FILE,
                physicsClientId=self.id,
            )
        except pybullet.error as exc:
            raise BulletError(f"PyBullet could not load {path}: {exc}") from exc

    def num_joints(self, body: int) -> int:
        """Number of joints (= non-base links) of a body, fixed joints included."""
        return pybullet.getNumJoints(body, physicsClientId=self.id)

    def _joint_infos(self, body: int) -> list[tuple]:
        return [
            pybullet.getJointInfo(body, j, physicsClientId=self.id)
            for j in range(self.num_joints(body))
        ]

    def joint_indices_by_name(self, body: int) -> dict[str, int]:
        """URDF joint name -> PyBullet joint index, for every joint (fixed ones too)."""
        return {
            info[_JOINT_NAME].decode("utf-8"): info[_JOINT_INDEX]
            for info in self._joint_infos(body)
        }

    def link_indices_by_name(self, body: int) -> dict[str, int]:
        """URDF link name -> PyBullet link index; the base link maps to ``BASE_LINK_INDEX`` (-1)."""
        base = pybullet.getBodyInfo(body, physicsClientId=self.id)[_BODY_BASE_NAME]
        links = {base.decode("utf-8"): BASE_LINK_INDEX}
        for info in self._joint_infos(body):  # link j is the child of joint j
            links[info[_JOINT_CHILD_LINK_NAME].decode("utf-8")] = info[_JOINT_INDEX]
        return links

    def joint_info(self, body: int, joint: int) -> dict[str, float]:
        """Limits of one joint as read back from PyBullet.

        Returns:
            ``{"lower", "upper"}`` (rad or m), ``"effort"`` (N m or N), ``"velocity"``
            (rad/s or m/s), and ``"type"`` (PyBullet's joint type code).
        """
        info = pybullet.getJointInfo(body, joint, physicsClientId=self.id)
        return {
            "type": info[_JOINT_TYPE],
            "lower": info[_JOINT_LOWER],
            "upper": info[_JOINT_UPPER],
            "effort": info[_JOINT_MAX_FORCE],
            "velocity": info[_JOINT_MAX_VELOCITY],
        }

    def link_mass(self, body: int, link_idx: int) -> float:
        """Mass of a link as PyBullet holds it, kg (0 for a fixed base)."""
        dyn = pybullet.getDynamicsInfo(body, link_idx, physicsClientId=self.id)
        return float(dyn[_DYNAMICS_MASS])

    def movable_joint_indices(self, body: int) -> list[int]:
        """Indices of the non-fixed joints, ascending: the order of PyBullet's IK output."""
        return [
            info[_JOINT_INDEX]
            for info in self._joint_infos(body)
            if info[_JOINT_TYPE] != pybullet.JOINT_FIXED
        ]

    # --- state ------------------------------------------------------------------------------

    def reset_joints(
        self, body: int, joint_idx: Sequence[int], q: Sequence[float] | np.ndarray
    ) -> None:
        """Teleport joints to positions, at zero velocity (no dynamics is simulated).

        Args:
            body: Body id.
            joint_idx: Joint indices, length n.
            q: Joint positions, shape (n,), rad (or m).
        """
        q = np.asarray(q, dtype=float)
        if q.shape != (len(joint_idx),):
            raise ValueError(f"q: expected shape ({len(joint_idx)},), got {q.shape}")
        for joint, value in zip(joint_idx, q, strict=True):
            pybullet.resetJointState(
                body, joint, float(value), targetVelocity=0.0, physicsClientId=self.id
            )

    def joint_positions(self, body: int, joint_idx: Sequence[int]) -> np.ndarray:
        """Current joint positions, shape (n,), rad (or m)."""
        states = pybullet.getJointStates(body, list(joint_idx), physicsClientId=self.id)
        return np.array([s[_JOINT_STATE_POSITION] for s in states], dtype=float)

    def _base_com_pose(self, body: int) -> np.ndarray:
        """World pose of the base link's inertial (COM) frame, which is what PyBullet calls the
        base pose."""
        com = pybullet.getBasePositionAndOrientation(body, physicsClientId=self.id)
        return pose_to_matrix(*com)

    def link_pose(self, body: int, link_idx: int) -> np.ndarray:
        """World pose of a link's URDF frame (not its centre-of-mass frame).

        PyBullet also reports this frame directly (``getLinkState`` fields 4 and 5,
        worldLinkFramePosition/Orientation), but rounded to single precision, errors ~1e-7.
        So it is composed here, in double precision, from the COM frame (fields 0, 1) and the
        COM's pose in the link frame (fields 2, 3): ``T_world_link = T_world_com inv(T_link_com)``.

        Args:
            body: Body id.
            link_idx: Link index; ``BASE_LINK_INDEX`` (-1) for the base link.

        Returns:
            ``T_world_link``, shape (4, 4), metres.
        """
        if link_idx == BASE_LINK_INDEX:
            dyn = pybullet.getDynamicsInfo(body, BASE_LINK_INDEX, physicsClientId=self.id)
            T_world_com = self._base_com_pose(body)
            T_link_com = pose_to_matrix(
                dyn[_DYNAMICS_LOCAL_INERTIAL_POSITION], dyn[_DYNAMICS_LOCAL_INERTIAL_ORIENTATION]
            )
        else:
            state = pybullet.getLinkState(
                body, link_idx, computeForwardKinematics=True, physicsClientId=self.id
            )
            T_world_com = pose_to_matrix(state[_LINK_COM_POSITION], state[_LINK_COM_ORIENTATION])
            T_link_com = pose_to_matrix(
                state[_LINK_LOCAL_INERTIAL_POSITION], state[_LINK_LOCAL_INERTIAL_ORIENTATION]
            )
        return T_world_com @ _inverse_pose(T_link_com)

    # --- inverse kinematics ----------------------------------------------------------------

    def inverse_kinematics(
        self,
        body: int,
        link_idx: int,
        T_world_target: np.ndarray,
        *,
        max_iterations: int | None = None,
        residual_threshold: float | None = None,
        lower_limits: Sequence[float] | None = None,
        upper_limits: Sequence[float] | None = None,
        joint_ranges: Sequence[float] | None = None,
        rest_poses: Sequence[float] | None = None,
        joint_damping: Sequence[float] | None = None,
        current_positions: Sequence[float] | None = None,
    ) -> np.ndarray:
        """PyBullet's numerical IK (``calculateInverseKinematics``) for a full pose target.

        Only the arguments given are passed on, so ``None`` means PyBullet's default. The seed is
        ``current_positions`` if given, else the body's current joint state (left unchanged).
        All per-joint sequences are in ``movable_joint_indices`` order. PyBullet applies the
        null-space terms only when all four of lower/upper limits, ranges and rest poses are
        given; so giving the limits alone fills in ``joint_ranges = upper - lower`` and
        ``rest_poses`` = the seed. The limits are an attraction, not a hard bound. The target is
        always a world pose here (PyBullet itself switches frames when given a seed).

        Args:
            body: Body id.
            link_idx: Link whose URDF frame should reach the target.
            T_world_target: Target pose of that frame in the world, shape (4, 4), metres.
            max_iterations: PyBullet's ``maxNumIterations``.
            residual_threshold: PyBullet's ``residualThreshold`` (position residual, metres).
            lower_limits: Null-space lower limits, shape (n_dof,).
            upper_limits: Null-space upper limits, shape (n_dof,).
            joint_ranges: Null-space ranges, shape (n_dof,).
            rest_poses: Null-space rest poses, shape (n_dof,).
            joint_damping: Damping of the damped-least-squares step, shape (n_dof,).
            current_positions: Seed, shape (n_dof,).

        Returns:
            Joint positions of the movable joints, shape (n_dof,), not checked for accuracy.

        Raises:
            ValueError: If only one of ``lower_limits``/``upper_limits`` is given, or ranges or
                rest poses are given without limits.
        """
        T_target = np.asarray(T_world_target, dtype=float)
        if current_positions is not None:
            # Given currentPositions, PyBullet reads the target in the base's inertial frame, not
            # in the world (PhysicsServerCommandProcessor, IK_HAS_CURRENT_JOINT_POSITIONS).
            T_target = _inverse_pose(self._base_com_pose(body)) @ T_target
        position, orientation = matrix_to_pose(T_target)
        kwargs: dict[str, object] = {}
        null_space = (lower_limits, upper_limits, joint_ranges, rest_poses)
        if any(v is not None for v in null_space):
            if lower_limits is None or upper_limits is None:
                raise ValueError("null-space IK needs both lower_limits and upper_limits")
            lower = np.asarray(lower_limits, dtype=float)
            upper = np.asarray(upper_limits, dtype=float)
            if joint_ranges is None:
                joint_ranges = upper - lower
            if rest_poses is None:
                rest_poses = (
                    current_positions
                    if current_positions is not None
                    else self.joint_positions(body, self.movable_joint_indices(body))
                )
            kwargs.update(
                lowerLimits=lower.tolist(),
                upperLimits=upper.tolist(),
                jointRanges=np.asarray(joint_ranges, dtype=float).tolist(),
                restPoses=np.asarray(rest_poses, dtype=float).tolist(),
            )
        if joint_damping is not None:
            kwargs["jointDamping"] = np.asarray(joint_damping, dtype=float).tolist()
        if current_positions is not None:
            kwargs["currentPositions"] = np.asarray(current_positions, dtype=float).tolist()
        if max_iterations is not None:
            kwargs["maxNumIterations"] = int(max_iterations)
        if residual_threshold is not None:
            kwargs["residualThreshold"] = float(residual_threshold)
        q = pybullet.calculateInverseKinematics(
            body, link_idx, position, orientation, physicsClientId=self.id, **kwargs
        )
        return np.array(q, dtype=float)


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

    Raises:
        BulletError: If the URDF lacks a joint or link named here.
        RobotDescriptionError: If the URDF does not match ``robot``.
    """

    JOINT_NAMES = tuple(f"joint_{i}" for i in range(1, N_JOINTS + 1))
    LINK_NAMES = ("base_link", *(f"link_{i}" for i in range(1, N_JOINTS + 1)))
    TOOL_LINK = "tool"

    def __init__(
        self,
        client: BulletClient,
        robot: RobotDescription = TA40,
        *,
        urdf: str | os.PathLike[str] | None = None,
        base_T_world: np.ndarray | None = None,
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
        movable = client.movable_joint_indices(self.body)
        if sorted(movable) != sorted(self.joint_indices):
            raise BulletError(f"URDF has movable joints {movable}, expected only joint_1..6")
        # Position of each of joint_1..6 in PyBullet's IK vector.
        self._ik_order = [movable.index(j) for j in self.joint_indices]
        self._check_against(robot)
        self.set_q(np.clip(np.zeros(N_JOINTS), robot.q_min, robot.q_max))

    def _check_against(self, robot: RobotDescription) -> None:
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
        # A generic configuration: every DH parameter shows in the frames.
        q = robot.q_min + (robot.q_max - robot.q_min) * np.linspace(0.3, 0.7, N_JOINTS)
        err = np.abs(self.base_frames(q) - fk_frames(q, robot)).max()
        if err > FRAME_CHECK_TOL:
            raise RobotDescriptionError(
                f"URDF link frames differ from {robot.name}'s DH frames by {err:.3g}"
            )

    def set_q(self, q: Sequence[float] | np.ndarray) -> None:
        """Teleport the arm to joint positions ``q``, shape (6,), radians."""
        self.client.reset_joints(self.body, self.joint_indices, q)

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
        return _inverse_pose(self.base_T_world) @ self.link_frames(q)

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
                movable_order = np.empty(N_JOINTS)
                movable_order[self._ik_order] = np.asarray(kw[key], dtype=float)
                kw[key] = movable_order
        T_world = self.base_T_world @ np.asarray(T_base_flange, dtype=float)
        q_all = self.client.inverse_kinematics(self.body, self.link_indices[-1], T_world, **kw)
        return q_all[self._ik_order]
