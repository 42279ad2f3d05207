"""Procedural, deterministic texture of a subsea control panel face (numpy and OpenCV only).

The panel is a vertical steel plate (1.2 m x 0.8 m by default) seen by the ROV's wrist stereo
cameras, which localise it with SIFT. The texture is therefore drawn to be rich in distinctive,
non-repetitive corner and blob structure at the scales seen from 0.5-2 m (features of ~5-50 mm):
a painted base with large-scale mottling, a bolted frame, bolted sub-plates with screws, label
plates with random tag codes, gauges, selector knobs, flanges, lamps, arrows, hazard stripes,
flow-diagram lines, scratches, rust streaks, marine growth and grime. Everything is drawn at full
resolution (at least 2 px/mm) and is a pure function of a :class:`PanelTextureSpec`: every random
draw comes from ``numpy.random.default_rng`` seeded with ``spec.seed``.

Image convention (it is how the renderer maps UVs): the image is the panel face viewed from the
front, the side the ROV sees. Image row 0 is the TOP edge of the panel (panel y = +height/2) and
column 0 is its LEFT edge (panel x = -width/2). Panel coordinates have x to the right, y up and
the origin at the panel centre, in metres. In continuous pixel coordinates, where pixel
``[row, col]`` covers ``[col, col + 1) x [row, row + 1)``::

    col = (x / width + 0.5) * W
    row = (0.5 - y / height) * H

with ``(H, W) = PanelTextureSpec.shape_px``. Text is drawn to read correctly in the stored image
(it is not mirrored). :func:`panel_xy_to_px` and :func:`px_to_panel_xy` implement the mapping.

Interfaces (hot stabs, valves) are decorated from :class:`PanelMark` entries: a painted ring
around the interface's outer radius, an ID plate and kind-specific markings; the interior of the
ring is left plain for the 3-D interface model.
"""

from __future__ import annotations

import dataclasses
import enum
import hashlib
import itertools
import json
import math
from collections.abc import Callable
from pathlib import Path

import cv2
import numpy as np

from ta40_task.errors import TA40Error
from ta40_task.fileio import write_atomic

__all__ = [
    "MARK_RING_RGB",
    "MIN_PX_PER_MM",
    "TEXTURE_VERSION",
    "MarkKind",
    "PanelMark",
    "PanelTextureSpec",
    "TextureError",
    "ensure_texture_png",
    "make_panel_texture",
    "panel_xy_to_px",
    "px_to_panel_xy",
    "texture_cache_path",
]

TEXTURE_VERSION = 1
"""Version of the drawing algorithm; part of the cache hash, so bumping it rebuilds textures."""

MIN_PX_PER_MM = 2.0
MAX_PX_PER_MM = 20.0
MAX_TEXTURE_PIXELS = 64_000_000
"""Upper bound on H * W, so a typo cannot allocate tens of gigabytes."""
MIN_SIDE_M = 0.2
MAX_SIDE_M = 5.0


class TextureError(TA40Error, ValueError):
    """A panel texture parameter is mis-typed or out of range; the message names the field."""


class MarkKind(enum.Enum):
    """Kind of panel interface, which selects its painted decoration."""

    HOT_STAB = "hot_stab"
    """Hot-stab receptacle: "HOT STAB" plate above the ring and pressure-rating labels."""
    VALVE = "valve"
    """ROV-operated valve: OPEN/CLOSE arrows on a 90 degree arc above the ring."""


class TextureStyle(enum.Enum):
    """How the face is finished."""

    RICH = "rich"
    """Plates of several paints with gauges, labels, lamps, flow lines (the reference)."""
    PLAIN = "plain"
    """One flat coat of yellow paint, the frame's bolts, a few stencilled labels: little
    texture away from the interfaces."""
    FOULED = "fouled"
    """The rich face under years of marine growth: speckle and colonies over much of it."""


MARK_RING_RGB: dict[MarkKind, tuple[int, int, int]] = {
    MarkKind.HOT_STAB: (200, 32, 28),
    MarkKind.VALVE: (26, 146, 64),
}
"""RGB colour of the painted ring drawn around each kind of interface (before weathering)."""


# --------------------------------------------------------------------------------------------
# Parameters


def _real(value: object, field: str) -> float:
    """``value`` as a finite float, or a TextureError naming ``field``."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise TextureError(f"{field} must be a real number, got {value!r}")
    out = float(value)
    if not math.isfinite(out):
        raise TextureError(f"{field} must be finite, got {value!r}")
    return out


@dataclasses.dataclass(frozen=True)
class PanelMark:
    """An interface location on the panel face to decorate.

    Attributes:
        name: Label text painted on the interface's ID plate, e.g. ``"HS-1"`` or ``"V-101"``;
            non-empty printable ASCII (the Hershey fonts have no other glyphs).
        center_m: Interface centre ``(x, y)`` in panel coordinates, metres (x right, y up,
            origin at the panel centre); coerced to a tuple of two floats.
        radius_m: Outer radius of the interface, metres. The ring is painted just outside it and
            the disc inside it is left plain for the 3-D interface model.
        kind: Which decoration to draw.
    """

    name: str
    center_m: tuple[float, float]
    radius_m: float
    kind: MarkKind

    def __post_init__(self) -> None:
        if (
            not isinstance(self.name, str)
            or not self.name.strip()
            or not all(32 <= ord(ch) < 127 for ch in self.name)
        ):
            raise TextureError(
                f"PanelMark.name must be a non-empty printable ASCII string, got {self.name!r}"
            )
        try:
            center = tuple(self.center_m)
        except TypeError:
            raise TextureError(
                f"PanelMark.center_m must be a pair (x, y) in metres, got {self.center_m!r}"
            ) from None
        if len(center) != 2:
            raise TextureError(
                f"PanelMark.center_m must be a pair (x, y) in metres, got {self.center_m!r}"
            )
        center = (_real(center[0], "PanelMark.center_m"), _real(center[1], "PanelMark.center_m"))
        object.__setattr__(self, "center_m", center)
        radius = _real(self.radius_m, "PanelMark.radius_m")
        if not 0.0 < radius <= 0.5:
            raise TextureError(f"PanelMark.radius_m must be in (0, 0.5] m, got {self.radius_m!r}")
        object.__setattr__(self, "radius_m", radius)
        if not isinstance(self.kind, MarkKind):
            try:
                object.__setattr__(self, "kind", MarkKind(self.kind))
            except ValueError:
                raise TextureError(
                    f"PanelMark.kind must be a MarkKind, got {self.kind!r}"
                ) from None


@dataclasses.dataclass(frozen=True)
class PanelTextureSpec:
    """Everything that determines a panel texture; equal specs give byte-identical images.

    Attributes:
        width_m: Panel width, metres, in [0.2, 5].
        height_m: Panel height, metres, in [0.2, 5].
        px_per_mm: Texture resolution, pixels per millimetre, in [2, 20].
        seed: Non-negative integer seed of every random choice.
        marks: Interfaces to decorate; each centre must lie on the panel. Coerced to a tuple.
        grime: Amount of weathering in [0, 1]: 0 is a clean new panel, 1 a panel after years
            subsea (dirt, rust streaks, scratches, marine growth).
        style: How the face is finished.
    """

    width_m: float = 1.2
    height_m: float = 0.8
    px_per_mm: float = 2.0
    seed: int = 0
    marks: tuple[PanelMark, ...] = ()
    grime: float = 1.0
    style: TextureStyle = TextureStyle.RICH

    def __post_init__(self) -> None:
        for field in ("width_m", "height_m"):
            value = _real(getattr(self, field), field)
            if not MIN_SIDE_M <= value <= MAX_SIDE_M:
                raise TextureError(
                    f"{field} must be in [{MIN_SIDE_M}, {MAX_SIDE_M}] m, got {value!r}"
                )
            object.__setattr__(self, field, value)
        ppm = _real(self.px_per_mm, "px_per_mm")
        if not MIN_PX_PER_MM <= ppm <= MAX_PX_PER_MM:
            raise TextureError(
                f"px_per_mm must be in [{MIN_PX_PER_MM}, {MAX_PX_PER_MM}] px/mm, got {ppm!r}"
            )
        object.__setattr__(self, "px_per_mm", ppm)
        h, w = self.shape_px
        if h * w > MAX_TEXTURE_PIXELS:
            raise TextureError(
                f"px_per_mm={ppm} gives a {w}x{h} texture, more than {MAX_TEXTURE_PIXELS} pixels"
            )
        if isinstance(self.seed, bool) or not isinstance(self.seed, (int, np.integer)):
            raise TextureError(f"seed must be an integer, got {self.seed!r}")
        if self.seed < 0:
            raise TextureError(f"seed must be non-negative, got {self.seed!r}")
        object.__setattr__(self, "seed", int(self.seed))
        try:
            marks = tuple(self.marks)
        except TypeError:
            raise TextureError(
                f"marks must be a sequence of PanelMark, got {self.marks!r}"
            ) from None
        for i, mark in enumerate(marks):
            if not isinstance(mark, PanelMark):
                raise TextureError(f"marks[{i}] must be a PanelMark, got {mark!r}")
            x, y = mark.center_m
            if abs(x) > self.width_m / 2 or abs(y) > self.height_m / 2:
                raise TextureError(
                    f"marks[{i}] ({mark.name!r}) centre {mark.center_m} m is off the "
                    f"{self.width_m} x {self.height_m} m panel"
                )
        object.__setattr__(self, "marks", marks)
        grime = _real(self.grime, "grime")
        if not 0.0 <= grime <= 1.0:
            raise TextureError(f"grime must be in [0, 1], got {grime!r}")
        object.__setattr__(self, "grime", grime)
        if not isinstance(self.style, TextureStyle):
            try:
                object.__setattr__(self, "style", TextureStyle(self.style))
            except ValueError:
                raise TextureError(
                    f"style must be one of {[t.value for t in TextureStyle]}, got {self.style!r}"
                ) from None

    @property
    def shape_px(self) -> tuple[int, int]:
        """Texture size ``(H, W)`` in pixels: ``round(height_m * 1000 * px_per_mm)``, ditto W."""
        return (
            round(self.height_m * 1000.0 * self.px_per_mm),
            round(self.width_m * 1000.0 * self.px_per_mm),
        )


# --------------------------------------------------------------------------------------------
# Pixel mapping


def panel_xy_to_px(spec: PanelTextureSpec, xy_m: np.ndarray) -> np.ndarray:
    """Map panel-face coordinates to continuous texture pixel coordinates.

    Args:
        spec: The texture's spec (gives the panel size and the image shape).
        xy_m: Points ``(x, y)`` on the panel face, shape (..., 2), metres; x right, y up, origin
            at the panel centre.

    Returns:
        ``(col, row)`` per point, shape (..., 2), float64 pixels; ``(0, 0)`` is the top-left
        corner of the image (the panel's top-left corner seen from the front) and pixel
        ``[row, col]`` covers ``[col, col + 1) x [row, row + 1)``.

    Raises:
        TextureError: ``xy_m`` does not have a last axis of length 2.
    """
    xy = np.asarray(xy_m, dtype=np.float64)
    if xy.ndim < 1 or xy.shape[-1] != 2:
        raise TextureError(f"xy_m must have shape (..., 2), got {xy.shape}")
    h, w = spec.shape_px
    col = (xy[..., 0] / spec.width_m + 0.5) * w
    row = (0.5 - xy[..., 1] / spec.height_m) * h
    return np.stack([col, row], axis=-1)


def px_to_panel_xy(spec: PanelTextureSpec, px: np.ndarray) -> np.ndarray:
    """Inverse of :func:`panel_xy_to_px`.

    Args:
        spec: The texture's spec.
        px: Continuous pixel coordinates ``(col, row)``, shape (..., 2), float pixels.

    Returns:
        Panel-face points ``(x, y)``, shape (..., 2), float64 metres.

    Raises:
        TextureError: ``px`` does not have a last axis of length 2.
    """
    p = np.asarray(px, dtype=np.float64)
    if p.ndim < 1 or p.shape[-1] != 2:
        raise TextureError(f"px must have shape (..., 2), got {p.shape}")
    h, w = spec.shape_px
    x = (p[..., 0] / w - 0.5) * spec.width_m
    y = (0.5 - p[..., 1] / h) * spec.height_m
    return np.stack([x, y], axis=-1)


# --------------------------------------------------------------------------------------------
# Drawing primitives. Coordinates are cv2 pixel-centre coordinates (continuous px - 0.5), in
# floats; they are passed to cv2 in fixed point so small shapes keep sub-pixel accuracy.

_SHIFT = 4
_ONE = 1 << _SHIFT
_AA = cv2.LINE_AA

Color = tuple[int, int, int]
Box = tuple[float, float, float, float]  # (u0, v0, u1, v1), px, half-open

_LIGHT_DIR = np.array([-1.0, -1.0]) / math.sqrt(2.0)  # light from the top left (image coords)
_FONTS = (
    cv2.FONT_HERSHEY_SIMPLEX,
    cv2.FONT_HERSHEY_DUPLEX,
    cv2.FONT_HERSHEY_COMPLEX,
    cv2.FONT_HERSHEY_TRIPLEX,
    cv2.FONT_HERSHEY_PLAIN,
    cv2.FONT_HERSHEY_COMPLEX_SMALL,
)
_BLACK: Color = (22, 22, 24)
_WHITE: Color = (238, 236, 228)
_STEEL: Color = (168, 170, 170)


def _c(col: object) -> Color:
    arr = np.clip(np.round(np.asarray(col, dtype=np.float64)), 0, 255)
    return (int(arr[0]), int(arr[1]), int(arr[2]))


def _shade(col: Color, f: float) -> Color:
    return _c(np.asarray(col, dtype=np.float64) * f)


def _lum(col: Color) -> float:
    return 0.299 * col[0] + 0.587 * col[1] + 0.114 * col[2]


def _ink_for(col: Color) -> Color:
    """Dark ink on light paint, light ink on dark paint."""
    return _BLACK if _lum(col) > 115 else _WHITE


def _fp(u: float, v: float) -> tuple[int, int]:
    return (round(u * _ONE), round(v * _ONE))


def _fpoly(pts: object) -> np.ndarray:
    return np.round(np.asarray(pts, dtype=np.float64) * _ONE).astype(np.int32).reshape(-1, 1, 2)


def _th(t: float) -> int:
    return max(1, round(t))


def _circle(img: np.ndarray, c: tuple[float, float], r: float, col: Color, t: float = -1) -> None:
    cv2.circle(img, _fp(*c), max(1, round(r * _ONE)), col, -1 if t < 0 else _th(t), _AA, _SHIFT)


def _line(img: np.ndarray, p: object, q: object, col: Color, t: float) -> None:
    cv2.line(img, _fp(p[0], p[1]), _fp(q[0], q[1]), col, _th(t), _AA, _SHIFT)


def _poly(img: np.ndarray, pts: object, col: Color) -> None:
    cv2.fillPoly(img, [_fpoly(pts)], col, _AA, _SHIFT)


def _polyline(img: np.ndarray, pts: object, col: Color, t: float, closed: bool = False) -> None:
    cv2.polylines(img, [_fpoly(pts)], closed, col, _th(t), _AA, _SHIFT)


def _arc(
    img: np.ndarray,
    c: tuple[float, float],
    r: float,
    a0_deg: float,
    a1_deg: float,
    col: Color,
    t: float,
) -> None:
    """Circular arc; angles in degrees, clockwise as seen in the image (v is down)."""
    rr = max(1, round(r * _ONE))
    cv2.ellipse(img, _fp(*c), (rr, rr), 0.0, a0_deg, a1_deg, col, _th(t), _AA, _SHIFT)


def _ibox(img: np.ndarray, box: Box) -> tuple[int, int, int, int]:
    h, w = img.shape[:2]
    u0, v0, u1, v1 = box
    return (
        min(max(round(u0), 0), w),
        min(max(round(v0), 0), h),
        min(max(round(u1), 0), w),
        min(max(round(v1), 0), h),
    )


def _fill_rect(img: np.ndarray, box: Box, col: Color) -> None:
    u0, v0, u1, v1 = _ibox(img, box)
    img[v0:v1, u0:u1] = col


def _bevel_rect(img: np.ndarray, box: Box, col: Color, t: float) -> None:
    """Light top/left and dark bottom/right edges: a raised plate lit from the top left."""
    u0, v0, u1, v1 = box
    hi, lo = _shade(col, 1.3), _shade(col, 0.55)
    _line(img, (u0, v1 - 1), (u1 - 1, v1 - 1), lo, t)
    _line(img, (u1 - 1, v0), (u1 - 1, v1 - 1), lo, t)
    _line(img, (u0, v0), (u1 - 1, v0), hi, t)
    _line(img, (u0, v0), (u0, v1 - 1), hi, t)


def _text_fit(
    img: np.ndarray,
    text: str,
    box: Box,
    col: Color,
    font: int,
    weight: float = 0.09,
    align: str = "center",
) -> None:
    """Draw ``text`` as large as fits in ``box`` (px), stroke ~``weight`` of the cap height."""
    u0, v0, u1, v1 = box
    bw, bh = u1 - u0, v1 - v0
    if bw <= 2 or bh <= 2 or not text:
        return
    (tw, th), _ = cv2.getTextSize(text, font, 1.0, 1)
    scale = min(bw / max(tw, 1), bh / max(th, 1))
    thick = max(1, round(scale * th * weight))
    (tw, th), _ = cv2.getTextSize(text, font, scale, thick)
    # The stroke widens the glyphs; shrink once so the text stays inside its box.
    shrink = min(1.0, bw / max(tw, 1), bh / max(th, 1))
    scale *= shrink
    (tw, th), _ = cv2.getTextSize(text, font, scale, thick)
    if align == "left":
        u = u0
    elif align == "right":
        u = u1 - tw
    else:
        u = u0 + (bw - tw) / 2
    v = v0 + (bh + th) / 2
    cv2.putText(img, text, (round(u), round(v)), font, scale, col, thick, _AA)


def _text_rotated(
    img: np.ndarray, text: str, box: Box, col: Color, font: int, weight: float = 0.09
) -> None:
    """Text reading bottom-to-top (rotated 90 degrees anticlockwise) fitted into ``box``."""
    u0, v0, u1, v1 = _ibox(img, box)
    if u1 - u0 < 3 or v1 - v0 < 3:
        return
    mask = np.zeros((u1 - u0, v1 - v0), np.uint8)  # drawn upright, then rotated into place
    _text_fit(mask, text, (0, 0, mask.shape[1], mask.shape[0]), (255, 255, 255), font, weight)
    alpha = np.rot90(mask, 1).astype(np.float32)[..., None] / 255.0
    roi = img[v0:v1, u0:u1]
    roi[:] = np.round(roi * (1.0 - alpha) + np.asarray(col, np.float32) * alpha).astype(np.uint8)


def _hex_bolt(
    img: np.ndarray, c: tuple[float, float], r: float, col: Color, angle: float, s: float
) -> None:
    """Hex bolt head with washer, lit from the top left; ``r`` is the across-corners radius."""
    cu, cv = c
    _circle(img, (cu + 0.25 * r, cv + 0.35 * r), 1.45 * r, (28, 28, 28))
    washer = _shade(col, 0.92)
    _circle(img, c, 1.4 * r, washer)
    _arc(img, c, 1.32 * r, 180, 270, _shade(washer, 1.25), max(1.0, 0.12 * r))
    _arc(img, c, 1.32 * r, 0, 90, _shade(washer, 0.6), max(1.0, 0.12 * r))
    verts = [
        (cu + r * math.cos(angle + k * math.pi / 3), cv + r * math.sin(angle + k * math.pi / 3))
        for k in range(6)
    ]
    for k in range(6):
        mid = angle + (k + 0.5) * math.pi / 3
        lit = math.cos(mid) * _LIGHT_DIR[0] + math.sin(mid) * _LIGHT_DIR[1]
        _poly(img, [c, verts[k], verts[(k + 1) % 6]], _shade(col, 0.78 + 0.4 * lit))
    _polyline(img, verts, _shade(col, 0.35), max(1.0, 0.25 * s), closed=True)
    _circle(img, c, 0.64 * r, _shade(col, 1.02))
    _circle(img, c, 0.64 * r, _shade(col, 0.7), max(1.0, 0.2 * s))


def _screw(img: np.ndarray, c: tuple[float, float], r: float, rng: np.random.Generator) -> None:
    """Domed screw head with a slot, cross or hex socket at a random angle."""
    cu, cv = c
    base = _c(np.array(_STEEL) * rng.uniform(0.75, 1.05))
    _circle(img, (cu + 0.3 * r, cv + 0.35 * r), 1.1 * r, (30, 30, 30))
    _circle(img, c, r, base)
    _circle(img, (cu - 0.3 * r, cv - 0.3 * r), 0.45 * r, _shade(base, 1.3))
    _circle(img, c, r, _shade(base, 0.45), max(1.0, 0.12 * r))
    a = rng.uniform(0, math.pi)
    d = (0.75 * r * math.cos(a), 0.75 * r * math.sin(a))
    kind = rng.integers(3)
    dark = (30, 30, 32)
    if kind == 0:
        _line(img, (cu - d[0], cv - d[1]), (cu + d[0], cv + d[1]), dark, 0.3 * r)
    elif kind == 1:
        _line(img, (cu - d[0], cv - d[1]), (cu + d[0], cv + d[1]), dark, 0.25 * r)
        _line(img, (cu - d[1], cv + d[0]), (cu + d[1], cv - d[0]), dark, 0.25 * r)
    else:
        hexagon = [
            (
                cu + 0.4 * r * math.cos(a + k * math.pi / 3),
                cv + 0.4 * r * math.sin(a + k * math.pi / 3),
            )
            for k in range(6)
        ]
        _poly(img, hexagon, dark)


def _noise(
    rng: np.random.Generator, h: int, w: int, cell_px: float, aspect: float = 1.0
) -> np.ndarray:
    """Smooth value noise, shape (h, w), float32, roughly zero mean and unit std.

    ``cell_px`` is the feature size across; ``aspect`` stretches it vertically (streaks).
    """
    gh = max(2, math.ceil(h / max(cell_px * aspect, 1.0)) + 1)
    gw = max(2, math.ceil(w / max(cell_px, 1.0)) + 1)
    grid = rng.standard_normal((gh, gw), dtype=np.float32)
    out = cv2.resize(grid, (w, h), interpolation=cv2.INTER_CUBIC)
    std = float(out[:: max(1, h // 64), :: max(1, w // 64)].std())
    return out / max(std, 1e-6)


# --------------------------------------------------------------------------------------------
# Words

_TAG_PREFIXES = (
    "HV", "XV", "PT", "PI", "TT", "FT", "SOV", "CV", "HS", "PSV", "ZSO", "ZSC", "LT", "FCV",
    "CIV", "AMV", "PMV", "XOV", "MIV", "DHV", "SCM", "HPU", "PV", "SDV", "ESD", "BV", "NV",
)  # fmt: skip
_PHRASES = (
    "HYDRAULIC SUPPLY", "RETURN", "LP SUPPLY", "HP SUPPLY", "ISOLATE", "VENT", "DRAIN",
    "DO NOT OPERATE", "ROV OPERABLE", "CHEM INJ", "MEG", "ANNULUS", "PRODUCTION", "BYPASS",
    "TEST PORT", "CLASS 1500", "ISO 13628-8", "FLUSH", "OVERRIDE", "MANIFOLD", "TO TREE",
    "FROM UMBILICAL", "PILOT", "SCSSV", "SAMPLE", "BLEED", "CROSSOVER", "WORKOVER", "CLOSED",
    "NORMALLY OPEN", "LOCK", "ESD", "CONTROL", "SPARE", "N2 CHARGE", "ACCUMULATOR",
)  # fmt: skip
_STENCILS = (
    "HP", "LP", "A", "B", "C", "D", "1", "2", "3", "4", "5", "ESD", "SCM", "MEG", "CI", "N2",
    "P1", "P2", "S1", "S2", "V1", "V2", "R", "X", "T1", "T2",
)  # fmt: skip
_GAUGE_SCALES = (
    (10, 6), (16, 5), (25, 6), (40, 5), (60, 7), (100, 6), (160, 9), (250, 6), (400, 5),
    (600, 7), (1000, 6), (5000, 6), (10000, 6),
)  # fmt: skip
_LABEL_STYLES: tuple[tuple[Color, Color], ...] = (
    (_WHITE, _BLACK),
    (_BLACK, _WHITE),
    ((232, 190, 30), _BLACK),
    ((180, 30, 28), _WHITE),
    ((28, 70, 150), _WHITE),
    ((190, 192, 190), (40, 40, 44)),  # engraved stainless
    ((30, 110, 60), _WHITE),
    ((226, 222, 205), (150, 25, 20)),
)


def _tag(rng: np.random.Generator) -> str:
    prefix = _TAG_PREFIXES[rng.integers(len(_TAG_PREFIXES))]
    digits = int(rng.integers(3, 5))
    number = int(rng.integers(10 ** (digits - 1), 10**digits))
    suffix = ("", "", "", "A", "B", "C")[rng.integers(6)]
    return f"{prefix}-{number}{suffix}"


def _phrase(rng: np.random.Generator) -> str:
    return _PHRASES[rng.integers(len(_PHRASES))]


def _font(rng: np.random.Generator) -> int:
    return _FONTS[rng.integers(len(_FONTS))]


# --------------------------------------------------------------------------------------------
# Panel elements. Each draws into ``box`` (px) on a plate of colour ``paint``.


@dataclasses.dataclass
class _Ctx:
    """Drawing state shared by the element painters (mutable, internal)."""

    s: float  # px per mm
    rng: np.random.Generator
    rust_sources: list[tuple[float, float, float]]  # (u, v, size) px, where rust may run from


def _draw_label(img: np.ndarray, box: Box, paint: Color, ctx: _Ctx) -> None:
    rng, s = ctx.rng, ctx.s
    u0, v0, u1, v1 = box
    bg, ink = _LABEL_STYLES[rng.integers(len(_LABEL_STYLES))]
    _fill_rect(img, (u0 + 1.2 * s, v0 + 1.5 * s, u1 + 1.2 * s, v1 + 1.5 * s), _shade(paint, 0.45))
    _fill_rect(img, box, bg)
    _bevel_rect(img, box, bg, max(1.0, 0.6 * s))
    h = v1 - v0
    pad = 0.12 * h
    rivets = (u1 - u0) > 3.5 * h and rng.random() < 0.7
    tu0, tu1 = u0 + pad, u1 - pad
    if rivets:
        rr = 0.1 * h
        for uu in (u0 + 0.3 * h, u1 - 0.3 * h):
            _circle(img, (uu, (v0 + v1) / 2), rr, _shade(bg, 0.6))
            _circle(img, (uu - 0.3 * rr, (v0 + v1) / 2 - 0.3 * rr), 0.45 * rr, _shade(bg, 1.2))
        tu0, tu1 = u0 + 0.55 * h, u1 - 0.55 * h
    if rng.random() < 0.4:
        inset = 0.09 * h
        cv2.rectangle(
            img,
            (round(u0 + inset), round(v0 + inset)),
            (round(u1 - inset), round(v1 - inset)),
            ink,
            _th(0.05 * h),
            _AA,
        )
    font = _font(rng)
    if h > 26 * s and rng.random() < 0.6:
        _text_fit(img, _tag(rng), (tu0, v0 + pad, tu1, v0 + 0.55 * h), ink, font)
        _text_fit(img, _phrase(rng), (tu0, v0 + 0.62 * h, tu1, v1 - pad), ink, _font(rng))
    else:
        text = _tag(rng) if rng.random() < 0.65 else _phrase(rng)
        _text_fit(img, text, (tu0, v0 + pad * 1.3, tu1, v1 - pad * 1.3), ink, font)


def _draw_vlabel(img: np.ndarray, box: Box, paint: Color, ctx: _Ctx) -> None:
    rng, s = ctx.rng, ctx.s
    u0, v0, u1, v1 = box
    bg, ink = _LABEL_STYLES[rng.integers(len(_LABEL_STYLES))]
    _fill_rect(img, (u0 + 1.2 * s, v0 + 1.5 * s, u1 + 1.2 * s, v1 + 1.5 * s), _shade(paint, 0.45))
    _fill_rect(img, box, bg)
    _bevel_rect(img, box, bg, max(1.0, 0.6 * s))
    w = u1 - u0
    text = _tag(rng) if rng.random() < 0.5 else _phrase(rng)
    _text_rotated(
        img, text, (u0 + 0.15 * w, v0 + 0.2 * w, u1 - 0.15 * w, v1 - 0.2 * w), ink, _font(rng)
    )


def _draw_gauge(img: np.ndarray, box: Box, paint: Color, ctx: _Ctx) -> None:
    rng, s = ctx.rng, ctx.s
    u0, v0, u1, v1 = box
    label_h = 0.2 * (u1 - u0)
    d = min(u1 - u0, v1 - v0 - label_h - 3 * s)
    r = d / 2
    c = ((u0 + u1) / 2, v0 + r)
    _circle(img, (c[0] + 0.04 * r, c[1] + 0.06 * r), r, _shade(paint, 0.4))
    bezel = _c(np.array(_STEEL) * rng.uniform(0.8, 1.1))
    _circle(img, c, r, bezel)
    _arc(img, c, 0.93 * r, 180, 270, _shade(bezel, 1.35), 0.08 * r)
    _arc(img, c, 0.93 * r, 0, 90, _shade(bezel, 0.55), 0.08 * r)
    rf = 0.84 * r
    dark_face = rng.random() < 0.2
    face, ink = ((28, 28, 30), _WHITE) if dark_face else ((240, 238, 230), _BLACK)
    _circle(img, c, rf, face)
    vmax, n_major = _GAUGE_SCALES[rng.integers(len(_GAUGE_SCALES))]
    n_minor = int(rng.choice([2, 4, 5]))
    a_start, sweep = 135.0, 270.0

    def at(t: float, rad: float) -> tuple[float, float]:
        a = math.radians(a_start + sweep * t)
        return (c[0] + rad * math.cos(a), c[1] + rad * math.sin(a))

    if rng.random() < 0.7:
        t_red = rng.uniform(0.7, 0.9)
        _arc(img, c, 0.9 * rf, a_start + sweep * t_red, a_start + sweep, (205, 35, 28), 0.08 * rf)
        if rng.random() < 0.5:
            _arc(img, c, 0.9 * rf, a_start, a_start + sweep * 0.35, (40, 150, 60), 0.08 * rf)
    for i in range((n_major - 1) * n_minor + 1):
        t = i / ((n_major - 1) * n_minor)
        major = i % n_minor == 0
        _line(
            img,
            at(t, (0.78 if major else 0.87) * rf),
            at(t, 0.96 * rf),
            ink,
            (0.035 if major else 0.015) * rf,
        )
    font = _font(rng)
    div = 1000 if vmax >= 5000 else 1
    for i in range(n_major):
        value = round(vmax * i / (n_major - 1) / div)
        p = at(i / (n_major - 1), 0.62 * rf)
        hh = 0.075 * rf
        _text_fit(
            img, str(value), (p[0] - 2.4 * hh, p[1] - hh, p[0] + 2.4 * hh, p[1] + hh), ink, font
        )
    unit = ("BAR", "PSI", "MPa", "kPa")[rng.integers(4)]
    if div > 1:
        unit += " x1000"
    _text_fit(
        img, unit, (c[0] - 0.4 * rf, c[1] + 0.3 * rf, c[0] + 0.4 * rf, c[1] + 0.46 * rf), ink, font
    )
    if rng.random() < 0.6:
        cls = ("CL 1.0", "CL 1.6", "EN 837", "NACE", "316 SS")[rng.integers(5)]
        _text_fit(
            img,
            cls,
            (c[0] - 0.28 * rf, c[1] - 0.42 * rf, c[0] + 0.28 * rf, c[1] - 0.3 * rf),
            ink,
            font,
        )
    t_needle = rng.uniform(0.05, 0.85)
    a = math.radians(a_start + sweep * t_needle)
    tip = (c[0] + 0.86 * rf * math.cos(a), c[1] + 0.86 * rf * math.sin(a))
    tail = (c[0] - 0.2 * rf * math.cos(a), c[1] - 0.2 * rf * math.sin(a))
    nrm = (-math.sin(a) * 0.035 * rf, math.cos(a) * 0.035 * rf)
    needle = (200, 30, 25) if rng.random() < 0.6 else ((20, 20, 20) if not dark_face else _WHITE)
    _poly(img, [tip, (c[0] + nrm[0], c[1] + nrm[1]), tail, (c[0] - nrm[0], c[1] - nrm[1])], needle)
    _circle(img, c, 0.08 * rf, (40, 40, 42))
    _circle(img, (c[0] - 0.02 * rf, c[1] - 0.02 * rf), 0.03 * rf, (150, 150, 150))
    _arc(img, c, 0.72 * rf, 200, 245, _shade(face, 0.85 if not dark_face else 2.5), 0.025 * rf)
    lb = (c[0] - 0.75 * r, v1 - label_h, c[0] + 0.75 * r, v1)
    _draw_label(img, lb, paint, ctx)
    ctx.rust_sources.append((c[0], c[1] + r, 0.2 * r))


def _draw_flange(img: np.ndarray, box: Box, paint: Color, ctx: _Ctx) -> None:
    rng, s = ctx.rng, ctx.s
    u0, v0, u1, v1 = box
    r = min(u1 - u0, v1 - v0) / 2
    c = ((u0 + u1) / 2, (v0 + v1) / 2)
    steel = _c(np.array(_STEEL) * rng.uniform(0.7, 1.05))
    _circle(img, (c[0] + 0.05 * r, c[1] + 0.07 * r), r, _shade(paint, 0.4))
    _circle(img, c, r, steel)
    _arc(img, c, 0.96 * r, 180, 270, _shade(steel, 1.3), 0.05 * r)
    _arc(img, c, 0.96 * r, 0, 90, _shade(steel, 0.55), 0.05 * r)
    _circle(img, c, 0.58 * r, _shade(steel, 1.12))
    _circle(img, c, 0.58 * r, _shade(steel, 0.5), max(1.0, 0.3 * s))
    n = int(rng.choice([4, 6, 8]))
    a0 = rng.uniform(0, 2 * math.pi)
    bolt = _c(np.array(_STEEL) * rng.uniform(0.6, 1.0))
    for k in range(n):
        a = a0 + 2 * math.pi * k / n
        _hex_bolt(
            img,
            (c[0] + 0.79 * r * math.cos(a), c[1] + 0.79 * r * math.sin(a)),
            0.1 * r,
            bolt,
            rng.uniform(0, math.pi),
            s,
        )
    if rng.random() < 0.5:
        _circle(img, c, 0.34 * r, (32, 32, 35))
        _circle(img, c, 0.24 * r, (55, 56, 60), max(1.0, 0.4 * s))
        _circle(img, (c[0] - 0.1 * r, c[1] - 0.1 * r), 0.06 * r, (90, 90, 95))
    else:
        _hex_bolt(img, c, 0.32 * r, _shade(steel, 0.9), rng.uniform(0, math.pi), s)
        cap = ((200, 40, 30), (230, 180, 30), (30, 80, 160))[rng.integers(3)]
        _circle(img, c, 0.15 * r, cap)
    ctx.rust_sources.append((c[0], c[1] + 0.8 * r, 0.15 * r))


def _draw_knob(img: np.ndarray, box: Box, paint: Color, ctx: _Ctx) -> None:
    rng = ctx.rng
    u0, v0, u1, v1 = box
    big = min(u1 - u0, v1 - v0) / 2
    r = 0.6 * big
    c = ((u0 + u1) / 2, (v0 + v1) / 2)
    ink = _ink_for(paint)
    positions = (
        ("OPEN", "SHUT"),
        ("ON", "OFF"),
        ("A", "B"),
        ("1", "2", "3"),
        ("HP", "LP"),
        ("AUTO", "MAN", "OFF"),
        ("L", "R"),
    )[rng.integers(7)]
    n = len(positions)
    span = 90.0 if n == 2 else 120.0
    a_mid = -90.0
    font = _font(rng)
    for i, name in enumerate(positions):
        a = math.radians(a_mid - span / 2 + span * i / (n - 1))
        p0 = (c[0] + 1.05 * r * math.cos(a), c[1] + 1.05 * r * math.sin(a))
        p1 = (c[0] + 1.25 * r * math.cos(a), c[1] + 1.25 * r * math.sin(a))
        _line(img, p0, p1, ink, 0.06 * r)
        q = (c[0] + 1.45 * r * math.cos(a), c[1] + 1.45 * r * math.sin(a))
        hh = 0.16 * r
        _text_fit(img, name, (q[0] - 0.45 * r, q[1] - hh, q[0] + 0.45 * r, q[1] + hh), ink, font)
    base = (35, 36, 38) if rng.random() < 0.6 else _c(np.array(_STEEL) * 0.8)
    _circle(img, (c[0] + 0.06 * r, c[1] + 0.08 * r), r, _shade(paint, 0.4))
    _circle(img, c, r, base)
    _arc(img, c, 0.92 * r, 180, 270, _shade(base, 1.8), 0.07 * r)
    _circle(img, c, 0.75 * r, _shade(base, 1.25), max(1.0, 0.04 * r))
    a = math.radians(a_mid - span / 2 + span * rng.integers(n) / (n - 1))
    d = np.array([math.cos(a), math.sin(a)])
    nrm = np.array([-d[1], d[0]])
    hc = np.array(c)
    handle = ((232, 180, 30), (190, 35, 30), (30, 30, 30), (30, 90, 170))[rng.integers(4)]
    half_w = 0.22 * r
    pts = [
        hc - 0.95 * r * d + half_w * nrm,
        hc + 1.1 * r * d + half_w * nrm,
        hc + 1.1 * r * d - half_w * nrm,
        hc - 0.95 * r * d - half_w * nrm,
    ]
    _poly(img, [p + np.array([0.05, 0.08]) * r for p in pts], (20, 20, 20))
    _poly(img, pts, handle)
    _line(
        img,
        hc - 0.8 * r * d + 0.5 * half_w * nrm,
        hc + 0.95 * r * d + 0.5 * half_w * nrm,
        _shade(handle, 1.35),
        0.08 * r,
    )
    _circle(img, hc + 0.85 * r * d, 0.09 * r, _shade(handle, 0.4))
    _circle(img, c, 0.18 * r, _c(np.array(_STEEL) * 0.9))
    _circle(img, c, 0.18 * r, (30, 30, 30), max(1.0, 0.03 * r))


def _draw_lamp(img: np.ndarray, box: Box, paint: Color, ctx: _Ctx) -> None:
    rng = ctx.rng
    u0, v0, u1, v1 = box
    lab_h = 0.3 * (u1 - u0)
    r = min(u1 - u0, v1 - v0 - lab_h) / 2
    c = ((u0 + u1) / 2, v0 + r)
    _circle(img, (c[0] + 0.08 * r, c[1] + 0.1 * r), r, _shade(paint, 0.4))
    bezel = _c(np.array(_STEEL) * rng.uniform(0.8, 1.1))
    _circle(img, c, r, bezel)
    _arc(img, c, 0.9 * r, 180, 270, _shade(bezel, 1.3), 0.1 * r)
    lens = ((200, 30, 25), (40, 170, 60), (235, 150, 20), (40, 90, 200), (230, 230, 220))
    lc = lens[rng.integers(len(lens))]
    _circle(img, c, 0.68 * r, _shade(lc, rng.uniform(0.55, 1.0)))
    _circle(img, (c[0] - 0.25 * r, c[1] - 0.25 * r), 0.18 * r, _shade(lc, 1.6))
    text = _tag(rng) if rng.random() < 0.5 else _STENCILS[rng.integers(len(_STENCILS))]
    _text_fit(img, text, (u0, v1 - lab_h * 0.9, u1, v1), _ink_for(paint), _font(rng))


def _draw_hazard(img: np.ndarray, box: Box, paint: Color, ctx: _Ctx) -> None:
    rng = ctx.rng
    u0, v0, u1, v1 = _ibox(img, box)
    roi = img[v0:v1, u0:u1]
    a_col, b_col = (((232, 184, 28), _BLACK), ((200, 32, 28), _WHITE))[int(rng.random() < 0.25)]
    roi[:] = a_col
    w, h = u1 - u0, v1 - v0
    pitch = 0.9 * min(w, h) * rng.uniform(0.8, 1.3)
    sign = 1 if rng.random() < 0.5 else -1
    k = -2 * max(w, h)
    while k < 2 * max(w, h):
        # Parallelograms at 45 degrees, clipped to the strip by drawing inside the ROI view.
        pts = [(k, 0), (k + pitch / 2, 0), (k + pitch / 2 + sign * h, h), (k + sign * h, h)]
        _poly(roi, pts, b_col)
        k += pitch
    _bevel_rect(img, (u0, v0, u1, v1), a_col, max(1.0, 0.5 * ctx.s))


def _draw_textblock(img: np.ndarray, box: Box, paint: Color, ctx: _Ctx) -> None:
    rng = ctx.rng
    u0, v0, u1, v1 = box
    ink = _ink_for(paint)
    if rng.random() < 0.3:
        ink = ((180, 30, 28), (25, 60, 140), ink)[rng.integers(3)]
    n = int(np.clip((v1 - v0) / (9 * ctx.s), 2, 5))
    line_h = (v1 - v0) / n
    font = _font(rng) | (cv2.FONT_ITALIC if rng.random() < 0.15 else 0)
    for i in range(n):
        text = (_phrase, _tag)[rng.integers(2)](rng)
        if rng.random() < 0.4:
            text = f"{text} {('MAX', 'WP', 'SET', 'ID', 'REF')[rng.integers(5)]} "
            text += str(int(rng.integers(1, 700)) * 5)
        width = (u1 - u0) * rng.uniform(0.55, 1.0)
        _text_fit(
            img,
            text,
            (
                u0,
                v0 + i * line_h + 0.15 * line_h,
                u0 + width,
                v0 + (i + 1) * line_h - 0.15 * line_h,
            ),
            ink,
            font,
            align="left",
        )


def _draw_stencil(img: np.ndarray, box: Box, paint: Color, ctx: _Ctx) -> None:
    rng = ctx.rng
    ink = (
        _ink_for(paint) if rng.random() < 0.7 else ((190, 30, 28), (240, 240, 235))[rng.integers(2)]
    )
    text = _STENCILS[rng.integers(len(_STENCILS))]
    _text_fit(img, text, box, ink, _font(rng), weight=0.14)


def _draw_arrow(img: np.ndarray, box: Box, paint: Color, ctx: _Ctx) -> None:
    rng = ctx.rng
    u0, v0, u1, v1 = box
    w, h = u1 - u0, v1 - v0
    horizontal = w >= h
    fill = (_ink_for(paint), (28, 70, 150), (200, 32, 28), _WHITE)[rng.integers(4)]
    if fill == _WHITE and _lum(paint) > 150:
        fill = _BLACK
    # Build the arrow pointing +u in a local frame, then flip/transpose into place.
    length, thick = (w, h) if horizontal else (h, w)
    head = min(0.35 * length, 1.2 * thick)
    local = np.array(
        [
            (0, 0.25),
            (length - head, 0.25),
            (length - head, 0.0),
            (length, 0.5),
            (length - head, 1.0),
            (length - head, 0.75),
            (0, 0.75),
        ]
    )
    local[:, 1] *= thick
    if rng.random() < 0.5:
        local[:, 0] = length - local[:, 0]
    pts = local + (u0, v0) if horizontal else local[:, ::-1] + (u0, v0)
    _poly(img, pts + 0.08 * thick, _shade(paint, 0.45))
    _poly(img, pts, fill)
    if horizontal and length - head > 2.2 * thick:
        text = ("FLOW", "SUPPLY", "RETURN", "TO HPU", "TO SCM", "VENT", "IN", "OUT")[
            rng.integers(8)
        ]
        tx0 = u0 + (head if local[0, 0] > 0 else 0) + 0.1 * thick
        tx1 = tx0 + length - head - 0.2 * thick
        _text_fit(
            img, text, (tx0, v0 + 0.3 * thick, tx1, v0 + 0.7 * thick), _ink_for(fill), _font(rng)
        )


def _draw_warning(img: np.ndarray, box: Box, paint: Color, ctx: _Ctx) -> None:
    rng = ctx.rng
    u0, v0, u1, v1 = box
    side = u1 - u0
    th = side * math.sqrt(3) / 2
    tri = np.array([(u0 + side / 2, v0), (u1, v0 + th), (u0, v0 + th)])
    _poly(img, tri + 0.04 * side, _shade(paint, 0.45))
    _poly(img, tri, _BLACK)
    centre = tri.mean(axis=0)
    _poly(img, centre + 0.8 * (tri - centre), (236, 186, 28))
    _text_fit(
        img,
        "!",
        (centre[0] - 0.15 * side, v0 + 0.32 * th, centre[0] + 0.15 * side, v0 + 0.9 * th),
        _BLACK,
        cv2.FONT_HERSHEY_DUPLEX,
        0.2,
    )
    text = ("HIGH PRESSURE", "DANGER", "CAUTION", "STORED ENERGY", "WARNING")[rng.integers(5)]
    _text_fit(
        img,
        text,
        (u0 - 0.1 * side, v0 + th + 0.05 * side, u1 + 0.1 * side, v1),
        _ink_for(paint),
        _font(rng),
    )


def _draw_datamatrix(img: np.ndarray, box: Box, paint: Color, ctx: _Ctx) -> None:
    rng = ctx.rng
    u0, v0, u1, v1 = _ibox(img, box)
    n = int(rng.integers(10, 17))
    img[v0:v1, u0:u1] = _WHITE
    q = (u1 - u0) * 0.1
    bits = rng.random((n, n)) < 0.5
    bits[:, 0] = True  # the L finder pattern (left column, bottom row) ...
    bits[-1, :] = True
    bits[0, :] = np.arange(n) % 2 == 0  # ... and the alternating timing pattern
    bits[:, -1] = np.arange(n) % 2 == 1
    cell = ((u1 - u0) - 2 * q) / n
    for i, j in zip(*np.nonzero(bits), strict=True):
        _fill_rect(
            img,
            (
                u0 + q + j * cell,
                v0 + q + i * cell,
                u0 + q + (j + 1) * cell,
                v0 + q + (i + 1) * cell,
            ),
            _BLACK,
        )


def _draw_bank(img: np.ndarray, box: Box, paint: Color, ctx: _Ctx) -> None:
    rng = ctx.rng
    u0, v0, u1, v1 = box
    h = v1 - v0
    r = 0.3 * h
    n = max(2, int((u1 - u0) / (2.6 * r)))
    pitch = (u1 - u0) / n
    ink = _ink_for(paint)
    font = _font(rng)
    letters = rng.random() < 0.5
    for k in range(n):
        c = (u0 + (k + 0.5) * pitch, v0 + 1.05 * r)
        _circle(img, (c[0] + 0.1 * r, c[1] + 0.12 * r), r, _shade(paint, 0.4))
        steel = _c(np.array(_STEEL) * rng.uniform(0.75, 1.05))
        _circle(img, c, r, steel)
        _arc(img, c, 0.9 * r, 180, 270, _shade(steel, 1.3), 0.12 * r)
        if rng.random() < 0.3:
            cap = ((200, 40, 30), (232, 180, 30), (30, 80, 160), (30, 30, 30))[rng.integers(4)]
            _circle(img, c, 0.7 * r, cap)
        else:
            _circle(img, c, 0.5 * r, (30, 30, 33))
            _circle(img, c, 0.25 * r, (80, 80, 85))
        label = chr(ord("A") + k) if letters else str(k + 1)
        _text_fit(img, label, (c[0] - r, v0 + 2.3 * r, c[0] + r, v1), ink, font)


_ITEM_DRAW: dict[str, Callable[[np.ndarray, Box, Color, _Ctx], None]] = {
    "gauge": _draw_gauge,
    "label": _draw_label,
    "vlabel": _draw_vlabel,
    "hazard": _draw_hazard,
    "textblock": _draw_textblock,
    "stencil": _draw_stencil,
    "flange": _draw_flange,
    "knob": _draw_knob,
    "lamp": _draw_lamp,
    "arrow": _draw_arrow,
    "warning": _draw_warning,
    "datamatrix": _draw_datamatrix,
    "bank": _draw_bank,
}
_PORTS = frozenset({"gauge", "flange", "knob", "lamp", "bank"})  # flow lines connect these
# Relative frequencies of the elements: a first pass of main elements, then small fillers.
_MAIN_MIX: dict[str, float] = {
    "gauge": 12,
    "label": 20,
    "vlabel": 3,
    "hazard": 4,
    "textblock": 10,
    "stencil": 8,
    "flange": 8,
    "knob": 7,
    "lamp": 6,
    "arrow": 7,
    "warning": 4,
    "datamatrix": 2,
    "bank": 5,
}
_FILL_MIX: dict[str, float] = {
    "label": 35,
    "datamatrix": 5,
    "lamp": 12,
    "stencil": 15,
    "textblock": 18,
    "arrow": 10,
}


def _item_size_mm(kind: str, rng: np.random.Generator, small: bool) -> tuple[float, float]:
    """Random (width, height) of an element, millimetres."""
    k = 0.5 if small else 1.0
    if kind == "gauge":
        d = rng.uniform(70, 150) * k
        return d + 2, d * 1.25 + 6
    if kind == "label":
        h = rng.uniform(16, 40) * (0.7 if small else 1.0)
        return h * rng.uniform(2.5, 6.5), h
    if kind == "vlabel":
        w = rng.uniform(18, 32)
        return w, w * rng.uniform(3.5, 7)
    if kind == "hazard":
        h = rng.uniform(18, 34)
        long = rng.uniform(120, 380)
        return (long, h) if rng.random() < 0.75 else (h, long * 0.7)
    if kind == "textblock":
        return rng.uniform(70, 220) * k, rng.uniform(25, 60) * k
    if kind == "stencil":
        h = rng.uniform(30, 80) * k
        return h * rng.uniform(1.0, 2.2), h
    if kind == "flange":
        d = rng.uniform(60, 130) * k
        return d, d
    if kind == "knob":
        d = rng.uniform(90, 150) * k
        return d, d
    if kind == "lamp":
        d = rng.uniform(22, 42)
        return d + 8, d * 1.4 + 8
    if kind == "arrow":
        h = rng.uniform(22, 42) * (0.7 if small else 1.0)
        long = rng.uniform(3, 6.5) * h
        return (long, h) if rng.random() < 0.7 else (h, long)
    if kind == "warning":
        side = rng.uniform(50, 95)
        return side, side * 0.87 + 0.25 * side
    if kind == "datamatrix":
        d = rng.uniform(14, 30)
        return d, d
    if kind == "bank":
        h = rng.uniform(40, 70)
        return h * rng.uniform(1.6, 3.5), h
    raise AssertionError(kind)


def _overlaps(box: Box, boxes: list[Box], margin: float) -> bool:
    u0, v0, u1, v1 = box
    for b0, c0, b1, c1 in boxes:
        if u0 < b1 + margin and b0 < u1 + margin and v0 < c1 + margin and c0 < v1 + margin:
            return True
    return False


# --------------------------------------------------------------------------------------------
# Layout

_BASE_PAINTS: tuple[Color, ...] = (
    (226, 176, 34),  # safety yellow
    (96, 116, 136),  # grey-blue
    (166, 169, 163),  # light grey
    (214, 118, 40),  # international orange
)


def _split_plates(
    rect: Box, rng: np.random.Generator, s: float, depth: int, out: list[Box]
) -> None:
    """Guillotine-split ``rect`` into sub-plates separated by gaps (px)."""
    u0, v0, u1, v1 = rect
    w, h = u1 - u0, v1 - v0
    min_side = 150 * s
    can_u, can_v = w >= 2 * min_side, h >= 2 * min_side
    if depth >= 4 or not (can_u or can_v) or (depth >= 2 and rng.random() < 0.2):
        out.append(rect)
        return
    gap = rng.uniform(14, 30) * s
    split_u = can_u and (not can_v or rng.random() < w / (w + h))
    if split_u:
        m = u0 + w * rng.uniform(0.3, 0.7)
        m = min(max(m, u0 + min_side), u1 - min_side)
        _split_plates((u0, v0, m - gap / 2, v1), rng, s, depth + 1, out)
        _split_plates((m + gap / 2, v0, u1, v1), rng, s, depth + 1, out)
    else:
        m = v0 + h * rng.uniform(0.3, 0.7)
        m = min(max(m, v0 + min_side), v1 - min_side)
        _split_plates((u0, v0, u1, m - gap / 2), rng, s, depth + 1, out)
        _split_plates((u0, m + gap / 2, u1, v1), rng, s, depth + 1, out)


def _draw_frame(img: np.ndarray, base: Color, band: float, ctx: _Ctx) -> None:
    rng, s = ctx.rng, ctx.s
    h, w = img.shape[:2]
    frame = _shade(base, rng.uniform(0.62, 0.8)) if rng.random() < 0.6 else (70, 74, 78)
    img[: round(band)] = frame
    img[h - round(band) :] = frame
    img[:, : round(band)] = frame
    img[:, w - round(band) :] = frame
    _bevel_rect(img, (0, 0, w, h), frame, 1.5 * s)
    # Inner edge: the frame stands proud of the face, so shade the opposite way.
    _bevel_rect(img, (band, band, w - band, h - band), _shade(frame, 0.9), 1.5 * s)
    bolt = _c(np.array(_STEEL) * rng.uniform(0.65, 0.95))
    r = 0.22 * band
    pitch = rng.uniform(90, 130) * s
    mid = band / 2
    for length, to_uv in (
        (w, lambda t: [(t, mid), (t, h - 1 - mid)]),
        (h, lambda t: [(mid, t), (w - 1 - mid, t)]),
    ):
        n = max(2, round((length - 2 * mid) / pitch))
        for i in range(n + 1):
            t = mid + (length - 1 - 2 * mid) * i / n
            for c in to_uv(t):
                _hex_bolt(img, c, r, bolt, rng.uniform(0, math.pi), s)
                ctx.rust_sources.append((c[0], c[1] + r, r))
    # A few stencilled/plated texts between bolts on the top and bottom bands.
    texts = (
        "ROV PANEL",
        "LIFT POINT",
        "SUBSEA CONTROL",
        "DO NOT STEP",
        "PANEL ID",
        "ISO 13628-8",
        "SWL 2 T",
        "MADE IN NORWAY",
    )
    n = max(2, round((w - 2 * mid) / pitch))
    step = (w - 1 - 2 * mid) / n
    for v in (0.0, h - band):
        for i in rng.choice(n, size=min(n, 3), replace=False):
            u_a = mid + step * i + 2.2 * r
            u_b = mid + step * (i + 1) - 2.2 * r
            text = texts[rng.integers(len(texts))]
            if rng.random() < 0.5:
                text = f"{text} {_tag(rng)}"
            box = (u_a, v + 0.22 * band, u_b, v + 0.78 * band)
            if rng.random() < 0.5:
                _fill_rect(img, box, _WHITE)
                _text_fit(
                    img,
                    text,
                    (u_a + 2 * s, box[1] + 2 * s, u_b - 2 * s, box[3] - 2 * s),
                    _BLACK,
                    _font(rng),
                )
            else:
                _text_fit(img, text, box, _ink_for(frame), _font(rng))


def _plate_paint(base: Color, rng: np.random.Generator) -> tuple[Color, str]:
    r = rng.random()
    if r < 0.45:
        return _shade(base, rng.uniform(0.86, 1.12)), "paint"
    if r < 0.65:
        return _c(np.array(_STEEL) * rng.uniform(0.95, 1.1)), "steel"
    if r < 0.8:
        return _c(np.array((62, 66, 70)) * rng.uniform(0.8, 1.2)), "dark"
    other = (96, 116, 136) if _lum(base) > 140 and base[2] < 100 else (226, 176, 34)
    return _shade(other, rng.uniform(0.9, 1.08)), "contrast"


def _draw_plate(img: np.ndarray, rect: Box, paint: Color, style: str, ctx: _Ctx) -> None:
    rng, s = ctx.rng, ctx.s
    u0, v0, u1, v1 = rect
    _fill_rect(img, (u0 + 3 * s, v0 + 4 * s, u1 + 3 * s, v1 + 4 * s), (30, 30, 32))
    _fill_rect(img, rect, paint)
    if style == "steel":
        iu0, iv0, iu1, iv1 = _ibox(img, rect)
        hh, ww = iv1 - iv0, iu1 - iu0
        brushed = _noise(rng, hh, ww, 3 * s, aspect=1 / 40)  # long horizontal brush marks
        roi = img[iv0:iv1, iu0:iu1].astype(np.float32)
        roi += (6.0 * brushed)[..., None]
        img[iv0:iv1, iu0:iu1] = np.clip(roi, 0, 255).astype(np.uint8)
    _bevel_rect(img, rect, paint, 1.6 * s)
    if rng.random() < 0.35:
        inset = 12 * s
        cv2.rectangle(
            img,
            (round(u0 + inset), round(v0 + inset)),
            (round(u1 - inset), round(v1 - inset)),
            _ink_for(paint),
            _th(0.8 * s),
            _AA,
        )
    r = 4.2 * s
    inset = 8 * s
    for uu in (u0 + inset, u1 - inset):
        for vv in (v0 + inset, v1 - inset):
            _screw(img, (uu, vv), r, rng)
            ctx.rust_sources.append((uu, vv + r, r))
    for a0, a1, fixed, along_u in (
        (u0, u1, v0, True),
        (u0, u1, v1, True),
        (v0, v1, u0, False),
        (v0, v1, u1, False),
    ):
        n = int((a1 - a0) / (260 * s))
        for i in range(1, n + 1):
            t = a0 + (a1 - a0) * i / (n + 1)
            off = inset if fixed in (v0, u0) else -inset
            c = (t, fixed + off) if along_u else (fixed + off, t)
            _screw(img, c, r, rng)


def _plan_plate(
    rect: Box, keepout: list[Box], rng: np.random.Generator, s: float
) -> tuple[list[tuple[str, Box]], list[tuple[float, float]]]:
    """Place elements on a sub-plate by rejection sampling.

    Returns:
        The elements as ``(kind, box)`` (px), and the points flow lines may connect (px).
    """
    inner = (rect[0] + 18 * s, rect[1] + 18 * s, rect[2] - 18 * s, rect[3] - 18 * s)
    iw, ih = inner[2] - inner[0], inner[3] - inner[1]
    items: list[tuple[str, Box]] = []
    ports: list[tuple[float, float]] = []
    if iw <= 10 * s or ih <= 10 * s:
        return items, ports
    placed: list[Box] = []
    if ih > 120 * s and rng.random() < 0.3:
        # A hazard-striped band across the plate, top or bottom.
        bh = rng.uniform(18, 30) * s
        v0 = inner[1] if rng.random() < 0.5 else inner[3] - bh
        box = (inner[0], v0, inner[2], v0 + bh)
        if not _overlaps(box, keepout, 4 * s):
            placed.append(box)
            items.append(("hazard", box))
    for small, n_try, mix in ((False, 90, _MAIN_MIX), (True, 160, _FILL_MIX)):
        kinds = tuple(mix)
        p = np.array([mix[k] for k in kinds], dtype=np.float64)
        p /= p.sum()
        for _ in range(n_try):
            kind = kinds[rng.choice(len(kinds), p=p)]
            bw, bh = (v * s for v in _item_size_mm(kind, rng, small))
            if bw > iw or bh > ih:
                continue
            u0 = inner[0] + rng.uniform(0, iw - bw)
            v0 = inner[1] + rng.uniform(0, ih - bh)
            box = (u0, v0, u0 + bw, v0 + bh)
            gap = (4 if small else 7) * s
            if _overlaps(box, placed, gap) or _overlaps(box, keepout, 4 * s):
                continue
            placed.append(box)
            items.append((kind, box))
            if kind in _PORTS:
                ports.append((u0 + bw / 2, v0 + 0.4 * bh))
    return items, ports


def _route(a: tuple[float, float], b: tuple[float, float], horiz_first: bool) -> np.ndarray:
    corner = (b[0], a[1]) if horiz_first else (a[0], b[1])
    return np.array([a, corner, b])


def _draw_flow(img: np.ndarray, pts: np.ndarray, col: Color, ctx: _Ctx) -> None:
    s = ctx.s
    t = ctx.rng.uniform(1.8, 3.2) * s
    _polyline(img, pts, col, t)
    seg = np.diff(pts, axis=0)
    lens = np.linalg.norm(seg, axis=1)
    k = int(np.argmax(lens))
    if lens[k] > 40 * s:
        d = seg[k] / lens[k]
        nrm = np.array([-d[1], d[0]])
        m = pts[k] + 0.5 * seg[k]
        a = 5 * s
        _poly(img, [m + 1.5 * a * d, m - a * d + a * nrm, m - a * d - a * nrm], col)
    if ctx.rng.random() < 0.5:
        _circle(img, tuple(pts[1]), 1.3 * t, col)


# --------------------------------------------------------------------------------------------
# Interface decorations


def _mark_geometry(mark: PanelMark, spec: PanelTextureSpec, s: float) -> dict[str, object]:
    c = panel_xy_to_px(spec, np.array(mark.center_m)) - 0.5
    r = mark.radius_m * 1000.0 * s
    ring_w = min(max(0.3 * r, 8 * s), 20 * s)
    r_in = r + 2 * s
    r_out = r_in + ring_w
    return {"c": (float(c[0]), float(c[1])), "r": r, "r_in": r_in, "r_out": r_out}


def _mark_boxes(mark: PanelMark, g: dict[str, object], img_h: int, s: float) -> dict[str, Box]:
    cu, cv = g["c"]
    r_out = g["r_out"]
    plate_w = min(max(1.6 * r_out, 70 * s), 200 * s)
    plate_h = 24 * s
    below = cv + r_out + 6 * s + plate_h < img_h
    if below:
        id_box = (
            cu - plate_w / 2,
            cv + r_out + 6 * s,
            cu + plate_w / 2,
            cv + r_out + 6 * s + plate_h,
        )
    else:
        id_box = (
            cu - plate_w / 2,
            cv - r_out - 6 * s - plate_h,
            cu + plate_w / 2,
            cv - r_out - 6 * s,
        )
    boxes = {"ring": (cu - r_out, cv - r_out, cu + r_out, cv + r_out), "id": id_box}
    if mark.kind is MarkKind.VALVE:
        ra = r_out + 10 * s
        boxes["arc"] = (cu - ra - 45 * s, cv - ra - 16 * s, cu + ra + 45 * s, cv)
    else:
        side_w = 48 * s
        boxes["hs"] = (
            cu - max(0.9 * r_out, 40 * s),
            cv - r_out - 30 * s,
            cu + max(0.9 * r_out, 40 * s),
            cv - r_out - 6 * s,
        )
        boxes["left"] = (cu - r_out - 6 * s - side_w, cv - 9 * s, cu - r_out - 6 * s, cv + 9 * s)
        boxes["right"] = (cu + r_out + 6 * s, cv - 9 * s, cu + r_out + 6 * s + side_w, cv + 9 * s)
    return boxes


def _draw_mark(img: np.ndarray, mark: PanelMark, spec: PanelTextureSpec, ctx: _Ctx) -> None:
    rng, s = ctx.rng, ctx.s
    g = _mark_geometry(mark, spec, s)
    boxes = _mark_boxes(mark, g, img.shape[0], s)
    c, r, r_in, r_out = g["c"], g["r"], g["r_in"], g["r_out"]
    ring = MARK_RING_RGB[mark.kind]
    _circle(img, (c[0] + 2 * s, c[1] + 3 * s), r_out + 1.5 * s, (30, 30, 30))
    _circle(img, c, r_out + 1.2 * s, _BLACK)
    _circle(img, c, r_out, ring)
    _circle(img, c, r_in, _BLACK)
    # Plain mounting face: the 3-D interface model sits here.
    _circle(img, c, r, (112, 114, 118))
    for k in range(4):  # white index ticks on the ring at 0/90/180/270 degrees
        a = k * math.pi / 2
        p0 = (c[0] + (r_in + 1.5 * s) * math.cos(a), c[1] + (r_in + 1.5 * s) * math.sin(a))
        p1 = (c[0] + (r_out - 1.5 * s) * math.cos(a), c[1] + (r_out - 1.5 * s) * math.sin(a))
        _line(img, p0, p1, _WHITE, 1.5 * s)
    id_box = boxes["id"]
    bg, ink = (_WHITE, _BLACK) if mark.kind is MarkKind.HOT_STAB else (_BLACK, _WHITE)
    _fill_rect(
        img,
        (id_box[0] + 1.5 * s, id_box[1] + 2 * s, id_box[2] + 1.5 * s, id_box[3] + 2 * s),
        (30, 30, 30),
    )
    _fill_rect(img, id_box, bg)
    _bevel_rect(img, id_box, bg, 0.6 * s)
    _text_fit(
        img,
        mark.name,
        (id_box[0] + 4 * s, id_box[1] + 3 * s, id_box[2] - 4 * s, id_box[3] - 3 * s),
        ink,
        cv2.FONT_HERSHEY_DUPLEX,
        0.12,
    )
    if mark.kind is MarkKind.VALVE:
        ra = r_out + 10 * s
        arc_col = _WHITE if rng.random() < 0.5 else _BLACK
        _arc(img, (c[0] + 0.8 * s, c[1] + 1.2 * s), ra, 225, 315, (30, 30, 30), 3 * s)
        _arc(img, c, ra, 225, 315, arc_col, 3 * s)
        for a_deg, sgn in ((225.0, -1.0), (315.0, 1.0)):
            a = math.radians(a_deg)
            p = np.array([c[0] + ra * math.cos(a), c[1] + ra * math.sin(a)])
            tangent = sgn * np.array([-math.sin(a), math.cos(a)])  # direction of travel
            nrm = np.array([math.cos(a), math.sin(a)])
            hl = 9 * s
            _poly(img, [p + hl * tangent, p + 0.6 * hl * nrm, p - 0.6 * hl * nrm], arc_col)
        # Valves open anticlockwise (left end) and close clockwise (right end).
        lu = c[0] - ra * math.cos(math.radians(45))
        lv = c[1] - ra * math.sin(math.radians(45))
        _text_fit(
            img,
            "OPEN",
            (lu - 44 * s, lv - 14 * s, lu - 4 * s, lv - 1 * s),
            arc_col,
            cv2.FONT_HERSHEY_SIMPLEX,
            0.12,
            align="right",
        )
        ru = c[0] + ra * math.cos(math.radians(45))
        _text_fit(
            img,
            "CLOSE",
            (ru + 4 * s, lv - 14 * s, ru + 44 * s, lv - 1 * s),
            arc_col,
            cv2.FONT_HERSHEY_SIMPLEX,
            0.12,
            align="left",
        )
        _text_fit(
            img,
            "90",
            (c[0] - 8 * s, c[1] - ra - 15 * s, c[0] + 8 * s, c[1] - ra - 4 * s),
            arc_col,
            cv2.FONT_HERSHEY_SIMPLEX,
            0.1,
        )
    else:
        hs = boxes["hs"]
        _fill_rect(
            img, (hs[0] + 1.5 * s, hs[1] + 2 * s, hs[2] + 1.5 * s, hs[3] + 2 * s), (30, 30, 30)
        )
        _fill_rect(img, hs, (200, 32, 28))
        _bevel_rect(img, hs, (200, 32, 28), 0.6 * s)
        _text_fit(
            img,
            "HOT STAB",
            (hs[0] + 4 * s, hs[1] + 4 * s, hs[2] - 4 * s, hs[3] - 4 * s),
            _WHITE,
            cv2.FONT_HERSHEY_DUPLEX,
            0.12,
        )
        bar, psi = ((207, 3000), (345, 5000), (690, 10000))[rng.integers(3)]
        for key, text in (("left", f"WP {bar} BAR"), ("right", f"{psi} PSI")):
            b = boxes[key]
            _fill_rect(img, b, _WHITE)
            _bevel_rect(img, b, _WHITE, 0.5 * s)
            _text_fit(
                img,
                text,
                (b[0] + 2 * s, b[1] + 3 * s, b[2] - 2 * s, b[3] - 3 * s),
                _BLACK,
                cv2.FONT_HERSHEY_SIMPLEX,
            )


# --------------------------------------------------------------------------------------------
# Weathering


def _scratches(img: np.ndarray, rng: np.random.Generator, s: float, grime: float) -> None:
    h, w = img.shape[:2]
    for _ in range(round(180 * grime * (h * w) / (2400 * 1600 / 4.0) / 4)):
        p = np.array([rng.uniform(0, w), rng.uniform(0, h)])
        a = rng.uniform(0, math.pi)
        length = rng.lognormal(math.log(35.0), 0.6) * s
        n = 4
        pts = [p]
        for _k in range(n):
            a += rng.normal(0, 0.15)
            pts.append(pts[-1] + length / n * np.array([math.cos(a), math.sin(a)]))
        col = _c(np.array((188, 188, 182)) * rng.uniform(0.8, 1.1))
        if rng.random() < 0.15:
            col = (50, 46, 42)
        _polyline(img, pts, col, 1 if rng.random() < 0.8 else 2)


def _weather(
    img: np.ndarray,
    rng: np.random.Generator,
    s: float,
    grime: float,
    sources: list[tuple[float, float, float]],
) -> np.ndarray:
    """Paint mottling, dirt, rust streaks and grain, in float; returns a new uint8 image."""
    h, w = img.shape[:2]
    f = img.astype(np.float32)
    mott = (
        1.0
        + 0.045 * _noise(rng, h, w, 250 * s)
        + 0.03 * _noise(rng, h, w, 60 * s)
        + 0.015 * _noise(rng, h, w, 12 * s)
    )
    if grime > 0:
        dirt = (
            0.55 * _noise(rng, h, w, 160 * s)
            + 0.3 * _noise(rng, h, w, 35 * s)
            + 0.15 * _noise(rng, h, w, 7 * s)
        )
        ramp = np.linspace(-0.45, 0.55, h, dtype=np.float32)[:, None]  # dirtier lower down
        d = np.clip(0.3 + 0.3 * dirt + ramp, 0.0, 1.0)
        a = (grime * 0.5) * d * d
        f *= (mott * (1.0 - a))[..., None]
        f += a[..., None] * np.array((78, 72, 52), np.float32)  # brown-green silt
        # Rust: tapered streaks running down from bolts, screws and edges.
        mask = np.zeros((h, w), np.float32)
        n_src = len(sources)
        picked = [sources[i] for i in np.nonzero(rng.random(n_src) < 0.12 + 0.35 * grime)[0]]
        for _ in range(round(25 * grime)):
            picked.append((rng.uniform(0, w), rng.uniform(0, h), rng.uniform(2, 6) * s))
        for u, v, size in picked:
            length = rng.lognormal(math.log(60.0), 0.7) * s * (0.4 + 0.6 * grime)
            width = max(2.0 * s, size * rng.uniform(0.6, 1.6))
            drift = rng.normal(0, 0.04) * length
            strength = rng.uniform(0.4, 1.0)
            n_seg = 6
            for i in range(n_seg):
                t0, t1 = i / n_seg, (i + 1) / n_seg
                w0, w1 = width * (1 - 0.6 * t0), width * (1 - 0.6 * t1)
                val = strength * (1 - t0) ** 1.5
                pts = [
                    (u + drift * t0 - w0 / 2, v + length * t0),
                    (u + drift * t0 + w0 / 2, v + length * t0),
                    (u + drift * t1 + w1 / 2, v + length * t1),
                    (u + drift * t1 - w1 / 2, v + length * t1),
                ]
                cv2.fillConvexPoly(mask, np.round(pts).astype(np.int32), float(val))
            if rng.random() < 0.5:
                cv2.circle(
                    mask,
                    (round(u), round(v - size)),
                    round(1.2 * size + s),
                    float(0.8 * strength),
                    -1,
                )
        mask = cv2.GaussianBlur(mask, (0, 0), sigmaX=1.0 * s, sigmaY=2.5 * s)
        streak = np.clip(0.55 + 0.45 * _noise(rng, h, w, 2.5 * s, aspect=14.0), 0.0, 1.0)
        alpha = np.clip(mask * streak, 0.0, 1.0) * (0.9 * min(1.0, 0.3 + grime))
        tone = np.clip(0.5 + 0.35 * _noise(rng, h, w, 20 * s), 0.0, 1.0)[..., None]
        rust = (1 - tone) * np.array((92, 44, 22), np.float32) + tone * np.array(
            (176, 92, 36), np.float32
        )
        f += alpha[..., None] * (rust - f)
    else:
        f *= mott[..., None]
    f += rng.standard_normal((h, w), dtype=np.float32)[..., None] * 2.5  # paint/sensor grain
    return np.clip(f + 0.5, 0, 255).astype(np.uint8)


def _marine_growth(img: np.ndarray, rng: np.random.Generator, s: float, grime: float) -> None:
    """Calcareous and algal speckle, denser near the bottom, plus a few small colonies."""
    h, w = img.shape[:2]
    area_m2 = (h / s / 1000.0) * (w / s / 1000.0)
    cols = np.array(
        [(222, 216, 196), (200, 196, 170), (96, 108, 62), (70, 56, 40), (150, 140, 110)]
    )
    n = round(grime * area_m2 * 2800)
    us = rng.uniform(0, w, n)
    vs = h * rng.uniform(0.0, 1.0, n) ** (1 / 3)  # density grows downward (as v^2)
    rs = np.clip(rng.lognormal(math.log(0.8), 0.5, n), 0.3, 4.0) * s
    ks = rng.integers(len(cols), size=n)
    shade = rng.uniform(0.8, 1.1, n)
    for u, v, r, k, sh in zip(us, vs, rs, ks, shade, strict=True):
        _circle(img, (u, v), r, _c(cols[k] * sh))
    for _ in range(round(12 * grime * area_m2)):
        cu, cv = rng.uniform(0, w), h * math.sqrt(rng.uniform(0.2, 1.0))
        spread = rng.uniform(8, 30) * s
        for _k in range(int(rng.integers(15, 50))):
            u, v = cu + rng.normal(0, spread), cv + rng.normal(0, spread * 0.7)
            r = rng.uniform(0.8, 3.5) * s
            _circle(img, (u, v), r, _c(cols[0] * rng.uniform(0.8, 1.0)))
            if r > 1.8 * s:  # barnacle-like: dark opening in the middle
                _circle(img, (u, v), 0.35 * r, (60, 55, 45))


# --------------------------------------------------------------------------------------------
# Public entry points


def make_panel_texture(spec: PanelTextureSpec) -> np.ndarray:
    """Draw the panel face texture described by ``spec``.

    The result is deterministic: equal specs give byte-identical arrays. Layout, weathering and
    marine growth use separate random streams seeded from ``spec.seed``, so changing ``grime``
    does not move the panel's elements.

    Image convention: row 0 is the TOP edge of the panel (panel y = +height/2), column 0 its
    LEFT edge (panel x = -width/2), seen from the front (the side the ROV sees); pixel
    ``(col, row) = ((x / width + 0.5) * W, (0.5 - y / height) * H)``. See
    :func:`panel_xy_to_px`. Text reads correctly in the stored image.

    Args:
        spec: Panel size, resolution, seed, interfaces to decorate and amount of grime.

    Returns:
        RGB image, shape ``(H, W, 3) = (*spec.shape_px, 3)``, dtype uint8.
    """
    if not isinstance(spec, PanelTextureSpec):
        raise TextureError(f"spec must be a PanelTextureSpec, got {type(spec).__name__}")
    h, w = spec.shape_px
    s = w / (spec.width_m * 1000.0)  # exact px/mm of the rounded image
    layout_rng = np.random.default_rng([spec.seed, 1])
    ctx = _Ctx(s=s, rng=layout_rng, rust_sources=[])
    base = _BASE_PAINTS[layout_rng.integers(len(_BASE_PAINTS))]
    if spec.style is TextureStyle.PLAIN:
        return _plain_face(spec, s, ctx)
    img = np.empty((h, w, 3), np.uint8)
    img[:] = base
    band = 40 * s
    _draw_frame(img, base, band, ctx)

    keepout: list[Box] = []
    for mark in spec.marks:
        g = _mark_geometry(mark, spec, s)
        keepout.extend(_mark_boxes(mark, g, h, s).values())

    rects: list[Box] = []
    margin = band + layout_rng.uniform(10, 22) * s
    _split_plates((margin, margin, w - margin, h - margin), layout_rng, s, 0, rects)
    plates = [(rect, *_plate_paint(base, layout_rng)) for rect in rects]
    for rect, paint, style in plates:
        _draw_plate(img, rect, paint, style, ctx)

    # Plan every plate's elements first, so flow lines can be drawn underneath them.
    planned: list[tuple[str, Box, Color]] = []
    plate_ports: list[list[tuple[float, float]]] = []
    for rect, paint, _style in plates:
        items, ports = _plan_plate(rect, keepout, layout_rng, s)
        planned.extend((kind, box, paint) for kind, box in items)
        plate_ports.append(ports)

    for (_rect, paint, _style), ports in zip(plates, plate_ports, strict=True):
        if len(ports) < 2:
            continue
        order = layout_rng.permutation(len(ports))
        col = _ink_for(paint) if layout_rng.random() < 0.7 else (28, 70, 150)
        for a, b in itertools.pairwise(order):
            if layout_rng.random() < 0.8:
                route = _route(ports[a], ports[b], bool(layout_rng.random() < 0.5))
                _draw_flow(img, route, col, ctx)
    all_ports = [p for ports in plate_ports for p in ports]
    for mark in spec.marks:
        if not all_ports:
            break
        c = _mark_geometry(mark, spec, s)["c"]
        k = int(np.argmin([math.dist(c, p) for p in all_ports]))
        _draw_flow(img, _route(c, all_ports[k], bool(layout_rng.random() < 0.5)), _BLACK, ctx)

    for kind, box, paint in planned:
        _ITEM_DRAW[kind](img, box, paint, ctx)
    for mark in spec.marks:
        _draw_mark(img, mark, spec, ctx)

    return _wear(img, spec, s, ctx)


FOULING_FACTOR = 4.0
"""Marine growth on a fouled face, as a multiple of a rich face's at the same grime."""


def _wear(img: np.ndarray, spec: PanelTextureSpec, s: float, ctx: _Ctx) -> np.ndarray:
    """Scratches, weathering and marine growth (heavier on a fouled face)."""
    wear_rng = np.random.default_rng([spec.seed, 2])
    _scratches(img, wear_rng, s, spec.grime)
    img = _weather(img, wear_rng, s, spec.grime, ctx.rust_sources)
    growth = spec.grime * (FOULING_FACTOR if spec.style is TextureStyle.FOULED else 1.0)
    _marine_growth(img, np.random.default_rng([spec.seed, 3]), s, growth)
    return img


PLAIN_YELLOW: Color = (214, 170, 40)
"""The flat coat of a plain face."""


def _plain_face(spec: PanelTextureSpec, s: float, ctx: _Ctx) -> np.ndarray:
    """A plain painted face: yellow, its frame and bolts, a few stencilled labels, the marks."""
    h, w = spec.shape_px
    rng = ctx.rng
    img = np.empty((h, w, 3), np.uint8)
    img[:] = _shade(PLAIN_YELLOW, rng.uniform(0.9, 1.05))
    band = 40 * s
    _draw_frame(img, PLAIN_YELLOW, band, ctx)
    keepout: list[Box] = []
    for mark in spec.marks:
        keepout.extend(_mark_boxes(mark, _mark_geometry(mark, spec, s), h, s).values())
    placed: list[Box] = []
    for _ in range(int(rng.integers(3, 7))):
        for _try in range(30):
            bw, bh = rng.uniform(120, 260) * s, rng.uniform(28, 50) * s
            u, v = rng.uniform(band + 20 * s, w - band - 20 * s - bw), rng.uniform(
                band + 20 * s, h - band - 20 * s - bh)  # fmt: skip
            box = (u, v, u + bw, v + bh)
            if not _overlaps(box, keepout + placed, 15 * s):
                _ITEM_DRAW["stencil"](img, box, PLAIN_YELLOW, ctx)
                placed.append(box)
                break
    for mark in spec.marks:
        _draw_mark(img, mark, spec, ctx)
    return _wear(img, spec, s, ctx)


def texture_cache_path(spec: PanelTextureSpec, cache_dir: Path) -> Path:
    """Path of the cached PNG of ``spec``: ``cache_dir / "panel_<hash>.png"``.

    The hash covers every spec field and :data:`TEXTURE_VERSION`, so any change rebuilds.

    Args:
        spec: The texture's spec.
        cache_dir: Directory holding cached textures.

    Returns:
        The path (the file need not exist).
    """
    if not isinstance(spec, PanelTextureSpec):
        raise TextureError(f"spec must be a PanelTextureSpec, got {type(spec).__name__}")
    fields = dataclasses.asdict(spec)
    if spec.style is TextureStyle.RICH:  # names of the textures before styles stay as they were
        del fields["style"]
    payload = json.dumps(
        {"version": TEXTURE_VERSION, "spec": fields},
        sort_keys=True,
        default=lambda o: o.value if isinstance(o, enum.Enum) else str(o),
    )
    digest = hashlib.sha256(payload.encode()).hexdigest()[:20]
    return Path(cache_dir) / f"panel_{digest}.png"


def ensure_texture_png(spec: PanelTextureSpec, cache_dir: Path) -> Path:
    """Make sure the PNG of ``spec`` exists in ``cache_dir`` and return its path.

    An existing file is reused untouched. Otherwise the texture is drawn and written to a
    temporary file in ``cache_dir`` that is then renamed into place, so concurrent readers never
    see a partial PNG.

    Args:
        spec: The texture's spec.
        cache_dir: Directory for cached textures; created if missing.

    Returns:
        Path of the PNG (RGB image stored the usual PNG way; ``cv2.imread`` gives BGR).
    """
    path = texture_cache_path(spec, cache_dir)
    if path.is_file():
        return path
    rgb = make_panel_texture(spec)
    ok, buf = cv2.imencode(".png", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
    if not ok:
        raise TA40Error(f"could not encode the panel texture as PNG for {path}")
    return write_atomic(path, lambda p: p.write_bytes(buf.tobytes()))
