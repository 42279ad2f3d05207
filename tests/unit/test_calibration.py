"""ChArUco stereo and hand-eye calibration: synthetic exact data and bad inputs (the simulated
calibration session and the planning of its views in ``tests/sim/test_calibration_session.py``)."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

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
