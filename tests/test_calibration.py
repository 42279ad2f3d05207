"""ChArUco stereo and hand-eye calibration: synthetic exact data, bad inputs, and the simulated
calibration session (behaviour and loose tolerances; the acceptance numbers are measured by
``scripts/calibrate_report.py``)."""

from __future__ import annotations

import json
import math

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from ta40_task.config import load_env
from ta40_task.kinematics.se3 import rotation_angle_rad
from ta40_task.vision.calibration import (
    ArucoDictionary,
    CalibrationInputError,
    CharucoBoardSpec,
    CharucoDetection,
    DistortionModel,
    HandEyeMethod,
    StereoRefinement,
    board_image,
    board_in_base,
    board_pose,
    calibrate_camera,
    calibrate_hand_eye,
    calibrate_hand_eye_all,
    calibrate_stereo,
    detect_charuco,
    refine_hand_eye,
    stereo_yaw_rad,
)
from ta40_task.vision.camera import PinholeCamera
from ta40_task.vision.rig import StereoCalibration

SPEC = CharucoBoardSpec()
LEFT = PinholeCamera(622.72, 622.73, 319.65, 240.02)
RIGHT = PinholeCamera(622.00, 621.91, 319.85, 239.64)
SIZE = (640, 480)


def _T(rotvec=(0.0, 0.0, 0.0), t=(0.0, 0.0, 0.0)) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = Rotation.from_rotvec(rotvec).as_matrix()
    T[:3, 3] = t
    return T


# A slightly imperfect rig: the right camera 50 mm along x, yawed 0.3 deg, rolled 0.1 deg.
T_LEFT_RIGHT = _T(np.radians([0.0, 0.3, 0.1]), (0.05, 0.0004, -0.0002))
X_TRUE = _T(np.radians([-22.0, 0.0, 0.0]), (-0.025, -0.14, 0.10))  # T_flange_left


def _board_views(rng: np.random.Generator, n: int) -> list[np.ndarray]:
    """Board poses in the left camera, 0.4-0.9 m, tilted up to 40 deg, board in view."""
    w, h = SPEC.size_m
    out = []
    while len(out) < n:
        R = Rotation.from_euler("xyz", rng.uniform(-40, 40, 3), degrees=True).as_matrix()
        centre = np.array([*rng.uniform(-0.05, 0.05, 2), rng.uniform(0.4, 0.9)])
        T = np.eye(4)
        T[:3, :3] = R
        T[:3, 3] = centre - R @ np.array([w / 2, h / 2, 0.0])
        out.append(T)
    return out


def _project(cam, T_cam_board, dist=None, ids=None):
    ids = np.arange(SPEC.n_corners) if ids is None else ids
    obj = SPEC.object_points(ids)
    rvec = cv2.Rodrigues(T_cam_board[:3, :3])[0]
    d = np.zeros(5) if dist is None else np.asarray(dist, dtype=float)
    uv = cv2.projectPoints(obj, rvec, T_cam_board[:3, 3], cam.K, d)[0].reshape(-1, 2)
    inside = (uv[:, 0] > 0) & (uv[:, 0] < 639) & (uv[:, 1] > 0) & (uv[:, 1] < 479)
    return CharucoDetection(ids[inside].astype(np.int32), uv[inside])


def _stereo_views(rng, n, dist_l=None, dist_r=None):
    poses = _board_views(rng, n)
    T_right_left = np.linalg.inv(T_LEFT_RIGHT)
    views_l = [_project(LEFT, T, dist_l) for T in poses]
    views_r = [_project(RIGHT, T_right_left @ T, dist_r) for T in poses]
    return views_l, views_r, poses


# --- the board ----------------------------------------------------------------------------------


def test_board_spec_geometry():
    assert SPEC.size_m == pytest.approx((0.36, 0.24))
    assert SPEC.n_corners == 40
    obj = SPEC.object_points()
    assert obj.shape == (40, 3)
    np.testing.assert_allclose(obj[0], [0.04, 0.04, 0.0])
    np.testing.assert_allclose(obj[39], [0.32, 0.20, 0.0])
    # The board frame in the face frame: board origin at the face's top-left corner.
    np.testing.assert_allclose(SPEC.T_face_board[:3, 3], [-0.18, 0.12, 0.0])


@pytest.mark.parametrize(
    "kwargs",
    [
        {"squares_x": 2},
        {"squares_y": 4.5},
        {"square_length_m": -0.04},
        {"marker_length_m": 0.05},
        {"dictionary": "DICT_5X5_100"},
        {"squares_x": 20, "squares_y": 20, "dictionary": ArucoDictionary.DICT_4X4_50},
    ],
)
def test_board_spec_rejects_bad_fields(kwargs):
    with pytest.raises(CalibrationInputError):
        CharucoBoardSpec(**kwargs)


def test_object_points_rejects_bad_ids():
    with pytest.raises(CalibrationInputError, match="ids"):
        SPEC.object_points(np.array([0, 40]))


def test_board_image_corners_are_where_the_geometry_says():
    ppm = 4.0
    img = board_image(SPEC, ppm)
    assert img.shape == (960, 1440, 3) and img.dtype == np.uint8
    det = detect_charuco(img, SPEC)
    assert det.ids.tolist() == list(range(40))
    expected = SPEC.object_points(det.ids)[:, :2] * ppm * 1000.0 - 0.5
    np.testing.assert_allclose(det.corners_px, expected, atol=0.1)


def test_board_image_grey_levels_and_bad_arguments():
    img = board_image(SPEC, 2.0, white=128, black=10)
    assert set(np.unique(img)) <= set(range(10, 129)) and img.max() == 128
    with pytest.raises(CalibrationInputError, match="px_per_mm"):
        board_image(SPEC, 1.01)
    with pytest.raises(CalibrationInputError, match="white/black"):
        board_image(SPEC, 2.0, white=10, black=20)


def test_detection_empty_without_a_board_and_rejects_bad_images():
    det = detect_charuco(np.full((480, 640, 3), 90, np.uint8), SPEC)
    assert det.empty and det.ids.shape == (0,) and det.corners_px.shape == (0, 2)
    with pytest.raises(CalibrationInputError, match="dtype"):
        detect_charuco(np.zeros((480, 640, 3), np.float32), SPEC)
    with pytest.raises(CalibrationInputError, match="shape"):
        detect_charuco(np.zeros((480, 640, 4), np.uint8), SPEC)
    with pytest.raises(CalibrationInputError, match="numpy array"):
        detect_charuco([[0]], SPEC)


# --- stereo ---------------------------------------------------------------------------------


@pytest.mark.parametrize("refinement", list(StereoRefinement))
def test_calibrate_stereo_recovers_a_synthetic_rig(refinement):
    views_l, views_r, poses = _stereo_views(np.random.default_rng(1), 15)
    res = calibrate_stereo(views_l, views_r, SPEC, SIZE, refinement=refinement)
    for est, true in ((res.left, LEFT), (res.right, RIGHT)):
        for f in ("fx", "fy", "cx", "cy"):
            assert getattr(est, f) == pytest.approx(getattr(true, f), abs=2e-3), f
    np.testing.assert_allclose(res.dist_left, 0.0, atol=1e-5)
    np.testing.assert_allclose(res.dist_right, 0.0, atol=1e-5)
    np.testing.assert_allclose(res.T_left_right[:3, 3], T_LEFT_RIGHT[:3, 3], atol=1e-6)
    assert rotation_angle_rad(res.T_left_right[:3, :3].T @ T_LEFT_RIGHT[:3, :3]) < 1e-6
    assert stereo_yaw_rad(res.T_left_right) == pytest.approx(math.radians(0.3), abs=1e-6)
    assert res.rms_px < 1e-3
    assert len(res.view_indices) == 15
    np.testing.assert_allclose(res.T_left_board[:, :3, 3], np.array(poses)[:, :3, 3], atol=1e-6)
    calib = res.to_stereo_calibration(X_TRUE, "synthetic")
    assert calib.baseline_m == pytest.approx(np.linalg.norm(T_LEFT_RIGHT[:3, 3]))


def test_calibrate_camera_recovers_distortion():
    dist = np.array([-0.12, 0.05, 0.0, 0.0, 0.0])
    poses = _board_views(np.random.default_rng(2), 15)
    views = [_project(LEFT, T, dist) for T in poses]
    res = calibrate_camera(views, SPEC, SIZE, distortion=DistortionModel.RADIAL_2)
    np.testing.assert_allclose(res.dist, dist, atol=1e-4)
    assert res.camera.fx == pytest.approx(LEFT.fx, abs=5e-3)
    assert res.camera.cx == pytest.approx(LEFT.cx, abs=5e-3)


def test_outlier_corners_are_rejected():
    views_l, views_r, _ = _stereo_views(np.random.default_rng(3), 12)
    bad = views_l[4]
    corners = bad.corners_px.copy()
    corners[7] += (4.0, -3.0)
    views_l[4] = CharucoDetection(bad.ids, corners)
    res = calibrate_stereo(views_l, views_r, SPEC, SIZE)
    cleaned = res.left_result.views[4]
    assert bad.ids[7] not in cleaned.ids and cleaned.ids.size == bad.ids.size - 1
    assert res.left.fx == pytest.approx(LEFT.fx, abs=2e-3)
    assert res.rms_px < 1e-3


def test_calibrate_stereo_rejects_bad_inputs():
    views_l, views_r, _ = _stereo_views(np.random.default_rng(4), 6)
    with pytest.raises(CalibrationInputError, match="views_right"):
        calibrate_stereo(views_l, views_r[:-1], SPEC, SIZE)
    with pytest.raises(CalibrationInputError, match="views_left: need at least 4"):
        calibrate_stereo(views_l[:3], views_r[:3], SPEC, SIZE)
    with pytest.raises(CalibrationInputError, match="image_size"):
        calibrate_stereo(views_l, views_r, SPEC, (640.5, 480))
    with pytest.raises(CalibrationInputError, match="corners_px"):
        calibrate_stereo([(views_l[0].ids, views_l[0].corners_px[:-1]), *views_l[1:]],
                         views_r, SPEC, SIZE)  # fmt: skip
    with pytest.raises(CalibrationInputError, match=r"views_left\[0\]: expected an"):
        calibrate_stereo([np.zeros(3), *views_l[1:]], views_r, SPEC, SIZE)
    with pytest.raises(CalibrationInputError, match="distortion"):
        calibrate_stereo(views_l, views_r, SPEC, SIZE, distortion="k1k2")
    # Views with too few corners do not count.
    few = [CharucoDetection(v.ids[:5], v.corners_px[:5]) for v in views_l]
    with pytest.raises(CalibrationInputError, match="need at least"):
        calibrate_stereo(few, views_r, SPEC, SIZE)


# --- hand-eye -----------------------------------------------------------------------------------


def _hand_eye_data(rng: np.random.Generator, n: int, X: np.ndarray = X_TRUE):
    """Flange poses around a fixed board, and the board in the camera (exact)."""
    T_base_board = _T(np.radians([180.0, 0.0, 40.0]), (0.77, 0.64, -0.8))
    A, B = [], []
    for _ in range(n):
        A_i = _T(rng.normal(0.0, 0.5, 3), rng.uniform(-0.3, 0.3, 3) + (0.8, 0.6, 0.0))
        A.append(A_i)
        B.append(np.linalg.inv(X) @ np.linalg.inv(A_i) @ T_base_board)
    return np.array(A), np.array(B), T_base_board


def _pose_close(T_est, T_true, tol_m=1e-6, tol_rad=1e-6):
    assert np.linalg.norm(T_est[:3, 3] - T_true[:3, 3]) < tol_m
    assert rotation_angle_rad(T_est[:3, :3].T @ T_true[:3, :3]) < tol_rad


@pytest.mark.parametrize("method", list(HandEyeMethod))
def test_every_hand_eye_method_recovers_X_exactly(method):
    A, B, _ = _hand_eye_data(np.random.default_rng(5), 12)
    _pose_close(calibrate_hand_eye(A, B, method), X_TRUE)


def test_calibrate_hand_eye_all_and_board_in_base():
    A, B, T_base_board = _hand_eye_data(np.random.default_rng(6), 10)
    results = calibrate_hand_eye_all(list(A), list(B))
    assert set(results) == set(HandEyeMethod)
    for X in results.values():
        _pose_close(X, X_TRUE)
    _pose_close(board_in_base(A, B, X_TRUE), T_base_board)


@settings(max_examples=20, deadline=None)
@given(
    rotvec=st.tuples(*[st.floats(-2.0, 2.0)] * 3),
    t=st.tuples(*[st.floats(-0.3, 0.3)] * 3),
    seed=st.integers(0, 2**16),
)
def test_hand_eye_recovers_any_mount(rotvec, t, seed):
    X = _T(rotvec, t)
    A, B, _ = _hand_eye_data(np.random.default_rng(seed), 8, X)
    _pose_close(calibrate_hand_eye(A, B, HandEyeMethod.PARK), X, 1e-6, 1e-6)


def test_refine_hand_eye_recovers_X_from_pixels():
    # Views that show the board: its poses in the camera first, the flange poses from them.
    T_base_board = _T(np.radians([180.0, 0.0, 40.0]), (0.77, 0.64, -0.8))
    B = np.array(_board_views(np.random.default_rng(7), 10))
    A = np.array([T_base_board @ np.linalg.inv(B_i) @ np.linalg.inv(X_TRUE) for B_i in B])
    T_right_left = np.linalg.inv(T_LEFT_RIGHT)
    views_l = [_project(LEFT, B_i) for B_i in B]
    views_r = [_project(RIGHT, T_right_left @ B_i) for B_i in B]
    rig = StereoCalibration(LEFT, RIGHT, np.zeros(5), np.zeros(5), T_LEFT_RIGHT, X_TRUE)
    X0 = X_TRUE @ _T(np.radians([0.3, -0.2, 0.4]), (0.002, -0.001, 0.003))
    for right in (None, views_r):
        ref = refine_hand_eye(A, views_l, SPEC, rig, X0, views_right=right)
        assert ref.success
        _pose_close(ref.T_flange_left, X_TRUE, 1e-6, 1e-6)
        _pose_close(ref.T_base_board, T_base_board, 1e-6, 1e-6)
        assert ref.rms_px < 1e-4 and ref.per_view_rms_px.shape == (10,)
    with pytest.raises(CalibrationInputError, match="views_left"):
        refine_hand_eye(A, views_l[:-1], SPEC, rig, X0)


def test_board_pose_from_one_view():
    T = _board_views(np.random.default_rng(8), 1)[0]
    _pose_close(board_pose(_project(LEFT, T), SPEC, LEFT), T, 1e-6, 1e-6)
    with pytest.raises(CalibrationInputError, match="detection"):
        board_pose(CharucoDetection(np.arange(3), np.zeros((3, 2))), SPEC, LEFT)


def test_hand_eye_rejects_bad_inputs():
    A, B, _ = _hand_eye_data(np.random.default_rng(9), 6)
    with pytest.raises(CalibrationInputError, match="T_left_board_list"):
        calibrate_hand_eye(A, B[:-1])
    with pytest.raises(CalibrationInputError, match="at least 3"):
        calibrate_hand_eye(A[:2], B[:2])
    bent = A.copy()
    bent[2, 0, 0] = 1.5
    with pytest.raises(CalibrationInputError, match=r"T_base_flange_list\[2\]: expected a rigid"):
        calibrate_hand_eye(bent, B)
    with pytest.raises(CalibrationInputError, match="shape"):
        calibrate_hand_eye(A[:, :3], B)
    with pytest.raises(CalibrationInputError, match="method"):
        calibrate_hand_eye(A, B, "park")
    # Rotations about one axis only leave the hand-eye transform undetermined.
    A_z = np.array([_T((0.0, 0.0, 0.3 * k), (0.1 * k, 0.0, 0.0)) for k in range(5)])
    with pytest.raises(CalibrationInputError, match="two different axes"):
        calibrate_hand_eye(A_z, B[:5])


# --- in the simulator ---------------------------------------------------------------------------


@pytest.fixture(scope="module")
def sim_calibration():
    """One short calibration session (the world is closed inside ``run_calibration``)."""
    from ta40_task.sim.calibration_site import run_calibration

    return run_calibration(load_env("subsea_panel"), seed=3, n_views=12, water=True)


REPORT_KEYS = {
    "reprojection_rms_px", "fx_err_px", "cx_err_px", "baseline_err_mm", "stereo_yaw_err_deg",
    "handeye_err_mm", "handeye_err_deg", "n_views", "n_views_planned", "n_views_used", "seed",
    "handeye_method_errors", "water",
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
