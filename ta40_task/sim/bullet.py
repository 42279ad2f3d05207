"""Thin PyBullet adapter: the only module of ta40_task that imports ``pybullet``.

Every call goes to this object's own physics server (``physicsClientId``), so several clients can
live in one process. Poses cross this boundary as (4, 4) homogeneous matrices in metres;
PyBullet's ``(position, quaternion (x, y, z, w))`` pairs stay inside this module. Joints and links
are looked up by their URDF names, never by hard-coded index.
"""

from __future__ import annotations

import dataclasses
import math
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from types import ModuleType, TracebackType

import numpy as np

from ta40_task.errors import DisplayUnavailableError, TA40Error
from ta40_task.kinematics.se3 import rigid_inverse, translate
from ta40_task.panel.interfaces import Box, Mesh, Solid


def _import_pybullet() -> ModuleType:
    """Import PyBullet without the "pybullet build time" banner it writes to file descriptor 2:
    the command line's errors are one line on stderr, and the banner would be a second."""
    sys.stderr.flush()
    try:
        saved = os.dup(2)
    except OSError:  # no stderr at all: nothing to keep clean
        import pybullet

        return pybullet
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, 2)
    try:
        import pybullet
    finally:
        os.dup2(saved, 2)
        os.close(saved)
        os.close(devnull)
    return pybullet


pybullet = _import_pybullet()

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

AMBIENT_LIGHT = 0.75
"""The renderer's ambient light coefficient (the water model adds the lamps)."""
DIFFUSE_LIGHT = 0.35
"""The renderer's diffuse coefficient, for light from straight above."""

MAX_COMPOUND = 16
"""Most shapes PyBullet keeps in one collision or visual shape array (it drops the rest)."""

BASE_LINK_INDEX = -1
"""PyBullet's index of a body's base link."""

BasePose = tuple[list[float], list[float]]
"""A body's base pose as PyBullet takes it: position (3,), m, and quaternion (x, y, z, w)."""

class BulletError(TA40Error, RuntimeError):
    """PyBullet refused a request (connection, file loading) or a body lacks a named part."""


class BulletClientClosedError(BulletError):
    """A ``BulletClient`` was used after ``close()``."""


def require_display() -> None:
    """Check that PyBullet's GUI has a display to open on.

    On Linux the GUI needs an X server (``DISPLAY``; a Wayland session provides one through
    XWayland, so ``WAYLAND_DISPLAY`` is accepted too). Without one, ``pybullet.connect(GUI)``
    does not fail: it aborts the whole process, so this must be asked first.

    Raises:
        DisplayUnavailableError: If there is no display, saying what to do instead.
    """
    if not sys.platform.startswith("linux"):
        return  # macOS and Windows always have a window server for a desktop user
    if os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"):
        return
    raise DisplayUnavailableError(
        "the GUI needs a display but neither DISPLAY nor WAYLAND_DISPLAY is set; run without "
        "the GUI (no --gui, render_mode=None or 'rgb_array'), or under a display (e.g. xvfb-run)"
    )


def quat_xyzw_to_matrix(quat: Sequence[float] | np.ndarray) -> np.ndarray:
    """Unit quaternion(s) in PyBullet's (x, y, z, w) order to rotation matrices.

    Args:
        quat: Quaternions, shape (..., 4), (x, y, z, w); normalised here.

    Returns:
        Rotation matrices, shape (..., 3, 3).
    """
    q = np.asarray(quat, dtype=float)
    if q.shape == (4,):  # one quaternion (every link pose read): Python floats are faster
        x, y, z, w = q.tolist()
        n = math.sqrt(x * x + y * y + z * z + w * w)
        x, y, z, w = x / n, y / n, z / n, w / n
        return np.array([
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ])  # fmt: skip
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
    return np.array(_quat_xyzw_of_rows(np.asarray(T, dtype=float)[:3, :3].tolist()))


def _quat_xyzw_of_rows(rows: list[list[float]]) -> list[float]:
    """``matrix_to_quat_xyzw`` of a rotation's (or pose's) rows as Python floats: this runs
    twice a physics step, where NumPy's per-call cost dominates."""
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = (row[:3] for row in rows[:3])
    trace = r00 + r11 + r22
    # Divide by the largest of the four candidate magnitudes: never by a small number.
    if trace >= max(r00, r11, r22):
        s = 2.0 * math.sqrt(1.0 + trace)
        q = ((r21 - r12) / s, (r02 - r20) / s, (r10 - r01) / s, s / 4)
    elif r00 >= max(r11, r22):
        s = 2.0 * math.sqrt(1.0 + r00 - r11 - r22)
        q = (s / 4, (r01 + r10) / s, (r02 + r20) / s, (r21 - r12) / s)
    elif r11 >= r22:
        s = 2.0 * math.sqrt(1.0 + r11 - r00 - r22)
        q = ((r01 + r10) / s, s / 4, (r12 + r21) / s, (r02 - r20) / s)
    else:
        s = 2.0 * math.sqrt(1.0 + r22 - r00 - r11)
        q = ((r02 + r20) / s, (r12 + r21) / s, s / 4, (r10 - r01) / s)
    norm = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    sign = -1.0 if q[3] < 0 else 1.0
    return [sign * x / norm for x in q]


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
    if T.shape != (4, 4) or not math.isfinite(T.sum()):
        raise ValueError(f"expected a finite (4, 4) pose, got shape {T.shape}")
    rows = T.tolist()
    return [rows[0][3], rows[1][3], rows[2][3]], _quat_xyzw_of_rows(rows)


@dataclasses.dataclass(frozen=True)
class DrawnPart:
    """What PyBullet draws of one link of a body this adapter created (``load_urdf`` bodies
    aside: PyBullet's ``getVisualShapeData`` describes theirs). It is the scene a renderer
    other than PyBullet's needs.

    Attributes:
        body: Body id.
        link: Link index; ``BASE_LINK_INDEX`` (-1) for the base.
        solids: Boxes and cylinders, in the link's frame (empty when ``mesh`` is drawn).
        mesh: A mesh, in the link's frame, drawn instead; None for solids. A textured face is
            recorded as its bare quad.
        rgba: The colour it is drawn in.
    """

    body: int
    link: int
    solids: tuple[Solid, ...]
    mesh: Mesh | None
    rgba: tuple[float, float, float, float]


class BulletClient:
    """One PyBullet physics server, owned by this object.

    Use it as a context manager, or call ``close()``; closing twice is harmless, and any other
    call after closing raises ``BulletClientClosedError``.

    Args:
        gui: Open the GUI (one per process) instead of the headless DIRECT server.

    Raises:
        BulletError: If PyBullet cannot start the server.
        DisplayUnavailableError: If ``gui`` is asked for without a display.
    """

    def __init__(self, gui: bool = False) -> None:
        self._base_com_offsets: dict[int, np.ndarray] = {}
        self._drawn: list[DrawnPart] = []
        self._id: int | None = None
        if gui:
            require_display()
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
            # Without the first flag PyBullet recomputes inertias from the collision shapes.
            # Without the second it turns each cylinder into a faceted hull 1 mm fatter than
            # the URDF's radius (its collision margin), which took 1 mm off the hot stab's
            # 1.5 mm radial clearance; the implicit cylinder is exact, and cheaper to collide.
            return pybullet.loadURDF(
                str(path),
                basePosition=position,
                baseOrientation=orientation,
                useFixedBase=fixed_base,
                flags=pybullet.URDF_USE_INERTIA_FROM_FILE | pybullet.URDF_USE_IMPLICIT_CYLINDER,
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
        return T_world_com @ rigid_inverse(T_link_com)

    # --- world building and stepping ---------------------------------------------------------

    def configure(
        self, time_step_s: float, gravity_m_s2: float, solver_iterations: int = 50
    ) -> None:
        """Fixed time step, gravity along -z and deterministic contact ordering.

        Args:
            time_step_s: Physics time step, seconds.
            gravity_m_s2: Magnitude of the (net of buoyancy) gravity, m/s^2.
            solver_iterations: Constraint solver iterations per step.
        """
        pybullet.setTimeStep(time_step_s, physicsClientId=self.id)
        pybullet.setGravity(0.0, 0.0, -gravity_m_s2, physicsClientId=self.id)
        pybullet.setPhysicsEngineParameter(
            deterministicOverlappingPairs=1,
            numSolverIterations=solver_iterations,
            physicsClientId=self.id,
        )

    def step(self) -> None:
        """Advance the physics by one time step."""
        pybullet.stepSimulation(physicsClientId=self.id)

    def _collision_array(self, solids: Sequence[Solid]) -> int:
        if len(solids) > MAX_COMPOUND:
            raise BulletError(
                f"a shape array holds at most {MAX_COMPOUND} solids, got {len(solids)}"
            )
        kinds, half, radii, lengths, pos, orn = [], [], [], [], [], []
        for sol in solids:
            p, q = matrix_to_pose(sol.T)
            pos.append(p)
            orn.append(q)
            if isinstance(sol, Box):
                kinds.append(pybullet.GEOM_BOX)
                half.append(list(sol.half_extents_m))
                radii.append(0.0)
                lengths.append(0.0)
            else:
                kinds.append(pybullet.GEOM_CYLINDER)
                half.append([0.0, 0.0, 0.0])
                radii.append(sol.radius_m)
                lengths.append(sol.length_m)
        return pybullet.createCollisionShapeArray(
            shapeTypes=kinds, halfExtents=half, radii=radii, lengths=lengths,
            collisionFramePositions=pos, collisionFrameOrientations=orn,
            physicsClientId=self.id,
        )  # fmt: skip

    def _visual_array(self, solids: Sequence[Solid]) -> int:
        if len(solids) > MAX_COMPOUND:
            raise BulletError(
                f"a shape array holds at most {MAX_COMPOUND} solids, got {len(solids)}"
            )
        kinds = [
            pybullet.GEOM_BOX if isinstance(x, Box) else pybullet.GEOM_CYLINDER for x in solids
        ]
        poses = [matrix_to_pose(x.T) for x in solids]
        return pybullet.createVisualShapeArray(
            shapeTypes=kinds,
            halfExtents=[
                list(x.half_extents_m) if isinstance(x, Box) else [0, 0, 0] for x in solids
            ],
            radii=[0.0 if isinstance(x, Box) else x.radius_m for x in solids],
            lengths=[0.0 if isinstance(x, Box) else x.length_m for x in solids],
            visualFramePositions=[p for p, _ in poses],
            visualFrameOrientations=[o for _, o in poses],
            physicsClientId=self.id,
        )

    def create_static_body(
        self,
        solids: Sequence[Solid],
        T_world_body: np.ndarray,
        mesh: Mesh | None = None,
        drawn: bool = True,
    ) -> list[int]:
        """Fixed compound bodies of boxes and cylinders, visible and colliding.

        Base-only bodies are made, one per colour (a visual shape array has one colour) and per
        ``MAX_COMPOUND`` solids (PyBullet silently drops the rest of a larger shape array), so
        that the physics step pays for no links.

        Args:
            solids: Boxes and cylinders in the body frame.
            T_world_body: Pose of the body frame in the world, shape (4, 4), metres.
            mesh: Drawn in place of the solids of its colour, which then only collide.
            drawn: False draws none of the solids (the caller composites them itself).

        Returns:
            The body ids, one per colour and chunk.
        """
        groups: dict[tuple[float, ...], list[Solid]] = {}
        for sol in solids:
            groups.setdefault(tuple(sol.rgba), []).append(sol)
        pos, orn = matrix_to_pose(T_world_body)
        bodies = []
        chunks = [
            (rgba, group[k : k + MAX_COMPOUND])
            for rgba, group in groups.items()
            for k in range(0, len(group), MAX_COMPOUND)
        ]
        mesh_rgba = None if mesh is None else tuple(mesh.rgba)
        mesh_drawn = False
        for rgba, group in chunks:
            part: DrawnPart | None = None
            if not drawn or (rgba == mesh_rgba and mesh_drawn):
                # Without a visual PyBullet draws the collision shapes: give it a speck hidden
                # inside a solid instead.
                visual = pybullet.createVisualShape(
                    pybullet.GEOM_BOX, halfExtents=[1e-4] * 3,
                    visualFramePosition=np.asarray(group[0].T)[:3, 3].tolist(),
                    physicsClientId=self.id,
                )  # fmt: skip
            elif rgba == mesh_rgba:
                visual, mesh_drawn = self._visual_mesh(mesh), True
                part = DrawnPart(-1, BASE_LINK_INDEX, (), mesh, rgba)
            else:
                visual = self._visual_array(group)
                part = DrawnPart(-1, BASE_LINK_INDEX, tuple(group), None, rgba)
            body = pybullet.createMultiBody(
                baseMass=0.0,
                baseCollisionShapeIndex=self._collision_array(group),
                baseVisualShapeIndex=visual,
                basePosition=pos,
                baseOrientation=orn,
                physicsClientId=self.id,
            )
            pybullet.changeVisualShape(
                body, BASE_LINK_INDEX, rgbaColor=list(rgba), physicsClientId=self.id
            )
            if part is not None:
                self._drawn.append(dataclasses.replace(part, body=body))
            bodies.append(body)
        if drawn and mesh is not None and not mesh_drawn:
            raise BulletError(f"no solid has the mesh's colour {mesh_rgba}")
        return bodies

    def _visual_mesh(self, mesh: Mesh) -> int:
        return pybullet.createVisualShape(
            pybullet.GEOM_MESH,
            vertices=np.asarray(mesh.vertices_m, dtype=float).tolist(),
            indices=np.asarray(mesh.triangles, dtype=int).reshape(-1).tolist(),
            normals=np.asarray(mesh.normals, dtype=float).tolist(),
            uvs=[[0.0, 0.0]] * len(mesh.vertices_m),
            rgbaColor=list(mesh.rgba),
            physicsClientId=self.id,
        )

    def create_plate(
        self,
        T_world_face: np.ndarray,
        size_m: tuple[float, float],
        thickness_m: float,
        texture_png: Path | None,
        rgba_edges: tuple[float, float, float, float] = (0.35, 0.36, 0.38, 1.0),
    ) -> int:
        """A fixed plate: a box collision shape behind its front face, visible edges, and
        optionally the face itself carrying an image.

        The face is left out when the caller composites it itself (``TexturedPlane``), which
        is much faster with the CPU renderer. With it, image row 0 is the face's +y edge and
        column 0 its -x edge, seen from the front (+z).

        Args:
            T_world_face: Pose of the face centre in the world, z out of the face, (4, 4), m.
            size_m: Face width (along x) and height (along y), metres.
            thickness_m: Plate thickness behind the face, metres.
            texture_png: The face image; None draws no face.
            rgba_edges: Colour of the plate's edges.

        Returns:
            The body id.
        """
        w, h = size_m
        t = thickness_m
        rim = 0.004
        edges = [
            Box(
                translate(0, h / 2 - rim / 2, -t / 2 - 1e-4), (w / 2, rim / 2, t / 2), rgba_edges
            ),
            Box(
                translate(0, -h / 2 + rim / 2, -t / 2 - 1e-4),
                (w / 2, rim / 2, t / 2),
                rgba_edges,
            ),
            Box(
                translate(w / 2 - rim / 2, 0, -t / 2 - 1e-4), (rim / 2, h / 2, t / 2), rgba_edges
            ),
            Box(
                translate(-w / 2 + rim / 2, 0, -t / 2 - 1e-4),
                (rim / 2, h / 2, t / 2),
                rgba_edges,
            ),
        ]
        col = pybullet.createCollisionShape(
            pybullet.GEOM_BOX, halfExtents=[w / 2, h / 2, t / 2],
            collisionFramePosition=[0, 0, -t / 2], physicsClientId=self.id,
        )  # fmt: skip
        # Without a base visual PyBullet draws the collision box, which costs the CPU renderer
        # as much as the face itself: give it a speck hidden inside the plate instead.
        face = pybullet.createVisualShape(
            pybullet.GEOM_BOX, halfExtents=[1e-4] * 3, visualFramePosition=[0, 0, -t / 2],
            physicsClientId=self.id,
        )  # fmt: skip
        if texture_png is not None:
            verts = [[-w / 2, -h / 2, 0.0], [w / 2, -h / 2, 0.0], [w / 2, h / 2, 0.0],
                     [-w / 2, h / 2, 0.0]]  # fmt: skip
            # TinyRenderer's texture v runs from the image's last row (v = 0) to its first.
            face = pybullet.createVisualShape(
                pybullet.GEOM_MESH, vertices=verts, indices=[0, 1, 2, 0, 2, 3],
                uvs=[[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]],
                normals=[[0.0, 0.0, 1.0]] * 4, rgbaColor=[1, 1, 1, 1], physicsClientId=self.id,
            )  # fmt: skip
        pos, orn = matrix_to_pose(T_world_face)
        body = pybullet.createMultiBody(
            baseMass=0.0, baseCollisionShapeIndex=col, baseVisualShapeIndex=face,
            basePosition=pos, baseOrientation=orn, linkMasses=[0.0],
            linkCollisionShapeIndices=[-1], linkVisualShapeIndices=[self._visual_array(edges)],
            linkPositions=[[0, 0, 0]], linkOrientations=[[0, 0, 0, 1]],
            linkInertialFramePositions=[[0, 0, 0]], linkInertialFrameOrientations=[[0, 0, 0, 1]],
            linkParentIndices=[0], linkJointTypes=[pybullet.JOINT_FIXED],
            linkJointAxis=[[0, 0, 1]], physicsClientId=self.id,
        )  # fmt: skip
        pybullet.changeVisualShape(body, 0, rgbaColor=list(rgba_edges), physicsClientId=self.id)
        self._drawn.append(DrawnPart(body, 0, tuple(edges), None, tuple(rgba_edges)))
        if texture_png is not None:
            quad = Mesh(np.array(verts), np.array([[0.0, 0.0, 1.0]] * 4),
                        np.array([[0, 1, 2], [0, 2, 3]]), (1.0, 1.0, 1.0, 1.0))  # fmt: skip
            self._drawn.append(DrawnPart(body, BASE_LINK_INDEX, (), quad, quad.rgba))
            tex = pybullet.loadTexture(str(texture_png), physicsClientId=self.id)
            if tex < 0:
                raise BulletError(f"PyBullet could not load the texture {texture_png}")
            pybullet.changeVisualShape(
                body, BASE_LINK_INDEX, textureUniqueId=tex, physicsClientId=self.id
            )
        return body

    def create_revolute_body(
        self, T_world_joint: np.ndarray, solids: Sequence[Solid], mass_kg: float
    ) -> int:
        """A fixed base with one link turning about the base's z axis (e.g. a valve paddle).

        Args:
            T_world_joint: Pose of the joint frame in the world, z the axis, (4, 4), metres.
            solids: The link's boxes and cylinders, in the joint frame; drawn in the first
                solid's colour.
            mass_kg: Link mass (PyBullet derives its inertia from the collision shapes).

        Returns:
            The body id; its joint has index 0.
        """
        col = self._collision_array(solids)
        visual = self._visual_array(solids)
        pos, orn = matrix_to_pose(T_world_joint)
        body = pybullet.createMultiBody(
            baseMass=0.0, baseCollisionShapeIndex=-1, baseVisualShapeIndex=-1,
            basePosition=pos, baseOrientation=orn, linkMasses=[mass_kg],
            linkCollisionShapeIndices=[col], linkVisualShapeIndices=[visual],
            linkPositions=[[0, 0, 0]], linkOrientations=[[0, 0, 0, 1]],
            linkInertialFramePositions=[[0, 0, 0]], linkInertialFrameOrientations=[[0, 0, 0, 1]],
            linkParentIndices=[0], linkJointTypes=[pybullet.JOINT_REVOLUTE],
            linkJointAxis=[[0, 0, 1]], physicsClientId=self.id,
        )  # fmt: skip
        pybullet.changeVisualShape(body, 0, rgbaColor=list(solids[0].rgba), physicsClientId=self.id)
        self._drawn.append(DrawnPart(body, 0, tuple(solids), None, tuple(solids[0].rgba)))
        return body

    def joint_state(self, body: int, joint: int) -> tuple[float, float]:
        """Position (rad) and velocity (rad/s) of one joint."""
        s = pybullet.getJointState(body, joint, physicsClientId=self.id)
        return float(s[0]), float(s[1])

    def joint_states(self, body: int, joint_idx: Sequence[int]) -> tuple[np.ndarray, np.ndarray]:
        """Positions (rad) and velocities (rad/s) of several joints, each shape (n,)."""
        states = pybullet.getJointStates(body, list(joint_idx), physicsClientId=self.id)
        return (
            np.array([s[0] for s in states], dtype=float),
            np.array([s[1] for s in states], dtype=float),
        )

    def set_joint_friction(self, body: int, joint: int, torque_nm: float) -> None:
        """Dry friction on a joint: a velocity motor held at zero speed with limited torque."""
        pybullet.setJointMotorControl2(
            body, joint, pybullet.VELOCITY_CONTROL, targetVelocity=0.0, force=torque_nm,
            physicsClientId=self.id,
        )  # fmt: skip

    def release_joints(self, body: int, joint_idx: Sequence[int]) -> None:
        """Switch off PyBullet's default velocity motors on joints, leaving them free."""
        if joint_idx:
            pybullet.setJointMotorControlArray(
                body, list(joint_idx), pybullet.VELOCITY_CONTROL, forces=[0.0] * len(joint_idx),
                physicsClientId=self.id,
            )  # fmt: skip

    def servo_joints(
        self,
        body: int,
        joint_idx: Sequence[int],
        q: Sequence[float],
        qd: Sequence[float],
        position_gain: float,
        velocity_gain: float,
        max_torque: Sequence[float],
    ) -> None:
        """PD position servo with torque limits on several joints (PyBullet's motors): target
        positions ``q`` (rad) and speeds ``qd`` (rad/s), each (n,)."""
        n = len(joint_idx)
        pybullet.setJointMotorControlArray(
            body, list(joint_idx), pybullet.POSITION_CONTROL,
            targetPositions=list(q), targetVelocities=list(qd),
            positionGains=[position_gain] * n, velocityGains=[velocity_gain] * n,
            forces=list(max_torque), physicsClientId=self.id,
        )  # fmt: skip

    def penetration_m(self, body_a: int, body_b: int, link_a: int | None = None) -> float:
        """Deepest penetration between two bodies (optionally one link of ``a``), metres; 0 if
        they do not touch. Uses closest points, so it works on kinematically posed bodies."""
        kw = {} if link_a is None else {"linkIndexA": link_a}
        pts = pybullet.getClosestPoints(body_a, body_b, 0.0, physicsClientId=self.id, **kw)
        return max((-p[8] for p in pts), default=0.0)

    def remove_body(self, body: int) -> None:
        """Remove a body from the world (PyBullet may give its id to a later body)."""
        pybullet.removeBody(body, physicsClientId=self.id)
        self._base_com_offsets.pop(body, None)
        self._drawn = [d for d in self._drawn if d.body != body]

    def drawn_parts(self) -> tuple[DrawnPart, ...]:
        """Everything drawn of the bodies this adapter created, in the order created."""
        return tuple(self._drawn)

    def disable_collision(self, body_a: int, link_a: int, body_b: int, link_b: int) -> None:
        """Never collide these two links."""
        pybullet.setCollisionFilterPair(
            body_a, body_b, link_a, link_b, enableCollision=0, physicsClientId=self.id
        )

    # --- bodies and rendering -----------------------------------------------------------------

    def set_base_pose(self, body: int, T_world_base: np.ndarray) -> None:
        """Teleport a body so that its URDF base link frame is at a pose.

        Args:
            body: Body id.
            T_world_base: Pose of the base link frame in the world, shape (4, 4), metres.
        """
        self.reset_base_pose(body, self.base_poses(body, np.asarray(T_world_base)[None])[0])

    def base_poses(self, body: int, T_world_bases: np.ndarray) -> list[BasePose]:
        """What ``reset_base_pose`` takes to put a body's URDF base link frame at each of
        several poses: the COM offset of the base link, which PyBullet's base pose refers to,
        is accounted for. Computing a physics step's worth at once saves NumPy's per-call cost
        in the stepping loop; the bits are those of one pose at a time.

        Args:
            body: Body id.
            T_world_bases: Poses of the base link frame in the world, shape (n, 4, 4), metres.

        Returns:
            ``(position (3,), quaternion (4,) in (x, y, z, w))`` of each pose, as lists of
            floats.

        Raises:
            ValueError: If the poses are not a finite (n, 4, 4) array.
        """
        T = np.asarray(T_world_bases, dtype=float)
        if T.ndim != 3 or T.shape[1:] != (4, 4) or not math.isfinite(T.sum()):
            raise ValueError(f"expected finite (n, 4, 4) poses, got shape {T.shape}")
        T_link_com = self._base_com_offsets.get(body)
        if T_link_com is None:  # fixed per body: look it up once
            dyn = pybullet.getDynamicsInfo(body, BASE_LINK_INDEX, physicsClientId=self.id)
            T_link_com = pose_to_matrix(
                dyn[_DYNAMICS_LOCAL_INERTIAL_POSITION], dyn[_DYNAMICS_LOCAL_INERTIAL_ORIENTATION]
            )
            self._base_com_offsets[body] = T_link_com
        return [
            ([rows[0][3], rows[1][3], rows[2][3]], _quat_xyzw_of_rows(rows))
            for rows in (T @ T_link_com).tolist()
        ]

    def reset_base_pose(self, body: int, pose: BasePose) -> None:
        """Teleport a body to one of ``base_poses``."""
        pybullet.resetBasePositionAndOrientation(body, *pose, physicsClientId=self.id)

    def contact_forces(self, body: int) -> dict[int, float]:
        """Sum of the normal contact forces between a body and each body it touches, newtons,
        at the last step."""
        out: dict[int, float] = {}
        for pt in pybullet.getContactPoints(bodyA=body, physicsClientId=self.id):
            out[pt[2]] = out.get(pt[2], 0.0) + pt[9]
        return out

    def contact_wrench(
        self, body: int, links: Sequence[int], T_world_point: np.ndarray
    ) -> np.ndarray:
        """The contact wrench on some links of a body at the last step, about a point.

        Args:
            body: The body.
            links: Its links whose contacts count.
            T_world_point: The frame the wrench is expressed in, at its origin, (4, 4).

        Returns:
            ``(fx, fy, fz, mx, my, mz)``, shape (6,), newtons and newton-metres, in that frame:
            normal and friction forces of every contact on those links.
        """
        R = np.asarray(T_world_point, dtype=float)[:3, :3]
        o = np.asarray(T_world_point, dtype=float)[:3, 3]
        wanted = set(links)
        f_sum = np.zeros(3)
        m_sum = np.zeros(3)
        pts = [pt for pt in pybullet.getContactPoints(bodyA=body, physicsClientId=self.id)
               if pt[3] in wanted]  # fmt: skip
        if pts:
            # All contacts at once (a seated tool has dozens each step); each force and moment
            # is summed in turn, as one at a time would.
            mag = np.array([(pt[9], pt[10], pt[12]) for pt in pts])
            dirs = np.array([(pt[7], pt[11], pt[13]) for pt in pts])  # (k, 3, 3)
            # Normal on B points from B to A: it pushes A. Friction directions as reported.
            f = mag[:, 0:1] * dirs[:, 0] + mag[:, 1:2] * dirs[:, 1] + mag[:, 2:3] * dirs[:, 2]
            m = np.cross(np.array([pt[5] for pt in pts]) - o, f)
            for f_k, m_k in zip(f, m, strict=True):
                f_sum += f_k
                m_sum += m_k
        return np.concatenate([R.T @ f_sum, R.T @ m_sum])

    def render(
        self,
        view: np.ndarray,
        projection: np.ndarray,
        width_px: int,
        height_px: int,
        *,
        segmentation: bool = False,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """Render with the CPU TinyRenderer.

        Args:
            view: OpenGL view matrix, row-major, shape (4, 4).
            projection: OpenGL projection matrix, row-major, shape (4, 4).
            width_px: Image width.
            height_px: Image height.
            segmentation: Also return the body id of each pixel.

        Returns:
            ``(rgb (H, W, 3) uint8, depth_buffer (H, W) float32 in [0, 1], segmentation (H, W)
            int32 body ids or None)``.
        """
        flags = 0 if segmentation else pybullet.ER_NO_SEGMENTATION_MASK
        _, _, rgba, depth, seg = pybullet.getCameraImage(
            width_px,
            height_px,
            viewMatrix=np.asarray(view, dtype=float).T.reshape(-1).tolist(),
            projectionMatrix=np.asarray(projection, dtype=float).T.reshape(-1).tolist(),
            renderer=pybullet.ER_TINY_RENDERER,
            shadow=0,
            lightDirection=[0.0, 0.0, 1.0],
            lightAmbientCoeff=AMBIENT_LIGHT,
            lightDiffuseCoeff=DIFFUSE_LIGHT,
            lightSpecularCoeff=0.02,
            flags=flags,
            physicsClientId=self.id,
        )
        rgb = np.asarray(rgba, dtype=np.uint8).reshape(height_px, width_px, 4)[..., :3].copy()
        depth = np.asarray(depth, dtype=np.float32).reshape(height_px, width_px)
        seg_arr = (
            np.asarray(seg, dtype=np.int32).reshape(height_px, width_px) if segmentation else None
        )
        return rgb, depth, seg_arr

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
            T_target = rigid_inverse(self._base_com_pose(body)) @ T_target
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
