"""Survey planning: every view it returns is one the arm takes, inside its margins, seeing the
face; sites where the square-on view is out of reach still get one; impossible sites say why."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ta40_task.config import load_env
from ta40_task.kinematics import fk, singularity_distances
from ta40_task.panel.interfaces import ToolKind
from ta40_task.sim.urdf import robot_with_tool
from ta40_task.tasks.survey_plan import (
    Q_REF,
    SurveyOrder,
    SurveyPlanError,
    SurveyRig,
    SurveySearch,
    SurveySite,
    candidate_views,
    face_sample,
    plan_survey,
    predicted_features,
    survey_planner,
    survey_start,
)

CFG = load_env("subsea_panel")
ROBOT = robot_with_tool(ToolKind.HOT_STAB)
CAMS = CFG.cameras
RIG = SurveyRig.design(CAMS)
FACE = tuple(CFG.site.panel.size_m)
SAMPLE = face_sample(FACE)


def T_panel_dock(cfg) -> np.ndarray:
    return np.linalg.inv(cfg.site.panel.T_world_panel.T) @ cfg.rov.T_world_dock.T


def moved_panel(dx: float, dy: float, dz: float, yaw_deg: float = 0.0):
    """The reference site with its panel moved in the world (x away from the vehicle)."""
    p = CFG.site.panel.T_world_panel
    xyz = [p.xyz_m[0] + dx, p.xyz_m[1] + dy, p.xyz_m[2] + dz]
    rpy = [p.rpy_deg[0], p.rpy_deg[1], p.rpy_deg[2] + yaw_deg]
    return CFG.with_overrides({"site": {"panel": {"T_world_panel": {"xyz_m": xyz,
                                                                    "rpy_deg": rpy}}}})


def check_views(plan, T_pb: np.ndarray, search: SurveySearch) -> None:
    """The invariants every returned view keeps."""
    for v in plan.viewpoints:
        # FK of the view's joints puts the left camera where the view says (FK o IK = id).
        T_base_left = fk(v.q, ROBOT) @ RIG.T_flange_left
        np.testing.assert_allclose(T_pb @ T_base_left, v.T_panel_left,
                                   atol=1e-6)  # fmt: skip
        assert np.all(v.q >= ROBOT.q_min + search.min_limit_margin_rad - 1e-12)
        assert np.all(v.q <= ROBOT.q_max - search.min_limit_margin_rad + 1e-12)
        sing = singularity_distances(v.q, ROBOT)
        assert sing.wrist_rad >= search.min_wrist_rad and sing.elbow_rad >= search.min_elbow_rad
        assert v.features >= search.min_features
        # The optical axis meets the face at the aim point, the rig's midpoint that far off.
        R = v.T_panel_left[:3, :3]
        mid = v.T_panel_left[:3, 3] + R[:, 0] * CAMS.baseline_m / 2
        s = -mid[2] / R[2, 2]
        np.testing.assert_allclose(mid + s * R[:, 2], [*v.aim_m, 0.0], atol=1e-9)
        assert s == pytest.approx(v.distance_m)
        assert math.degrees(math.acos(-R[2, 2])) == pytest.approx(v.tilt_deg, abs=1e-6)
    scores = [v.score for v in plan.viewpoints[1:]]
    assert scores == sorted(scores, reverse=True)


def test_reference_site_leads_with_its_square_on_view():
    search = SurveySearch(preferred_distance_m=CAMS.survey_distance_m)
    T_pb = T_panel_dock(CFG)
    plan = plan_survey(T_pb, ROBOT, RIG, FACE, SAMPLE, None, Q_REF, search)
    assert plan.ok and plan.candidates > 1000
    first = plan.viewpoints[0]
    assert first.key == (CAMS.survey_distance_m, 0.0, 0.0, 0.0, 0.0, 0.0)
    check_views(plan, T_pb, search)
    np.testing.assert_allclose(survey_start(T_pb, ROBOT, RIG, FACE, 1.0, Q_REF), first.q,
                               atol=1e-12)  # fmt: skip


@pytest.mark.parametrize("seed", range(4))
def test_seeded_sites_get_views_that_keep_the_invariants(seed):
    """Panels moved about the reference pose, as sites differ: nearer, aside, lower, turned."""
    g = np.random.default_rng(1000 + seed)
    dx, dy, dz = g.uniform([-0.1, -0.15, -0.12], [0.1, 0.15, 0.12])
    cfg = moved_panel(dx, dy, dz, yaw_deg=float(g.uniform(-8.0, 8.0)))
    T_pb = T_panel_dock(cfg)
    search = SurveySearch(preferred_distance_m=1.0)
    plan = plan_survey(T_pb, ROBOT, RIG, FACE, SAMPLE, None, Q_REF, search)
    assert plan.ok, plan.why_none()
    check_views(plan, T_pb, search)
    q = survey_start(T_pb, ROBOT, RIG, FACE, 1.0, Q_REF)
    assert ROBOT.within_limits(q)


def test_a_nearer_lower_panel_aside_gets_a_survey_the_square_on_view_cannot_give():
    # The site that made the setup refuse: "the survey pose is out of reach".
    cfg = moved_panel(-0.05, -0.12, -0.10)
    T_pb = T_panel_dock(cfg)
    search = SurveySearch(preferred_distance_m=1.0)
    plan = plan_survey(T_pb, ROBOT, RIG, FACE, SAMPLE, None, Q_REF, search)
    assert plan.ok
    assert plan.viewpoints[0].key != (1.0, 0.0, 0.0, 0.0, 0.0, 0.0)  # that one is out of reach
    assert plan.rejected  # and the plan says what it ruled out
    check_views(plan, T_pb, search)


def test_a_panel_out_of_reach_is_refused_with_what_ruled_out_its_views():
    T_pb = T_panel_dock(moved_panel(3.0, 0.0, 0.0))
    plan = plan_survey(T_pb, ROBOT, RIG, FACE, SAMPLE, None, Q_REF, SurveySearch())
    assert not plan.ok
    assert plan.why_none().startswith(f"no survey view is feasible: of {plan.candidates}")
    assert "out of reach" in plan.why_none()
    with pytest.raises(SurveyPlanError, match="out of reach"):
        survey_start(T_pb, ROBOT, RIG, FACE, 1.0, Q_REF)


def test_nearer_views_come_nearest_first():
    plan = plan_survey(T_panel_dock(CFG), ROBOT, RIG, FACE, SAMPLE, None, Q_REF,
                       SurveySearch(preferred_distance_m=1.0))  # fmt: skip
    near = plan.closer_than(1.0)
    assert near and all(v.distance_m < 1.0 for v in near)
    assert [v.distance_m for v in near] == sorted(v.distance_m for v in near)
    assert len(near) == sum(v.distance_m < 1.0 for v in plan.viewpoints)


def test_predicted_features_match_a_direct_projection():
    """Counted points are exactly those in front of both cameras and inside both images."""
    g = np.random.default_rng(7)
    search = SurveySearch(distances_m=(0.5, 1.2), tilts_deg=(0.0, 25.0))
    T, _ = candidate_views(FACE, RIG.T_left_right, search)
    T = T[g.choice(len(T), 12, replace=False)]
    P = np.column_stack([g.uniform(-0.6, 0.6, 500), g.uniform(-0.4, 0.4, 500), np.zeros(500)])
    counts, spread = predicted_features(T, RIG, P, None, FACE[0] * FACE[1])
    for k in range(len(T)):
        ok = np.ones(len(P), bool)
        for T_cam_panel, c in ((np.linalg.inv(T[k]), RIG.left),
                               (np.linalg.inv(T[k] @ RIG.T_left_right), RIG.right)):  # fmt: skip
            X = P @ T_cam_panel[:3, :3].T + T_cam_panel[:3, 3]
            u = c.fx * X[:, 0] / X[:, 2] + c.cx
            v = c.fy * X[:, 1] / X[:, 2] + c.cy
            ok &= (X[:, 2] > 0.05) & (u >= 0) & (u < c.width_px) & (v >= 0) & (v < c.height_px)
        assert counts[k] == ok.sum()
        assert 0.0 <= spread[k] <= 1.0
    # The whole face in view spans about all of it; a point spans nothing.
    assert predicted_features(T[:1], RIG, np.zeros((1, 3)), None, 1.0)[1][0] == 0.0


def test_map_levels_count_each_feature_once():
    """With map levels, a point counts only at the level nearest the view's resolution."""
    T, _ = candidate_views(FACE, RIG.T_left_right, SurveySearch(
        distances_m=(1.0,), aim_fractions=(0.0,), tilts_deg=(0.0,), rolls_deg=(0.0,)))
    P = np.repeat(np.array([[0.0, 0.0, 0.0]]), 5, axis=0)
    levels = np.array([0.45, 0.62, 0.85, 1.2, 1.7])  # px/mm; the view has f/1 m = 0.62
    counts, _ = predicted_features(T, RIG, P, levels, 1.0)
    assert counts[0] == 1


@pytest.mark.parametrize("field, value", [
    ("distances_m", ()), ("distances_m", (0.0,)), ("aim_fractions", (1.5,)),
    ("tilts_deg", (90.0,)), ("min_features", 0), ("rolls_deg", (float("nan"),)),
    ("min_tool_standoff_m", -0.1),
])  # fmt: skip
def test_bad_searches_are_refused_naming_the_field(field, value):
    with pytest.raises(SurveyPlanError, match=field):
        SurveySearch(**{field: value})


def test_views_keep_the_tool_off_the_face_by_the_standoff():
    search = SurveySearch(preferred_distance_m=1.0)
    T_pb = T_panel_dock(CFG)
    plan = plan_survey(T_pb, ROBOT, RIG, FACE, SAMPLE, None, Q_REF, search)
    tips = [(T_pb @ fk(v.q, ROBOT) @ ROBOT.tool)[2, 3] for v in plan.viewpoints]
    assert min(tips) >= search.min_tool_standoff_m
    assert plan.rejected.get("the tool too near the face", 0) > 0  # the 0.4 m views


# --- the order views are tried in --------------------------------------------------------------


def _plans():
    T_pb = T_panel_dock(CFG)
    return survey_planner(SurveySite(T_pb, ROBOT, RIG, FACE, SAMPLE, None), SurveySearch(), 1.0)


def test_the_square_on_view_first_then_nearer_views_after_a_failure():
    planner = _plans()
    calls: list[bool] = []

    def counting(square_on: bool):
        calls.append(square_on)
        return planner(square_on)

    order = SurveyOrder(counting, attempts=3)
    first = order.next()
    assert first.key == (1.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    assert calls == [True]  # the whole search is planned only once it is needed
    assert order.localised(first, ok=False)  # nearer views exist
    second = order.next()
    assert second.distance_m == min(v.distance_m for v in order.plan.viewpoints)
    nearer = order.plan.closer_than(second.distance_m + 1e-6)  # as near, or nearer
    assert order.localised(second, ok=False) == bool(nearer)
    third = order.next()
    offered = {first.key, second.key}
    expected = next(v for v in (*nearer, *order.plan.viewpoints) if v.key not in offered)
    assert third.key == expected.key
    order.localised(third, ok=False)
    assert order.next() is None  # three localised from: the attempts are used up
    assert len({first.key, second.key, third.key}) == 3


def test_a_success_ends_the_order_and_blocked_views_do_not_count():
    order = SurveyOrder(_plans(), attempts=2)
    skipped = order.next()  # say its path is blocked: not localised from
    tried = order.next()
    assert tried is not None and tried.key != skipped.key
    assert not order.localised(tried, ok=True)
    assert order.localised_from == 1
    with pytest.raises(SurveyPlanError, match="attempts"):
        SurveyOrder(_plans(), attempts=0)


def test_an_infeasible_site_offers_no_view():
    T_pb = T_panel_dock(moved_panel(3.0, 0.0, 0.0))
    site = SurveySite(T_pb, ROBOT, RIG, FACE, SAMPLE, None)
    order = SurveyOrder(survey_planner(site, SurveySearch(), 1.0), attempts=3)
    assert order.next() is None
    assert not order.plan.ok and "out of reach" in order.plan.why_none()
