"""The panel as built: seeded wear over the CAD texture drawn at full size, and the simulator
renders it (the specification's checks in ``tests/unit/test_as_built_spec.py``)."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from ta40_task.config import load_env
from ta40_task.panel.as_built import (
    KEEPOUT_MARGIN_M,
    AsBuiltSpec,
    WearKind,
    as_built_texture,
    ensure_as_built_png,
)
from ta40_task.panel.texture import PanelTextureSpec, make_panel_texture

PX_PER_MM = 2.0
SIZE_M = (1.2, 0.8)


@pytest.fixture(scope="module")
def cad_rgb() -> np.ndarray:
    return make_panel_texture(PanelTextureSpec(width_m=SIZE_M[0], height_m=SIZE_M[1], seed=3))


@pytest.fixture(scope="module")
def keepout_px() -> np.ndarray:
    # Two discs (u, v, r) in texture pixels: 0.1 m and 0.08 m in radius.
    return np.array([[700.0, 800.0, 200.0], [1700.0, 600.0, 160.0]])


def test_level_zero_is_the_cad(cad_rgb, keepout_px):
    out, changes = as_built_texture(cad_rgb, AsBuiltSpec(0.0, 1), PX_PER_MM, keepout_px)
    assert changes == ()
    np.testing.assert_array_equal(out, cad_rgb)


def test_same_spec_same_face_other_seed_other_face(cad_rgb, keepout_px):
    a, ca = as_built_texture(cad_rgb, AsBuiltSpec(0.5, 1), PX_PER_MM, keepout_px)
    b, cb = as_built_texture(cad_rgb, AsBuiltSpec(0.5, 1), PX_PER_MM, keepout_px)
    c, _ = as_built_texture(cad_rgb, AsBuiltSpec(0.5, 2), PX_PER_MM, keepout_px)
    np.testing.assert_array_equal(a, b)
    assert ca == cb
    assert np.mean(np.any(a != c, axis=2)) > 0.5  # another shade at least
    assert cad_rgb.flags.writeable and not np.shares_memory(a, cad_rgb)


@pytest.mark.parametrize("seed", range(6))
def test_every_change_stays_clear_of_the_interfaces(cad_rgb, keepout_px, seed):
    out, changes = as_built_texture(cad_rgb, AsBuiltSpec(1.0, seed), PX_PER_MM, keepout_px)
    kinds = {c.kind for c in changes}
    assert WearKind.SHADE in kinds and len(kinds) >= 4
    margin = KEEPOUT_MARGIN_M * 1000 * PX_PER_MM
    vv, uu = np.mgrid[0 : cad_rgb.shape[0], 0 : cad_rgb.shape[1]]
    for u, v, r in keepout_px:
        inside = np.hypot(uu - u, vv - v) <= r + margin
        # Inside a disc only the repaint's per-channel gain acts: one gain fits every pixel.
        src = cad_rgb[inside].astype(float)
        dst = out[inside].astype(float)
        bright = src.min(axis=1) > 40
        gain = np.median(dst[bright] / src[bright], axis=0)
        assert np.all(np.abs(dst - np.clip(src * gain, 0, 255)) <= 1.5)
    for ch in changes:
        if ch.kind is WearKind.SHADE:
            continue
        u0, v0, u1, v1 = ch.box_px
        nu, nv = np.clip(keepout_px[:, 0], u0, u1), np.clip(keepout_px[:, 1], v0, v1)
        assert np.all(np.hypot(keepout_px[:, 0] - nu, keepout_px[:, 1] - nv) > keepout_px[:, 2])


def test_a_moved_label_is_the_cad_patch_shifted(cad_rgb, keepout_px):
    moved = []
    for seed in range(20):
        out, changes = as_built_texture(cad_rgb, AsBuiltSpec(1.0, seed), PX_PER_MM, keepout_px)
        # The first moved patch is drawn before any fade, fouling or scratch could touch it.
        order = [c.kind for c in changes]
        first = next((i for i, k in enumerate(order) if k is WearKind.MOVED), None)
        if first is not None and all(k in (WearKind.SHADE, WearKind.PLATE, WearKind.MISSING,
                                           WearKind.MOVED) for k in order[:first]):  # fmt: skip
            moved.append((out, changes, first))
    assert moved, "no seed drew a moved label"
    out, changes, i = moved[0]
    later = [c for c in changes[i + 1 :] if c.kind is not WearKind.SCRATCH]
    ch = changes[i]
    du, dv = ch.moved_px
    assert 5 * PX_PER_MM - 1 <= np.hypot(du, dv) <= 25 * PX_PER_MM + 1
    u0, v0, u1, v1 = ch.box_px
    su0, sv0, su1, sv1 = u0 + max(0, -du), v0 + max(0, -dv), u1 - max(0, du), v1 - max(0, dv)
    src = cad_rgb[sv0:sv1, su0:su1].astype(float)
    dst = out[sv0 + dv : sv1 + dv, su0 + du : su1 + du].astype(float)
    overlapped = any(
        not (c.box_px[2] <= u0 or c.box_px[0] >= u1 or c.box_px[3] <= v0 or c.box_px[1] >= v1)
        for c in later
    )
    if not overlapped:  # the patch is the CAD's, under the face's new shade
        err = np.abs(dst - src * np.median(dst / np.maximum(src, 1), axis=(0, 1)))
        assert np.median(err) <= 2.0


def test_png_is_cached_and_the_cad_is_left_alone(tmp_path, cad_rgb):
    cad_png = tmp_path / "cad.png"
    cv2.imwrite(str(cad_png), cv2.cvtColor(cad_rgb, cv2.COLOR_RGB2BGR))
    before = cad_png.read_bytes()
    keep_m = np.array([[-0.25, 0.0, 0.1]])
    spec = AsBuiltSpec(0.5, 4)
    path = ensure_as_built_png(cad_png, spec, SIZE_M, keep_m, tmp_path / "c")
    assert path != cad_png and cad_png.read_bytes() == before
    assert ensure_as_built_png(cad_png, spec, SIZE_M, keep_m, tmp_path / "c") == path
    other = ensure_as_built_png(cad_png, AsBuiltSpec(0.5, 5), SIZE_M, keep_m, tmp_path / "c")
    assert other != path
    assert ensure_as_built_png(cad_png, AsBuiltSpec(0.0, 4), SIZE_M, keep_m, tmp_path) == cad_png
    img = cv2.cvtColor(cv2.imread(str(path)), cv2.COLOR_BGR2RGB)
    assert img.shape == cad_rgb.shape and np.any(img != cad_rgb)


def test_the_simulator_renders_the_face_as_built_and_the_map_keeps_the_cad(tmp_path):
    from ta40_task.panel.cad import PanelCAD
    from ta40_task.sim.world import SubseaWorld

    cfg = load_env("subsea_panel")
    assert cfg.site.panel.as_built.level > 0
    cad = PanelCAD.from_config(cfg)
    with SubseaWorld(cfg, seed=0, cache_dir=tmp_path) as world:
        seen = cv2.cvtColor(cv2.imread(str(world.as_built_png)), cv2.COLOR_BGR2RGB)
    drawn = cad.texture(tmp_path / "textures")
    assert seen.shape == drawn.shape
    assert np.mean(np.any(seen != drawn, axis=2)) > 0.5
    np.testing.assert_array_equal(drawn, cad.texture())
    flat = cfg.with_overrides({"site": {"panel": {"as_built": {"level": 0.0}}}})
    with SubseaWorld(flat, seed=0, cache_dir=tmp_path) as world:
        np.testing.assert_array_equal(
            cv2.cvtColor(cv2.imread(str(world.as_built_png)), cv2.COLOR_BGR2RGB), drawn
        )
