"""Wear of the panel face: scratches, paint mottling, dirt, rust streaks, grain and marine
growth, each from its own random stream."""

from __future__ import annotations

import math

import cv2
import numpy as np

from ta40_task.panel.texture.draw import (
    _c,
    _circle,
    _Ctx,
    _noise,
    _polyline,
)
from ta40_task.panel.texture.spec import (
    PanelTextureSpec,
    TextureStyle,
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
