"""Procedural panel texture, drawn at full size: shape, determinism, SIFT richness, orientation,
cache, styles (its specification alone in ``tests/unit/test_texture_spec.py``)."""

from __future__ import annotations

import os
from pathlib import Path

import cv2
import numpy as np
import pytest

from ta40_task.panel.texture import (
    MARK_RING_RGB,
    MarkKind,
    PanelMark,
    PanelTextureSpec,
    TextureError,
    ensure_texture_png,
    make_panel_texture,
    panel_xy_to_px,
    texture_cache_path,
)
from ta40_task.panel.texture import face as texture_face

FOCAL_PX = 622.7
CAM_W, CAM_H = 640, 480
MIN_SIFT_1M = 500
MIN_SIFT_2M = 150
MIN_SIFT_PER_CELL = 10

HS_XY = (-0.3, 0.2)  # top-left quadrant of the panel (x < 0, y > 0)
VALVE_XY = (0.3, -0.2)  # bottom-right quadrant
MARK_RADIUS_M = 0.05


@pytest.fixture(scope="module")
def default_spec() -> PanelTextureSpec:
    return PanelTextureSpec()


@pytest.fixture(scope="module")
def default_texture(default_spec: PanelTextureSpec) -> np.ndarray:
    return make_panel_texture(default_spec)


@pytest.fixture(scope="module")
def marked_spec() -> PanelTextureSpec:
    return PanelTextureSpec(
        grime=0.0,
        marks=(
            PanelMark("F4R", HS_XY, MARK_RADIUS_M, MarkKind.HOT_STAB),
            PanelMark("V-7", VALVE_XY, MARK_RADIUS_M, MarkKind.VALVE),
        ),
    )


@pytest.fixture(scope="module")
def marked_texture(marked_spec: PanelTextureSpec) -> np.ndarray:
    return make_panel_texture(marked_spec)


def camera_view(img: np.ndarray, spec: PanelTextureSpec, distance_m: float) -> np.ndarray:
    """Grey 640x480 fronto-parallel view of the panel from ``distance_m``, centred on it.

    The texture is resampled to the camera's px/mm (f / distance), then centre-cropped, or padded
    with a dark background where the panel does not fill the view.
    """
    ppm = FOCAL_PX / (distance_m * 1000.0)
    fx = ppm * spec.width_m * 1000.0 / img.shape[1]
    fy = ppm * spec.height_m * 1000.0 / img.shape[0]
    small = cv2.resize(img, None, fx=fx, fy=fy, interpolation=cv2.INTER_AREA)
    gray = cv2.cvtColor(small, cv2.COLOR_RGB2GRAY)
    out = np.full((CAM_H, CAM_W), 20, np.uint8)
    h, w = gray.shape
    # Source and destination windows of the centred crop/pad, per axis.
    sy, dy, ny = max(0, (h - CAM_H) // 2), max(0, (CAM_H - h) // 2), min(h, CAM_H)
    sx, dx, nx = max(0, (w - CAM_W) // 2), max(0, (CAM_W - w) // 2), min(w, CAM_W)
    out[dy : dy + ny, dx : dx + nx] = gray[sy : sy + ny, sx : sx + nx]
    return out


def sift_points(gray: np.ndarray) -> np.ndarray:
    kps = cv2.SIFT_create().detect(gray, None)
    return np.array([kp.pt for kp in kps], dtype=np.float64).reshape(-1, 2)


# --------------------------------------------------------------------------------------------
# Shape and validation


def test_default_shape_and_dtype(default_spec, default_texture):
    assert default_spec.shape_px == (1600, 2400)
    assert default_texture.shape == (1600, 2400, 3)
    assert default_texture.dtype == np.uint8


def test_three_px_per_mm_shape():
    spec = PanelTextureSpec(px_per_mm=3.0)
    img = make_panel_texture(spec)
    assert img.shape == (2400, 3600, 3)
    assert img.dtype == np.uint8


# --------------------------------------------------------------------------------------------
# Determinism


def test_same_spec_is_byte_identical(default_spec, default_texture):
    again = make_panel_texture(PanelTextureSpec(**vars(default_spec)))
    assert again.tobytes() == default_texture.tobytes()


def test_different_seed_differs_substantially(default_texture):
    other = make_panel_texture(PanelTextureSpec(seed=1))
    diff = np.abs(other.astype(np.int16) - default_texture.astype(np.int16)).max(axis=2)
    assert np.mean(diff > 40) > 0.3


# --------------------------------------------------------------------------------------------
# SIFT richness


def test_sift_at_1m_enough_and_spread(default_spec, default_texture):
    gray = camera_view(default_texture, default_spec, 1.0)
    pts = sift_points(gray)
    cols = np.minimum((pts[:, 0] // (CAM_W / 4)).astype(int), 3)
    rows = np.minimum((pts[:, 1] // (CAM_H / 3)).astype(int), 2)
    grid = np.zeros((3, 4), int)
    np.add.at(grid, (rows, cols), 1)
    print(f"SIFT at 1 m: {len(pts)} keypoints; per 4x3 cell: {grid.tolist()}")
    assert len(pts) >= MIN_SIFT_1M
    assert grid.min() >= MIN_SIFT_PER_CELL, grid


def test_sift_at_2m(default_spec, default_texture):
    gray = camera_view(default_texture, default_spec, 2.0)
    n = len(sift_points(gray))
    print(f"SIFT at 2 m (whole panel in view): {n} keypoints")
    assert n >= MIN_SIFT_2M


def test_sift_at_1m_with_marks(marked_spec, marked_texture):
    # Even clean (grime=0) and with plain interface discs, the panel stays feature-rich.
    n = len(sift_points(camera_view(marked_texture, marked_spec, 1.0)))
    assert n >= MIN_SIFT_1M


def ring_samples(img: np.ndarray, spec: PanelTextureSpec, center_m, flip_u=False, flip_v=False):
    """RGB samples on a circle 6 mm outside the interface radius (inside the painted ring).

    The centre is computed from the documented convention directly, not from the helpers:
    row 0 is the top edge (y = +h/2), column 0 the left edge (x = -w/2).
    """
    h, w = img.shape[:2]
    col = (center_m[0] / spec.width_m + 0.5) * w
    row = (0.5 - center_m[1] / spec.height_m) * h
    if flip_u:
        col = w - col
    if flip_v:
        row = h - row
    rad = (MARK_RADIUS_M * 1000.0 + 6.0) * spec.px_per_mm
    # Stay clear of the white index ticks at 0/90/180/270 degrees.
    ang = np.deg2rad(np.concatenate([np.arange(12, 80, 6) + q for q in (0, 90, 180, 270)]))
    cc = np.round(col - 0.5 + rad * np.cos(ang)).astype(int)
    rr = np.round(row - 0.5 + rad * np.sin(ang)).astype(int)
    return img[rr, cc].astype(np.float64)


def is_colour(samples: np.ndarray, rgb, tol=45.0) -> np.ndarray:
    return np.linalg.norm(samples - np.asarray(rgb, np.float64), axis=1) < tol


def test_marks_are_decorated_where_they_are(marked_spec, marked_texture):
    h, w = marked_texture.shape[:2]
    hs_px = panel_xy_to_px(marked_spec, np.array(HS_XY))
    assert hs_px[0] < w / 2 and hs_px[1] < h / 2  # top-left quadrant of the image
    red, green = MARK_RING_RGB[MarkKind.HOT_STAB], MARK_RING_RGB[MarkKind.VALVE]
    hs = ring_samples(marked_texture, marked_spec, HS_XY)
    assert is_colour(hs, red).mean() > 0.9
    valve = ring_samples(marked_texture, marked_spec, VALVE_XY)
    assert is_colour(valve, green).mean() > 0.9
    # A mirrored or flipped image would put the red ring at one of these places instead (other
    # red elements may happen to be there, so do not ask for none at all).
    for flip_u, flip_v in ((True, False), (False, True), (True, True)):
        other = ring_samples(marked_texture, marked_spec, HS_XY, flip_u, flip_v)
        assert is_colour(other, red).mean() < 0.5, (flip_u, flip_v)


def best_text_match(window: np.ndarray, text: str, mirrored: bool) -> float:
    """Best normalised correlation of dark ``text`` (any height 10-44 px) in ``window``."""
    font = cv2.FONT_HERSHEY_DUPLEX
    best = -1.0
    (_, th1), _ = cv2.getTextSize(text, font, 1.0, 1)
    for height in range(10, 46, 2):
        scale = height / th1
        thick = max(1, round(0.12 * height))
        (tw, th), _ = cv2.getTextSize(text, font, scale, thick)
        tmpl = np.full((th + 8, tw + 8), 255, np.uint8)
        cv2.putText(tmpl, text, (4, th + 4), font, scale, 0, thick, cv2.LINE_AA)
        if mirrored:
            tmpl = tmpl[:, ::-1]
        if tmpl.shape[0] <= window.shape[0] and tmpl.shape[1] <= window.shape[1]:
            best = max(best, float(cv2.matchTemplate(window, tmpl, cv2.TM_CCOEFF_NORMED).max()))
    return best


def test_label_text_is_not_mirrored(marked_spec, marked_texture):
    gray = cv2.cvtColor(marked_texture, cv2.COLOR_RGB2GRAY)
    col, row = panel_xy_to_px(marked_spec, np.array(HS_XY))
    s = marked_spec.px_per_mm
    r = MARK_RADIUS_M * 1000.0 * s
    # The ID plate with the mark's name sits just below the ring.
    window = gray[int(row + r) : int(row + r + 60 * s), int(col - 120 * s) : int(col + 120 * s)]
    upright = best_text_match(window, "F4R", mirrored=False)
    mirrored = best_text_match(window, "F4R", mirrored=True)
    assert upright > 0.8
    assert upright > mirrored + 0.15


# --------------------------------------------------------------------------------------------
# PNG cache


def test_png_cache(tmp_path: Path, default_spec, default_texture, monkeypatch):
    cache = tmp_path / "cache"
    path = ensure_texture_png(default_spec, cache)
    assert path == texture_cache_path(default_spec, cache)
    assert path.is_file() and path.parent == cache
    assert sorted(p.name for p in cache.iterdir()) == [path.name]  # no temp files left
    bgr = cv2.imread(str(path), cv2.IMREAD_COLOR)
    np.testing.assert_array_equal(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB), default_texture)

    mtime = path.stat().st_mtime_ns
    os.utime(path, ns=(mtime - 10**9, mtime - 10**9))  # so a rewrite would surely show
    mtime = path.stat().st_mtime_ns

    def no_redraw(spec):
        raise AssertionError("texture redrawn although cached")

    monkeypatch.setattr(texture_face, "make_panel_texture", no_redraw)
    assert ensure_texture_png(PanelTextureSpec(**vars(default_spec)), cache) == path
    assert path.stat().st_mtime_ns == mtime
    monkeypatch.undo()

    other_spec = PanelTextureSpec(grime=0.5)
    other = ensure_texture_png(other_spec, cache)
    assert other != path and other.is_file()
    assert path.stat().st_mtime_ns == mtime
    assert len(list(cache.iterdir())) == 2


def test_styles_are_seeded_and_a_plain_face_has_less_texture_than_a_rich_one():
    import cv2

    from ta40_task.panel.texture import TextureStyle

    def energy(img):  # keypoints at about a camera's resolution 1 m off (0.5 px/mm)
        g = cv2.resize(cv2.cvtColor(img, cv2.COLOR_RGB2GRAY), None, fx=0.25, fy=0.25,
                       interpolation=cv2.INTER_AREA)  # fmt: skip
        return len(cv2.SIFT_create().detect(g, None))

    imgs = {}
    for style in TextureStyle:
        spec = PanelTextureSpec(width_m=0.6, height_m=0.4, seed=4, grime=0.5, style=style)
        imgs[style] = make_panel_texture(spec)
        np.testing.assert_array_equal(imgs[style], make_panel_texture(spec))
    assert energy(imgs[TextureStyle.PLAIN]) < 0.6 * energy(imgs[TextureStyle.RICH])
    assert not np.array_equal(imgs[TextureStyle.FOULED], imgs[TextureStyle.RICH])
    # A rich spec keeps the cache name it had before styles existed.
    rich = PanelTextureSpec(seed=4, style="rich")
    assert texture_cache_path(rich, Path("c")) != texture_cache_path(
        PanelTextureSpec(seed=4, style="plain"), Path("c"))
    with pytest.raises(TextureError, match="style must be one of"):
        PanelTextureSpec(style="glossy")
