"""The calibration gate and its stereo repair, on synthetic exact data: a sound session passes
every figure, and each kind of failure is caught by the figure that names it."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from test_calibration import LEFT, RIGHT, SIZE, SPEC, T_LEFT_RIGHT, X_TRUE, _stereo_views

from ta40_task.vision.calibration import CharucoDetection, calibrate_stereo
from ta40_task.vision.calibration.gate import (
    CalibrationLimits,
    DesignRig,
    GateFigure,
    gate_report,
)
from ta40_task.vision.calibration.stereo import StereoRefinement, bundle_stereo
from ta40_task.vision.camera import PinholeCamera

DESIGN = DesignRig(LEFT, RIGHT, float(np.linalg.norm(T_LEFT_RIGHT[:3, 3])), X_TRUE)


def _stereo(seed: int = 3, n: int = 16, **kw):
    views_l, views_r, _ = _stereo_views(np.random.default_rng(seed), n, **kw)
    return calibrate_stereo(views_l, views_r, SPEC, SIZE), views_l, views_r


def test_bundle_adjustment_recovers_a_rig_with_distortion():
    dist_l, dist_r = [0.05, -0.1, 0, 0, 0], [-0.03, 0.08, 0, 0, 0]
    st, _, _ = _stereo(dist_l=dist_l, dist_r=dist_r)
    b = bundle_stereo(st.left_result, st.right_result, SPEC, SIZE)
    assert b.refinement is StereoRefinement.BUNDLE and b.rms_px < 1e-3
    for est, true in ((b.left, LEFT), (b.right, RIGHT)):
        for f in ("fx", "fy", "cx", "cy"):
            assert getattr(est, f) == pytest.approx(getattr(true, f), abs=2e-3), f
    np.testing.assert_allclose(b.dist_left[:2], dist_l[:2], atol=1e-5)
    np.testing.assert_allclose(b.dist_right[:2], dist_r[:2], atol=1e-5)
    np.testing.assert_allclose(b.T_left_right, T_LEFT_RIGHT, atol=1e-7)


def test_a_sound_session_passes_every_figure():
    st, _, _ = _stereo()
    views, mm, deg = st.relative_pose_spread()
    assert len(views) == 16 and mm.max() < 1e-3 and deg.max() < 1e-4
    gate = gate_report(st, X_TRUE, 0.05, 16, DESIGN, CalibrationLimits())
    assert gate.passed and not gate.failures and gate.outlier_views == ()
    assert gate.to_json()["figures"]["baseline_mm"]["ok"] is True


def test_a_wrong_relative_pose_fails_the_stereo_figures_and_the_design():
    st, _, _ = _stereo()
    bad = st.T_left_right.copy()
    bad[:3, 3] = [0.026, 0.0007, 0.007]  # the kind of answer a diverged refinement gives
    gate = gate_report(dataclasses.replace(st, T_left_right=bad, rms_px=14.8), X_TRUE, 0.05, 16,
                       DESIGN, CalibrationLimits())  # fmt: skip
    failing = {f.name for f in gate.failures}
    assert {"stereo_rms_px", "stereo_spread_mm", "baseline_mm"} <= failing
    assert gate.failures[0].name == "stereo_rms_px"  # the worst first: 14.8 against 1 px
    assert str(gate.failures[0]) == "stereo_rms_px 14.8 (at most 1)"
    assert gate.outlier_views == ()  # the views agree among themselves: the solution is wrong


def test_a_view_whose_corners_are_off_is_an_outlier():
    views_l, views_r, _ = _stereo_views(np.random.default_rng(5), 16)
    # A whole view 40 px off in one camera (the board seen elsewhere than the other camera
    # saw it): each camera alone fits it, the pair cannot.
    views_r[4] = CharucoDetection(views_r[4].ids, views_r[4].corners_px + [40.0, 0.0])
    st = calibrate_stereo(views_l, views_r, SPEC, SIZE)
    gate = gate_report(st, X_TRUE, 0.05, 16, DESIGN, CalibrationLimits())
    assert gate.outlier_views == (4,)
    assert not gate.figure("stereo_spread_mm").ok


def test_design_tolerances_and_floors():
    st, _, _ = _stereo()
    far = DesignRig(PinholeCamera(700.0, 700.0, 319.65, 240.02), RIGHT, DESIGN.baseline_m, X_TRUE)
    gate = gate_report(st, X_TRUE, 0.05, 8, far, CalibrationLimits())
    names = {f.name for f in gate.failures}
    assert names == {"focal_rel", "min_views"}
    views = gate.figure("min_views")
    assert views.floor and not views.ok and str(views) == "min_views 8 (at least 12)"
    assert not GateFigure("handeye_rms_px", math.nan, 1.0).ok  # a figure not computed fails


def test_limits_must_be_positive():
    with pytest.raises(ValueError, match="stereo_rms_px"):
        CalibrationLimits(stereo_rms_px=0.0)
