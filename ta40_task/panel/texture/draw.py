"""Drawing primitives of the panel texture: colours, fixed-point OpenCV shapes, bevels, fitted
text, bolts and screws, value noise, and the drawing state the painters share."""

from __future__ import annotations

import dataclasses
import math

import cv2
import numpy as np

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
# Drawing state


@dataclasses.dataclass
class _Ctx:
    """Drawing state shared by the element painters (mutable, internal)."""

    s: float  # px per mm
    rng: np.random.Generator
    rust_sources: list[tuple[float, float, float]]  # (u, v, size) px, where rust may run from
