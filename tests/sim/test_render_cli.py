"""`ta40 render` and `ta40 bench sim`: the files and keys outside checks rely on."""

from __future__ import annotations

import json
import subprocess
import sys

import cv2
import numpy as np

from ta40_task.vision.camera import APPENDIX_B_LEFT, APPENDIX_B_RIGHT


def run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "ta40_task.apps.cli", *args], capture_output=True, text=True
    )


def test_render_writes_images_depth_and_meta(tmp_path):
    out = tmp_path / "r"
    proc = run("render", "--env", "subsea_panel", "--seed", "3", "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    for name in ("left.png", "right.png", "left_depth.npy", "right_depth.npy", "meta.json"):
        assert (out / name).is_file(), name
    meta = json.loads((out / "meta.json").read_text())
    np.testing.assert_allclose(meta["K_left"], APPENDIX_B_LEFT.K)
    np.testing.assert_allclose(meta["K_right"], APPENDIX_B_RIGHT.K)
    for key in ("T_world_left", "T_world_right", "T_world_base", "T_world_panel"):
        T = np.array(meta[key])
        assert T.shape == (4, 4)
        np.testing.assert_allclose(T[:3, :3] @ T[:3, :3].T, np.eye(3), atol=1e-9)
    img = cv2.imread(str(out / "left.png"))
    assert img.shape == (480, 640, 3)
    depth = np.load(out / "left_depth.npy")
    assert depth.shape == (480, 640) and depth.dtype == np.float32
    # The panel centre, projected with K and the camera pose, lies where the depth says.
    T_lp = np.linalg.inv(np.array(meta["T_world_left"])) @ np.array(meta["T_world_panel"])
    u, v, w = np.array(meta["K_left"]) @ T_lp[:3, 3]
    u, v = u / w, v / w
    assert 0 <= u < 640 and 0 <= v < 480
    assert abs(depth[round(v), round(u)] - T_lp[2, 3]) < 0.02
    # The baseline between the two cameras is 50 mm along the left camera's x.
    T_lr = np.linalg.inv(np.array(meta["T_world_left"])) @ np.array(meta["T_world_right"])
    np.testing.assert_allclose(T_lr[:3, 3], (0.05, 0, 0), atol=1e-9)


def test_render_with_joints_and_bad_joints(tmp_path):
    proc = run("render", "--env", "subsea_panel", "--out", str(tmp_path / "a"),
               "--joints", "0.7,1.4,-0.9,0.0,0.8,1.5", "--json")  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    meta = json.loads(proc.stdout)
    np.testing.assert_allclose(meta["joints_rad"], [0.7, 1.4, -0.9, 0.0, 0.8, 1.5], atol=1e-9)
    proc = run("render", "--env", "subsea_panel", "--out", str(tmp_path / "b"), "--joints", "1,2")
    assert proc.returncode == 2 and "--joints" in proc.stderr and "Traceback" not in proc.stderr


def test_bench_sim_json_keys():
    proc = run("bench", "sim", "--json", "--steps", "240", "--pairs", "1")
    assert proc.returncode == 0, proc.stderr
    r = json.loads(proc.stdout)
    for key in (
        "physics_steps_per_s",
        "stereo_pair_ms",
        "stereo_pair_water_ms",
        "versions",
        "seed",
    ):
        assert key in r
    assert r["arm_moved_rad"] > 0.01 and r["physics_steps"] == 240
