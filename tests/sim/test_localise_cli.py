"""`ta40 localise`: the summary keys outside checks rely on, and its one-line errors."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from ta40_task.config import load_env
from ta40_task.sim.world import StereoRig
from ta40_task.vision.rig import StereoCalibration

KEYS = {"n", "failures", "pos_err_mm", "rot_err_deg", "latency_ms", "inliers", "seed", "versions"}


@pytest.fixture(scope="module")
def calibration_file(tmp_path_factory):
    # The rig's design values in a calibration file: this checks the command, not calibration.
    rig = StereoRig.from_config(load_env("subsea_panel"))
    calib = StereoCalibration(rig.left, rig.right, np.zeros(5), np.zeros(5), rig.T_left_right,
                              rig.T_flange_left, source="design values (test)")  # fmt: skip
    return calib.save(tmp_path_factory.mktemp("cal") / "rig.json")


def run(*args):
    return subprocess.run(
        [sys.executable, "-m", "ta40_task.apps.cli", *args], capture_output=True, text=True
    )


def test_localise_summary(calibration_file):
    proc = run("localise", "--env", "subsea_panel_docked", "--episodes", "3", "--seed", "40",
               "--calibration", str(calibration_file), "--json")  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    r = json.loads(proc.stdout)
    assert r.keys() >= KEYS
    assert r["n"] == 3 and r["seed"] == 40
    assert r["failures"] == 0 and r["silent_wrong_poses"] == 0
    assert r["pos_err_mm"]["median"] < 3.0
    assert set(r["pos_err_mm"]) == {"median", "p95", "max"}
    assert set(r["latency_ms"]) == {"median", "p95"}
    assert set(r["interface_pos_err_mm"]) == {"HS-1", "V-101"}


def test_localise_bad_calibration_file(tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text('{"format": "ta40_task.stereo_calibration/1", "left": {}}')
    proc = run("localise", "--env", "subsea_panel", "--episodes", "1", "--calibration", str(bad))
    assert proc.returncode == 1
    lines = [ln for ln in proc.stderr.splitlines() if not ln.startswith("pybullet build")]
    assert len(lines) == 1 and str(bad) in lines[0] and "Traceback" not in proc.stderr
    proc = run("localise", "--env", "subsea_panel", "--calibration", str(tmp_path / "none.json"))
    assert proc.returncode == 1 and "calibration file not found" in proc.stderr


def test_calibrate_cameras_report_keys_and_file(tmp_path):
    out = tmp_path / "rig.json"
    proc = run("calibrate-cameras", "--env", "subsea_panel", "--views", "12", "--no-water",
               "--out", str(out), "--json")  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    r = json.loads(proc.stdout)
    for key in ("reprojection_rms_px", "fx_err_px", "cx_err_px", "baseline_err_mm",
                "stereo_yaw_err_deg", "handeye_err_mm", "handeye_err_deg"):  # fmt: skip
        assert isinstance(r[key], float), key
    calib = StereoCalibration.load(out)
    assert abs(calib.baseline_m - 0.05) < 1e-3
