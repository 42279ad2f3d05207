"""The public entry points: draw a face (rich, plain or fouled) from its spec, and the PNG cache
keyed by a hash of the spec and ``TEXTURE_VERSION``."""

from __future__ import annotations

import dataclasses
import enum
import hashlib
import itertools
import json
import math
from pathlib import Path

import cv2
import numpy as np

from ta40_task.errors import TA40Error
from ta40_task.fileio import write_atomic
from ta40_task.panel.texture.draw import (
    _BLACK,
    Box,
    Color,
    _Ctx,
    _ink_for,
    _shade,
)
from ta40_task.panel.texture.items import (
    _ITEM_DRAW,
    _overlaps,
)
from ta40_task.panel.texture.marks import (
    _draw_mark,
    _mark_boxes,
    _mark_geometry,
)
from ta40_task.panel.texture.plates import (
    _BASE_PAINTS,
    _draw_flow,
    _draw_frame,
    _draw_plate,
    _plan_plate,
    _plate_paint,
    _route,
    _split_plates,
)
from ta40_task.panel.texture.spec import (
    TEXTURE_VERSION,
    PanelTextureSpec,
    TextureError,
    TextureStyle,
)
from ta40_task.panel.texture.wear import (
    _wear,
)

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
