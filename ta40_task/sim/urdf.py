"""URDF model of a TA-40-type arm, generated from its DH table (pure Python and numpy).

Frames: URDF link ``base_link`` is DH frame 0 and URDF link ``link_i`` is DH frame i, exactly.
A URDF revolute joint turns its child about an axis through the child's origin, but DH joint i
turns about ``z_{i-1}``, which does not pass through the origin of frame i when ``a_i != 0`` or
``d_i != 0``. So each DH joint becomes two URDF joints::

    link_{i-1} --joint_i (revolute, origin Rz(theta_offset_i), axis z)--> link_i_rotor
    link_i_rotor --link_i_dh (fixed, origin Tz(d_i) Tx(a_i) Rx(alpha_i))--> link_i

and the tool hangs off ``link_6`` through the fixed joint ``tool_joint`` (origin
``robot.T_flange_tool``).

Geometry is a set of solid cylinders sized to the real arm; masses and inertias are computed from
them at one effective density. Units are SI throughout (metres, radians, kilograms).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import numpy as np

from ta40_task.kinematics._arrays import snap
from ta40_task.kinematics.gec import error_transform
from ta40_task.kinematics.robot import N_JOINTS, TA40, RobotDescription
from ta40_task.panel.interfaces import (
    Box,
    HotStabSpec,
    Solid,
    ToolCompliance,
    ToolKind,
    ValveClass4Spec,
)

DENSITY_KG_M3 = 1500.0
"""Effective density of the arm's solids: steel tube, actuators and hydraulic oil, averaged."""

ROTOR_MASS_KG = 1e-3
ROTOR_INERTIA_KG_M2 = 1e-6
JOINT_DAMPING_NM_S_RAD = 0.5
GIMBAL_TOL = 1e-15

MATERIALS: dict[str, tuple[float, float, float, float]] = {
    "ta40_yellow": (1.0, 0.76, 0.05, 1.0),
    "ta40_dark": (0.2, 0.2, 0.22, 1.0),
    "ta40_grey": (0.55, 0.57, 0.6, 1.0),
}
"""RGBA colours: yellow arm tubes, dark actuator housings, grey mount."""

# Per link 1..6: radius of the tube from the origin of DH frame i-1 to that of frame i.
SEGMENT_RADIUS_M = (0.12, 0.08, 0.07, 0.06, 0.05, 0.05)
# Per link 1..6: (radius, length, centre offset along z_i) of the housing on the axis of joint i+1
# (for link 6: the tool flange, ending at the flange face).
HOUSING_M = (
    (0.12, 0.36, 0.0),
    (0.09, 0.26, 0.0),
    (0.07, 0.22, 0.0),
    (0.06, 0.18, 0.0),
    (0.05, 0.16, 0.0),
    (0.07, 0.03, -0.015),
)
# Link 1's turret bearing: (radius, length) on the joint-1 axis, just below DH frame 0's origin.
TURRET_M = (0.13, 0.14)
# Base mount below the turret: (radius, length), in base_link, on the joint-1 axis.
MOUNT_M = (0.16, 0.30)


@dataclasses.dataclass(frozen=True)
class Cylinder:
    """A solid cylinder placed in a link frame.

    Attributes:
        T_link_cyl: Pose of the cylinder in its link frame, shape (4, 4), metres; the cylinder's
            axis is its local z and its centre is the local origin (URDF convention).
        radius_m: Radius, metres.
        length_m: Length along the axis, metres.
        material: Key into ``MATERIALS``.
    """

    T_link_cyl: np.ndarray
    radius_m: float
    length_m: float
    material: str

    @property
    def mass_kg(self) -> float:
        """Mass at ``DENSITY_KG_M3``, kilograms."""
        return DENSITY_KG_M3 * math.pi * self.radius_m**2 * self.length_m

    def inertia_at_centre(self) -> np.ndarray:
        """Inertia tensor about the centre in the link frame's axes, shape (3, 3), kg m^2."""
        m, r, h = self.mass_kg, self.radius_m, self.length_m
        local = np.diag([m * (3 * r * r + h * h) / 12.0] * 2 + [m * r * r / 2.0])
        R = self.T_link_cyl[:3, :3]
        return R @ local @ R.T


def rpy_to_matrix(rpy: Sequence[float]) -> np.ndarray:
    """URDF roll-pitch-yaw to a rotation: ``R = Rz(yaw) Ry(pitch) Rx(roll)`` (fixed axes).

    Args:
        rpy: ``(roll, pitch, yaw)``, radians.

    Returns:
        Rotation matrix, shape (3, 3).
    """
    r, p, y = (float(v) for v in rpy)
    cr, sr = math.cos(r), math.sin(r)
    cp, sp = math.cos(p), math.sin(p)
    cy, sy = math.cos(y), math.sin(y)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def matrix_to_rpy(T: np.ndarray) -> tuple[float, float, float]:
    """Rotation (or the rotation part of a pose) to URDF roll-pitch-yaw.

    Inverts ``R = Rz(yaw) Ry(pitch) Rx(roll)``. Roll and pitch are solved after removing the yaw,
    from entries that stay well conditioned near pitch = +-pi/2, so the round trip is exact to
    rounding everywhere; at the gimbal lock itself (``R[0,0] = R[1,0] = 0``) yaw is set to 0.

    Args:
        T: Rotation, shape (3, 3), or pose, shape (4, 4).

    Returns:
        ``(roll, pitch, yaw)``, radians; pitch in [-pi/2, pi/2].
    """
    R = np.asarray(T, dtype=float)[:3, :3]
    gimbal = math.hypot(R[0, 0], R[1, 0]) < GIMBAL_TOL
    yaw = 0.0 if gimbal else math.atan2(R[1, 0], R[0, 0])
    cy, sy = math.cos(yaw), math.sin(yaw)
    pitch = math.atan2(-R[2, 0], cy * R[0, 0] + sy * R[1, 0])
    roll = math.atan2(sy * R[0, 2] - cy * R[1, 2], cy * R[1, 1] - sy * R[0, 1])
    return (roll + 0.0, pitch + 0.0, yaw + 0.0)  # + 0.0 turns -0.0 into 0.0


def dh_fixed_part(robot: RobotDescription, i: int) -> np.ndarray:
    """The joint-independent part ``Tz(d_i) Tx(a_i) Rx(alpha_i)`` of DH transform i.

    Args:
        robot: The arm.
        i: Joint number, 1..6.

    Returns:
        Pose of DH frame i in the rotor frame of joint i, shape (4, 4), metres.
    """
    a, d, alpha = robot.a_m[i - 1], robot.d_m[i - 1], robot.alpha_rad[i - 1]
    ca, sa = snap(math.cos(alpha)), snap(math.sin(alpha))
    return np.array([[1.0, 0.0, 0.0, a], [0.0, ca, -sa, 0.0], [0.0, sa, ca, d], [0, 0, 0, 1.0]])


def _rotation_z_to(u: np.ndarray) -> np.ndarray:
    """The rotation about ``e_z x u`` taking ``e_z`` to the unit vector ``u``; exact on axes."""
    c, s = u[2], math.hypot(u[0], u[1])
    if s == 0.0:
        return np.eye(3) if c > 0 else np.diag([1.0, -1.0, -1.0])
    k = np.array([-u[1], u[0], 0.0]) / s  # e_z x u, normalised
    K = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + s * K + (1.0 - c) * (K @ K)


def _clean(a: np.ndarray) -> np.ndarray:
    """Zero the rounding noise (|x| < 1e-15) so that the XML shows exact zeros."""
    a = np.array(a, dtype=float)
    a[np.abs(a) < 1e-15] = 0.0
    return a


def _cylinder_between(p0, p1, radius: float, material: str) -> Cylinder:
    p0, p1 = np.asarray(p0, dtype=float), np.asarray(p1, dtype=float)
    length = float(np.linalg.norm(p1 - p0))
    T = np.eye(4)
    T[:3, :3] = _clean(_rotation_z_to((p1 - p0) / length))
    T[:3, 3] = _clean((p0 + p1) / 2.0)
    return Cylinder(T, radius, length, material)


def link_cylinders(robot: RobotDescription = TA40) -> dict[str, list[Cylinder]]:
    """The solids of each link, in that link's frame (= its DH frame).

    Link i has a tube from the origin of DH frame i-1 (a point on joint i's axis, fixed in link i)
    to the origin of frame i, and an actuator housing on ``z_i``, the axis of joint i+1. Link 1
    also has the turret bearing on the joint-1 axis; ``base_link`` has the mount below it.

    Args:
        robot: The arm.

    Returns:
        Link name -> cylinders, for ``base_link`` and ``link_1..link_6``.
    """
    mount_r, mount_l = MOUNT_M
    turret_r, turret_l = TURRET_M
    top = -turret_l  # the mount ends where link 1's turret begins
    parts = {
        "base_link": [_cylinder_between((0, 0, top - mount_l), (0, 0, top), mount_r, "ta40_grey")]
    }
    for i in range(1, N_JOINTS + 1):
        inv = np.linalg.inv(dh_fixed_part(robot, i))
        p_prev = _clean(inv[:3, 3])  # origin of DH frame i-1, in frame i
        z_prev = _clean(inv[:3, 2])  # axis of joint i, in frame i
        cyls = []
        if i == 1:
            cyls.append(
                _cylinder_between(p_prev - turret_l * z_prev, p_prev, turret_r, "ta40_dark")
            )
        if np.linalg.norm(p_prev) > 1e-9:
            cyls.append(
                _cylinder_between(p_prev, np.zeros(3), SEGMENT_RADIUS_M[i - 1], "ta40_yellow")
            )
        radius, length, offset = HOUSING_M[i - 1]
        half = np.array([0.0, 0.0, length / 2.0])
        centre = np.array([0.0, 0.0, offset])
        cyls.append(_cylinder_between(centre - half, centre + half, radius, "ta40_dark"))
        parts[f"link_{i}"] = cyls
    return parts


def mass_properties(cylinders: Sequence[Cylinder]) -> tuple[float, np.ndarray, np.ndarray]:
    """Combine solids into one rigid body (overlaps are counted twice, which is harmless here).

    Args:
        cylinders: The link's solids, in the link frame.

    Returns:
        ``(mass, com, inertia)``: kilograms; centre of mass in the link frame, shape (3,), metres;
        inertia tensor about the COM in the link frame's axes, shape (3, 3), kg m^2 (parallel-axis
        theorem).
    """
    masses = np.array([c.mass_kg for c in cylinders])
    centres = np.array([c.T_link_cyl[:3, 3] for c in cylinders])
    mass = float(masses.sum())
    com = masses @ centres / mass
    inertia = np.zeros((3, 3))
    for c, m, p in zip(cylinders, masses, centres, strict=True):
        r = p - com
        inertia += c.inertia_at_centre() + m * (r @ r * np.eye(3) - np.outer(r, r))
    return mass, com, (inertia + inertia.T) / 2.0


def _f(x: float) -> str:
    """Shortest text that parses back to the same double (``repr``), without ``-0.0``."""
    return repr(float(x) + 0.0)


def _vec(v) -> str:
    return " ".join(_f(x) for x in v)


def _origin(T: np.ndarray) -> str:
    return f'<origin xyz="{_vec(T[:3, 3])}" rpy="{_vec(matrix_to_rpy(T))}"/>'


def _inertial(mass: float, com, inertia: np.ndarray) -> list[str]:
    i = _clean(inertia)
    return [
        "<inertial>",
        f'  <origin xyz="{_vec(_clean(com))}" rpy="0.0 0.0 0.0"/>',
        f'  <mass value="{_f(mass)}"/>',
        (
            f'  <inertia ixx="{_f(i[0, 0])}" ixy="{_f(i[0, 1])}" ixz="{_f(i[0, 2])}"'
            f' iyy="{_f(i[1, 1])}" iyz="{_f(i[1, 2])}" izz="{_f(i[2, 2])}"/>'
        ),
        "</inertial>",
    ]


def _link(name: str, cylinders: Sequence[Cylinder]) -> list[str]:
    body: list[str] = []
    if cylinders:
        body += _inertial(*mass_properties(cylinders))
    else:  # never omit <inertial>: PyBullet would give the link a mass of 1 kg
        body += _inertial(ROTOR_MASS_KG, np.zeros(3), ROTOR_INERTIA_KG_M2 * np.eye(3))
    for c in cylinders:
        geometry = f'<cylinder radius="{_f(c.radius_m)}" length="{_f(c.length_m)}"/>'
        for tag in ("visual", "collision"):
            body += [f"<{tag}>", f"  {_origin(c.T_link_cyl)}", f"  <geometry>{geometry}</geometry>"]
            if tag == "visual":
                body.append(f'  <material name="{c.material}"/>')
            body.append(f"</{tag}>")
    return [f'<link name="{name}">', *(f"  {line}" for line in body), "</link>"]


def _joint(name: str, kind: str, parent: str, child: str, T: np.ndarray, extra=()) -> list[str]:
    body = [f'<parent link="{parent}"/>', f'<child link="{child}"/>', _origin(T), *extra]
    return [f'<joint name="{name}" type="{kind}">', *(f"  {line}" for line in body), "</joint>"]


TOOL_DENSITY_KG_M3 = 2500.0
"""Effective density of tool solids (steel shells, hydraulics, voids)."""


def _solid_mass_properties(solids: Sequence[Solid]) -> tuple[float, np.ndarray, np.ndarray]:
    """Mass, COM (3,) and COM inertia (3, 3) of boxes and cylinders in one frame."""
    masses, centres, inertias = [], [], []
    for sol in solids:
        R = sol.T[:3, :3]
        if isinstance(sol, Box):
            a, b, c = (2 * h for h in sol.half_extents_m)
            m = TOOL_DENSITY_KG_M3 * a * b * c
            local = m / 12 * np.diag([b * b + c * c, a * a + c * c, a * a + b * b])
        else:
            r, h = sol.radius_m, sol.length_m
            m = TOOL_DENSITY_KG_M3 * math.pi * r * r * h
            side = m * (3 * r * r + h * h) / 12
            local = np.diag([side, side, m * r * r / 2])
        masses.append(m)
        centres.append(sol.T[:3, 3])
        inertias.append(R @ local @ R.T)
    masses_a = np.array(masses)
    mass = float(masses_a.sum())
    com = masses_a @ np.array(centres) / mass
    inertia = np.zeros((3, 3))
    for m, p, i_c in zip(masses, centres, inertias, strict=True):
        r = p - com
        inertia += i_c + m * (r @ r * np.eye(3) - np.outer(r, r))
    return mass, com, (inertia + inertia.T) / 2


def _solid_link(name: str, solids: Sequence[Solid]) -> list[str]:
    """A link made of boxes and cylinders, each with its own colour."""
    if not solids:
        return _link(name, [])
    body = _inertial(*_solid_mass_properties(solids))
    for k, sol in enumerate(solids):
        if isinstance(sol, Box):
            geometry = f'<box size="{_vec([2 * h for h in sol.half_extents_m])}"/>'
        else:
            geometry = f'<cylinder radius="{_f(sol.radius_m)}" length="{_f(sol.length_m)}"/>'
        T = np.array(sol.T, dtype=float)
        T[:3, 3] = _clean(T[:3, 3])
        body += ["<visual>", f"  {_origin(T)}", f"  <geometry>{geometry}</geometry>"]
        body += [
            f'  <material name="{name}_{k}"><color rgba="{_vec(sol.rgba)}"/></material>',
            "</visual>",
        ]
        body += ["<collision>", f"  {_origin(T)}", f"  <geometry>{geometry}</geometry>"]
        body.append("</collision>")
    return [f'<link name="{name}">', *(f"  {line}" for line in body), "</link>"]


def _frame_errors(frame_errors: np.ndarray) -> np.ndarray:
    arr = np.asarray(frame_errors, dtype=float)
    if arr.shape != (7, 6) or not np.all(np.isfinite(arr)):
        raise ValueError(f"frame_errors: expected finite values of shape (7, 6), got {arr.shape}")
    return arr


def make_ta40_urdf(
    robot: RobotDescription = TA40,
    tool_solids: Sequence[Solid] = (),
    frame_errors: np.ndarray | None = None,
    compliance: ToolCompliance | None = None,
) -> str:
    """The URDF text of the arm, deterministic: the same description gives the same bytes.

    Floats are printed with ``repr``, which round-trips doubles exactly, so the URDF link frames
    equal the DH frames to rounding (about 1e-15).

    Args:
        robot: The arm: DH table, joint limits, speed and torque limits, tool.
        tool_solids: Boxes and cylinders of the tool, in the tool frame (``robot.tool`` places it
            on the flange); none gives a bare flange.
        frame_errors: Generalized errors of DH frames 0..6, shape (7, 6) (see
            ``ta40_task.kinematics.gec``), for a "true" arm that differs from its DH table:
            ``E0`` precedes joint 1 and ``E_i`` follows ``A_i``, so link ``link_i`` is the frame
            ``E0 A1 E1 ... A_i E_i``. None is the nominal arm.
        compliance: A compliance unit between the flange and the tool: its joints
            (``ToolCompliance.axes``, limited to the unit's travel) carry link ``tool``, which
            is the TCP frame when they are at zero. None welds the tool to the flange.

    Returns:
        The URDF XML, ending in a newline. Link ``link_i`` is DH frame i; joint ``joint_i`` is
        revolute with the robot's position, speed (rad/s) and torque (N m) limits.
    """
    slug = "".join(ch if ch.isalnum() else "_" for ch in robot.name.lower())
    lines = [
        '<?xml version="1.0"?>',
        f"<!-- Generated by scripts/make_urdf.py from the {robot.name} DH table in",
        "     ta40_task/kinematics/robot.py (ta40_task.sim.urdf.make_ta40_urdf).",
        "     Do not edit by hand: change the generator and rerun it.",
        "     Link link_i is DH frame i; joint_i turns link_i_rotor, and the fixed joint",
        "     link_i_dh adds Tz(d_i) Tx(a_i) Rx(alpha_i). -->",
        f'<robot name="{slug}">',
    ]
    body: list[str] = []
    for name, rgba in MATERIALS.items():
        body += [f'<material name="{name}">', f'  <color rgba="{_vec(rgba)}"/>', "</material>"]
    cylinders = link_cylinders(robot)
    errors = None if frame_errors is None else error_transform(_frame_errors(frame_errors))
    body += _link("base_link", cylinders["base_link"])
    for i in range(1, N_JOINTS + 1):
        parent = "base_link" if i == 1 else f"link_{i - 1}"
        limits = (
            f'<limit lower="{_f(robot.q_min_rad[i - 1])}" upper="{_f(robot.q_max_rad[i - 1])}"'
            f' effort="{_f(robot.torque_max_nm[i - 1])}"'
            f' velocity="{_f(robot.qd_max_rad_s[i - 1])}"/>'
        )
        extra = (
            '<axis xyz="0.0 0.0 1.0"/>',
            limits,
            f'<dynamics damping="{_f(JOINT_DAMPING_NM_S_RAD)}" friction="0.0"/>',
        )
        if errors is None:
            # Written directly so that rpy is exactly (0, 0, theta_offset) and (alpha, 0, 0).
            rotor_origin = (
                f'<origin xyz="0.0 0.0 0.0" rpy="0.0 0.0 {_f(robot.theta_offset_rad[i - 1])}"/>'
            )
            dh_origin = (
                f'<origin xyz="{_vec((robot.a_m[i - 1], 0.0, robot.d_m[i - 1]))}"'
                f' rpy="{_f(robot.alpha_rad[i - 1])} 0.0 0.0"/>'
            )
        else:
            c, s = math.cos(robot.theta_offset_rad[i - 1]), math.sin(robot.theta_offset_rad[i - 1])
            rz = np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])
            rotor_origin = _origin((errors[0] if i == 1 else np.eye(4)) @ rz)
            dh_origin = _origin(dh_fixed_part(robot, i) @ errors[i])
        body += [
            f'<joint name="joint_{i}" type="revolute">',
            f'  <parent link="{parent}"/>',
            f'  <child link="link_{i}_rotor"/>',
            f"  {rotor_origin}",
            *(f"  {line}" for line in extra),
            "</joint>",
        ]
        body += _link(f"link_{i}_rotor", [])
        body += [
            f'<joint name="link_{i}_dh" type="fixed">',
            f'  <parent link="link_{i}_rotor"/>',
            f'  <child link="link_{i}"/>',
            f"  {dh_origin}",
            "</joint>",
        ]
        body += _link(f"link_{i}", cylinders[f"link_{i}"])
    if compliance is None:
        body += _joint("tool_joint", "fixed", "link_6", "tool", robot.tool)
    else:
        # The unit's joints all sit at the TCP (its compliance centre), one per axis.
        body += _joint("tool_joint", "fixed", "link_6", "tool_mount", robot.tool)
        body += _link("tool_mount", [])
        parent = "tool_mount"
        axes = compliance.axes
        for k, (name, kind, axis, breakaway, travel) in enumerate(axes):
            child = "tool" if k == len(axes) - 1 else f"{name}_link"
            xyz = [0.0, 0.0, 0.0]
            xyz[axis] = 1.0
            extra = (
                f'<axis xyz="{_vec(xyz)}"/>',
                f'<limit lower="{_f(-travel)}" upper="{_f(travel)}"'
                f' effort="{_f(breakaway)}" velocity="1.0"/>',
                '<dynamics damping="0.0" friction="0.0"/>',
            )
            body += _joint(name, kind, parent, child, np.eye(4), extra)
            if child != "tool":
                body += _link(child, [])
            parent = child
    body += _solid_link("tool", tool_solids)
    lines += [f"  {line}" for line in body]
    lines.append("</robot>")
    return "\n".join(lines) + "\n"


TOOL_URDF_NAMES = {
    None: "ta40.urdf",
    ToolKind.HOT_STAB: "ta40_hot_stab.urdf",
    ToolKind.TORQUE_TOOL: "ta40_torque_tool.urdf",
}
"""The packaged URDF of the arm with each tool (``None``: the bare flange)."""


def tool_spec(kind: ToolKind | None) -> HotStabSpec | ValveClass4Spec | None:
    """The default interface spec that defines a tool's geometry."""
    if kind is None:
        return None
    return HotStabSpec() if kind is ToolKind.HOT_STAB else ValveClass4Spec()


def robot_with_tool(kind: ToolKind | None, robot: RobotDescription = TA40) -> RobotDescription:
    """The robot description carrying a tool: its ``T_flange_tool`` is the tool's TCP."""
    spec = tool_spec(kind)
    return robot if spec is None else robot.with_tool(spec.T_flange_tool)


def make_urdf_for_tool(
    kind: ToolKind | None, robot: RobotDescription = TA40, frame_errors: np.ndarray | None = None
) -> str:
    """The URDF text of the arm with a tool (see ``TOOL_URDF_NAMES`` for the packaged files),
    optionally with generalized frame errors (see ``make_ta40_urdf``)."""
    spec = tool_spec(kind)
    if spec is None:
        return make_ta40_urdf(robot, (), frame_errors)
    return make_ta40_urdf(
        robot_with_tool(kind, robot), spec.tool_solids(), frame_errors, spec.compliance
    )
