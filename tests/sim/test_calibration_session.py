"""The simulated calibration session: the planning of its views (reachable, clear of the panel,
for another rig; refused with what ruled them out), behaviour and loose tolerances (the acceptance
numbers are measured by ``scripts/calibrate_report.py``), its cache, and the board in a render."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from ta40_task.config import load_env
from ta40_task.vision.calibration import CharucoBoardSpec, HandEyeMethod, detect_charuco
from ta40_task.vision.rig import StereoCalibration

SPEC = CharucoBoardSpec()


def _T(rotvec=(0.0, 0.0, 0.0), t=(0.0, 0.0, 0.0)) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = Rotation.from_rotvec(rotvec).as_matrix()
    T[:3, 3] = t
    return T


# --- in the simulator ---------------------------------------------------------------------------


@pytest.fixture(scope="module")
def sim_calibration():
    """One short calibration session (the world is closed inside ``run_calibration``)."""
    from ta40_task.sim.calibration_site import run_calibration

    return run_calibration(load_env("subsea_panel"), seed=3, n_views=12, water=True)


REPORT_KEYS = {
    "accepted", "reprojection_rms_px", "fx_err_px", "cx_err_px", "baseline_err_mm",
    "stereo_yaw_err_deg", "handeye_err_mm", "handeye_err_deg", "n_views", "n_views_planned",
    "n_views_used", "seed", "handeye_method_errors", "water", "gate", "repairs",
    "stereo_refinement",
}  # fmt: skip


def test_run_calibration_meets_loose_tolerances(sim_calibration):
    calib, report = sim_calibration
    assert isinstance(calib, StereoCalibration)
    assert set(report) == REPORT_KEYS
    json.dumps(report)
    assert report["n_views"] == report["n_views_planned"] == 12
    assert report["seed"] == 3 and report["water"] is True
    assert report["n_views_used"] >= 10
    assert report["reprojection_rms_px"] < 0.5
    assert report["fx_err_px"] < 1.0
    assert report["cx_err_px"] < 1.5
    assert report["baseline_err_mm"] < 0.5
    assert report["stereo_yaw_err_deg"] < 0.1
    assert report["handeye_err_mm"] < 2.0
    assert report["handeye_err_deg"] < 0.2
    assert set(report["handeye_method_errors"]) == {m.name for m in HandEyeMethod} | {"refined"}
    assert np.abs(calib.dist_left).max() < 0.05 and np.abs(calib.dist_right).max() < 0.05
    assert "ChArUco" in calib.source
    # The reference rig passes its gate as it is: no repair, OpenCV's joint refinement.
    assert report["accepted"] and report["gate"]["passed"] and report["repairs"] == []
    assert report["stereo_refinement"] == "joint"


def test_sim_calibration_round_trips_through_json(sim_calibration, tmp_path):
    calib, _ = sim_calibration
    loaded = StereoCalibration.load(calib.save(tmp_path / "rig.json"))
    assert loaded.left == calib.left and loaded.right == calib.right
    np.testing.assert_array_equal(loaded.T_flange_left, calib.T_flange_left)
    np.testing.assert_array_equal(loaded.T_left_right, calib.T_left_right)
    np.testing.assert_array_equal(loaded.dist_left, calib.dist_left)
    assert loaded.reprojection_rms_px == calib.reprojection_rms_px
    assert loaded.source == calib.source


def test_calibration_for_env_caches(sim_calibration, tmp_path, monkeypatch):
    from ta40_task.sim import calibration_site

    calls = []

    def fake_run(config, seed, n_views, water, **kw):
        calls.append((config.id, seed, n_views, water, kw))
        return sim_calibration

    monkeypatch.setattr(calibration_site, "run_calibration", fake_run)
    first = calibration_site.calibration_for_env("subsea_panel", seed=5, cache_dir=tmp_path)
    again = calibration_site.calibration_for_env("subsea_panel", seed=5, cache_dir=tmp_path)
    assert len(calls) == 1 and calls[0][:4] == ("SubseaPanel-v0", 5, 30, True)
    np.testing.assert_array_equal(again.T_flange_left, first.T_flange_left)
    files = sorted(p.name for p in (tmp_path / "calibration").iterdir())
    assert len(files) == 2 and any(f.endswith("_report.json") for f in files)
    # Another seed is another file; an unreadable file is recomputed.
    calibration_site.calibration_for_env(load_env("subsea_panel"), seed=6, cache_dir=tmp_path)
    assert len(calls) == 2
    cached = next(p for p in (tmp_path / "calibration").glob("*.json") if "report" not in p.name)
    cached.write_text("{not json")
    calibration_site.calibration_for_env("subsea_panel", seed=5, cache_dir=tmp_path)
    calibration_site.calibration_for_env("subsea_panel", seed=6, cache_dir=tmp_path)
    assert len(calls) == 3


def test_view_plan_is_seeded_and_reachable():
    from ta40_task.kinematics import TA40
    from ta40_task.panel.interfaces import ToolKind
    from ta40_task.sim.calibration_site import plan_views
    from ta40_task.sim.urdf import robot_with_tool

    config = load_env("subsea_panel")
    robot = robot_with_tool(ToolKind.HOT_STAB, TA40)
    q0 = np.radians([40.0, 62.0, -72.0, 0.0, 122.0, 90.0])
    qs = plan_views(config, robot, q0, 10, np.random.default_rng(1))
    again = plan_views(config, robot, q0, 10, np.random.default_rng(1))
    np.testing.assert_array_equal(qs, again)
    assert qs.shape == (10, 6) and np.all(robot.within_limits(qs))


OTHER_RIG = {"cameras": {
    "baseline_m": 0.08,
    "T_flange_left": {"xyz_m": [-0.04, -0.155, 0.115], "rpy_deg": [-22.0, 0.0, 0.0]},
    "left": {"fx": 540.0, "fy": 540.0, "cx": 322.0, "cy": 236.0, "width_px": 640, "height_px": 480},
    "right": {"fx": 541.0, "fy": 540.5, "cx": 318.0, "cy": 243.0, "width_px": 640,
              "height_px": 480},
}}  # fmt: skip
"""A rig unlike the reference: the mount 15 mm further out, an 80 mm baseline, wider lenses. The
first 60 candidates chain into only 16 views for it."""


def _views_and_chain(config, n: int):
    from ta40_task.kinematics import TA40, fk
    from ta40_task.panel.interfaces import ToolKind
    from ta40_task.sim.calibration_site import BoardMount, plan_views
    from ta40_task.sim.urdf import robot_with_tool

    robot = robot_with_tool(ToolKind.HOT_STAB, TA40)
    q0 = np.radians([40.0, 62.0, -72.0, 0.0, 122.0, 90.0])
    qs = plan_views(config, robot, q0, n, np.random.default_rng(0))
    T_face_base = np.linalg.inv(BoardMount().T_base_face(config))
    cams = T_face_base @ fk(qs, robot) @ config.cameras.T_flange_left.T
    return qs, robot, cams


def test_another_rig_gets_its_calibration_views_planned():
    config = load_env("subsea_panel").with_overrides(OTHER_RIG)
    qs, robot, cams = _views_and_chain(config, 30)
    assert qs.shape == (30, 6) and np.all(robot.within_limits(qs))
    # Every camera is above the board, looking down at it, within the planned range.
    assert np.all(cams[:, 2, 3] > 0.3) and np.all(cams[:, 2, 2] < 0.0)
    assert len({tuple(np.round(q, 6)) for q in qs}) == 30


def test_a_start_near_a_close_panel_may_be_left_for_the_board():
    """A panel 15 cm nearer and 14 cm lower than the reference: the survey pose the arm starts
    from lies inside the panel's box inflated by the docking envelope. Leaving it is allowed."""
    from ta40_task.panel.interfaces import ToolKind
    from ta40_task.sim.calibration_site import BoardMount, _Obstacles, plan_views
    from ta40_task.sim.urdf import robot_with_tool
    from ta40_task.tasks.survey_plan import Q_REF, SurveyRig, survey_start

    config = load_env("subsea_panel").with_overrides({"site": {"panel": {"T_world_panel": {
        "xyz_m": [1.7542, -0.0951, 1.0644], "rpy_deg": [91.384, 0.0, -96.932]}}}})
    robot = robot_with_tool(ToolKind.HOT_STAB)
    c = config.cameras
    rig = SurveyRig.design(c)
    T_panel_dock = np.linalg.inv(config.site.panel.T_world_panel.T) @ config.rov.T_world_dock.T
    q0 = survey_start(T_panel_dock, robot, rig, tuple(config.site.panel.size_m), 1.0, Q_REF)
    obstacles = _Obstacles.from_config(config, BoardMount().T_base_face(config), SPEC, 0.12)
    assert not obstacles.clear(q0, robot, c.T_flange_left.T)
    qs = plan_views(config, robot, q0, 30, np.random.default_rng(0))
    assert len(qs) >= 15
    assert all(obstacles.clear(q, robot, c.T_flange_left.T) for q in qs)


def test_too_few_views_is_refused_with_what_ruled_them_out():
    from ta40_task.sim.calibration_site import CalibrationSiteError

    # A board mount too low for the arm: its views are out of reach.
    config = load_env("subsea_panel").with_overrides(OTHER_RIG)
    from ta40_task.panel.interfaces import ToolKind
    from ta40_task.sim.calibration_site import BoardMount, ViewPlanParams, plan_views
    from ta40_task.sim.urdf import robot_with_tool

    robot = robot_with_tool(ToolKind.HOT_STAB)
    q0 = np.radians([40.0, 62.0, -72.0, 0.0, 122.0, 90.0])
    with pytest.raises(CalibrationSiteError, match=r"only 0 calibration views \(15 at least\)"
                       r".* are out of the arm's reach"):  # fmt: skip
        plan_views(config, robot, q0, 30, np.random.default_rng(0),
                   mount=BoardMount(down_m=2.5), params=ViewPlanParams(max_tries=3000))  # fmt: skip


def test_board_is_detected_in_a_render_and_not_without_it():
    from ta40_task.sim.calibration_site import BoardMount
    from ta40_task.sim.world import SubseaWorld

    config = load_env("subsea_panel")
    mount = BoardMount()
    with SubseaWorld(config, 0) as world:
        T_world_face = world.true_T_world_base() @ mount.T_base_face(config)
        world.add_textured_plate(mount.texture(SPEC), SPEC.size_m, T_world_face)
        # A camera 0.6 m above the board, looking down at it, image x along the board's x.
        T_face_cam = _T(np.radians([180.0, 0.0, 0.0]), (0.0, 0.0, 0.6))
        T_world_cam = T_world_face @ T_face_cam
        cam = world.rig.left
        img = world.render_view(cam, T_world_cam, water=True).rgb
        det = detect_charuco(img, SPEC)
        assert det.ids.size >= 30
        T_cam_board = np.linalg.inv(T_face_cam) @ SPEC.T_face_board
        p = SPEC.object_points(det.ids) @ T_cam_board[:3, :3].T + T_cam_board[:3, 3]
        err = np.linalg.norm(det.corners_px - cam.project(p), axis=1)
        assert np.median(err) < 0.2 and err.max() < 1.0
        # Looking away, over the sea floor with no board: nothing, and no error.
        T_away = T_world_face @ _T(np.radians([180.0, 0.0, 0.0]), (3.0, 0.0, 0.6))
        assert detect_charuco(world.render_view(cam, T_away, water=True).rgb, SPEC).empty
