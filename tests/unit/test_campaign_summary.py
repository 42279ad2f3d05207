"""A campaign's summary from its records: the success interval, the seats and fixes it counts, the
seeds it names, and its progress bar."""

from __future__ import annotations

import time

import pytest
from campaign_helpers import make_record
from hypothesis import given
from hypothesis import strategies as st

from ta40_task.apps.campaign import wilson95
from ta40_task.apps.records import FixScore
from ta40_task.control.fixes import FixKind


def test_wilson_interval():
    lo, hi = wilson95(196, 200)
    assert 0.949 < lo < 0.951 and 0.99 < hi < 1.0
    assert wilson95(0, 10)[0] == 0.0 and wilson95(10, 10)[1] == pytest.approx(1.0)


@given(st.integers(1, 5000), st.data())
def test_the_wilson_interval_holds_the_rate_and_stays_in_0_1(n, data):
    k = data.draw(st.integers(0, n))
    lo, hi = wilson95(k, n)
    assert 0.0 <= lo <= k / n <= hi <= 1.0  # the error bars drawn from it are never negative
    assert (lo == 0.0) == (k == 0) and (hi == 1.0) == (k == n)


def test_the_summary_counts_the_seats_that_doubted_the_camera_mount():
    from ta40_task.apps.campaign import _block

    def rec(*fits):
        return make_record(seat_checks=tuple({"interface": "HS-1", "fits": f, "fixes": 2}
                                             for f in fits))  # fmt: skip

    block = _block([rec(True), rec(False), rec(), rec(True, False)])
    assert block["seat_checks"] == 4 and block["seats_doubted"] == 2
    assert _block([rec()])["seat_checks"] == 0 and _block([rec()])["seats_doubted"] == 0


def test_the_summary_counts_the_fixes_that_overran_their_budget():
    from ta40_task.apps.campaign import _block
    from ta40_task.control.execution import ExecutorConfig

    budgets_ms = {k.value: 1e3 * v for k, v in ExecutorConfig().fixes.budgets_s.items()}

    def rec(*fixes):  # (kind, ms)
        return make_record(
            fixes=tuple(FixScore(1.0 + i, FixKind(k), 0.5, 0.3) for i, (k, _) in enumerate(fixes)),
            tracked_fixes=sum(k == "tracked" for k, _ in fixes),
            fix_processing_ms=tuple(ms for _, ms in fixes), fix_refresh_ms=(0.0,) * len(fixes),
        )  # fmt: skip

    over = {k: b + 1.0 for k, b in budgets_ms.items()}
    block = _block([
        rec(("survey", over["survey"]), ("tracked", 10.0), ("tracked", over["tracked"])),
        rec(("survey", budgets_ms["survey"]), ("stereo", 100.0)),  # at the budget: on time
        rec(("stereo", over["stereo"])),
    ])["fix_processing_ms"]  # fmt: skip
    assert {k: (b["n"], b["over_budget"]) for k, b in block.items()} == {
        "survey": (2, 1), "stereo": (2, 1), "tracked": (2, 1)}  # fmt: skip
    assert {k: b["budget_ms"] for k, b in block.items()} == budgets_ms
    assert block["tracked"]["max"] == over["tracked"]
    assert block["stereo"]["p99"] <= block["stereo"]["max"]
    assert _block([rec()])["fix_processing_ms"]["survey"] == {
        "n": 0, "median": None, "p95": None, "max": None, "p99": None,
        "budget_ms": budgets_ms["survey"], "over_budget": 0}  # fmt: skip


def test_the_summary_names_the_seeds_it_holds():
    from ta40_task.apps.campaign import seed_ranges

    # A campaign resumed with another --seed, one seed recorded under two sweep values.
    assert seed_ranges([100, 101, 0, 1, 2, 5, 102, 1]) == [[0, 2], [5, 5], [100, 102]]
    assert seed_ranges([]) == []


def test_progress_bar_shows_count_and_eta():
    import io

    from ta40_task.apps.campaign import _progress

    buf = io.StringIO()
    t0 = time.perf_counter() - 10.0  # 10 s for the first 2 of 6
    _progress(2, 6, t0, buf)
    line = buf.getvalue()
    assert line.startswith("\r[") and "2/6" in line and "ETA 00:2" in line  # about 20 s left
    _progress(6, 6, t0, buf)
    assert buf.getvalue().endswith("6/6  ETA 00:00\n")
