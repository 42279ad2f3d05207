"""The panel tracker on rendered images: following a localisation's map points into the next left
image."""

from __future__ import annotations

import numpy as np
import pytest

from ta40_task.control.executor import ExecutorConfig
from ta40_task.vision.localise import TrackPoints
from ta40_task.vision.track import PanelTracker


def _survey_then_move(dq_deg: list[float], settle_s: float):
    """A survey localisation, then the joints moved by ``dq_deg`` and the left image taken
    again ``settle_s`` later. Yields ``(localiser, first left image, fix, later left image,
    encoders then, true T_panel_base)``."""
    from sim_helpers import docked_localiser

    with docked_localiser() as (w, loc):
        frame = w.capture_stereo()
        q0 = w.read_joints()
        fix = loc.localise(frame.left.rgb, frame.right.rgb, q0)
        w.command_joints(q0 + np.radians(dq_deg))
        w.step(round(settle_s / w.dt_s))
        later = w.capture_left()
        T_panel_base = np.linalg.inv(w.T_world_panel) @ w.true_T_world_base()
        yield loc, frame.left.rgb, fix, later.rgb, w.read_joints(), T_panel_base


@pytest.fixture(scope="module")
def moved():
    """The arm turned a little: about 20 px of image motion (joint 1 by 0.6 deg, joint 5 by
    0.5 deg)."""
    yield from _survey_then_move([0.6, 0.0, 0.0, 0.0, 0.5, 0.0], 1.5)


@pytest.fixture(scope="module")
def rolled():
    """The wrist rolled 30 deg, as a valve turn rolls it between tracked images."""
    yield from _survey_then_move([0.0, 0.0, 0.0, 0.0, 0.0, 30.0], 3.0)


def _tracker(loc):
    return PanelTracker(loc.calib, loc.map, loc.robot, localiser_config=loc.config)


def test_a_track_follows_the_points_and_finds_the_base(moved):
    loc, left0, fix, left1, q1, T_true = moved
    assert fix.ok, fix.reason
    assert len(fix.track) > 200  # the left image's inliers come with the fix
    tr = _tracker(loc)
    tr.start(left0, fix.track)
    assert tr.active and tr.n_points == min(len(fix.track), tr.config.max_points)
    res = tr.track(left1, q1, fix.T_panel_base)
    assert res.ok, res.reason
    assert np.linalg.norm(res.T_panel_base[:3, 3] - T_true[:3, 3]) < 0.003
    # The points it followed are the next start, each still tied to its map point.
    assert len(res.track) >= tr.config.min_points and tr.n_points == len(res.track)
    assert set(res.track.map_index.tolist()) <= set(fix.track.map_index.tolist())
    assert res.sigma_check_m < loc.config.max_sigma_base_m


def test_a_track_follows_the_panel_through_a_wrist_roll(rolled):
    """Square windows cannot follow a 30 deg roll of the image; the last image warped onto the
    predicted view can."""
    loc, left0, fix, left1, q1, T_true = rolled
    assert fix.ok, fix.reason
    tr = _tracker(loc)
    tr.start(left0, fix.track)
    res = tr.track(left1, q1, fix.T_panel_base)
    assert res.ok, res.reason
    assert np.linalg.norm(res.T_panel_base[:3, 3] - T_true[:3, 3]) < 0.003
    # Enough points follow on that the executor needs no refresh from a feature search.
    assert len(res.track) >= ExecutorConfig().fixes.track_min_points


def test_a_track_from_a_bad_prediction_is_never_silently_wrong(moved):
    """A prior 8 cm off predicts the points ~50 px away: the track fails or is still right."""
    loc, left0, fix, left1, q1, T_true = moved
    tr = _tracker(loc)
    tr.start(left0, fix.track)
    prior = fix.T_panel_base.copy()
    prior[:3, 3] += (0.08, -0.05, 0.0)
    res = tr.track(left1, q1, prior)
    if res.ok:
        assert np.linalg.norm(res.T_panel_base[:3, 3] - T_true[:3, 3]) < 0.003
    else:
        assert np.isnan(res.T_panel_base).all() and not tr.active


def test_a_tracker_without_points_fails_with_a_reason(moved):
    loc, left0, fix, left1, q1, _ = moved
    tr = _tracker(loc)
    res = tr.track(left1, q1, fix.T_panel_base)
    assert not res.ok and res.reason == "too few matches"
    tr.start(left0, TrackPoints(fix.track.uv_px[:10], fix.track.map_index[:10]))
    assert not tr.active
    tr.start(left0, fix.track)
    tr.reset()
    assert not tr.active and tr.n_points == 0
