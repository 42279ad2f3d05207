"""What determines a panel texture: its spec, its interface marks, the limits on both, and the
mapping between panel-face metres and texture pixels (see the package docstring for the image
convention)."""

from __future__ import annotations

import dataclasses
import enum
import math

import numpy as np

from ta40_task.errors import TA40Error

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
