"""Stereo triangulation: exact on noise-free matches (with and without lens distortion), the
optimal method minimises reprojection error, cheirality flags, input validation."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from hypothesis import assume, given
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp
from scipy.spatial.transform import Rotation

from ta40_task.vision.camera import APPENDIX_B_LEFT, APPENDIX_B_RIGHT, PinholeCamera
from ta40_task.vision.rig import StereoCalibration
from ta40_task.vision.triangulation import (
    CameraSide,
    TriangulationInputError,
    TriangulationMethod,
    TriangulationResult,
    correct_matches,
    project,
    triangulate,
)

METHODS = list(TriangulationMethod)


def make_calib(
    t_m=(0.05, 0.0, 0.0),
    rot_deg=(0.0, 0.0, 0.0),
    dist_left=(0.0, 0.0, 0.0, 0.0, 0.0),
    dist_right=(0.0, 0.0, 0.0, 0.0, 0.0),
    right: PinholeCamera = APPENDIX_B_RIGHT,
) -> StereoCalibration:
    """Appendix B intrinsics; the right camera at ``t_m`` (left frame), rotated by XYZ Euler."""
    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler("xyz", rot_deg, degrees=True).as_matrix()
    T[:3, 3] = t_m
    return StereoCalibration(APPENDIX_B_LEFT, right, dist_left, dist_right, T, np.eye(4))


# The dissertation's rig (Eq. 5.3.1): parallel cameras 50 mm apart along x.
PARALLEL = make_calib()
# A converging rig, without and with lens distortion (5-coefficient left, 8-coefficient
# rational right).
CONVERGING = make_calib(t_m=(0.1, 0.004, -0.003), rot_deg=(0.8, -4.0, 0.5))
DISTORTED = make_calib(
    t_m=(0.1, 0.004, -0.003),
    rot_deg=(0.8, -4.0, 0.5),
    dist_left=(-0.12, 0.06, 1e-3, -5e-4, 0.01),
    dist_right=(0.08, -0.03, -1e-3, 4e-4, 0.0, 0.01, 0.0, 0.0),
)
CALIBS = {"parallel": PARALLEL, "distorted": DISTORTED}


def cv2_project(points_left: np.ndarray, calib: StereoCalibration, side: CameraSide) -> np.ndarray:
    """Reference projection with cv2.projectPoints, distortion included (no skew here)."""
    if side is CameraSide.LEFT:
        T, cam, dist = np.eye(4), calib.left, calib.dist_left
    else:
        T, cam, dist = calib.T_right_left, calib.right, calib.dist_right
    rvec = cv2.Rodrigues(T[:3, :3])[0]
    uv, _ = cv2.projectPoints(points_left.astype(np.float64), rvec, T[:3, 3], cam.K, dist)
    return uv.reshape(-1, 2)


def in_view(points_left: np.ndarray, calib: StereoCalibration) -> np.ndarray:
    """(N,) bool: in front of both cameras (z > 5 cm) and inside both (ideal) images."""
    ok = points_left[:, 2] > 0.05
    T = calib.T_right_left
    p_right = points_left @ T[:3, :3].T + T[:3, 3]
    ok &= p_right[:, 2] > 0.05
    for cam, p in ((calib.left, points_left), (calib.right, p_right)):
        with np.errstate(divide="ignore", invalid="ignore"):
            uv = cam.project(p)
        ok &= (uv[:, 0] >= 0) & (uv[:, 0] <= cam.width_px - 1)
        ok &= (uv[:, 1] >= 0) & (uv[:, 1] <= cam.height_px - 1)
    return ok


def points_from_fractions(frac: np.ndarray, cam: PinholeCamera = APPENDIX_B_LEFT) -> np.ndarray:
    """(N, 3) fractions in [0, 1] -> points: depth log-uniform in 0.1-5 m, left pixel in view."""
    z = 0.1 * 50.0 ** frac[:, 0]
    u = 2.0 + frac[:, 1] * (cam.width_px - 5.0)
    v = 2.0 + frac[:, 2] * (cam.height_px - 5.0)
    rays = np.linalg.solve(cam.K, np.stack([u, v, np.ones_like(u)]))
    return (rays * z).T


def seeded_points(calib: StereoCalibration, n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    p = points_from_fractions(rng.random((n, 3)))
    return p[in_view(p, calib)]


def relative_error(est: np.ndarray, truth: np.ndarray) -> np.ndarray:
    return np.linalg.norm(est - truth, axis=1) / np.linalg.norm(truth, axis=1)


fractions = hnp.arrays(
    np.float64,
    st.integers(1, 25).map(lambda n: (n, 3)),
    elements=st.floats(0.0, 1.0, allow_nan=False, allow_infinity=False),
)


# --- exact recovery -------------------------------------------------------------------------


@pytest.mark.parametrize("calib_name", list(CALIBS))
@pytest.mark.parametrize("method", METHODS, ids=lambda m: m.name)
@given(frac=fractions)
def test_noise_free_matches_triangulate_exactly(method, calib_name, frac):
    calib = CALIBS[calib_name]
    p = points_from_fractions(frac)
    p = p[in_view(p, calib)]
    assume(len(p) > 0)
    res = triangulate(
        cv2_project(p, calib, CameraSide.LEFT),
        cv2_project(p, calib, CameraSide.RIGHT),
        calib,
        method=method,
    )
    assert res.points_left.shape == (len(p), 3)
    assert np.all(res.valid)
    assert np.all(relative_error(res.points_left, p) <= 1e-9)
    assert np.all(res.ray_gap_m <= 1e-9 * np.linalg.norm(p, axis=1))
    assert np.all(res.reprojection_error_px <= 1e-6)


@pytest.mark.parametrize("calib_name", list(CALIBS))
@pytest.mark.parametrize("method", METHODS, ids=lambda m: m.name)
def test_seeded_regression_set_triangulates_exactly(method, calib_name):
    calib = CALIBS[calib_name]
    p = seeded_points(calib, 5000, seed=2006)
    assert len(p) > 2000
    uv_l, uv_r = project(p, calib, CameraSide.LEFT), project(p, calib, CameraSide.RIGHT)
    res = triangulate(uv_l, uv_r, calib, method=method)
    assert res.method is method
    assert np.all(res.valid)
    assert relative_error(res.points_left, p).max() <= 1e-9


def test_hand_computed_pixels_of_the_dissertation_rig():
    """Right camera 50 mm to the right: a point on the left axis at 1 m is imaged
    fx_r * 0.05 / 1 pixels to the left of the right principal point."""
    p = np.array([[0.0, 0.0, 1.0], [0.1, -0.05, 2.0]])
    L, R = APPENDIX_B_LEFT, APPENDIX_B_RIGHT
    uv_l = np.array([[L.cx, L.cy], [L.cx + L.fx * 0.05, L.cy - L.fy * 0.025]])
    uv_r = np.array([[R.cx - R.fx * 0.05, R.cy], [R.cx + R.fx * 0.025, R.cy - R.fy * 0.025]])
    np.testing.assert_allclose(project(p, PARALLEL, CameraSide.LEFT), uv_l, atol=1e-12)
    np.testing.assert_allclose(project(p, PARALLEL, CameraSide.RIGHT), uv_r, atol=1e-12)
    for method in METHODS:
        res = triangulate(uv_l, uv_r, PARALLEL, method=method)
        np.testing.assert_allclose(res.points_left, p, atol=1e-12)


@pytest.mark.parametrize("side", list(CameraSide), ids=lambda s: s.name)
def test_project_matches_cv2_project_points_with_distortion(side):
    p = seeded_points(DISTORTED, 500, seed=7)
    np.testing.assert_allclose(
        project(p, DISTORTED, side), cv2_project(p, DISTORTED, side), atol=1e-9
    )


def test_skewed_camera_triangulates_exactly():
    skewed = PinholeCamera(fx=700.0, fy=690.0, cx=330.0, cy=250.0, skew=3.5)
    T = np.eye(4)
    T[:3, 3] = (0.08, 0.0, 0.0)
    calib = StereoCalibration(skewed, APPENDIX_B_RIGHT, [-0.05, 0.01, 0, 0, 0], [0.0] * 5, T, T)
    p = seeded_points(calib, 2000, seed=3)
    uv_l, uv_r = project(p, calib, CameraSide.LEFT), project(p, calib, CameraSide.RIGHT)
    for method in METHODS:
        res = triangulate(uv_l, uv_r, calib, method=method)
        assert relative_error(res.points_left, p).max() <= 1e-9


def test_empty_input_gives_empty_result():
    res = triangulate(np.zeros((0, 2)), np.zeros((0, 2)), PARALLEL)
    assert isinstance(res, TriangulationResult)
    assert res.points_left.shape == (0, 3) and res.valid.shape == (0,)
    assert res.ray_gap_m.shape == (0,) and res.reprojection_error_px.shape == (0, 2)


def test_result_arrays_are_read_only():
    p = seeded_points(PARALLEL, 50, seed=1)
    res = triangulate(
        project(p, PARALLEL, CameraSide.LEFT), project(p, PARALLEL, CameraSide.RIGHT), PARALLEL
    )
    with pytest.raises(ValueError):
        res.points_left[0, 0] = 1.0


# --- diagnostics and noise ------------------------------------------------------------------


def noisy_matches(calib, p, sigma_px, seed):
    rng = np.random.default_rng(seed)
    uv_l = project(p, calib, CameraSide.LEFT) + rng.normal(0.0, sigma_px, (len(p), 2))
    uv_r = project(p, calib, CameraSide.RIGHT) + rng.normal(0.0, sigma_px, (len(p), 2))
    return uv_l, uv_r


def test_ray_gap_is_the_distance_between_the_rays():
    p = seeded_points(DISTORTED, 2000, seed=11)
    uv_l, uv_r = noisy_matches(DISTORTED, p, 1.0, seed=12)
    res = triangulate(uv_l, uv_r, DISTORTED, method=TriangulationMethod.MIDPOINT)
    # Reference: undistort with OpenCV, distance between two skew lines |t . (a x b)| / |a x b|.
    a = cv2.undistortPoints(
        uv_l.reshape(-1, 1, 2),
        DISTORTED.left.K,
        DISTORTED.dist_left,
        criteria=(cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-16),
    )
    b = cv2.undistortPoints(
        uv_r.reshape(-1, 1, 2),
        DISTORTED.right.K,
        DISTORTED.dist_right,
        criteria=(cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-16),
    )
    a = np.concatenate([a.reshape(-1, 2), np.ones((len(p), 1))], axis=1)
    b = np.concatenate([b.reshape(-1, 2), np.ones((len(p), 1))], axis=1)
    b = b @ DISTORTED.T_left_right[:3, :3].T
    w = np.cross(a, b)
    gap = np.abs(w @ DISTORTED.T_left_right[:3, 3]) / np.linalg.norm(w, axis=1)
    np.testing.assert_allclose(res.ray_gap_m, gap, rtol=1e-9, atol=1e-15)
    # The midpoint lies half the gap away from each ray.
    t = DISTORTED.T_left_right[:3, 3]
    for origin, ray in ((np.zeros(3), a), (t, b)):
        d = res.points_left - origin
        u = ray / np.linalg.norm(ray, axis=1, keepdims=True)
        off = np.linalg.norm(d - np.einsum("ni,ni->n", d, u)[:, None] * u, axis=1)
        np.testing.assert_allclose(off, res.ray_gap_m / 2, rtol=1e-6, atol=1e-12)


def test_correct_matches_agrees_with_opencv():
    p = seeded_points(DISTORTED, 3000, seed=5)
    rng = np.random.default_rng(6)
    # Ideal (undistorted) pixels with noise: the domain of the fundamental matrix.
    uv_l = APPENDIX_B_LEFT.project(p) + rng.normal(0.0, 1.0, (len(p), 2))
    T = DISTORTED.T_right_left
    uv_r = APPENDIX_B_RIGHT.project(p @ T[:3, :3].T + T[:3, 3]) + rng.normal(0, 1.0, (len(p), 2))
    F = DISTORTED.fundamental
    ours_l, ours_r = correct_matches(uv_l, uv_r, F)
    cv_l, cv_r = cv2.correctMatches(F, uv_l.reshape(1, -1, 2), uv_r.reshape(1, -1, 2))
    np.testing.assert_allclose(ours_l, cv_l.reshape(-1, 2), atol=1e-8)
    np.testing.assert_allclose(ours_r, cv_r.reshape(-1, 2), atol=1e-8)
    h_l = np.concatenate([ours_l, np.ones((len(p), 1))], axis=1)
    h_r = np.concatenate([ours_r, np.ones((len(p), 1))], axis=1)
    assert np.abs(np.einsum("ni,ij,nj->n", h_r, F, h_l)).max() < 1e-12


# Rigs for the statistical comparisons: the dissertation's, one with the point much nearer one
# camera, and one with unequal focal lengths (where the midpoint's equal 3-D weighting of the two
# rays is furthest from the pixel-noise optimum).
ASYMMETRIC = {
    "near_one_camera": make_calib(t_m=(1.0, 0.0, -0.5), rot_deg=(0.0, -40.0, 0.0)),
    "unequal_focal": make_calib(
        t_m=(0.6, 0.0, 0.0),
        rot_deg=(0.0, -30.0, 0.0),
        right=PinholeCamera(fx=207.0, fy=207.0, cx=319.85, cy=239.64),
    ),
}


def noisy_run(calib, z_range, sigma_px, n=40000, seed=20061):
    rng = np.random.default_rng(seed)
    frac = rng.random((n, 3))
    lo, hi = np.log(z_range[0] / 0.1) / np.log(50), np.log(z_range[1] / 0.1) / np.log(50)
    frac[:, 0] = lo + (hi - lo) * frac[:, 0]
    p = points_from_fractions(frac)
    p = p[in_view(p, calib)]
    uv_l, uv_r = noisy_matches(calib, p, sigma_px, seed + 1)
    res = {m: triangulate(uv_l, uv_r, calib, method=m) for m in METHODS}
    ok = np.logical_and.reduce([r.valid for r in res.values()])
    assert ok.mean() > 0.99
    err = {m: np.linalg.norm(r.points_left[ok] - p[ok], axis=1) for m, r in res.items()}
    reproj_sq = {m: (r.reprojection_error_px[ok] ** 2).sum(axis=1) for m, r in res.items()}
    return err, reproj_sq


@pytest.mark.parametrize(
    "calib",
    [PARALLEL, CONVERGING, *ASYMMETRIC.values()],
    ids=["parallel", "converging", *ASYMMETRIC],
)
def test_optimal_minimises_reprojection_error(calib):
    """Per point, OPTIMAL's reprojection error is the smallest of the three (it is the
    Hartley-Sturm optimum); in RMS, OPTIMAL <= DLT <= MIDPOINT."""
    _, sq = noisy_run(calib, (0.3, 2.0), sigma_px=1.0)
    opt, dlt, mid = (
        sq[m]
        for m in (
            TriangulationMethod.OPTIMAL,
            TriangulationMethod.DLT,
            TriangulationMethod.MIDPOINT,
        )
    )
    assert np.all(opt <= dlt + 1e-9) and np.all(opt <= mid + 1e-9)
    assert opt.mean() <= dlt.mean() <= mid.mean()


@pytest.mark.parametrize("name", list(ASYMMETRIC))
def test_optimal_3d_error_beats_midpoint_on_asymmetric_rigs(name):
    err, _ = noisy_run(ASYMMETRIC[name], (0.3, 1.0), sigma_px=1.0)
    rms = {m: np.sqrt(np.mean(e**2)) for m, e in err.items()}
    med = {m: np.median(e) for m, e in err.items()}
    assert rms[TriangulationMethod.OPTIMAL] <= rms[TriangulationMethod.MIDPOINT]
    assert rms[TriangulationMethod.OPTIMAL] <= rms[TriangulationMethod.DLT]
    assert med[TriangulationMethod.OPTIMAL] <= 0.97 * med[TriangulationMethod.MIDPOINT]


def test_methods_are_equivalent_in_3d_on_the_dissertation_rig():
    """On the near-symmetric parallel rig the three 3-D error distributions agree within 1 %
    (depth error comes from disparity noise, which no method can remove). OPTIMAL is not
    systematically better in 3-D RMS here: at long range the error is heavy-tailed and the
    midpoint's slight shrinkage towards the cameras can even lower its RMS."""
    err, _ = noisy_run(PARALLEL, (0.3, 2.0), sigma_px=0.5)
    rms = {m: np.sqrt(np.mean(e**2)) for m, e in err.items()}
    med = {m: np.median(e) for m, e in err.items()}
    for m in METHODS:
        assert rms[m] == pytest.approx(rms[TriangulationMethod.OPTIMAL], rel=0.01)
        assert med[m] == pytest.approx(med[TriangulationMethod.OPTIMAL], rel=0.01)


# --- cheirality ---------------------------------------------------------------------------


@pytest.mark.parametrize("method", METHODS, ids=lambda m: m.name)
def test_points_behind_both_cameras_are_invalid(method):
    p = seeded_points(PARALLEL, 400, seed=21)
    behind = -p  # images at the mirrored pixels: the lines meet behind the cameras
    both = np.concatenate([p, behind])
    res = triangulate(
        project(both, PARALLEL, CameraSide.LEFT),
        project(both, PARALLEL, CameraSide.RIGHT),
        PARALLEL,
        method=method,
    )
    np.testing.assert_array_equal(res.valid, np.r_[np.ones(len(p)), np.zeros(len(p))] > 0)


@pytest.mark.parametrize("method", METHODS, ids=lambda m: m.name)
def test_point_behind_the_right_camera_only_is_invalid(method):
    calib = make_calib(t_m=(0.05, 0.0, 1.0))  # right camera 1 m ahead of the left one
    rng = np.random.default_rng(22)
    p = np.stack(
        [rng.uniform(-0.1, 0.1, 200), rng.uniform(-0.1, 0.1, 200), rng.uniform(0.3, 0.8, 200)],
        axis=1,
    )
    res = triangulate(
        project(p, calib, CameraSide.LEFT),
        project(p, calib, CameraSide.RIGHT),
        calib,
        method=method,
    )
    assert not np.any(res.valid)
    assert np.all(res.points_left[:, 2] > 0)  # in front of the left camera all the same


@pytest.mark.parametrize("method", METHODS, ids=lambda m: m.name)
def test_parallel_rays_are_invalid(method):
    direction = np.array([[0.1, -0.05, 1.0], [0.0, 0.0, 1.0]])
    uv_l = APPENDIX_B_LEFT.project(direction)
    uv_r = APPENDIX_B_RIGHT.project(direction)  # same direction from the right centre
    res = triangulate(uv_l, uv_r, PARALLEL, method=method)
    assert not np.any(res.valid)
    assert np.all(np.isnan(res.points_left)) and np.all(np.isnan(res.ray_gap_m))


# --- input validation -------------------------------------------------------------------------


GOOD = np.array([[320.0, 240.0], [100.0, 200.0]])


@pytest.mark.parametrize(
    ("uv_left", "uv_right", "match"),
    [
        (GOOD[0], GOOD, "uv_left: expected shape"),
        (GOOD, GOOD[:, :1], "uv_right: expected shape"),
        (np.zeros((2, 3)), GOOD, "uv_left: expected shape"),
        (GOOD, GOOD[:1], "uv_right: expected the shape of uv_left"),
        (np.array([[np.nan, 1.0], [1.0, 1.0]]), GOOD, "uv_left: row 0 is not finite"),
        (GOOD, np.array([[1.0, 1.0], [np.inf, 1.0]]), "uv_right: row 1 is not finite"),
        ([["a", "b"]], GOOD, "uv_left: expected a numeric array"),
    ],
)
def test_bad_pixels_raise(uv_left, uv_right, match):
    with pytest.raises(TriangulationInputError, match=match) as exc:
        triangulate(uv_left, uv_right, PARALLEL)
    assert isinstance(exc.value, ValueError)


def test_bad_method_and_calibration_raise():
    with pytest.raises(TriangulationInputError, match="method"):
        triangulate(GOOD, GOOD, PARALLEL, method="midpoint")
    with pytest.raises(TriangulationInputError, match="calib"):
        triangulate(GOOD, GOOD, {"left": APPENDIX_B_LEFT})


def test_bad_project_arguments_raise():
    with pytest.raises(TriangulationInputError, match="side"):
        project(np.zeros((1, 3)), PARALLEL, "left")
    with pytest.raises(TriangulationInputError, match="points_left: expected shape"):
        project(np.zeros((3,)), PARALLEL, CameraSide.LEFT)
    with pytest.raises(TriangulationInputError, match="points_left: row 0"):
        project(np.array([[0.0, 0.0, np.nan]]), PARALLEL, CameraSide.LEFT)
    assert np.all(np.isnan(project(np.zeros((1, 3)), PARALLEL, CameraSide.LEFT)))


def test_bad_fundamental_raises():
    with pytest.raises(TriangulationInputError, match="fundamental"):
        correct_matches(GOOD, GOOD, np.eye(2))
