"""``validate.loop_factor``: the loop's part of a predicted success is the chance of its next
success from its record, never a certainty."""

from __future__ import annotations

import pytest

from ta40_task.apps.validate import loop_factor


@pytest.mark.parametrize(("k", "n"), [(200, 200), (198, 200), (0, 10), (1, 1)])
def test_the_loops_factor_is_the_rule_of_succession(k, n):
    got = loop_factor({"successes": k, "episodes": n})
    assert got["share"] == pytest.approx((k + 1) / (n + 2))
    assert got["rate"] == pytest.approx(k / n) and (got["passed"], got["of"]) == (k, n)
    lo, hi = got["wilson95"]
    assert lo <= got["share"] <= hi  # inside the rate's interval


def test_a_record_without_a_failure_promises_no_certainty():
    got = loop_factor({"successes": 200, "episodes": 200})
    assert got["rate"] == 1.0 and got["share"] == pytest.approx(0.995, abs=1e-3)


def test_no_record_gives_no_factor():
    got = loop_factor({"successes": 0, "episodes": 0})
    assert got["share"] is None and got["rate"] is None
