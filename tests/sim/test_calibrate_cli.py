"""`ta40 calibrate` on the simulated arm: the tracker and the pose measurement restore its accuracy,
and too few poses or a method that cannot measure a pose are refused in one line."""

from __future__ import annotations

import numpy as np


def test_ta40_calibrate_tracker_restores_sub_0_15_mm_accuracy(tmp_path):
    import json
    import subprocess
    import sys

    out = tmp_path / "arm.json"
    proc = subprocess.run(
        [sys.executable, "-m", "ta40_task.apps.cli", "calibrate", "--env", "subsea_panel",
         "--poses", "40", "--noise-mm", "0.1", "--method", "tracker", "--seed", "3",
         "--out", str(out), "--json"],
        capture_output=True, text=True,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    r = json.loads(proc.stdout)
    assert r["n_params"] == 25 and r["condition_number"] < 20
    assert r["rms_before_mm"] > 3.0 and r["rms_after_mm"] <= 0.15
    assert r["observability_o1"] > r["observability_o1_random_poses"]
    saved = json.loads(out.read_text())
    assert np.array(saved["eps"]).shape == (7, 6) and len(saved["errors"]) == 25
    few = subprocess.run(
        [sys.executable, "-m", "ta40_task.apps.cli", "calibrate", "--env", "subsea_panel",
         "--poses", "8", "--out", str(tmp_path / "few.json")],
        capture_output=True, text=True,
    )  # fmt: skip
    lines = [ln for ln in few.stderr.splitlines() if not ln.startswith("pybullet build")]
    assert few.returncode == 1 and len(lines) == 1 and "fewer than the 25" in lines[0]
    assert not (tmp_path / "few.json").exists()


def test_ta40_calibrate_pose_measurement_identifies_the_orientation(tmp_path):
    import json
    import subprocess
    import sys

    out = tmp_path / "arm.json"
    base = [
        sys.executable, "-m", "ta40_task.apps.cli", "calibrate", "--env", "subsea_panel_arm_errors",
        "--poses", "40", "--noise-mm", "0.1", "--seed", "1",
    ]  # fmt: skip
    proc = subprocess.run(
        [*base, "--measure", "pose", "--out", str(out), "--json"], capture_output=True, text=True
    )
    assert proc.returncode == 0, proc.stderr
    r = json.loads(proc.stdout)
    assert r["measure"] == "pose" and r["n_params"] == 30
    assert r["rms_after_mm"] <= 0.15 and r["rot_rms_after_mrad"] <= 0.2
    assert r["rot_rms_before_mrad"] > 3.0
    assert len(json.loads(out.read_text())["errors"]) == 30
    bad = subprocess.run(
        [*base, "--measure", "pose", "--method", "camera", "--out", str(tmp_path / "c.json")],
        capture_output=True, text=True,
    )  # fmt: skip
    lines = [ln for ln in bad.stderr.splitlines() if not ln.startswith("pybullet build")]
    assert bad.returncode != 0 and len(lines) == 1 and "--measure pose" in lines[0]
