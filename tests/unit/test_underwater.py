"""Invariants of the underwater image formation model (never wall-clock time)."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ta40_task.errors import TA40Error
from ta40_task.vision.underwater import (
    DEFAULT_LAMPS,
    OPEN_WATER_DEPTH_M,
    SNOW_NEAR_M,
    Lamp,
    WaterModel,
    WaterModelError,
    WaterType,
    degrade,
)

H, W = 120, 160
FX = 0.5 * W / math.tan(math.radians(30.0))  # 60 deg horizontal field of view
K = np.array([[FX, 0.0, (W - 1) / 2], [0.0, FX, (H - 1) / 2], [0.0, 0.0, 1.0]])
WATERS = [w for w in WaterType if w is not WaterType.NONE]
QUIET = {"noise_sigma": 0.0, "shot_noise_factor": 0.0, "marine_snow_per_m3": 0.0, "blur_px": 0.0}
"""Deterministic optics only: no noise, no snow, no blur."""
CENTRE = (slice(H // 2 - 24, H // 2 + 24), slice(W // 2 - 32, W // 2 + 32))


def grey(level: int, h: int = H, w: int = W) -> np.ndarray:
    return np.full((h, w, 3), level, np.uint8)


def flat(depth_m: float, h: int = H, w: int = W) -> np.ndarray:
    return np.full((h, w), depth_m, np.float32)


def checker(high: int, low: int, square_px: int = 8) -> tuple[np.ndarray, np.ndarray]:
    v, u = np.mgrid[0:H, 0:W]
    light = ((u // square_px + v // square_px) % 2).astype(bool)
    g = np.where(light, high, low).astype(np.uint8)
    return np.stack([g, g, g], axis=-1), light


def run(rgb, depth, model, seed=0, K=K):
    return degrade(rgb, depth, K, model, np.random.default_rng(seed))


def michelson(img: np.ndarray, light: np.ndarray) -> float:
    g = img[..., 1][CENTRE].astype(float)
    m = light[CENTRE]
    hi, lo = g[m].mean(), g[~m].mean()
    return (hi - lo) / (hi + lo)


@pytest.fixture
def scene(rng):
    rgb = rng.integers(0, 256, (H, W, 3), dtype=np.uint8)
    depth = rng.uniform(0.3, 4.0, (H, W)).astype(np.float32)
    depth[:20] = np.inf
    return rgb, depth


# --- clear water is a copy -------------------------------------------------------------------


def test_none_returns_an_equal_copy_and_leaves_the_generator_alone(scene):
    rgb, depth = scene
    rng = np.random.default_rng(5)
    state = rng.bit_generator.state
    for model in (WaterModel(WaterType.NONE), WaterModel(WaterType.NONE, turbidity=3.0)):
        out = degrade(rgb, depth, K, model, rng)
        assert out is not rgb
        assert not np.shares_memory(out, rgb)
        assert out.dtype == np.uint8
        np.testing.assert_array_equal(out, rgb)
    assert rng.bit_generator.state == state


# --- shape, type, determinism ----------------------------------------------------------------


@pytest.mark.parametrize("water", WATERS, ids=lambda w: w.value)
def test_output_is_uint8_of_the_input_shape_and_deterministic(scene, water):
    rgb, depth = scene
    rgb0, depth0 = rgb.copy(), depth.copy()
    model = WaterModel(water, marine_snow_per_m3=200.0)
    a = run(rgb, depth, model, seed=7)
    b = run(rgb, depth, model, seed=7)
    c = run(rgb, depth, model, seed=8)
    assert a.dtype == np.uint8 and a.shape == rgb.shape
    assert a.tobytes() == b.tobytes()
    assert not np.array_equal(a, c)
    np.testing.assert_array_equal(rgb, rgb0)  # inputs untouched
    np.testing.assert_array_equal(depth, depth0)


def test_generator_state_carries_on_between_frames(scene):
    rgb, depth = scene
    model = WaterModel(WaterType.COASTAL_1C)
    rng = np.random.default_rng(3)
    first, second = degrade(rgb, depth, K, model, rng), degrade(rgb, depth, K, model, rng)
    assert not np.array_equal(first, second)  # fresh noise every frame
    rng = np.random.default_rng(3)
    assert degrade(rgb, depth, K, model, rng).tobytes() == first.tobytes()


def test_full_size_frame_and_float64_depth():
    fx = 0.5 * 640 / math.tan(math.radians(30.0))
    K_vga = np.array([[fx, 0.0, 319.5], [0.0, fx, 239.5], [0.0, 0.0, 1.0]])
    out = degrade(
        grey(128, 480, 640), flat(1.5, 480, 640).astype(np.float64), K_vga,
        WaterModel(WaterType.CLEAR_OCEANIC), np.random.default_rng(0),
    )  # fmt: skip
    assert out.shape == (480, 640, 3) and out.dtype == np.uint8


@settings(max_examples=30, deadline=None)
@given(
    water=st.sampled_from(WATERS),
    turbidity=st.floats(0.0, 5.0),
    depth=st.one_of(st.floats(1e-3, 500.0), st.just(math.inf)),
    level=st.integers(0, 255),
    seed=st.integers(0, 2**32 - 1),
)
def test_any_valid_input_gives_a_deterministic_image(water, turbidity, depth, level, seed):
    model = WaterModel(water, turbidity=turbidity, marine_snow_per_m3=100.0)
    rgb, d = grey(level, 12, 16), flat(depth, 12, 16)
    K_small = np.array([[14.0, 0.0, 7.5], [0.0, 14.0, 5.5], [0.0, 0.0, 1.0]])
    a = degrade(rgb, d, K_small, model, np.random.default_rng(seed))
    b = degrade(rgb, d, K_small, model, np.random.default_rng(seed))
    assert a.shape == (12, 16, 3) and a.dtype == np.uint8
    assert a.tobytes() == b.tobytes()


# --- attenuation, colour, backscatter ---------------------------------------------------------


def test_default_exposure_shows_a_white_panel_at_1m_in_clear_water_well():
    out = run(grey(255), flat(1.0), WaterModel(WaterType.CLEAR_OCEANIC, **QUIET))
    mean = out[CENTRE].reshape(-1, 3).mean(axis=0)
    assert 120.0 < mean[1] < 235.0 and 120.0 < mean[2] < 245.0
    assert mean[0] < mean[1]  # red already lost most


def test_contrast_falls_with_range_and_faster_in_turbid_water():
    rgb, light = checker(64, 8)
    depths = (0.5, 1.0, 2.0, 4.0)
    contrast = {}
    for water in WATERS:
        model = WaterModel(water, **QUIET)
        contrast[water] = [michelson(run(rgb, flat(d), model), light) for d in depths]
    for water in (WaterType.CLEAR_OCEANIC, WaterType.COASTAL_1C):
        assert np.all(np.diff(contrast[water]) < 0.0), (water, contrast[water])
    turbid, clear = contrast[WaterType.TURBID_5C], contrast[WaterType.CLEAR_OCEANIC]
    assert np.all(np.diff(turbid) <= 0.0) and turbid[0] > turbid[1] > turbid[2]
    assert np.all(np.array(turbid) < np.array(clear))
    # Faster: a smaller fraction of the 0.5 m contrast is left at every larger range.
    assert np.all(np.array(turbid[1:]) / turbid[0] < np.array(clear[1:]) / clear[0])


def test_red_is_lost_first_in_clear_oceanic_water():
    model = WaterModel(WaterType.CLEAR_OCEANIC, **QUIET)

    def rgb_mean(d):
        return run(grey(100), flat(d), model)[CENTRE].reshape(-1, 3).mean(axis=0)

    near, far = rgb_mean(0.5), rgb_mean(3.0)
    assert np.all(near < 255.0)  # not saturated: the ratios mean something
    assert far[0] / far[2] < near[0] / near[2]
    assert far[0] / far[1] < near[0] / near[1]
    assert far[0] < far[1] < far[2]


@pytest.mark.parametrize("water", WATERS, ids=lambda w: w.value)
def test_open_water_is_the_backscatter_colour(water):
    model = WaterModel(water, **QUIET)
    inf_img = run(grey(200), flat(math.inf), model)
    far_img = run(grey(200), flat(1e3), model)
    np.testing.assert_array_equal(inf_img, far_img)  # both are "no surface"
    # Albedo does not matter: there is no surface.
    np.testing.assert_array_equal(inf_img, run(grey(0), flat(math.inf), model))
    mean = inf_img.reshape(-1, 3).mean(axis=0)
    assert mean.max() > 5.0, "lamp-lit water should not be black"
    centre = inf_img[CENTRE].reshape(-1, 3).astype(float)
    assert np.all(centre.std(axis=0) <= 0.15 * centre.mean(axis=0) + 1.0)  # uniform-ish
    if water is WaterType.CLEAR_OCEANIC:
        assert mean[2] > mean[1] > mean[0]  # blue
    else:
        assert mean[1] > mean[2] and mean[1] > mean[0]  # green


@pytest.mark.parametrize("water", WATERS, ids=lambda w: w.value)
def test_surfaces_fade_into_the_open_water_colour(water):
    model = WaterModel(water, **QUIET)
    veil = run(grey(0), flat(math.inf), model)[CENTRE].astype(float)
    gaps = [
        np.abs(run(grey(200), flat(d), model)[CENTRE].astype(float) - veil).mean()
        for d in (0.5, 1.0, 2.0, 4.0, 8.0, 60.0)
    ]
    assert gaps[-1] <= 1.0
    assert np.all(np.diff(gaps[1:]) < 0.0), gaps  # at 0.5 m the image may be saturated


def test_turbidity_scales_attenuation():
    thin = WaterModel(WaterType.COASTAL_1C, turbidity=0.5, **QUIET)
    thick = WaterModel(WaterType.COASTAL_1C, turbidity=2.0, **QUIET)
    np.testing.assert_allclose(thick.attenuation_per_m, 4.0 * thin.attenuation_per_m)
    rgb, light = checker(64, 8)
    assert michelson(run(rgb, flat(1.5), thick), light) < michelson(
        run(rgb, flat(1.5), thin), light
    )


def test_no_lamps_and_no_ambient_is_black():
    model = WaterModel(WaterType.CLEAR_OCEANIC, lamps=(), ambient=0.0, **QUIET)
    assert run(grey(255), flat(1.0), model).max() == 0


# --- lamps ------------------------------------------------------------------------------------


def test_a_lamp_on_the_axis_lights_the_centre_most_and_falls_off_with_distance():
    lamp = Lamp((0.0, 0.0, 0.0), power=1.0, beam_half_angle_deg=40.0)
    model = WaterModel(WaterType.CLEAR_OCEANIC, lamps=(lamp,), ambient=0.0, **QUIET)
    at_1m = run(grey(120), flat(1.0), model)[..., 1].astype(float)
    at_2m = run(grey(120), flat(2.0), model)[..., 1].astype(float)
    centre = at_1m[H // 2 - 2 : H // 2 + 2, W // 2 - 2 : W // 2 + 2].mean()
    corners = [at_1m[:4, :4], at_1m[:4, -4:], at_1m[-4:, :4], at_1m[-4:, -4:]]
    assert centre < 255.0
    assert all(centre > c.mean() + 10.0 for c in corners)
    assert at_2m[H // 2, W // 2] < 0.5 * at_1m[H // 2, W // 2]


def test_a_lamp_facing_away_does_not_light_the_scene():
    backwards = Lamp((0.0, 0.0, 0.0), beam_half_angle_deg=90.0, direction=(0.0, 0.0, -1.0))
    model = WaterModel(WaterType.CLEAR_OCEANIC, lamps=(backwards,), ambient=0.0, **QUIET)
    out = run(grey(255), flat(1.0), model)
    assert out.max() <= 1  # its light only reaches the water behind the camera


def test_lamp_direction_is_normalised_and_models_are_hashable():
    lamp = Lamp((0.1, 0.0, 0.0), direction=(0.0, 0.0, 5.0))
    assert lamp.direction == (0.0, 0.0, 1.0)
    assert hash(WaterModel(WaterType.TURBID_5C)) == hash(WaterModel(WaterType.TURBID_5C))
    assert WaterModel(WaterType.TURBID_5C).lamps == DEFAULT_LAMPS
    half_power = Lamp((0.0, 0.0, 0.0), beam_half_angle_deg=30.0)
    assert math.cos(math.radians(30.0)) ** half_power.beam_exponent == pytest.approx(0.5)


# --- forward scatter and marine snow -----------------------------------------------------------


def test_forward_scatter_blurs_more_with_range():
    rgb, _ = checker(200, 20, square_px=2)
    sharp = WaterModel(WaterType.COASTAL_1C, **QUIET)
    blurry = WaterModel(WaterType.COASTAL_1C, **{**QUIET, "blur_px": 1.0})

    def detail(model, d):
        g = run(rgb, flat(d), model)[..., 1][CENTRE].astype(float)
        return np.abs(np.diff(g, axis=1)).mean() / g.mean()

    assert detail(blurry, 0.8) < detail(sharp, 0.8)
    # Relative to the unblurred image at the same range, more detail is lost farther away.
    assert detail(blurry, 1.6) / detail(sharp, 1.6) < detail(blurry, 0.8) / detail(sharp, 0.8)


def snow_only(depth, density, seed=0, h=H, w=W, K=K, max_range=2.5):
    """Marine snow added to a black scene: the difference snow on minus snow off."""
    kw = {**QUIET, "snow_max_range_m": max_range}
    with_snow = WaterModel(WaterType.CLEAR_OCEANIC, **{**kw, "marine_snow_per_m3": density})
    without = WaterModel(WaterType.CLEAR_OCEANIC, **kw)
    rgb = grey(0, h, w)
    a = degrade(rgb, depth, K, with_snow, np.random.default_rng(seed)).astype(int)
    b = degrade(rgb, depth, K, without, np.random.default_rng(seed)).astype(int)
    assert np.all(a >= b)  # snow only adds light
    return (a - b).max(axis=-1)


def test_marine_snow_is_hidden_behind_nearer_geometry():
    depth = flat(math.inf)
    depth[:, : W // 2] = SNOW_NEAR_M  # a wall in front of every floc
    diff = snow_only(depth, density=3000.0)
    assert diff[:, : W // 2].max() == 0
    assert (diff[:, W // 2 :] > 2).sum() > 50

    # The same flocs with a wall at 0.3 m on the left: the flocs behind it disappear, the others
    # stay, and the right half does not change.
    open_water = snow_only(flat(math.inf), density=3000.0, seed=1)
    depth = flat(math.inf)
    depth[:, : W // 2] = 0.3
    walled = snow_only(depth, density=3000.0, seed=1)
    left, right = slice(None, W // 2), slice(W // 2, None)
    assert np.abs(walled[:, right] - open_water[:, right]).max() <= 1
    # Lit on the wall implies lit in open water (not brighter: saturation differs with the veil).
    assert np.all(open_water[:, left][walled[:, left] > 3] > 1)
    assert 0 < count_specks(walled[:, left]) < 0.5 * count_specks(open_water[:, left])


def count_specks(diff: np.ndarray, threshold: int = 3) -> int:
    n, _ = cv2.connectedComponents((diff > threshold).astype(np.uint8), connectivity=8)
    return n - 1


def test_marine_snow_count_scales_with_density():
    h, w = 240, 320
    fx = 0.5 * w / math.tan(math.radians(30.0))
    K_big = np.array([[fx, 0.0, (w - 1) / 2], [0.0, fx, (h - 1) / 2], [0.0, 0.0, 1.0]])
    depth = flat(math.inf, h, w)
    counts = [
        count_specks(snow_only(depth, d, seed=2, h=h, w=w, K=K_big, max_range=1.5))
        for d in (100.0, 400.0)
    ]
    assert counts[0] >= 10
    assert 2.5 < counts[1] / counts[0] < 5.5, counts
    assert snow_only(depth, 0.0, h=h, w=w, K=K_big).max() == 0


# --- validation -------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"water": "clear_oceanic"}, "water"),
        ({"turbidity": -0.1}, "turbidity"),
        ({"turbidity": math.nan}, "turbidity"),
        ({"noise_sigma": -1.0}, "noise_sigma"),
        ({"shot_noise_factor": -1.0}, "shot_noise_factor"),
        ({"ambient": -0.01}, "ambient"),
        ({"exposure": 0.0}, "exposure"),
        ({"blur_px": -1.0}, "blur_px"),
        ({"marine_snow_per_m3": -5.0}, "marine_snow_per_m3"),
        ({"marine_snow_per_m3": math.inf}, "marine_snow_per_m3"),
        ({"snow_max_range_m": 0.01}, "snow_max_range_m"),
        ({"lamps": ((0.0, 0.0, 0.0),)}, "lamps[0]"),
        ({"lamps": 3}, "lamps"),
        ({"noise_sigma": True}, "noise_sigma"),
    ],
)
def test_bad_model_fields_are_named(kwargs, field):
    args = {"water": WaterType.CLEAR_OCEANIC, **kwargs}
    with pytest.raises(WaterModelError, match=field.replace("[", r"\[")) as info:
        WaterModel(**args)
    assert isinstance(info.value, ValueError) and isinstance(info.value, TA40Error)


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"beam_half_angle_deg": 0.0}, "beam_half_angle_deg"),
        ({"beam_half_angle_deg": 90.5}, "beam_half_angle_deg"),
        ({"beam_half_angle_deg": -30.0}, "beam_half_angle_deg"),
        ({"power": -1.0}, "power"),
        ({"position_m": (0.0, 0.0)}, "position_m"),
        ({"position_m": (0.0, math.inf, 0.0)}, "position_m"),
        ({"direction": (0.0, 0.0, 0.0)}, "direction"),
    ],
)
def test_bad_lamp_fields_are_named(kwargs, field):
    args = {"position_m": (0.0, 0.0, 0.0), **kwargs}
    with pytest.raises(WaterModelError, match=field):
        Lamp(**args)


def test_beam_half_angle_of_90_degrees_is_allowed():
    assert Lamp((0.0, 0.0, 0.0), beam_half_angle_deg=90.0).beam_exponent > 0.0


@pytest.mark.parametrize(
    ("change", "arg"),
    [
        ({"rgb": grey(10).astype(np.float32)}, "rgb"),
        ({"rgb": grey(10)[..., 0]}, "rgb"),
        ({"rgb": np.zeros((H, W, 4), np.uint8)}, "rgb"),
        ({"rgb": grey(10).tolist()}, "rgb"),
        ({"depth_m": flat(1.0, H, W - 1)}, "depth_m"),
        ({"depth_m": flat(math.nan)}, "depth_m"),
        ({"depth_m": flat(0.0)}, "depth_m"),
        ({"depth_m": flat(-1.0)}, "depth_m"),
        ({"depth_m": flat(-math.inf)}, "depth_m"),
        ({"K": K[:2]}, "K"),
        ({"K": np.eye(4)}, "K"),
        ({"K": np.diag([-FX, FX, 1.0])}, "K"),
        ({"K": np.array([[FX, 0, 80], [0, FX, 60], [0, 0.1, 1]])}, "K"),
        ({"model": "clear"}, "model"),
        ({"rng": 0}, "rng"),
        ({"rng": None}, "rng"),
    ],
)
def test_bad_degrade_arguments_are_named(change, arg):
    args = {
        "rgb": grey(10),
        "depth_m": flat(1.0),
        "K": K,
        "model": WaterModel(WaterType.CLEAR_OCEANIC),
        "rng": np.random.default_rng(0),
        **change,
    }
    with pytest.raises(WaterModelError, match=arg) as info:
        degrade(**args)
    assert isinstance(info.value, ValueError)


def test_open_water_threshold_is_documented_behaviour():
    model = WaterModel(WaterType.TURBID_5C, **QUIET)
    just_below = run(grey(255), flat(OPEN_WATER_DEPTH_M * 0.999), model)
    at = run(grey(255), flat(OPEN_WATER_DEPTH_M), model)
    # In 5C water a surface 100 m away is invisible, so the threshold changes nothing there.
    np.testing.assert_array_equal(just_below, at)


# --- the implementation is the documented model ----------------------------------------------


def reference_degrade(rgb, depth, K, model):
    """The module docstring's equations, evaluated directly in float64 (no noise, snow or blur)."""
    optics = model.water.optics
    c = model.attenuation_per_m
    ambient = model.ambient * np.array(optics.ambient_rgb)
    h, w = depth.shape
    v, u = np.mgrid[0:h, 0:w].astype(float)
    p = np.einsum("ij,hwj->hwi", np.linalg.inv(K), np.stack([u, v, np.ones_like(u)], axis=-1))
    open_px = depth >= OPEN_WATER_DEPTH_M
    z = np.where(open_px, 1e4, depth)[..., None]
    X = z * p
    r = z * np.linalg.norm(p, axis=-1, keepdims=True)
    X1 = p / np.linalg.norm(p, axis=-1, keepdims=True)  # 1 m along the ray

    def lamp_light(points, lamp, c_k):
        q = points - np.array(lamp.position_m)
        dist = np.maximum(np.linalg.norm(q, axis=-1, keepdims=True), 0.01)
        cos = np.maximum(q @ np.array(lamp.direction)[:, None] / dist, 0.0)
        return lamp.power * cos**lamp.beam_exponent / dist**2 * np.exp(-c_k * dist)

    E = ambient + sum(lamp_light(X, lamp, c) for lamp in model.lamps)
    V = sum(lamp_light(X1, lamp, 0.0) for lamp in model.lamps)
    J = np.where(open_px[..., None], 0.0, rgb / 255.0)
    binf, kappa = np.array(optics.backscatter_rgb), 1.0
    B = binf * ambient * (1 - np.exp(-c * r)) + binf * V * c / (c + kappa) * (
        1 - np.exp(-(c + kappa) * r)
    )
    out = 255.0 * model.exposure * (J * E * np.exp(-c * r) + B)
    return np.clip(np.rint(out), 0, 255).astype(np.uint8)


@pytest.mark.parametrize(
    "model",
    [
        WaterModel(WaterType.CLEAR_OCEANIC, **QUIET),
        WaterModel(WaterType.COASTAL_1C, turbidity=0.7, ambient=0.3, **QUIET),
        WaterModel(WaterType.TURBID_5C, turbidity=1.8, exposure=2.0, **QUIET),
        WaterModel(
            WaterType.COASTAL_1C,
            lamps=(
                Lamp((0.1, 0.2, 0.05), power=2.0, beam_half_angle_deg=25.0, direction=(1, -1, 2)),
                Lamp((-0.3, 0.0, -0.1), power=0.5, beam_half_angle_deg=90.0),
                Lamp((0.0, 0.0, 0.0), power=0.0),
            ),
            **QUIET,
        ),
        WaterModel(WaterType.CLEAR_OCEANIC, lamps=(), ambient=1.0, **QUIET),
    ],
    ids=["clear", "coastal-daylight", "turbid-bright", "odd-lamps", "daylight-only"],
)
def test_degrade_evaluates_the_documented_model(scene, model):
    rgb, depth = scene
    K_skew = K.copy()
    K_skew[0, 1] = 3.0
    for K_used in (K, K_skew):
        out = degrade(rgb, depth, K_used, model, np.random.default_rng(0)).astype(int)
        ref = reference_degrade(rgb, depth.astype(float), K_used, model).astype(int)
        assert np.abs(out - ref).max() <= 1
        assert np.mean(out != ref) < 0.02  # only rounding ties differ


def test_noise_has_the_stated_read_and_shot_variance():
    clean_model = WaterModel(WaterType.CLEAR_OCEANIC, **QUIET)
    noisy_model = WaterModel(WaterType.CLEAR_OCEANIC, noise_sigma=2.0, shot_noise_factor=0.5,
                             marine_snow_per_m3=0.0, blur_px=0.0)  # fmt: skip
    rgb, depth = grey(200, 240, 320), flat(1.0, 240, 320)
    fx = 0.5 * 320 / math.tan(math.radians(30.0))
    K_big = np.array([[fx, 0.0, 159.5], [0.0, fx, 119.5], [0.0, 0.0, 1.0]])
    clean = degrade(rgb, depth, K_big, clean_model, np.random.default_rng(0)).astype(float)
    noisy = degrade(rgb, depth, K_big, noisy_model, np.random.default_rng(0)).astype(float)
    keep = (clean > 20) & (clean < 200)  # away from clipping
    residual = (noisy - clean)[keep]
    expected_var = 4.0 + 0.5 * clean[keep] + 1.0 / 12.0  # read + shot + rounding
    assert abs(residual.mean()) < 0.1
    assert np.mean(residual**2) == pytest.approx(expected_var.mean(), rel=0.05)
