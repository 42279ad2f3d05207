"""ROV tooling interfaces in the style of API 17H / ISO 13628-8: the tools and their receptacles.

Each interface is a matched pair: a tool carried on the flange and a receptacle on the panel. The
clearances here are the problem the loop must solve; they are never enlarged to make a task pass.

Frames:
- ``tool``: the tool centre point (TCP) on the tool axis at the tool's tip, z pointing out of the
  tool (along the flange z); ``T_flange_tool`` places it.
- ``iface``: the interface frame on the panel, at the centre of the receptacle mouth, z pointing
  out of the panel (towards the ROV). A tool is aligned when its z is ``-z_iface``.

Pure Python and NumPy: the simulator builds PyBullet shapes from these solids.
"""

from __future__ import annotations

import dataclasses
import enum
import math

import numpy as np

from ta40_task.kinematics.se3 import rot_z, translate


class ToolKind(enum.Enum):
    """The tools the arm can carry."""

    HOT_STAB = "hot_stab"
    TORQUE_TOOL = "torque_tool"


class InterfaceKind(enum.Enum):
    """The receptacles a panel can carry."""

    HOT_STAB = "hot_stab"
    VALVE_CLASS4 = "valve_class4"


@dataclasses.dataclass(frozen=True)
class Cyl:
    """A solid cylinder along its local z, centred at its local origin.

    Attributes:
        T: Pose of the cylinder in its parent frame, shape (4, 4), metres.
        radius_m: Radius.
        length_m: Length along the axis.
        rgba: Colour.
    """

    T: np.ndarray
    radius_m: float
    length_m: float
    rgba: tuple[float, float, float, float]


@dataclasses.dataclass(frozen=True)
class Box:
    """A solid box centred at its local origin.

    Attributes:
        T: Pose of the box in its parent frame, shape (4, 4), metres.
        half_extents_m: Half sizes along the local axes, shape (3,).
        rgba: Colour.
    """

    T: np.ndarray
    half_extents_m: tuple[float, float, float]
    rgba: tuple[float, float, float, float]


Solid = Cyl | Box


@dataclasses.dataclass(frozen=True)
class Mesh:
    """A flat-shaded triangle mesh that is drawn only: the solids it covers do the colliding.

    Attributes:
        vertices_m: Vertex positions in the parent frame, shape (n, 3), metres.
        normals: Unit normal of each vertex (that of its face), shape (n, 3).
        triangles: Vertex indices, shape (m, 3); counter-clockwise seen from the side the face
            is seen from, so a renderer may cull back faces.
        rgba: Colour.
    """

    vertices_m: np.ndarray
    normals: np.ndarray
    triangles: np.ndarray
    rgba: tuple[float, float, float, float]


def _polygon(apothem_m: float, n: int, z_m: float) -> np.ndarray:
    """Corners of the regular n-gon whose side k faces the angle 2 pi k / n, shape (n, 3)."""
    ang = (2 * np.arange(n) - 1) * math.pi / n
    r = apothem_m / math.cos(math.pi / n)
    return np.column_stack([r * np.cos(ang), r * np.sin(ang), np.full(n, z_m)])


def _bands(
    ring_a: np.ndarray, ring_b: np.ndarray, splits: int, facing: str
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The n planar quads between two n-gons (corner k to k + 1 on each), each cut into
    ``splits`` strips from ``ring_a`` to ``ring_b``: short triangles cost a scan-line renderer
    less than long thin ones over the same area.

    Args:
        ring_a: Polygon corners, shape (n, 3), metres.
        ring_b: The matching corners, shape (n, 3), metres.
        splits: Strips per quad, >= 1.
        facing: The side the faces are seen from: ``"in"`` (towards the z axis), ``"out"`` or
            ``"+z"``.

    Returns:
        ``(vertices (4 n splits, 3), normals (4 n splits, 3), triangles (2 n splits, 3))``.
    """
    a0, b0 = np.asarray(ring_a, dtype=float), np.asarray(ring_b, dtype=float)
    a1, b1 = np.roll(a0, -1, axis=0), np.roll(b0, -1, axis=0)
    f0 = (np.arange(splits) / splits)[None, :, None]  # (1, splits, 1)
    f1 = f0 + 1.0 / splits

    def cut(a: np.ndarray, b: np.ndarray, f: np.ndarray) -> np.ndarray:
        return a[:, None] + f * (b - a)[:, None]  # (n, splits, 3)

    quad = np.stack([cut(a0, b0, f0), cut(a1, b1, f0), cut(a1, b1, f1), cut(a0, b0, f1)], axis=2)
    normal = np.cross(quad[:, :, 1] - quad[:, :, 0], quad[:, :, 3] - quad[:, :, 0])
    normal /= np.linalg.norm(normal, axis=-1, keepdims=True)
    radial = quad.mean(axis=2) * (1.0, 1.0, 0.0)
    want = {"in": -radial, "out": radial, "+z": np.array([0.0, 0.0, 1.0])}[facing]
    flip = np.sum(normal * want, axis=-1) < 0
    quad = np.where(flip[..., None, None], quad[:, :, ::-1], quad)
    normal = np.where(flip[..., None], -normal, normal)
    base = 4 * np.arange(quad.shape[0] * splits)[:, None]
    tris = np.stack([base + (0, 1, 2), base + (0, 2, 3)], axis=1).reshape(-1, 3)
    return quad.reshape(-1, 3), np.repeat(normal.reshape(-1, 3), 4, axis=0), tris


def _mesh(parts: list[tuple[np.ndarray, np.ndarray, np.ndarray]], rgba) -> Mesh:
    verts, normals, tris, base = [], [], [], 0
    for v, nrm, t in parts:
        verts.append(v)
        normals.append(nrm)
        tris.append(t + base)
        base += len(v)
    return Mesh(np.concatenate(verts), np.concatenate(normals), np.concatenate(tris), rgba)


@dataclasses.dataclass(frozen=True)
class ToolCompliance:
    """A passive float unit between the flange and a tool, as on ROV tooling.

    Its centre is at the TCP, so a lateral force at the tip shifts the tool and a moment tilts
    it, without coupling (a remote-centre compliance). Each axis holds the tool centred up to a
    breakaway force and yields at that force beyond it, out to a hard stop; when free it
    re-centres. Roll about the tool axis is stiff, so a torque tool still turns what it holds.

    A stiff position-servoed arm cannot follow a guide funnel or a drifting base: this unit is
    what lets a receptacle's guide do its job. Its stroke is sized for the vehicle's drift while
    the tool is engaged and the cameras cannot see the panel (a few seconds of station keeping,
    about 8 mm 1-sigma per axis): 40 mm is about 5 sigma.

    Attributes:
        lateral_force_n: Breakaway force across the tool axis (x and y of the tool frame).
        axial_force_n: Breakaway force along the tool axis.
        tilt_torque_nm: Breakaway moment about the tool's x and y.
        recentre_time_s: Time constant of the return to centre when free.
        lateral_travel_m: Deflection to the hard stop, each way across the axis.
        axial_travel_m: Deflection to the hard stop, each way along the axis.
        tilt_travel_rad: Tilt to the hard stop, each way.
    """

    lateral_force_n: float = 60.0
    axial_force_n: float = 400.0
    tilt_torque_nm: float = 10.0
    recentre_time_s: float = 0.2
    lateral_travel_m: float = 0.040
    axial_travel_m: float = 0.040
    tilt_travel_rad: float = math.radians(8.0)

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            if not getattr(self, f.name) > 0:
                raise ValueError(
                    f"{f.name}: expected a positive value, got {getattr(self, f.name)}"
                )

    @property
    def axes(self) -> tuple[tuple[str, str, int, float, float], ...]:
        """The unit's joints, from the flange side: ``(name, kind, axis, breakaway, travel)``
        with ``kind`` ``"prismatic"`` or ``"revolute"``, ``axis`` 0, 1, 2 for the tool's x, y,
        z, the breakaway force (N) or moment (N m), and the travel (m or rad)."""
        return (
            ("compliance_x", "prismatic", 0, self.lateral_force_n, self.lateral_travel_m),
            ("compliance_y", "prismatic", 1, self.lateral_force_n, self.lateral_travel_m),
            ("compliance_z", "prismatic", 2, self.axial_force_n, self.axial_travel_m),
            ("compliance_rx", "revolute", 0, self.tilt_torque_nm, self.tilt_travel_rad),
            ("compliance_ry", "revolute", 1, self.tilt_torque_nm, self.tilt_travel_rad),
        )


FUNNEL_STAVE_M = 0.006
"""Thickness of the hot-stab funnel's staves."""

STEEL = (0.62, 0.64, 0.66, 1.0)
DARK = (0.18, 0.18, 0.2, 1.0)
ORANGE = (0.95, 0.45, 0.08, 1.0)
RECEPTACLE_GREY = (0.45, 0.47, 0.5, 1.0)


def _cone_stave(phi: float, n: int, r_mouth: float, r_bottom: float, depth: float) -> Box:
    """One of ``n`` thin flat staves whose inner faces form a guide cone, at angle ``phi``
    about z: from radius ``r_mouth`` at z = 0 down to ``r_bottom`` at z = -depth.

    The stave is lowered so that its outer top edge stays at the mouth plane (the face ring
    behind it carries the load)."""
    wf = FUNNEL_STAVE_M
    slope = math.atan2(r_mouth - r_bottom, depth)
    length = math.hypot(r_mouth - r_bottom, depth)
    r_mid = (r_mouth + r_bottom) / 2 + (wf / 2) * math.cos(slope)
    z_mid = -depth / 2 + (wf / 2) * math.sin(slope) - wf * math.sin(slope)
    width = 2 * (r_mouth + wf) * math.tan(math.pi / n)
    # Tilt about the stave's tangent (y) so that its inner face follows the cone.
    tilt = np.eye(4)
    c, s = math.cos(slope), math.sin(slope)
    tilt[:3, :3] = ((c, 0, s), (0, 1, 0), (-s, 0, c))
    T = rot_z(phi) @ translate(x=r_mid, z=z_mid) @ tilt
    return Box(T, (wf / 2, width / 2, length / 2), RECEPTACLE_GREY)


# --- hot stab ------------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class HotStabSpec:
    """A single-port hot stab and its receptacle (API 17H style proportions).

    Attributes:
        stab_radius_m: Radius of the stab body.
        nose_radius_m: Radius of the chamfered nose tip.
        nose_length_m: Length of the nose taper.
        stab_length_m: Length of the stab from the flange face to the nose tip.
        radial_clearance_m: Bore radius minus stab radius.
        insertion_depth_m: Full insertion depth, from the mouth to the bore bottom.
        capture_m: Lateral error the guide funnel catches, at the nose tip.
        funnel_depth_m: Axial length of the conical guide funnel at the mouth.
        wall_m: Wall thickness of the receptacle housing.
        segments: Number of flat staves that approximate the round bore and funnel (each
            stave within PyBullet's contact margin of the stab costs physics time, touching
            or not: 24 took 40 % longer than 12 in contact).
        compliance: The stab's compliance unit.
    """

    stab_radius_m: float = 0.019
    nose_radius_m: float = 0.015
    nose_length_m: float = 0.012
    stab_length_m: float = 0.30
    radial_clearance_m: float = 0.0015
    insertion_depth_m: float = 0.100
    capture_m: float = 0.010
    funnel_depth_m: float = 0.018
    wall_m: float = 0.030
    segments: int = 12
    compliance: ToolCompliance = ToolCompliance()

    def __post_init__(self) -> None:
        if not 0 < self.radial_clearance_m <= 0.0015:
            raise ValueError("radial_clearance_m: expected 0 < clearance <= 1.5 mm")
        if not 0 < self.nose_radius_m <= self.stab_radius_m:
            raise ValueError("nose_radius_m: expected 0 < nose radius <= stab radius")
        if self.insertion_depth_m <= self.funnel_depth_m:
            raise ValueError("insertion_depth_m: expected more than funnel_depth_m")

    @property
    def bore_radius_m(self) -> float:
        """Radius of the bore (inscribed radius of the stave polygon)."""
        return self.stab_radius_m + self.radial_clearance_m

    @property
    def mouth_radius_m(self) -> float:
        """Radius of the funnel mouth: the nose tip lands inside it up to ``capture_m`` off axis."""
        return self.nose_radius_m + self.capture_m + 0.001

    @property
    def T_flange_tool(self) -> np.ndarray:
        """The TCP at the nose tip, shape (4, 4), metres."""
        return translate(z=self.stab_length_m)

    def tool_solids(self) -> list[Solid]:
        """The stab in the tool frame: a handle block, the stab body and the nose."""
        L, r = self.stab_length_m, self.stab_radius_m
        body_len = L - 0.08 - self.nose_length_m
        return [
            Cyl(translate(z=-L + 0.04), 0.055, 0.08, ORANGE),  # handle / hose block
            Cyl(translate(z=-self.nose_length_m - body_len / 2), r, body_len, STEEL),
            Cyl(
                translate(z=-self.nose_length_m / 2), self.nose_radius_m, self.nose_length_m, STEEL
            ),
        ]

    def receptacle_solids(self) -> list[Solid]:
        """The receptacle in the interface frame: bore staves, funnel staves, bottom, housing.

        The mouth is at z = 0 and the bore runs to z = -insertion_depth.
        """
        solids: list[Solid] = []
        n, w = self.segments, self.wall_m
        depth = self.insertion_depth_m
        bore_len = depth - self.funnel_depth_m
        half_angle = math.pi / n
        for k in range(n):
            phi = 2 * math.pi * k / n
            # Bore stave: inner face tangent to the bore radius.
            r_c = self.bore_radius_m + w / 2
            width = 2 * (self.bore_radius_m + w) * math.tan(half_angle)
            T = rot_z(phi) @ translate(x=r_c, z=-self.funnel_depth_m - bore_len / 2)
            solids.append(Box(T, (w / 2, width / 2, bore_len / 2), RECEPTACLE_GREY))
            solids.append(_cone_stave(phi, n, self.mouth_radius_m, self.bore_radius_m,
                                      self.funnel_depth_m))  # fmt: skip
        outer = self.mouth_radius_m + w
        solids.append(Cyl(translate(z=-depth - 0.01), outer, 0.02, DARK))  # bore bottom
        # Face flange around the mouth, flush with it: stops a stab that misses the funnel.
        ring_r = self.mouth_radius_m + w + 0.03
        for k in range(n):
            phi = 2 * math.pi * k / n
            width_r = 2 * ring_r * math.tan(half_angle)
            T = rot_z(phi) @ translate(x=(self.mouth_radius_m + ring_r) / 2, z=-0.015)
            half = ((ring_r - self.mouth_radius_m) / 2, width_r / 2, 0.015)
            solids.append(Box(T, half, RECEPTACLE_GREY))
        return solids

    def receptacle_mesh(self) -> Mesh:
        """The visible surfaces of the grey ``receptacle_solids`` (all but the bore bottom): the
        face flange's front and rim, the funnel and the bore, in the interface frame.

        Drawing this instead of the staves' boxes draws each visible surface once, and none of
        the faces the staves hide in one another."""
        n = self.segments
        depth, funnel = self.insertion_depth_m, self.funnel_depth_m
        ring_r = self.outer_radius_m
        mouth = _polygon(self.mouth_radius_m, n, 0.0)
        bore_top = _polygon(self.bore_radius_m, n, -funnel)
        return _mesh([
            _bands(mouth, _polygon(ring_r, n, 0.0), 4, "+z"),
            _bands(_polygon(ring_r, n, 0.0), _polygon(ring_r, n, -0.03), 1, "out"),
            _bands(mouth, bore_top, 2, "in"),
            _bands(bore_top, _polygon(self.bore_radius_m, n, -depth), 8, "in"),
        ], RECEPTACLE_GREY)  # fmt: skip

    @property
    def outer_radius_m(self) -> float:
        """Radius of the face flange around the mouth."""
        return self.mouth_radius_m + self.wall_m + 0.03


# --- class-4 rotary valve -----------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class ValveClass4Spec:
    """A class-4 rotary torque-tool bucket with its paddle, and the matching torque tool.

    Attributes:
        bucket_radius_m: Radius of the guide's mouth; less the tool radius, the lateral capture.
        tool_radius_m: Radius of the torque tool nose.
        guide_clearance_m: Radial clearance of the tool nose in the guide bore below the entry
            chamfer, which centres the slot over the paddle.
        chamfer_depth_m: Axial length of the conical entry from the mouth to the guide bore.
        bucket_depth_m: Depth of the guide from its mouth to the paddle's top.
        paddle_width_m: Paddle width (across the slot).
        paddle_thickness_m: Paddle thickness.
        paddle_height_m: Paddle height along the axis.
        slot_width_m: Width of the tool's slot.
        engage_tol_deg: Slot-to-paddle angle within which the tool can drop over the paddle.
        breakout_torque_nm: Torque needed to start the paddle turning.
        running_torque_nm: Friction torque once it turns.
        wall_m: Wall thickness of the guide.
        segments: Staves approximating the round guide (see ``HotStabSpec.segments``).
        compliance: The torque tool's compliance unit.
    """

    bucket_radius_m: float = 0.060
    tool_radius_m: float = 0.050
    guide_clearance_m: float = 0.0015
    chamfer_depth_m: float = 0.020
    bucket_depth_m: float = 0.080
    paddle_width_m: float = 0.070
    paddle_thickness_m: float = 0.016
    paddle_height_m: float = 0.040
    slot_width_m: float = 0.0196
    engage_tol_deg: float = 3.0
    breakout_torque_nm: float = 150.0
    running_torque_nm: float = 80.0
    wall_m: float = 0.030
    segments: int = 12
    compliance: ToolCompliance = ToolCompliance()

    def __post_init__(self) -> None:
        if self.tool_radius_m >= self.bucket_radius_m:
            raise ValueError("tool_radius_m: expected less than bucket_radius_m")
        if not 0 < self.guide_clearance_m < self.bucket_radius_m - self.tool_radius_m:
            raise ValueError("guide_clearance_m: expected more than 0 and less than the capture")
        if not 0 < self.chamfer_depth_m < self.bucket_depth_m:
            raise ValueError("chamfer_depth_m: expected more than 0 and less than bucket_depth_m")
        if self.slot_width_m <= self.paddle_thickness_m:
            raise ValueError("slot_width_m: expected wider than paddle_thickness_m")
        if self.running_torque_nm > self.breakout_torque_nm:
            raise ValueError("running_torque_nm: expected at most breakout_torque_nm")

    @property
    def capture_m(self) -> float:
        """Lateral error the guide catches."""
        return self.bucket_radius_m - self.tool_radius_m

    @property
    def slot_play_deg(self) -> float:
        """Rotational play of the paddle in the slot: the engage tolerance the geometry gives."""
        gap = (self.slot_width_m - self.paddle_thickness_m) / 2
        return math.degrees(math.atan2(gap, self.paddle_width_m / 2))

    @property
    def T_flange_tool(self) -> np.ndarray:
        """The TCP on the tool axis at the jaw tips, shape (4, 4), metres."""
        return translate(z=0.30)

    def tool_solids(self) -> list[Solid]:
        """The torque tool in the tool frame: motor body, nose disc and two jaws forming the slot.

        The jaws reach from z = -jaw length to the TCP at z = 0; the slot runs along the tool's x.
        """
        jaw_len = self.paddle_height_m + 0.005
        # The jaws lead the nose into the guide: their corners stay well inside the guide bore
        # (38.9 mm against 51.5 mm) so that they pass it even at the full lateral capture, and
        # the nose is in the bore, centring the slot, before they reach the paddle.
        jaw_t = 0.015
        half_w = 0.030
        solids: list[Solid] = [
            Cyl(translate(z=-0.30 + 0.09), 0.075, 0.18, ORANGE),  # motor and gearbox
            Cyl(translate(z=-jaw_len - 0.035), self.tool_radius_m, 0.07, STEEL),  # nose
        ]
        for sign in (-1.0, 1.0):
            y = sign * (self.slot_width_m / 2 + jaw_t / 2)
            solids.append(
                Box(translate(y=y, z=-jaw_len / 2), (half_w, jaw_t / 2, jaw_len / 2), DARK)
            )
        return solids

    @property
    def guide_radius_m(self) -> float:
        """Radius of the guide bore below the entry chamfer."""
        return self.tool_radius_m + self.guide_clearance_m

    def bucket_solids(self) -> list[Solid]:
        """The guide bucket in the interface frame: an outer wall from the mouth (z = 0) to the
        floor, the conical entry, and the close guide bore below it."""
        solids: list[Solid] = []
        n, w = self.segments, self.wall_m
        depth = self.bucket_depth_m + self.paddle_height_m + 0.01
        half_angle = math.pi / n
        r_in, r_out = self.guide_radius_m, self.bucket_radius_m
        bore_len = depth - self.chamfer_depth_m
        for k in range(n):
            phi = 2 * math.pi * k / n
            width = 2 * (r_out + w) * math.tan(half_angle)
            T = rot_z(phi) @ translate(x=r_out + w / 2, z=-depth / 2)
            solids.append(Box(T, (w / 2, width / 2, depth / 2), RECEPTACLE_GREY))
            solids.append(_cone_stave(phi, n, r_out, r_in, self.chamfer_depth_m))
            width_b = 2 * r_out * math.tan(half_angle)
            T = rot_z(phi) @ translate(x=(r_in + r_out) / 2, z=-self.chamfer_depth_m - bore_len / 2)
            solids.append(Box(T, ((r_out - r_in) / 2, width_b / 2, bore_len / 2), RECEPTACLE_GREY))
        solids.append(Cyl(translate(z=-depth - 0.01), self.bucket_radius_m + w, 0.02, DARK))
        return solids

    def bucket_mesh(self) -> Mesh:
        """The visible surfaces of the grey ``bucket_solids`` (all but the floor): the rim, the
        outer wall, the conical entry and the guide bore, in the interface frame."""
        n, w = self.segments, self.wall_m
        depth = self.bucket_depth_m + self.paddle_height_m + 0.01
        r_in, r_out = self.guide_radius_m, self.bucket_radius_m
        mouth = _polygon(r_out, n, 0.0)
        rim = _polygon(r_out + w, n, 0.0)
        guide_top = _polygon(r_in, n, -self.chamfer_depth_m)
        return _mesh([
            _bands(mouth, rim, 2, "+z"),
            _bands(rim, _polygon(r_out + w, n, -depth), 4, "out"),
            _bands(mouth, guide_top, 2, "in"),
            _bands(guide_top, _polygon(r_in, n, -depth), 8, "in"),
        ], RECEPTACLE_GREY)  # fmt: skip

    def paddle_solids(self) -> list[Solid]:
        """The paddle in its own joint frame (on the bucket axis at the paddle's base), whose
        z is the valve axis; the paddle's long side lies along x at zero valve angle."""
        h = self.paddle_height_m
        return [
            Box(
                translate(z=h / 2),
                (self.paddle_width_m / 2, self.paddle_thickness_m / 2, h / 2),
                ORANGE,
            ),
            Cyl(translate(z=-0.005), 0.025, 0.01, DARK),  # stem collar
        ]

    @property
    def T_iface_paddle_joint(self) -> np.ndarray:
        """The paddle joint frame in the interface frame, shape (4, 4), metres."""
        return translate(z=-self.bucket_depth_m - self.paddle_height_m)

    @property
    def outer_radius_m(self) -> float:
        """Outer radius of the guide."""
        return self.bucket_radius_m + self.wall_m
