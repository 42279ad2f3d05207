"""The panel elements: the words they carry (tags, phrases, stencils, scales) and the painters
of each kind of element (gauges, labels, flanges, knobs, lamps, ...), with their sizes and mix."""

from __future__ import annotations

import math
from collections.abc import Callable

import cv2
import numpy as np

from ta40_task.panel.texture.draw import (
    _AA,
    _BLACK,
    _FONTS,
    _STEEL,
    _WHITE,
    Box,
    Color,
    _arc,
    _bevel_rect,
    _c,
    _circle,
    _Ctx,
    _fill_rect,
    _hex_bolt,
    _ibox,
    _ink_for,
    _line,
    _lum,
    _poly,
    _shade,
    _text_fit,
    _text_rotated,
    _th,
)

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
