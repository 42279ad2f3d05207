"""Injected faults without the simulator: the environment file's schema, the seeded schedule, and
the image health checks (each fault's effect in the simulator in ``tests/sim/test_faults.py``)."""

from __future__ import annotations

import hashlib
import json
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from ta40_task.apps.campaign import Sweep
from ta40_task.config import EnvConfigError, load_env
from ta40_task.faults import FaultKind, FaultsConfig
from ta40_task.sim.faults import FaultSchedule
from ta40_task.vision.image_health import (
    ImageHealthConfig,
    ImageHealthError,
    grey_thumbnail,
    image_health,
)

ENV = load_env("subsea_panel")
FAULTS_ENV = load_env("subsea_panel_faults")
SIZE = (640, 480)


# --- the schema ------------------------------------------------------------------------------


def test_example_file_configures_every_fault_kind():
    configured = [kind for kind, _ in FAULTS_ENV.faults.configured()]
    assert configured == list(FaultKind)
    assert FAULTS_ENV.faults.camera_blackout.cameras.value == "right"
    assert ENV.faults == FaultsConfig() and not ENV.faults.any_configured


@pytest.mark.parametrize(
    "faults, match",
    [
        ({"camera_blackout": {"start_s": 1, "cameras": "top"}}, "faults.camera_blackout.cameras"),
        ({"camera_blackout": {"duration_s": 1}}, "faults.camera_blackout.start_s: missing field"),
        ({"frozen_frame": {"start_s": [3, 1]}}, r"faults.frozen_frame.start_s: .*lo <= hi"),
        ({"frozen_frame": {"start_s": -1}}, "faults.frozen_frame.start_s: expected finite"),
        ({"lamp_failure": {"start_s": 1, "duration_s": 0}}, "faults.lamp_failure.duration_s"),
        ({"lamp_failure": {"start_s": 1, "side": "up"}}, "faults.lamp_failure.side"),
        ({"occlusion": {"start_s": 1}}, "faults.occlusion: duration_s"),
        ({"occlusion": {"start_s": 1, "duration_s": 1, "coverage": 2}},
         "faults.occlusion.coverage"),
        ({"servo_degradation": {"start_s": 1, "joint": 7}}, "faults.servo_degradation.joint"),
        ({"servo_degradation": {"start_s": 1, "gain_factor": 1.5}},
         "faults.servo_degradation.gain_factor"),
        ({"encoder_glitch": {"start_s": 1, "mode": "wobble"}}, "faults.encoder_glitch.mode"),
        ({"encoder_glitch": {"start_s": 1, "jump_rad": 0}}, "faults.encoder_glitch: jump_rad"),
        ({"mount_shift": {"start_s": 1, "duration_s": 2}}, "faults.mount_shift.duration_s"),
        ({"gusts": {"start_s": 1, "amplitude": 2}}, "faults.gusts.amplitude: unknown field"),
        ({"earthquake": {"start_s": 1}}, "faults.earthquake: unknown field"),
    ],
)  # fmt: skip
def test_bad_fault_fields_give_one_line_naming_the_file_and_field(tmp_path, faults, match):
    raw = yaml.safe_load(Path(ENV.source).read_text())
    raw["faults"] = faults
    path = tmp_path / "site.yaml"
    path.write_text(yaml.safe_dump(raw))
    with pytest.raises(EnvConfigError, match=match) as info:
        load_env(path)
    assert str(path) in str(info.value) and "\n" not in str(info.value)


def test_a_sweep_reaches_a_fault_field():
    sweep = Sweep.parse("faults.camera_blackout.start_s=5,10,15")
    assert sweep.values == (5.0, 10.0, 15.0)
    swept = FAULTS_ENV.with_overrides(sweep.override(10.0))
    assert swept.faults.camera_blackout.start_s == 10.0
    assert swept.faults.camera_blackout.cameras.value == "right"  # the rest of the entry stays
    added = ENV.with_overrides(sweep.override(5.0))  # a file without the fault gets one
    assert added.faults.camera_blackout.start_s == 5.0
    assert added.config_hash() != ENV.config_hash()


def test_config_hash_of_files_without_faults_ignores_the_section():
    content = ENV.model_dump(mode="json", exclude={"faults"})
    del content["site"]["panel"]["texture"]["style"]  # a rich face, as before texture styles
    del content["cameras"]["calibrated_at"]  # its own site, as before calibration sites
    text = json.dumps(content, sort_keys=True)
    assert ENV.config_hash() == hashlib.sha256(text.encode()).hexdigest()[:16]
    plain = ENV.with_overrides({"site": {"panel": {"texture": {"style": "plain"}}}})
    assert plain.config_hash() != ENV.config_hash()
    elsewhere = ENV.with_overrides({"cameras": {"calibrated_at": "subsea_panel"}})
    assert elsewhere.config_hash() != ENV.config_hash()


def test_schedule_is_drawn_from_the_seed_within_its_ranges():
    def log(seed: int, faults: FaultsConfig) -> list[dict]:
        return FaultSchedule(faults, np.random.default_rng(seed), SIZE).true_log()

    a, b, c = (log(s, FAULTS_ENV.faults) for s in (7, 7, 8))
    assert a == b and a != c
    by_kind = {e["kind"]: e for e in a}
    assert 3.0 <= by_kind["camera_blackout"]["start_s"] <= 6.0
    assert by_kind["camera_blackout"]["end_s"] == pytest.approx(
        by_kind["camera_blackout"]["start_s"] + 1.5
    )
    assert by_kind["mount_shift"]["end_s"] is None
    json.dumps(a)  # JSON-ready
    # Each kind draws from its own stream: dropping the others leaves its draw as it was.
    only = FaultsConfig(camera_blackout=FAULTS_ENV.faults.camera_blackout)
    assert log(7, only) == [by_kind["camera_blackout"]]


# --- the image health checks (synthetic images) ----------------------------------------------


def _scene(rng: np.random.Generator, noise: float = 2.0) -> np.ndarray:
    """A textured synthetic frame (H, W, 3) uint8 with read noise."""
    y, x = np.mgrid[0:480, 0:640]
    base = 100 + 60 * np.sin(x / 23.0) * np.cos(y / 31.0)
    img = base[..., None] + rng.normal(0.0, noise, (480, 640, 3))
    return np.clip(np.rint(img), 0, 255).astype(np.uint8)


def test_image_health_flags_black_frames():
    rng = np.random.default_rng(0)
    black = np.clip(rng.normal(1.0, 1.0, (480, 640, 3)), 0, 255).astype(np.uint8)
    h = image_health(black)
    assert h.black and not h.frozen and not h.usable and math.isnan(h.change)
    dim = (_scene(rng) * 0.15).astype(np.uint8)  # dark, but with structure
    assert not image_health(dim).black
    assert not image_health(_scene(rng)).black


def test_image_health_tells_a_repeated_frame_from_a_live_still_one():
    rng = np.random.default_rng(1)
    a = _scene(rng)
    b = _scene(rng)  # the same view, fresh read noise
    assert image_health(a, a.copy()).frozen
    live = image_health(b, a)
    assert not live.frozen and live.change > 3 * ImageHealthConfig().frozen_change
    shifted = np.roll(a, 5, axis=1)
    assert not image_health(shifted, a).frozen
    black = np.zeros_like(a)
    assert not image_health(black, black).frozen  # black, not frozen


def test_image_health_levels_and_validation():
    rng = np.random.default_rng(2)
    a = _scene(rng)
    h = image_health(a)
    assert h.mean_level == pytest.approx(100.0, abs=3.0)
    assert 20.0 < h.contrast < 40.0 and not h.low_contrast
    flat = np.full((480, 640, 3), 120, np.uint8)
    assert image_health(flat).low_contrast
    assert grey_thumbnail(a).shape == (60, 80)
    assert grey_thumbnail(a[:, :, 0], 1).shape == (480, 640)
    with pytest.raises(ImageHealthError, match="image"):
        image_health(np.zeros((4, 4, 4), np.uint8))
    with pytest.raises(ImageHealthError, match="previous"):
        image_health(a, a[:100])
    with pytest.raises(ImageHealthError, match="downsample"):
        ImageHealthConfig(downsample=0)
    with pytest.raises(ImageHealthError, match="frozen_change"):
        ImageHealthConfig(frozen_change=-1.0)
