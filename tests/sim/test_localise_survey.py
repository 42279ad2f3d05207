"""Base localisation on the simulated docked site: a survey, guided matching and fused views."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ta40_task.errors import KinematicsInputError
from ta40_task.vision.features import FeatureParams, ImageInputError, detect
from ta40_task.vision.pose import PoseStatus


def _T(rx, ry, rz, t):
    from scipy.spatial.transform import Rotation

    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler("xyz", [rx, ry, rz]).as_matrix()
    T[:3, 3] = t
    return T


def _rot_deg(A, B):
    R = A[:3, :3].T @ B[:3, :3]
    return math.degrees(math.acos(np.clip((np.trace(R) - 1) / 2, -1, 1)))


# --- one simulated survey ---------------------------------------------------------------------


@pytest.fixture(scope="module")
def survey():
    from sim_helpers import docked_localiser

    with docked_localiser() as (w, loc):
        frame = w.capture_stereo()
        yield loc, frame, w.read_joints(), w.T_world_panel, w.true_T_world_base()


def test_simulated_survey_localises_the_base_to_the_millimetre(survey):
    loc, frame, q, T_world_panel, T_world_base = survey
    res = loc.localise(frame.left.rgb, frame.right.rgb, q)
    assert res.ok, res.reason
    T_est = T_world_panel @ res.T_panel_base
    assert np.linalg.norm(T_est[:3, 3] - T_world_base[:3, 3]) < 0.003
    assert _rot_deg(T_est, T_world_base) < 0.1
    assert res.panel.inliers_left > 200 and res.panel.inliers_right > 200
    assert set(res.timings_ms) == {"features", "matching", "estimation", "total"}
    assert res.sigma_base_pos_m < 0.003


def test_localiser_fails_cleanly_on_open_water_and_bad_input(survey):
    loc, frame, q, *_ = survey
    rng = np.random.default_rng(0)
    water = rng.integers(20, 24, (480, 640, 3), dtype=np.uint8)
    res = loc.localise(water, water, q)
    assert not res.ok and res.reason in ("too few features", "too few matches", "too few inliers")
    assert np.isnan(res.T_panel_base).all()
    with pytest.raises(ImageInputError, match="left: expected 640x480"):
        loc.localise(frame.left.rgb[:100], frame.right.rgb, q)
    with pytest.raises(KinematicsInputError, match="q"):
        loc.localise(frame.left.rgb, frame.right.rgb, np.full(6, np.nan))


def test_rigid_3d_initialisation_gives_the_same_answer(survey):
    import dataclasses

    from ta40_task.vision.localise import Localiser
    from ta40_task.vision.pose import PoseInit

    loc, frame, q, T_world_panel, T_world_base = survey
    rigid = Localiser(
        loc.calib, loc.map, loc.robot, dataclasses.replace(loc.config, init=PoseInit.RIGID_3D)
    )
    res = rigid.localise(frame.left.rgb, frame.right.rgb, q, np.random.default_rng(1))
    assert res.ok, res.reason
    T_est = T_world_panel @ res.T_panel_base
    assert np.linalg.norm(T_est[:3, 3] - T_world_base[:3, 3]) < 0.003


def test_guided_matching_recovers_from_a_first_pose_a_degree_off(survey):
    """A first pose 2 deg and 15 mm off must not leave the final fit biased (a survey showed a
    38 mm base error, reported as good, from a PnP start 1.2 deg off): guided matching is
    repeated until the pose stops moving. One pass stays centimetres off, unflagged."""
    import dataclasses
    import time

    from ta40_task.kinematics import fk
    from ta40_task.vision.features import detect_pair
    from ta40_task.vision.localise import Localiser
    from ta40_task.vision.pose import PanelPose

    loc, frame, q, T_world_panel, T_world_base = survey
    T_base_left = fk(q, loc.robot) @ loc.calib.T_flange_left
    T_panel_base = np.linalg.inv(T_world_panel) @ T_world_base
    T_left_panel = np.linalg.inv(T_base_left) @ np.linalg.inv(T_panel_base)
    T_off = T_left_panel @ _T(np.radians(2.0), 0.0, 0.0, [0.0, 0.0, 0.015])
    start = PanelPose(PoseStatus.OK, T_off, np.eye(6) * 1e-8, 300, 300, 600)
    fl, fr = detect_pair(frame.left.rgb, frame.right.rgb, loc.config.features)
    t = time.perf_counter()

    def final(localiser):
        res = localiser._finish(start, fl, fr, (0, 0), 0, T_base_left, None, (t, t, t))
        return np.linalg.norm((T_world_panel @ res.T_panel_base)[:3, 3] - T_world_base[:3, 3])

    one_pass = Localiser(
        loc.calib, loc.map, loc.robot, dataclasses.replace(loc.config, guided_passes=1)
    )
    assert final(loc) < 0.003
    assert final(one_pass) > 0.01


def test_a_prior_further_off_than_its_search_does_not_pull_the_fix_to_it(survey):
    """A prior 80 mm off, as a gust leaves the estimate: the candidates near where its map
    points project can agree on a wrong pose close to it, with a few dozen inliers, that the
    innovation gate (comparing the fix with that same prior) would pass. Such a weak pose is
    checked against a search of the whole map, which finds the right one."""
    import dataclasses

    from ta40_task.vision.localise import Localiser

    loc, frame, q, T_world_panel, T_world_base = survey
    T_prior = np.linalg.inv(T_world_panel) @ T_world_base
    T_prior[:3, 3] += (0.08, 0.0, 0.0)

    def localised(localiser):
        res = localiser.localise(frame.left.rgb, frame.right.rgb, q, prior_T_panel_base=T_prior)
        assert res.ok, res.reason
        error_m = np.linalg.norm((T_world_panel @ res.T_panel_base)[:3, 3] - T_world_base[:3, 3])
        return error_m, res.panel.inliers_left + res.panel.inliers_right

    error_m, inliers = localised(loc)
    assert error_m < 0.003 and inliers >= loc.config.prior_min_inliers
    # Trusting every pose the prior's search finds, the fix lands near the prior.
    trusting = Localiser(
        loc.calib, loc.map, loc.robot, dataclasses.replace(loc.config, prior_min_inliers=0)
    )
    error_m, inliers = localised(trusting)
    assert error_m > 0.05 and inliers < loc.config.prior_min_inliers


@pytest.mark.parametrize("one_thread", [False, True])
def test_detect_pair_equals_two_detections(survey, one_thread):
    import cv2

    from ta40_task.vision.features import detect_pair

    _, frame, *_ = survey
    before = cv2.getNumThreads()
    try:
        if one_thread:  # as in a campaign worker: the two detections run in turn
            cv2.setNumThreads(1)
        threads = cv2.getNumThreads()
        pair = detect_pair(frame.left.rgb, frame.right.rgb, FeatureParams())
        assert cv2.getNumThreads() == threads
    finally:
        cv2.setNumThreads(before)
    for img, f in zip((frame.left.rgb, frame.right.rgb), pair, strict=True):
        one = detect(img, FeatureParams())
        np.testing.assert_array_equal(f.uv_px, one.uv_px)
        np.testing.assert_array_equal(f.descriptors, one.descriptors)


# --- weak survey views, fused --------------------------------------------------------------


def _weaken(img: np.ndarray, contrast: float, seed: int, noise_dn: float) -> np.ndarray:
    """The image's contrast cut to ``contrast`` about its mean, plus read noise: turbid water."""
    f = img.astype(np.float32)
    out = f.mean() + contrast * (f - f.mean())
    out += np.random.default_rng(seed).normal(0.0, noise_dn, f.shape)
    return np.clip(out, 0, 255).astype(np.uint8)


@pytest.fixture(scope="module")
def two_views():
    from sim_helpers import docked_localiser

    with docked_localiser() as (w, loc):
        frames = [(w.capture_stereo(), w.read_joints())]
        w.command_joints(w.read_joints() + np.radians([1.0, -1.0, 0.0, 0.0, 1.0, 0.0]))
        w.step(240)
        frames.append((w.capture_stereo(), w.read_joints()))
        yield loc, frames, np.linalg.inv(w.T_world_panel) @ w.true_T_world_base()


def test_weak_views_that_fail_alone_localise_fused(two_views):
    loc, frames, T_true = two_views
    # 7 % of the contrast (the face as built): alone, none of 12 such views localise; fused, 6
    # pairs of 6 do.
    weak = [(_weaken(f.left.rgb, 0.07, 2 * k, 2.5), _weaken(f.right.rgb, 0.07, 2 * k + 1, 2.5),
             q) for k, (f, q) in enumerate(frames)]  # fmt: skip
    for view in weak:
        assert not loc.localise(*view).ok
    fused = loc.localise_views(weak)
    assert fused.ok, fused.reason
    assert np.linalg.norm(fused.T_panel_base[:3, 3] - T_true[:3, 3]) < 0.005
    assert fused.panel.inliers_left >= 25  # the usual thresholds, from a fused seed


def test_views_too_weak_to_agree_fail_without_a_pose(two_views):
    loc, frames, _ = two_views
    weak = [(_weaken(f.left.rgb, 0.05, 2 * k, 2.0), _weaken(f.right.rgb, 0.05, 2 * k + 1, 2.0), q)
            for k, (f, q) in enumerate(frames)]  # fmt: skip
    fused = loc.localise_views(weak)
    assert not fused.ok and np.all(np.isnan(fused.T_panel_base))
