"""`ta40 bench episode`: the stage budget from episode records, and the baseline comparison."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from ta40_task.apps.bench import (
    REGRESSION_FLOOR_S,
    STAGES,
    BenchBaselineError,
    baseline_figures,
    compare_budget,
    episode_budget,
)
from ta40_task.control.fixes import FixKind


def record(seed: int, scale: float, fixes: list[tuple[str, float, float]]) -> dict:
    """A made-up episode record: every stage ``scale`` seconds, and fixes (kind, ms, refresh
    ms)."""
    return {
        "seed": seed,
        "success": True,
        "wall_breakdown_s": {k: scale for k in STAGES},
        "wall_time_s": scale * len(STAGES),
        "sim_time_s": 18.0,
        "real_time_factor": 18.0 / (scale * len(STAGES)),
        "fixes": [
            {"t_s": 1.0 + i, "kind": kind, "tracked": kind == "tracked"}
            for i, (kind, _, _) in enumerate(fixes)
        ],
        "fix_processing_ms": [ms for _, ms, _ in fixes],
        "fix_refresh_ms": [ms for _, _, ms in fixes],
    }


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
    slower = [dict(r, wall_breakdown_s=dict(r["wall_breakdown_s"])) for r in RECORDS]
    for r in slower:
        r["wall_breakdown_s"]["water"] *= 1.5  # 50 % slower
        r["wall_breakdown_s"]["physics"] *= 1.1  # within 20 %
    now = episode_budget(slower, BUDGETS)
    flagged = compare_budget(now, baseline_figures(then), tolerance=0.2)
    assert {(f["stage"], f["figure"]) for f in flagged} == {("water", "median"), ("water", "p95")}
    assert compare_budget(then, baseline_figures(then), tolerance=0.0) == []


def test_growth_below_the_floor_is_not_a_regression():
    tiny = [record(i, 0.001, []) for i in range(3)]
    grown = [record(i, 0.001, []) for i in range(3)]
    for r in grown:  # ten times the cost, and still below the floor
        r["wall_breakdown_s"]["composite"] += 0.5 * REGRESSION_FLOOR_S
    base = baseline_figures(episode_budget(tiny, BUDGETS))
    assert compare_budget(episode_budget(grown, BUDGETS), base, tolerance=0.2) == []


def test_a_baseline_without_a_stage_is_refused_by_name():
    b = episode_budget(RECORDS, BUDGETS)
    del b["stages_s"]["water"]
    with pytest.raises(BenchBaselineError, match=r"stages_s\.water"):
        baseline_figures(b)


def _bench(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "ta40_task.apps.cli", "bench", "episode", *args],
                          capture_output=True, text=True)  # fmt: skip


@pytest.mark.parametrize(
    "content, why",
    [
        ("{", "not JSON"),
        ('{"benchmark": "sim"}', "not an output of ta40 bench episode"),
        ('{"benchmark": "episode", "stages_s": {}}', "stages_s.physics"),
    ],
)
def test_a_bad_baseline_is_one_line_before_any_episode(tmp_path, content, why):
    path = tmp_path / "base.json"
    path.write_text(content)
    proc = _bench("--baseline", str(path), "--json")
    assert proc.returncode == 1 and proc.stdout == ""
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and str(path) in lines[0] and why in lines[0], proc.stderr


def test_bench_episode_json_against_its_own_baseline(tmp_path):
    args = ("--env", "subsea_panel_docked", "--episodes", "1", "--mode", "open", "--json")
    proc = _bench(*args)
    assert proc.returncode == 0, proc.stderr
    r = json.loads(proc.stdout)
    assert r["benchmark"] == "episode" and r["episodes"] == 1 and set(r["stages_s"]) == set(STAGES)
    assert r["stages_s"]["physics"]["median"] > 0 and r["sim_time_s"]["median"] > 1.0
    assert set(r["fixes"]) == {"survey", "stereo", "tracked"}
    # Its own output as the baseline, with a tolerance no run-to-run noise reaches.
    (tmp_path / "base.json").write_text(proc.stdout)
    again = baseline_figures(json.loads((tmp_path / "base.json").read_text()))
    assert compare_budget(r, again, tolerance=0.0) == []
