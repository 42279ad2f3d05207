"""The panel layout: the bolted frame, the sub-plates and their paints and screws, the placement
of elements on each plate, and the flow lines between them."""

from __future__ import annotations

import math

import cv2
import numpy as np

from ta40_task.panel.texture.draw import (
    _AA,
    _BLACK,
    _STEEL,
    _WHITE,
    Box,
    Color,
    _bevel_rect,
    _c,
    _circle,
    _Ctx,
    _fill_rect,
    _hex_bolt,
    _ibox,
    _ink_for,
    _lum,
    _noise,
    _poly,
    _polyline,
    _screw,
    _shade,
    _text_fit,
    _th,
)
from ta40_task.panel.texture.items import (
    _FILL_MIX,
    _MAIN_MIX,
    _PORTS,
    _font,
    _item_size_mm,
    _overlaps,
    _tag,
)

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
