"""A calibration session gates its rig on its own figures: a rig OpenCV's stereo step sends
astray is repaired and then accepted; a rig that fails is refused in one line, never cached,
and its refusal remembered."""

from __future__ import annotations

import json

import numpy as np
import pytest

from ta40_task.apps.sites import draw_rig
from ta40_task.config import load_env

# The rig of the site trial "ta40 sites --count 16 --seed 737373 --rigs 3" (its rig 2, a 50 mm
# baseline): in coastal water OpenCV's joint stereo refinement took it to 14.8 px rms, its
# principal point 245 px off and its hand-eye 28 mm off, and the session was accepted.
ASTRAY = (737373, 2)


def _rig_env(water: str):
    base = load_env("subsea_panel")
    rig = draw_rig(np.random.default_rng([ASTRAY[0], 1, ASTRAY[1]]), base)
    return base.with_overrides({"cameras": rig, "water": {"type": water}})


def test_a_stereo_step_that_went_astray_is_repaired_and_then_accurate():
    from ta40_task.sim.calibration_site import run_calibration

    calib, report = run_calibration(_rig_env("coastal_1c"), 0)
    assert report["accepted"] and report["gate"]["passed"]
    assert report["stereo_refinement"] == "bundle"
    assert report["repairs"][0].startswith("stereo pair re-solved by bundle adjustment")
    assert "stereo_rms_px" in report["repairs"][0]  # what failed before the repair
    assert report["reprojection_rms_px"] < 0.2
    assert report["handeye_err_mm"] < 1.0 and report["baseline_err_mm"] < 0.5  # the truth
    assert "bundle adjustment" in calib.source


def test_a_refused_rig_is_remembered_and_never_cached(tmp_path, monkeypatch):
    from ta40_task.sim import calibration_site as cs

    calls = []
    gate = {"passed": False, "figures": {"stereo_rms_px": {"value": 9.0, "limit": 1.0,
                                                           "ok": False}}}  # fmt: skip

    def refuse(config, seed, n_views, water, **kw):
        calls.append(config.id)
        raise cs.CalibrationRefusedError("calibration refused: stereo_rms_px 9 (at most 1), "
                                         "after 3 repairs (...)", gate, ("a", "b"))  # fmt: skip

    monkeypatch.setattr(cs, "run_calibration", refuse)
    with pytest.raises(cs.CalibrationRefusedError, match="stereo_rms_px 9"):
        cs.calibration_for_env("subsea_panel", seed=0, cache_dir=tmp_path)
    files = sorted(p.name for p in (tmp_path / "calibration").iterdir())
    assert len(files) == 1 and files[0].endswith("_refused.json")  # no rig file, no report
    with pytest.raises(cs.CalibrationRefusedError) as again:
        cs.calibration_for_env("subsea_panel", seed=0, cache_dir=tmp_path)
    assert calls == ["SubseaPanel-v0"]  # remembered, not run again
    assert again.value.gate == gate and again.value.repairs == ("a", "b")
    with pytest.raises(cs.CalibrationRefusedError):
        cs.cached_calibration("subsea_panel", seed=0, cache_dir=tmp_path)
    assert cs.cached_calibration("subsea_panel", seed=1, cache_dir=tmp_path) is None


def test_ta40_calibrate_cameras_shows_the_gate_and_a_refusal_in_one_line(capsys, monkeypatch):
    from ta40_task.apps import cli
    from ta40_task.sim import calibration_site as cs
    from ta40_task.vision.calibration.gate import CalibrationLimits

    # A gate no session can pass (0.001 px), one repair: the session runs, and is refused.
    strict = cs.CalibrationSettings(limits=CalibrationLimits(stereo_rms_px=1e-3), max_repairs=1)
    monkeypatch.setattr(cs, "CalibrationSettings", lambda: strict)
    code = cli.main(["calibrate-cameras", "--env", "subsea_panel", "--views", "12", "--json"])
    got = capsys.readouterr()
    out = json.loads(got.out)
    assert code == 1 and out["accepted"] is False and len(out["repairs"]) == 1
    assert out["gate"]["figures"]["stereo_rms_px"]["ok"] is False
    assert out["gate"]["figures"]["camera_rms_px"]["ok"] is True
    lines = got.err.strip().splitlines()
    assert len(lines) == 1 and "calibration refused: stereo_rms_px" in lines[0], got.err
    assert "(at most 0.001)" in lines[0]
