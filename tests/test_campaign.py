"""Campaigns: determinism, summaries and plots, sweeps, bad input (kill -9 and Ray in
``test_campaign_backends.py``)."""

from __future__ import annotations

import json
import subprocess
import sys
import time

import pytest
from campaign_helpers import spec as _spec
from campaign_helpers import without_timings as _without_timings

from ta40_task.apps.campaign import (
    EPISODES_FILE,
    CampaignError,
    Sweep,
    plan_jobs,
    read_records,
    run_campaign,
    run_job,
    wilson95,
)
from ta40_task.control.executor import Mode


def test_wilson_interval():
    lo, hi = wilson95(196, 200)
    assert 0.949 < lo < 0.951 and 0.99 < hi < 1.0
    assert wilson95(0, 10)[0] == 0.0 and wilson95(10, 10)[1] == pytest.approx(1.0)


def test_same_seed_twice_gives_identical_records(tmp_path):
    (job,) = plan_jobs(_spec(tmp_path, episodes=1, seed=3, mode=Mode.CLOSED))
    a, b = run_job(job), run_job(job)
    assert a["success"] and a["relocalisations"] >= 4
    assert _without_timings(a) == _without_timings(b)


def test_summary_plots_and_refusal_to_overwrite(tmp_path):
    spec = _spec(tmp_path, episodes=3)
    summary = run_campaign(spec, progress=False)
    assert summary["episodes"] == 3 and summary["episodes_run_now"] == 3
    assert summary["success_rate"] == summary["successes"] / 3
    assert summary["episodes_per_min"] > 0 and summary["real_time_factor"] > 0
    out = spec.out
    on_disk = json.loads((out / "summary.json").read_text())
    assert on_disk["wilson95"] == summary["wilson95"]
    for name in ("success_vs_offset.png", "success_vs_drift.png", "localisation_error.png"):
        assert (out / name).stat().st_size > 1000
    records = read_records(out / EPISODES_FILE)
    assert sorted(r["seed"] for r in records) == [0, 1, 2]
    for r in records:
        keys = {"config_hash", "true_docking_offset", "drift_rms_mm", "reason", "wall_time_s"}
        assert keys <= set(r)
    with pytest.raises(CampaignError, match="--resume"):
        run_campaign(spec, progress=False)
    assert len(read_records(out / EPISODES_FILE)) == 3  # nothing lost


def test_the_summary_counts_the_seats_that_doubted_the_camera_mount():
    from ta40_task.apps.campaign import _block

    def rec(*fits):
        return {"success": True, "reason": "none", "outcome_class": "success", "retries": 0,
                "retry_time_s": 0.0, "base_err_mm": 0.5, "fixes": [],
                "seat_checks": [{"interface": "HS-1", "fits": f} for f in fits]}  # fmt: skip

    block = _block([rec(True), rec(False), rec(), rec(True, False), {**rec(), "seat_checks": []}])
    assert block["seat_checks"] == 4 and block["seats_doubted"] == 2
    old = rec()
    del old["seat_checks"]  # a record from before the check
    assert _block([old])["seat_checks"] == 0


def test_the_summary_counts_the_fixes_that_overran_their_budget():
    from ta40_task.apps.campaign import _block
    from ta40_task.control.execution import ExecutorConfig

    budgets_ms = {k.value: 1e3 * v for k, v in ExecutorConfig().fixes.budgets_s.items()}

    def rec(*fixes):  # (kind, ms); a record from before the kinds has only "tracked"
        return {"success": True, "reason": "none", "outcome_class": "success", "retries": 0,
                "retry_time_s": 0.0, "base_err_mm": 0.5,
                "fixes": [{"kind": k, "base_err_mm": 0.5, "iface_err_mm": 0.3} if k else
                          {"tracked": False, "base_err_mm": 0.5, "iface_err_mm": 0.3}
                          for k, _ in fixes],
                "fix_processing_ms": [ms for _, ms in fixes]}  # fmt: skip

    over = {k: b + 1.0 for k, b in budgets_ms.items()}
    block = _block([
        rec(("survey", over["survey"]), ("tracked", 10.0), ("tracked", over["tracked"])),
        rec(("survey", budgets_ms["survey"]), ("stereo", 100.0)),  # at the budget: on time
        rec((None, over["stereo"])),  # an old record's untyped stereo fix
    ])["fix_processing_ms"]
    assert {k: (b["n"], b["over_budget"]) for k, b in block.items()} == {
        "survey": (2, 1), "stereo": (2, 1), "tracked": (2, 1)}
    assert {k: b["budget_ms"] for k, b in block.items()} == budgets_ms
    assert block["tracked"]["max"] == over["tracked"]
    assert block["stereo"]["p99"] <= block["stereo"]["max"]
    assert _block([rec()])["fix_processing_ms"]["survey"] == {
        "n": 0, "median": None, "p95": None, "max": None, "p99": None,
        "budget_ms": budgets_ms["survey"], "over_budget": 0}


def test_the_summary_names_the_seeds_it_holds():
    from ta40_task.apps.campaign import seed_ranges

    # A campaign resumed with another --seed, one seed recorded under two sweep values.
    assert seed_ranges([100, 101, 0, 1, 2, 5, 102, 1]) == [[0, 2], [5, 5], [100, 102]]
    assert seed_ranges([]) == []


def test_sweep_runs_every_value(tmp_path):
    # 10 mm is the site's own sigma: its calibration is the other tests' (one session fewer).
    spec = _spec(tmp_path, episodes=1, sweep=Sweep.parse("drift.sigma_mm=10,20"),
                 env="subsea_panel")  # fmt: skip
    summary = run_campaign(spec, progress=False)
    values = [v["value"] for v in summary["sweep"]["by_value"]]
    assert values == [10.0, 20.0] and summary["episodes"] == 2
    assert (spec.out / "success_vs_sweep.png").is_file()
    hashes = {r["config_hash"] for r in read_records(spec.out / EPISODES_FILE)}
    assert len(hashes) == 2


@pytest.mark.parametrize(
    "args, message",
    [
        (["--sweep", "drift.sigma_mm"], "--sweep"),
        (["--sweep", "drift.nonsense=1,2"], "--sweep drift.nonsense"),
        (["--address", "127.0.0.1:6379"], "--address"),
        (["--episodes", "0"], "--episodes"),
    ],
)  # fmt: skip
def test_campaign_bad_arguments_are_one_line(tmp_path, args, message):
    proc = subprocess.run(
        [sys.executable, "-m", "ta40_task.apps.cli", "campaign", "--env", "subsea_panel_docked",
         "--task", "hot_stab", "--out", str(tmp_path / "c"), *args],
        capture_output=True, text=True,
    )  # fmt: skip
    assert proc.returncode in (1, 2)
    lines = [ln for ln in proc.stderr.splitlines() if not ln.startswith("pybullet build")]
    assert len(lines) == 1 and message in lines[0] and "Traceback" not in proc.stderr, proc.stderr
    assert not (tmp_path / "c" / EPISODES_FILE).exists()


def test_the_table_of_a_campaign_resumed_with_another_seed_names_both(tmp_path):
    def table(seed: int) -> list[str]:
        proc = subprocess.run(
            [sys.executable, "-m", "ta40_task.apps.cli", "campaign", "--env", "subsea_panel_docked",
             "--task", "hot_stab", "--mode", "open", "--episodes", "1", "--seed", str(seed),
             "--workers", "1", "--out", str(tmp_path / "c"), "--resume"],
            capture_output=True, text=True,
        )  # fmt: skip
        assert proc.returncode == 0, proc.stderr
        return [ln.split(None, 1) for ln in proc.stdout.splitlines() if ln.startswith("episodes")]

    assert table(0) == [["episodes", "1 (seeds 0)"]]
    assert table(3) == [["episodes", "2 (seeds 0, 3)"]]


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
