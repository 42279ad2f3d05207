"""Panel pose estimation and base localisation: synthetic invariants (one simulated survey in
``tests/sim/test_localise_survey.py``)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ta40_task.vision.camera import APPENDIX_B_LEFT, APPENDIX_B_RIGHT
from ta40_task.vision.features import FeatureParams, ImageInputError, detect, epipolar_distance_px
from ta40_task.vision.pose import PoseParams, PoseStatus, estimate_panel_pose, kabsch, rigid_ransac
from ta40_task.vision.rig import StereoCalibration


def _calib() -> StereoCalibration:
    T = np.eye(4)
    T[0, 3] = 0.05
    return StereoCalibration(
        APPENDIX_B_LEFT, APPENDIX_B_RIGHT, np.zeros(5), np.zeros(5), T, np.eye(4)
    )


def _T(rx, ry, rz, t):
    from scipy.spatial.transform import Rotation

    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler("xyz", [rx, ry, rz]).as_matrix()
    T[:3, 3] = t
    return T


def _project(cam, T_cam_panel, P):
    Pc = P @ T_cam_panel[:3, :3].T + T_cam_panel[:3, 3]
    return cam.project(Pc)


def _scene(rng, n=400):
    """Panel points on the face, a camera 1 m away looking at it (panel z towards the camera)."""
    P = np.column_stack([rng.uniform(-0.5, 0.5, n), rng.uniform(-0.35, 0.35, n), np.zeros(n)])
    T_left_panel = _T(math.pi + 0.1, 0.15, 0.05, [0.02, -0.03, 1.0])
    return P, T_left_panel


def _rot_deg(A, B):
    R = A[:3, :3].T @ B[:3, :3]
    return math.degrees(math.acos(np.clip((np.trace(R) - 1) / 2, -1, 1)))


def test_refinement_recovers_a_known_pose_from_both_images(rng):
    calib = _calib()
    P, T = _scene(rng)
    uv_l = _project(calib.left, T, P) + rng.normal(0, 0.3, (len(P), 2))
    uv_r = _project(calib.right, calib.T_right_left @ T, P) + rng.normal(0, 0.3, (len(P), 2))
    est = estimate_panel_pose(uv_l, P, uv_r, P, calib, PoseParams())
    assert est.ok, est.status
    assert np.linalg.norm(est.T_left_panel[:3, 3] - T[:3, 3]) < 2e-3
    assert _rot_deg(est.T_left_panel, T) < 0.05
    assert 0.2 < est.rms_px < 0.5
    # The covariance is honest: the error is within a few sigma.
    sigma = math.sqrt(np.linalg.eigvalsh(est.covariance[3:, 3:]).max())
    assert np.linalg.norm(est.T_left_panel[:3, 3] - T[:3, 3]) < 5 * sigma + 1e-6


def test_noise_free_matches_give_the_exact_pose(rng):
    calib = _calib()
    P, T = _scene(rng, 60)
    uv_l = _project(calib.left, T, P)
    uv_r = _project(calib.right, calib.T_right_left @ T, P)
    est = estimate_panel_pose(uv_l, P, uv_r, P, calib, PoseParams())
    np.testing.assert_allclose(est.T_left_panel, T, atol=1e-8)


def test_thirty_percent_outliers_are_rejected(rng):
    calib = _calib()
    P, T = _scene(rng, 500)
    uv_l = _project(calib.left, T, P) + rng.normal(0, 0.3, (len(P), 2))
    uv_r = _project(calib.right, calib.T_right_left @ T, P) + rng.normal(0, 0.3, (len(P), 2))
    bad = rng.random(len(P)) < 0.3
    uv_l[bad] = rng.uniform([0, 0], [640, 480], (int(bad.sum()), 2))
    bad_r = rng.random(len(P)) < 0.3
    uv_r[bad_r] = rng.uniform([0, 0], [640, 480], (int(bad_r.sum()), 2))
    est = estimate_panel_pose(uv_l, P, uv_r, P, calib, PoseParams())
    assert est.ok
    assert np.linalg.norm(est.T_left_panel[:3, 3] - T[:3, 3]) < 3e-3
    assert _rot_deg(est.T_left_panel, T) < 0.05
    assert est.inliers_left <= int((~bad).sum()) + 5 and est.inliers_left > 0.9 * (~bad).sum()


def test_a_close_view_with_far_off_matches_keeps_its_inliers(rng):
    # Seed 184's stand-off view, in miniature: a panel 0.5 m away, matches of the left image
    # only, and a tenth of them to map points that project 1000-1500 px away. Such matches
    # once pulled the fit off a good start (7 inliers left of 290).
    calib = _calib()
    P = np.column_stack([rng.uniform(-0.6, 0.6, 320), rng.uniform(-0.4, 0.4, 320), np.zeros(320)])
    T = _T(math.pi + 0.05, 0.6, 0.1, [0.33, -0.09, 0.52])
    uv = _project(calib.left, T, P) + rng.normal(0, 0.3, (len(P), 2))
    seen = (uv[:, 0] > 0) & (uv[:, 0] < 640) & (uv[:, 1] > 0) & (uv[:, 1] < 480)
    P, uv = P[seen], uv[seen]
    far = np.column_stack([rng.uniform(-2.6, -2.0, 30), rng.uniform(-0.4, 0.4, 30), np.zeros(30)])
    P_all = np.vstack([P, far])  # well outside the view
    uv_all = np.vstack([uv, rng.uniform([0, 0], [640, 480], (30, 2))])
    assert (
        np.median(
            np.linalg.norm(_project(calib.left, T, P_all[len(P) :]) - uv_all[len(P) :], axis=1)
        )
        > 500
    )
    est = estimate_panel_pose(
        uv_all, P_all, np.zeros((0, 2)), np.zeros((0, 3)), calib, PoseParams()
    )
    assert est.ok, est.status
    assert est.inliers_left >= 0.95 * len(P)
    assert np.linalg.norm(est.T_left_panel[:3, 3] - T[:3, 3]) < 3e-3


def test_weak_evidence_fails_with_a_reason(rng):
    calib = _calib()
    P, T = _scene(rng, 10)
    uv = _project(calib.left, T, P)
    assert (
        estimate_panel_pose(uv, P, uv[:0], P[:0], calib, PoseParams()).status
        is PoseStatus.TOO_FEW_MATCHES
    )
    P, T = _scene(rng, 200)
    junk = rng.uniform([0, 0], [640, 480], (200, 2))
    est = estimate_panel_pose(junk, P, junk, P, calib, PoseParams())
    assert not est.ok and est.status in (
        PoseStatus.TOO_FEW_INLIERS,
        PoseStatus.COVARIANCE_TOO_LARGE,
    )
    assert np.isnan(est.T_left_panel).all() or est.status is PoseStatus.COVARIANCE_TOO_LARGE


def test_kabsch_and_rigid_ransac(rng):
    A = rng.normal(size=(100, 3))
    T = _T(0.3, -0.2, 0.9, [0.1, 0.2, -0.3])
    B = A @ T[:3, :3].T + T[:3, 3]
    np.testing.assert_allclose(kabsch(A, B), T, atol=1e-12)
    B[:30] += rng.normal(0, 1.0, (30, 3))
    T_est, inl = rigid_ransac(A, B, 0.01, 200, rng)
    np.testing.assert_allclose(T_est, T, atol=1e-9)
    assert inl[30:].all() and inl[:30].sum() < 3


def test_epipolar_distance_is_zero_for_true_pairs(rng):
    calib = _calib()
    P, T = _scene(rng, 50)
    uv_l = _project(calib.left, T, P)
    uv_r = _project(calib.right, calib.T_right_left @ T, P)
    assert epipolar_distance_px(uv_l, uv_r, calib.fundamental).max() < 1e-6
    assert epipolar_distance_px(uv_l, uv_r + [0, 3.0], calib.fundamental).min() > 2.5


@pytest.mark.parametrize(
    "image, match",
    [
        (np.zeros((480, 640, 3), np.float32), "uint8"),
        (np.zeros((0, 0, 3), np.uint8), "shape"),
        (np.zeros((480, 640, 4), np.uint8), "shape"),
        (np.full((480, 640, 3), 7, np.uint8), "blank"),
        (np.full((480, 640, 3), np.nan, np.float64), "uint8"),
    ],
)
def test_bad_images_are_rejected(image, match):
    with pytest.raises(ImageInputError, match=match):
        detect(image, FeatureParams())


@pytest.mark.parametrize("n", [0, 1, 2047, 2048, 2049, 9000])
def test_paired_descriptor_distances_in_chunks_have_the_bits_of_all_at_once(rng, n):
    from ta40_task.vision.localise import _pair_sq_distances

    a = rng.random((500, 128), dtype=np.float32)
    b = rng.random((300, 128), dtype=np.float32)
    ia, ib = rng.integers(0, 500, n), np.sort(rng.integers(0, 300, n))
    diff = a[ia] - b[ib]
    assert np.array_equal(_pair_sq_distances(a, ia, b, ib), np.einsum("nd,nd->n", diff, diff))


@pytest.mark.parametrize("n", [0, 1, 2, 50, 5000])
def test_first_minimum_per_run_is_the_first_of_each_key_after_lexsort(rng, n):
    from ta40_task.vision.localise import _first_minimum_per_run

    key = np.sort(rng.integers(0, max(1, n // 4), n))
    d = rng.integers(0, 5, n).astype(np.float32)  # many ties
    order = np.lexsort((d, key))
    first = np.ones(len(order), dtype=bool)
    first[1:] = key[order][1:] != key[order][:-1]
    assert np.array_equal(_first_minimum_per_run(key, d), order[first])
