"""Campaigns: determinism, summaries and plots, sweeps, a resume with another seed (kill -9 and
Ray in ``test_campaign_backends.py``; the summary's figures in
``tests/unit/test_campaign_summary.py``)."""

from __future__ import annotations

import json
import subprocess
import sys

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
)
from ta40_task.apps.records import SCHEMA_VERSION
from ta40_task.control.executor import Mode
from ta40_task.fileio import dumps_strict


def test_same_seed_twice_gives_identical_records(tmp_path):
    (job,) = plan_jobs(_spec(tmp_path, episodes=1, seed=3, mode=Mode.CLOSED))
    a, b = run_job(job), run_job(job)
    assert a.success and a.relocalisations >= 4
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
    assert sorted(r.seed for r in records) == [0, 1, 2]
    # On disk, each line is the typed record's JSON, with its schema version.
    lines = [json.loads(ln) for ln in (out / EPISODES_FILE).read_text().splitlines()]
    for obj, r in zip(lines, records, strict=True):
        keys = {"config_hash", "true_docking_offset", "drift_rms_mm", "reason", "wall_time_s"}
        assert keys <= set(obj) and obj["schema_version"] == SCHEMA_VERSION
        assert json.loads(dumps_strict(r.to_json())) == obj  # read back without a loss
    with pytest.raises(CampaignError, match="--resume"):
        run_campaign(spec, progress=False)
    assert len(read_records(out / EPISODES_FILE)) == 3  # nothing lost


def test_sweep_runs_every_value(tmp_path):
    # 10 mm is the site's own sigma: its calibration is the other tests' (one session fewer).
    spec = _spec(tmp_path, episodes=1, sweep=Sweep.parse("drift.sigma_mm=10,20"),
                 env="subsea_panel")  # fmt: skip
    summary = run_campaign(spec, progress=False)
    values = [v["value"] for v in summary["sweep"]["by_value"]]
    assert values == [10.0, 20.0] and summary["episodes"] == 2
    assert (spec.out / "success_vs_sweep.png").is_file()
    hashes = {r.config_hash for r in read_records(spec.out / EPISODES_FILE)}
    assert len(hashes) == 2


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
