"""``scripts/make_results.py``: the results page is a pure function of the commands' JSON, and a
job without output shows as such, never as a number."""

from __future__ import annotations

import importlib.util
import json
import re
import sys
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[2] / "scripts" / "make_results.py"


@pytest.fixture(scope="module")
def mr():
    spec = importlib.util.spec_from_file_location("make_results", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    sys.modules["make_results"] = module  # dataclasses look their module up while built
    spec.loader.exec_module(module)
    yield module
    del sys.modules["make_results"]


def _campaign_summary(successes: int, n: int) -> dict:
    return {
        "command": "campaign", "env": "SubseaPanel-v0", "task": "hot_stab", "mode": "closed",
        "seed": 4242, "seed_ranges": [[4242, 4242 + n - 1]], "episodes": n,
        "successes": successes, "success_rate": successes / n, "wilson95": [0.8125, 0.9871],
        "outcome_classes": {"success": successes, "aborted": n - successes},
        "failures_by_cause": {"back_off": n - successes}, "aborted_by_cause": {"back_off": 2},
        "retries": 3, "retry_time_s": {"n": 3, "median": 14.5, "p95": 15.0, "max": 15.2},
        "seat_checks": 0, "seats_doubted": 0, "steps": [],
        "base_err_mm": {"survey_fix": {"n": n, "median": 0.61, "p95": 1.27, "max": 1.4},
                        "final_estimate": {"n": n, "median": 0.7, "p95": 1.3, "max": 1.5}},
        "iface_err_mm_all_fixes": {"n": 500, "median": 0.4, "p95": 0.9, "max": 1.9},
        "episodes_run_now": n, "elapsed_s": 120.0, "episodes_per_min": 23.4,
        "real_time_factor": 7.7, "workers": 2, "backend": "local",
        "versions": {"ta40_task": "0.1.0", "numpy": "2.4.6"},
    }  # fmt: skip


def test_a_campaign_section_carries_the_figures_of_its_json(mr):
    d = _campaign_summary(28, 30)
    job = "campaign_hot_stab"
    entry = {"status": "ok", "command": "ta40 campaign ... --json", "profile": "full",
             "stamp": {"commit": "abc", "dirty": False}}  # fmt: skip
    manifest = {"jobs": {job: entry}}
    page = mr.render_page(manifest, {job: mr.strict(d)})
    section = page.split("### Hot stab on subsea_panel", 1)[1].split("\n### ", 1)[0]
    assert "28" in section and "30" in section
    assert "81.2" in section and "98.7" in section  # the Wilson interval, as given
    assert "0.61" in section and "1.27" in section  # the survey fix error
    assert "23.4 episodes/min" in section
    assert "`back_off` 2" in section  # aborted by cause
    # The other jobs were never run: named as such, with no figure for them.
    assert "`bench_ik` not run" in page
    assert not re.search(r"\bnan\b", page, flags=re.I)


def test_a_failed_job_shows_its_reason_and_no_figures(mr):
    job = "localise_subsea_panel"
    manifest = {"jobs": {job: {"status": "failed", "reason": "exit status 1: ta40: boom",
                               "command": "ta40 localise --json"}}}  # fmt: skip
    page = mr.render_page(manifest, {})
    section = page.split("### Localisation on subsea_panel", 1)[1].split("\n### ", 1)[0]
    assert "**Failed:** exit status 1: ta40: boom" in section
    assert "median" not in section


def test_the_page_rerenders_from_stored_json_identically(mr, tmp_path):
    job = "campaign_hot_stab"
    manifest = {"format": mr.MANIFEST_FORMAT,
                "jobs": {job: {"status": "ok", "command": "ta40 campaign --json"}}}  # fmt: skip
    (tmp_path / "manifest.json").write_text(json.dumps(manifest))
    (tmp_path / f"{job}.json").write_text(json.dumps(_campaign_summary(30, 30)))
    m, outputs = mr.load_outputs(tmp_path, mr.load_manifest(tmp_path))
    once = mr.render_page(m, outputs)
    m2, outputs2 = mr.load_outputs(tmp_path, mr.load_manifest(tmp_path))
    assert mr.render_page(m2, outputs2) == once
    (tmp_path / f"{job}.json").write_text("{not json")
    m3, outputs3 = mr.load_outputs(tmp_path, mr.load_manifest(tmp_path))
    assert job not in outputs3 and "unreadable" in m3["jobs"][job]["reason"]


def test_the_self_check_passes(mr):
    assert mr._self_check() == 0
