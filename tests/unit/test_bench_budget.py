"""`ta40 bench episode`'s figures: the stage budget from episode records, and the baseline
comparison (the command itself in ``tests/sim/test_bench_cli.py`` and
``tests/episodes/test_bench_episode.py``)."""

from __future__ import annotations

import dataclasses

import pytest
from campaign_helpers import make_record

from ta40_task.apps.bench import (
    REGRESSION_FLOOR_S,
    STAGES,
    BenchBaselineError,
    baseline_figures,
    compare_budget,
    episode_budget,
)
from ta40_task.apps.records import EpisodeRecord, FixScore
from ta40_task.control.fixes import FixKind


def record(seed: int, scale: float, fixes: list[tuple[str, float, float]]) -> EpisodeRecord:
    """A made-up episode record: every stage ``scale`` seconds, and fixes (kind, ms, refresh
    ms)."""
    return make_record(
        seed=seed,
        wall_breakdown_s={k: scale for k in STAGES},
        wall_time_s=scale * len(STAGES),
        sim_time_s=18.0,
        real_time_factor=18.0 / (scale * len(STAGES)),
        fixes=tuple(FixScore(1.0 + i, FixKind(k), 1.0, 0.5) for i, (k, _, _) in enumerate(fixes)),
        tracked_fixes=sum(kind == "tracked" for kind, _, _ in fixes),
        fix_processing_ms=tuple(ms for _, ms, _ in fixes),
        fix_refresh_ms=tuple(ms for _, _, ms in fixes),
    )


def scaled(r: EpisodeRecord, stage: str, factor: float = 1.0, plus_s: float = 0.0):
    """``r`` with the wall time of one stage scaled by ``factor``, then ``plus_s`` added."""
    breakdown = dict(r.wall_breakdown_s)
    breakdown[stage] = factor * breakdown[stage] + plus_s
    return dataclasses.replace(r, wall_breakdown_s=breakdown)


RECORDS = [
    record(0, 1.0, [("survey", 450.0, 0.0), ("tracked", 40.0, 0.0), ("tracked", 130.0, 0.0)]),
    record(1, 2.0, [("survey", 380.0, 0.0), ("stereo", 320.0, 0.0), ("tracked", 60.0, 70.0)]),
    record(2, 3.0, [("tracked", 90.0, 80.0), ("stereo", 250.0, 0.0)]),
]
BUDGETS = {FixKind.SURVEY: 0.4, FixKind.STEREO: 0.3, FixKind.TRACKED: 0.1}


def test_the_budget_has_every_stage_and_the_fixes_that_overran():
    b = episode_budget(RECORDS, BUDGETS)
    assert b["episodes"] == 3 and b["successes"] == 3
    assert set(b["stages_s"]) == set(STAGES)
    assert b["stages_s"]["render"]["median"] == pytest.approx(2.0)
    assert b["stages_s"]["render"]["max"] == pytest.approx(3.0)
    assert 2.0 < b["stages_s"]["render"]["p95"] <= 3.0
    survey, stereo, tracked = (b["fixes"][k] for k in ("survey", "stereo", "tracked"))
    assert (survey["n"], stereo["n"], tracked["n"]) == (2, 2, 4)
    assert stereo["budget_ms"] == pytest.approx(300.0)
    assert survey["overruns"] == [{"seed": 0, "t_s": 1.0, "ms": 450.0}]
    assert stereo["overruns"] == [{"seed": 1, "t_s": 2.0, "ms": 320.0}]
    assert tracked["overruns"] == [{"seed": 0, "t_s": 3.0, "ms": 130.0}]
    assert tracked["median_ms"] == pytest.approx(75.0) and tracked["max_ms"] == 130.0
    # A tracker refresh comes after its fix's estimate: reported, not a fix's latency.
    assert b["tracker_refreshes"]["n"] == 2 and b["tracker_refreshes"]["max_ms"] == 80.0


def test_a_stage_that_grew_past_the_tolerance_is_flagged_and_no_other():
    then = episode_budget(RECORDS, BUDGETS)
    # Water 50 % slower, physics 10 % (within 20 %).
    slower = [scaled(scaled(r, "water", 1.5), "physics", 1.1) for r in RECORDS]
    now = episode_budget(slower, BUDGETS)
    flagged = compare_budget(now, baseline_figures(then), tolerance=0.2)
    assert {(f["stage"], f["figure"]) for f in flagged} == {("water", "median"), ("water", "p95")}
    assert compare_budget(then, baseline_figures(then), tolerance=0.0) == []


def test_growth_below_the_floor_is_not_a_regression():
    tiny = [record(i, 0.001, []) for i in range(3)]
    # Ten times the cost, and still below the floor.
    grown = [scaled(r, "composite", plus_s=0.5 * REGRESSION_FLOOR_S) for r in tiny]
    base = baseline_figures(episode_budget(tiny, BUDGETS))
    assert compare_budget(episode_budget(grown, BUDGETS), base, tolerance=0.2) == []


def test_a_baseline_without_a_stage_is_refused_by_name():
    b = episode_budget(RECORDS, BUDGETS)
    del b["stages_s"]["water"]
    with pytest.raises(BenchBaselineError, match=r"stages_s\.water"):
        baseline_figures(b)
