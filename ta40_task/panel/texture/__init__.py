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

The package, by job: ``spec`` (the spec, its limits and the pixel mapping), ``draw`` (drawing
primitives), ``items`` (the words and the element painters), ``plates`` (frame, plates, flow
lines), ``marks`` (the interface decorations), ``wear`` (scratches, weathering, marine growth) and
``face`` (``make_panel_texture`` and the PNG cache).
"""

from ta40_task.panel.texture.face import (
    ensure_texture_png,
    make_panel_texture,
    texture_cache_path,
)
from ta40_task.panel.texture.spec import (
    MARK_RING_RGB,
    MIN_PX_PER_MM,
    TEXTURE_VERSION,
    MarkKind,
    PanelMark,
    PanelTextureSpec,
    TextureError,
    TextureStyle,
    panel_xy_to_px,
    px_to_panel_xy,
)

__all__ = [
    "MARK_RING_RGB",
    "MIN_PX_PER_MM",
    "TEXTURE_VERSION",
    "MarkKind",
    "PanelMark",
    "PanelTextureSpec",
    "TextureError",
    "TextureStyle",
    "ensure_texture_png",
    "make_panel_texture",
    "panel_xy_to_px",
    "px_to_panel_xy",
    "texture_cache_path",
]
