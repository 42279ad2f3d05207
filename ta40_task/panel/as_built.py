"""The panel as built: its CAD face texture plus seeded wear (numpy and OpenCV only).

A real panel is not its drawing. Years subsea and a few interventions leave it fouled in
patches, its labels faded, moved or gone, scratched, repainted in another shade, and with a
plate or two replaced. The simulator renders :func:`as_built_texture` of the CAD texture; the
localiser's map is still built from the CAD texture alone, so every difference below is one the
localiser meets as it would on a real site.

What a level of 1 draws on a 1 m^2 face (counts scale with the level and the face's area):

=================  =========  ===================================================================
change             count      what
=================  =========  ===================================================================
``shade``          1          the whole face repainted: per-channel gain within about ±8 %
``plate``          1.2        a rectangle 10-25 cm a side replaced by a new plate: flat paint of
                              another colour, four bolts at its corners
``missing``        6          a label-sized rectangle painted over in the paint around it, a faint
                              outline left
``moved``          4          a label-sized patch moved 5-25 mm, its old place painted over
``faded``          6          a 5-20 cm region with its contrast halved and its tone lightened
``fouling``        5          a soft-edged patch of silt and growth, 2-8 cm in radius
``scratch``        120        a thin bright or dark scratch, 1-8 cm long
=================  =========  ===================================================================

No change comes within :data:`KEEPOUT_MARGIN_M` of an interface's disc: the receptacles stand
out of the face there, and the painted ring around each is part of the interface.

Image convention as in :mod:`ta40_task.panel.texture`: row 0 is the panel's top edge, column 0
its left edge, seen from the front.
"""

from __future__ import annotations

import dataclasses
import enum
import hashlib
import json
import math
from pathlib import Path

import cv2
import numpy as np

from ta40_task.errors import TA40Error
from ta40_task.fileio import write_atomic

__all__ = [
    "AS_BUILT_VERSION",
    "KEEPOUT_MARGIN_M",
    "AsBuiltError",
    "AsBuiltSpec",
    "WearChange",
    "WearKind",
    "as_built_texture",
    "ensure_as_built_png",
]

AS_BUILT_VERSION = 1
"""Version of the wear drawing; part of the as-built texture's cache name."""

KEEPOUT_MARGIN_M = 0.02
"""Clearance kept between any change and an interface's disc, metres."""

_PER_M2_AT_LEVEL_1 = {
    "plate": 1.2,
    "missing": 6.0,
    "moved": 4.0,
    "faded": 6.0,
    "fouling": 5.0,
    "scratch": 120.0,
}
_PLACEMENT_TRIES = 40


class AsBuiltError(TA40Error, ValueError):
    """An as-built spec or its input texture is invalid."""


class WearKind(enum.Enum):
    """One kind of difference between the panel as built and its CAD."""

    SHADE = "shade"
    PLATE = "plate"
    MISSING = "missing"
    MOVED = "moved"
    FADED = "faded"
    FOULING = "fouling"
    SCRATCH = "scratch"


@dataclasses.dataclass(frozen=True)
class AsBuiltSpec:
    """How far the panel as built departs from its CAD.

    Attributes:
        level: Amount of wear in [0, 1]; 0 renders the CAD texture unchanged.
        seed: Non-negative integer seed of every random choice.
    """

    level: float
    seed: int

    def __post_init__(self) -> None:
        if isinstance(self.level, bool) or not isinstance(self.level, (int, float, np.floating)):
            raise AsBuiltError(f"as_built.level must be a number, got {self.level!r}")
        level = float(self.level)
        if not (math.isfinite(level) and 0.0 <= level <= 1.0):
            raise AsBuiltError(f"as_built.level must be in [0, 1], got {self.level!r}")
        object.__setattr__(self, "level", level)
        if isinstance(self.seed, bool) or not isinstance(self.seed, (int, np.integer)):
            raise AsBuiltError(f"as_built.seed must be an integer, got {self.seed!r}")
        if self.seed < 0:
            raise AsBuiltError(f"as_built.seed must be non-negative, got {self.seed!r}")
        object.__setattr__(self, "seed", int(self.seed))


@dataclasses.dataclass(frozen=True)
class WearChange:
    """One change drawn on the face.

    Attributes:
        kind: What changed.
        box_px: ``(u0, v0, u1, v1)``, the texture pixels it touched (columns, rows; end
            exclusive); the whole image for ``shade``.
        moved_px: For ``moved``, the shift ``(du, dv)`` of the patch in pixels; else ``(0, 0)``.
    """

    kind: WearKind
    box_px: tuple[int, int, int, int]
    moved_px: tuple[int, int] = (0, 0)


def as_built_texture(
    cad_rgb: np.ndarray,
    spec: AsBuiltSpec,
    px_per_mm: float,
    keepout_px: np.ndarray,
) -> tuple[np.ndarray, tuple[WearChange, ...]]:
    """The face as built: the CAD texture with seeded wear drawn over it.

    Deterministic: equal inputs give byte-identical outputs.

    Args:
        cad_rgb: The CAD face texture, shape (H, W, 3), uint8 RGB.
        spec: Wear level and seed.
        px_per_mm: The texture's resolution, pixels per millimetre (> 0).
        keepout_px: Interface discs to leave untouched, shape (K, 3): centre column, centre row
            and radius, in texture pixels. The margin :data:`KEEPOUT_MARGIN_M` is added here.

    Returns:
        The as-built texture, shape (H, W, 3), uint8 RGB (a new array), and the changes drawn,
        in drawing order.

    Raises:
        AsBuiltError: If an argument has the wrong shape, type or range.
    """
    img = np.asarray(cad_rgb)
    if img.ndim != 3 or img.shape[2] != 3 or img.dtype != np.uint8:
        raise AsBuiltError(f"cad_rgb must be an (H, W, 3) uint8 image, got {img.dtype} {img.shape}")
    if not isinstance(spec, AsBuiltSpec):
        raise AsBuiltError(f"spec must be an AsBuiltSpec, got {type(spec).__name__}")
    s = float(px_per_mm)
    if not (math.isfinite(s) and s > 0):
        raise AsBuiltError(f"px_per_mm must be a positive number, got {px_per_mm!r}")
    keep = np.asarray(keepout_px, float).reshape(-1, 3).copy()
    keep[:, 2] += KEEPOUT_MARGIN_M * 1000.0 * s
    out = img.copy()
    if spec.level == 0.0:
        return out, ()
    h, w = img.shape[:2]
    area_m2 = (h / s / 1000.0) * (w / s / 1000.0)
    rng = np.random.default_rng([spec.seed, 0xA5B1])
    changes: list[WearChange] = []

    gain = 1.0 + np.clip(rng.normal(0.0, 0.045, 3), -0.08, 0.08) * (0.5 + spec.level)
    f = out.astype(np.float32) * gain.astype(np.float32)
    out = np.clip(f + 0.5, 0, 255).astype(np.uint8)
    changes.append(WearChange(WearKind.SHADE, (0, 0, w, h)))

    def count(kind: str) -> int:
        return int(rng.poisson(_PER_M2_AT_LEVEL_1[kind] * spec.level * area_m2))

    def place(bw: float, bh: float) -> tuple[int, int, int, int] | None:
        for _ in range(_PLACEMENT_TRIES):
            u0 = rng.uniform(0, max(w - bw, 1.0))
            v0 = rng.uniform(0, max(h - bh, 1.0))
            box = (int(u0), int(v0), int(min(w, u0 + bw)), int(min(h, v0 + bh)))
            if _clear_of(box, keep):
                return box
        return None

    for _ in range(count("plate")):
        box = place(rng.uniform(100, 250) * s, rng.uniform(100, 250) * s)
        if box is not None:
            _new_plate(out, box, rng, s)
            changes.append(WearChange(WearKind.PLATE, box))
    for _ in range(count("missing")):
        box = place(rng.uniform(40, 120) * s, rng.uniform(15, 40) * s)
        if box is not None:
            _paint_over(out, box, rng, outline=True)
            changes.append(WearChange(WearKind.MISSING, box))
    for _ in range(count("moved")):
        bw, bh = rng.uniform(40, 120) * s, rng.uniform(20, 50) * s
        dist = rng.uniform(5, 25) * s
        ang = rng.uniform(0, 2 * math.pi)
        du, dv = round(dist * math.cos(ang)), round(dist * math.sin(ang))
        box = place(bw + abs(du), bh + abs(dv))
        if box is None:
            continue
        u0, v0, u1, v1 = box
        src = (u0 + max(0, -du), v0 + max(0, -dv), u1 - max(0, du), v1 - max(0, dv))
        dst = (src[0] + du, src[1] + dv, src[2] + du, src[3] + dv)
        patch = out[src[1] : src[3], src[0] : src[2]].copy()
        _paint_over(out, src, rng, outline=False)
        out[dst[1] : dst[3], dst[0] : dst[2]] = patch
        changes.append(WearChange(WearKind.MOVED, box, (du, dv)))
    for _ in range(count("faded")):
        box = place(rng.uniform(50, 200) * s, rng.uniform(50, 200) * s)
        if box is not None:
            _fade(out, box, rng)
            changes.append(WearChange(WearKind.FADED, box))
    for _ in range(count("fouling")):
        r = rng.uniform(20, 80) * s
        box = place(2 * r, 2 * r)
        if box is not None:
            _foul(out, box, rng, s)
            changes.append(WearChange(WearKind.FOULING, box))
    for _ in range(count("scratch")):
        length = rng.uniform(10, 80) * s
        box = place(length, length)
        if box is not None:
            _scratch(out, box, rng)
            changes.append(WearChange(WearKind.SCRATCH, box))
    return out, tuple(changes)


def _clear_of(box: tuple[int, int, int, int], keep: np.ndarray) -> bool:
    """True if the box stays out of every disc ``(u, v, r)`` of ``keep``, shape (K, 3)."""
    if keep.size == 0:
        return True
    u0, v0, u1, v1 = box
    nu = np.clip(keep[:, 0], u0, u1)
    nv = np.clip(keep[:, 1], v0, v1)
    return bool(np.all(np.hypot(keep[:, 0] - nu, keep[:, 1] - nv) > keep[:, 2]))


def _ring_median(img: np.ndarray, box: tuple[int, int, int, int]) -> np.ndarray:
    """Median colour of a 3 px band just outside the box, shape (3,), float32."""
    u0, v0, u1, v1 = box
    h, w = img.shape[:2]
    a, b = max(0, u0 - 3), min(w, u1 + 3)
    c, d = max(0, v0 - 3), min(h, v1 + 3)
    band = np.concatenate(
        [img[c:v0, a:b].reshape(-1, 3), img[v1:d, a:b].reshape(-1, 3),
         img[v0:v1, a:u0].reshape(-1, 3), img[v0:v1, u1:b].reshape(-1, 3)]
    )  # fmt: skip
    if band.size == 0:
        band = img[v0:v1, u0:u1].reshape(-1, 3)
    return np.median(band, axis=0).astype(np.float32)


def _paint_over(
    img: np.ndarray, box: tuple[int, int, int, int], rng: np.random.Generator, outline: bool
) -> None:
    u0, v0, u1, v1 = box
    if u1 <= u0 or v1 <= v0:
        return
    col = _ring_median(img, box) * np.float32(rng.uniform(0.95, 1.05))
    hh, ww = v1 - v0, u1 - u0
    grain = rng.standard_normal((hh, ww), dtype=np.float32)[..., None] * 2.0
    img[v0:v1, u0:u1] = np.clip(col + grain + 0.5, 0, 255).astype(np.uint8)
    if outline:
        dark = tuple(int(c) for c in np.clip(col * 0.85, 0, 255))
        cv2.rectangle(img, (u0, v0), (u1 - 1, v1 - 1), dark, 1)


def _fade(img: np.ndarray, box: tuple[int, int, int, int], rng: np.random.Generator) -> None:
    u0, v0, u1, v1 = box
    region = img[v0:v1, u0:u1].astype(np.float32)
    if region.size == 0:
        return
    mean = region.reshape(-1, 3).mean(axis=0)
    keep = rng.uniform(0.4, 0.6)
    lighter = rng.uniform(8.0, 25.0)
    # Soft edges: full effect inside, none at the border.
    hh, ww = region.shape[:2]
    ramp = np.minimum(
        np.minimum(np.arange(hh)[:, None] + 1, hh - np.arange(hh)[:, None]),
        np.minimum(np.arange(ww)[None, :] + 1, ww - np.arange(ww)[None, :]),
    ).astype(np.float32)
    a = np.clip(ramp / max(3.0, 0.15 * min(hh, ww)), 0.0, 1.0)[..., None]
    faded = mean + (region - mean) * keep + lighter
    img[v0:v1, u0:u1] = np.clip(region + a * (faded - region) + 0.5, 0, 255).astype(np.uint8)


def _new_plate(
    img: np.ndarray, box: tuple[int, int, int, int], rng: np.random.Generator, s: float
) -> None:
    u0, v0, u1, v1 = box
    hh, ww = v1 - v0, u1 - u0
    if hh < 4 or ww < 4:
        return
    paint = rng.uniform(40, 220, 3).astype(np.float32)
    low = cv2.resize(rng.standard_normal((4, 4), dtype=np.float32), (ww, hh),
                     interpolation=cv2.INTER_CUBIC)  # fmt: skip
    f = paint * (1.0 + 0.04 * low[..., None])
    f += rng.standard_normal((hh, ww), dtype=np.float32)[..., None] * 2.0
    img[v0:v1, u0:u1] = np.clip(f + 0.5, 0, 255).astype(np.uint8)
    edge = tuple(int(c) for c in np.clip(paint * 0.6, 0, 255))
    cv2.rectangle(img, (u0, v0), (u1 - 1, v1 - 1), edge, max(1, round(1.5 * s)))
    inset, r = round(12 * s), max(2, round(5 * s))
    for u, v in ((u0 + inset, v0 + inset), (u1 - inset, v0 + inset),
                 (u0 + inset, v1 - inset), (u1 - inset, v1 - inset)):  # fmt: skip
        cv2.circle(img, (u, v), r, (150, 150, 146), -1, cv2.LINE_AA)
        cv2.circle(img, (u, v), r, (60, 58, 54), 1, cv2.LINE_AA)


def _foul(
    img: np.ndarray, box: tuple[int, int, int, int], rng: np.random.Generator, s: float
) -> None:
    u0, v0, u1, v1 = box
    hh, ww = v1 - v0, u1 - u0
    if hh < 4 or ww < 4:
        return
    yy, xx = np.mgrid[0:hh, 0:ww].astype(np.float32)
    rr = np.hypot((xx - ww / 2) / (ww / 2), (yy - hh / 2) / (hh / 2))
    lumps = cv2.resize(rng.standard_normal((6, 6), dtype=np.float32), (ww, hh),
                       interpolation=cv2.INTER_CUBIC)  # fmt: skip
    a = np.clip((1.0 - rr + 0.25 * lumps) * 2.5, 0.0, 1.0) * rng.uniform(0.6, 0.95)
    silt = np.array(rng.choice([(78, 72, 52), (96, 108, 62), (150, 140, 110)]), np.float32)
    region = img[v0:v1, u0:u1].astype(np.float32)
    fine = rng.standard_normal((hh, ww), dtype=np.float32)[..., None] * 10.0
    region += a[..., None] * (silt + fine - region)
    img[v0:v1, u0:u1] = np.clip(region + 0.5, 0, 255).astype(np.uint8)
    for _ in range(int(rng.integers(5, 30))):  # barnacle-like specks inside the patch
        u, v = rng.uniform(0, ww), rng.uniform(0, hh)
        if rr[int(v), int(u)] < 0.8:
            rad = max(1, round(rng.uniform(0.8, 3.0) * s))
            cv2.circle(img, (u0 + int(u), v0 + int(v)), rad, (222, 216, 196), -1)


def _scratch(img: np.ndarray, box: tuple[int, int, int, int], rng: np.random.Generator) -> None:
    u0, v0, u1, v1 = box
    p = np.array([(u0 + u1) / 2, (v0 + v1) / 2])  # from the centre, so it stays in the box
    ang = rng.uniform(0, 2 * math.pi)
    length = min(u1 - u0, v1 - v0) / 2 - 1
    pts = [p]
    for _k in range(4):
        ang += rng.normal(0, 0.15)
        pts.append(pts[-1] + length / 4 * np.array([math.cos(ang), math.sin(ang)]))
    col = (196, 196, 190) if rng.random() < 0.8 else (48, 44, 40)
    poly = np.round(np.array(pts)).astype(np.int32)
    cv2.polylines(img, [poly], False, col, 1, cv2.LINE_AA)


def ensure_as_built_png(
    cad_png: Path,
    spec: AsBuiltSpec,
    size_m: tuple[float, float],
    keepout_m: np.ndarray,
    cache_dir: Path,
) -> Path:
    """Make sure the as-built PNG of a CAD face image exists in ``cache_dir``; return its path.

    The name hashes the CAD image's bytes, the spec, the keep-out discs and
    :data:`AS_BUILT_VERSION`. An existing file is reused; a new one is written atomically.

    Args:
        cad_png: The CAD face image (RGB PNG, row 0 the top edge).
        spec: Wear level and seed; level 0 returns ``cad_png`` itself.
        size_m: The face's width and height, metres.
        keepout_m: Interface discs, shape (K, 3): centre x and y on the face and radius, metres.
        cache_dir: Directory for cached textures; created if missing.

    Raises:
        AsBuiltError: If the CAD image cannot be read.
    """
    if spec.level == 0.0:
        return Path(cad_png)
    data = Path(cad_png).read_bytes()
    keep = np.asarray(keepout_m, float).reshape(-1, 3)
    payload = json.dumps(
        {"version": AS_BUILT_VERSION, "cad": hashlib.sha256(data).hexdigest(),
         "spec": dataclasses.asdict(spec), "size_m": list(size_m), "keepout_m": keep.tolist()},
        sort_keys=True,
    )  # fmt: skip
    path = Path(cache_dir) / f"asbuilt_{hashlib.sha256(payload.encode()).hexdigest()[:20]}.png"
    if path.is_file():
        return path
    bgr = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
    if bgr is None:
        raise AsBuiltError(f"{cad_png}: cannot read the panel texture")
    h, w = bgr.shape[:2]
    s = w / (size_m[0] * 1000.0)
    u = (keep[:, 0] / size_m[0] + 0.5) * w
    v = (0.5 - keep[:, 1] / size_m[1]) * h
    keep_px = np.column_stack([u, v, keep[:, 2] * 1000 * s])
    rgb, _changes = as_built_texture(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB), spec, s, keep_px)
    ok, buf = cv2.imencode(".png", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
    if not ok:
        raise AsBuiltError(f"could not encode the as-built texture as PNG for {path}")
    return write_atomic(path, lambda p: p.write_bytes(buf.tobytes()))
