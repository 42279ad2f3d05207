"""``ta40 envelope``'s search, without episodes: the stopping rule on Wilson bounds, the grid,
and the bisection finding the limit of a known success curve with fewer episodes than a grid."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from ta40_task.apps import envelope as env_mod
from ta40_task.apps.campaign import Backend
from ta40_task.apps.envelope import (
    Axis,
    EnvelopeError,
    EnvelopeSpec,
    LevelDecision,
    StoppingRule,
    grid_limit,
    search_axis,
)


def test_axis_parse_and_grid():
    a = Axis.parse("drift.gust_amplitude_mm=0:300:20")
    assert (a.path, a.lo, a.hi, a.step) == ("drift.gust_amplitude_mm", 0.0, 300.0, 20.0)
    assert a.levels[0] == 0.0 and a.levels[-1] == 300.0 and len(a.levels) == 16
    assert Axis.parse("water.turbidity=0.5:2:0.4").levels == (0.5, 0.9, 1.3, 1.7)
    for bad in ("drift.x", "drift.x=1:0:1", "drift.x=0:1:0", "=0:1:1", "drift.x=a:b:c"):
        with pytest.raises(EnvelopeError, match="--axis"):
            Axis.parse(bad)


def test_the_stopping_rule():
    r = StoppingRule(min_success=0.9, tolerance=0.1, batch=10, max_episodes=50)
    assert r.decide(10, 10, 0) is LevelDecision.MORE  # Wilson lower 0.72
    assert r.decide(20, 20, 0) is LevelDecision.PASS  # lower 0.84 >= 0.8
    assert r.decide(5, 10, 0) is LevelDecision.FAIL  # upper 0.76 < 0.9
    assert r.decide(20, 20, 1) is LevelDecision.FAIL  # any damage
    assert r.decide(45, 50, 0) is LevelDecision.PASS
    assert r.decide(44, 50, 0) is LevelDecision.FAIL  # at the most, by the rate itself
    with pytest.raises(EnvelopeError, match="min-success"):
        StoppingRule(min_success=0.0)
    with pytest.raises(EnvelopeError, match="batch"):
        StoppingRule(batch=60, max_episodes=50)


def _spec(tmp_path: Path, axis: Axis) -> EnvelopeSpec:
    return EnvelopeSpec(env="subsea_panel_surge", task="hot_stab_surge", axes=(axis,),
                        rule=StoppingRule(), seed=0, workers=1, backend=Backend.LOCAL,
                        out=tmp_path)  # fmt: skip


def _simulated(success_at, damage_from: float, rule: StoppingRule, rng: np.random.Generator):
    """A stand-in for a level's campaign: seeded Bernoulli episodes under the rule."""
    spent = []

    def probe(spec, axis, level):
        p = success_at(level)
        k = n = 0
        while True:
            n += rule.batch
            k += int(rng.binomial(rule.batch, p))
            damaged = int(level >= damage_from) * rule.batch
            d = rule.decide(k, n, damaged)
            if d is not LevelDecision.MORE:
                break
        spent.append(n)
        lo, hi = env_mod.wilson95(k, n)
        return {"value": level, "episodes": n, "successes": k, "damaged": damaged,
                "aborted": 0, "success_rate": k / n, "wilson95": [lo, hi],
                "decision": d.value, "causes": {}}  # fmt: skip

    return probe, spent


def test_bisection_finds_a_known_limit_with_a_fifth_of_a_grid(tmp_path, monkeypatch):
    axis = Axis("drift.gust_amplitude_mm", 0.0, 300.0, 20.0)
    rule = StoppingRule()

    def curve(level):  # holds to 100 mm, then falls away
        return 1.0 if level <= 100 else 0.3

    probe, spent = _simulated(curve, damage_from=1e9, rule=rule, rng=np.random.default_rng(3))
    monkeypatch.setattr(env_mod, "probe_level", probe)
    got = search_axis(_spec(tmp_path, axis), axis)
    assert got["design_limit"] == 100.0 and got["first_failing"] == 120.0
    assert got["operational_limit"] == pytest.approx(0.89 * 100.0)
    grid_episodes = 50 * len(axis.levels)
    assert got["episodes"] == sum(spent) <= grid_episodes / 5
    assert [r["value"] for r in got["levels"]] == sorted(r["value"] for r in got["levels"])


def test_a_damaged_level_fails_and_the_ends_of_the_grid(tmp_path, monkeypatch):
    axis = Axis("drift.gust_amplitude_mm", 0.0, 100.0, 25.0)
    probe, _ = _simulated(lambda level: 1.0, damage_from=60.0, rule=StoppingRule(),
                          rng=np.random.default_rng(1))  # fmt: skip
    monkeypatch.setattr(env_mod, "probe_level", probe)
    got = search_axis(_spec(tmp_path, axis), axis)
    assert got["design_limit"] == 50.0 and got["damaged"] > 0
    probe, _ = _simulated(lambda level: 1.0, 1e9, StoppingRule(), np.random.default_rng(1))
    monkeypatch.setattr(env_mod, "probe_level", probe)
    assert search_axis(_spec(tmp_path, axis), axis)["beyond_grid"] is True
    probe, _ = _simulated(lambda level: 0.2, 1e9, StoppingRule(), np.random.default_rng(1))
    monkeypatch.setattr(env_mod, "probe_level", probe)
    low = search_axis(_spec(tmp_path, axis), axis)
    assert low["below_grid"] is True and low["design_limit"] is None


def test_a_grid_limit_is_the_last_level_passed_before_the_first_that_failed():
    grid = {40.0: (50, 50, 0), 80.0: (46, 50, 0), 120.0: (1, 50, 0), 160.0: (48, 50, 0)}
    assert grid_limit(grid, 0.9) == 80.0  # a pass above the first failure does not count
    assert grid_limit({**grid, 80.0: (49, 50, 1)}, 0.9) == 40.0  # damaged fails a level
    assert grid_limit({**grid, 80.0: (44, 50, 0)}, 0.9) == 40.0  # 0.88 < 0.9
    assert grid_limit({40.0: (40, 50, 0)}, 0.9) is None
    with pytest.raises(EnvelopeError, match="grid level 40"):
        grid_limit({40.0: (0, 0, 0)}, 0.9)
