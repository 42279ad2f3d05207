"""Procedural panel texture without drawing it: the specification's validation, its pixel mapping,
the cache path, and an import that needs no PyBullet."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from ta40_task.errors import TA40Error
from ta40_task.panel.texture import (
    MarkKind,
    PanelMark,
    PanelTextureSpec,
    TextureError,
    panel_xy_to_px,
    px_to_panel_xy,
    texture_cache_path,
)


def test_shape_rounds_non_integer_sizes():
    spec = PanelTextureSpec(width_m=0.50025, height_m=0.3331, px_per_mm=2.5)
    assert spec.shape_px == (round(333.1 * 2.5), round(500.25 * 2.5))


def test_px_per_mm_below_two_raises():
    with pytest.raises(TextureError, match="px_per_mm"):
        PanelTextureSpec(px_per_mm=1.99)


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"width_m": 0.0}, "width_m"),
        ({"width_m": float("nan")}, "width_m"),
        ({"width_m": "1.2"}, "width_m"),
        ({"height_m": 50.0}, "height_m"),
        ({"px_per_mm": float("inf")}, "px_per_mm"),
        ({"px_per_mm": True}, "px_per_mm"),
        ({"seed": -1}, "seed"),
        ({"seed": 1.5}, "seed"),
        ({"seed": True}, "seed"),
        ({"grime": 1.01}, "grime"),
        ({"grime": -0.1}, "grime"),
        ({"marks": (object(),)}, "marks"),
        ({"marks": (PanelMark("V-1", (0.7, 0.0), 0.05, MarkKind.VALVE),)}, "marks"),
    ],
)
def test_bad_spec_fields_raise(kwargs, field):
    with pytest.raises(TextureError, match=field) as info:
        PanelTextureSpec(**kwargs)
    assert isinstance(info.value, ValueError)
    assert isinstance(info.value, TA40Error)


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"name": ""}, "name"),
        ({"name": "V\u00e9-1"}, "name"),
        ({"center_m": (0.0,)}, "center_m"),
        ({"center_m": (0.0, float("nan"))}, "center_m"),
        ({"center_m": 0.1}, "center_m"),
        ({"radius_m": 0.0}, "radius_m"),
        ({"radius_m": -0.01}, "radius_m"),
        ({"kind": "bogus"}, "kind"),
    ],
)
def test_bad_mark_fields_raise(kwargs, field):
    args = {"name": "HS-1", "center_m": (0.0, 0.0), "radius_m": 0.05, "kind": MarkKind.HOT_STAB}
    args.update(kwargs)
    with pytest.raises(TextureError, match=field):
        PanelMark(**args)


def test_mark_coerces_fields():
    mark = PanelMark("HS-1", [0, 1e-1], np.float32(0.25), "valve")
    assert mark.center_m == (0.0, 0.1)
    assert type(mark.radius_m) is float and mark.radius_m == 0.25
    assert mark.kind is MarkKind.VALVE
    spec = PanelTextureSpec(marks=[mark], width_m=1, seed=np.int64(3))
    assert spec.marks == (mark,)
    assert spec == PanelTextureSpec(marks=(mark,), width_m=1.0, seed=3)
    hash(spec)


# --------------------------------------------------------------------------------------------
# Orientation


def test_pixel_mapping_round_trips_and_hits_corners(rng):
    spec = PanelTextureSpec(width_m=1.3, height_m=0.7, px_per_mm=2.2)
    h, w = spec.shape_px
    xy = rng.uniform(-0.5, 0.5, (50, 3, 2)) * (spec.width_m, spec.height_m)
    px = panel_xy_to_px(spec, xy)
    assert px.shape == xy.shape
    np.testing.assert_allclose(px_to_panel_xy(spec, px), xy, atol=1e-12)
    corners = np.array([[-0.65, 0.35], [0.65, -0.35], [0.0, 0.0]])
    np.testing.assert_allclose(
        panel_xy_to_px(spec, corners), [[0, 0], [w, h], [w / 2, h / 2]], atol=1e-9
    )
    with pytest.raises(TextureError, match="xy_m"):
        panel_xy_to_px(spec, np.zeros((4, 3)))
    with pytest.raises(TextureError, match="px"):
        px_to_panel_xy(spec, np.zeros(3))


def test_cache_path_depends_on_every_field(tmp_path: Path):
    base = PanelTextureSpec()
    variants = [
        PanelTextureSpec(width_m=1.1),
        PanelTextureSpec(height_m=0.9),
        PanelTextureSpec(px_per_mm=2.5),
        PanelTextureSpec(seed=7),
        PanelTextureSpec(grime=0.0),
        PanelTextureSpec(marks=(PanelMark("V-1", (0.1, 0.1), 0.04, MarkKind.VALVE),)),
        PanelTextureSpec(marks=(PanelMark("V-1", (0.1, 0.1), 0.04, MarkKind.HOT_STAB),)),
    ]
    paths = {texture_cache_path(spec, tmp_path) for spec in [base, *variants]}
    assert len(paths) == len(variants) + 1
    assert texture_cache_path(PanelTextureSpec(px_per_mm=2, grime=1), tmp_path) == (
        texture_cache_path(base, tmp_path)
    )


def test_module_imports_without_pybullet():
    code = "import sys; sys.modules['pybullet'] = None; import ta40_task.panel.texture"
    subprocess.run([sys.executable, "-c", code], check=True)
