"""``ta40 envelope`` on real episodes (a tiny search, resumed without re-running), and ``ta40
plan`` reading it into a page whose JSON twin is the plan."""

from __future__ import annotations

import json
import re
import subprocess
import sys

import pytest


def run(*args):
    return subprocess.run(
        [sys.executable, "-m", "ta40_task.apps.cli", *args], capture_output=True, text=True
    )


@pytest.mark.slow
def test_a_small_search_then_the_dive_plan(tmp_path):
    out = tmp_path / "envelope"
    # Two levels of station-keeping drift, one episode each, a rule a single success passes.
    args = ("envelope", "subsea_panel", "--task", "hot_stab", "--axis", "drift.sigma_mm=5:10:5",
            "--batch", "1", "--max-episodes", "1", "--min-success", "0.5", "--tolerance", "0.45",
            "--seed", "3", "--workers", "1", "--out", str(out), "--json")  # fmt: skip
    proc = run(*args)
    assert proc.returncode == 0, proc.stderr[-2000:]
    rep = json.loads(proc.stdout)
    (axis,) = rep["axes"]
    assert axis["grid"] == [5.0, 10.0] and [r["value"] for r in axis["levels"]] == [5.0, 10.0]
    assert rep["episodes"] == 2 and rep["damaged"] == 0 and rep["task_name"] == "hot_stab"
    if axis["design_limit"] is not None:
        assert axis["operational_limit"] == pytest.approx(rep["alpha"] * axis["design_limit"])
    png = out / "envelope_drift_sigma_mm.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # Resumed: nothing runs again, the same report.
    again = run(*args[:-1], "--resume", "--json")
    assert again.returncode == 0 and json.loads(again.stdout)["axes"] == rep["axes"]
    # Without --resume an existing search is refused in one line.
    refused = run(*args[:-1])
    assert refused.returncode == 1 and "--resume" in refused.stderr
    assert "Traceback" not in refused.stderr

    plan_dir = tmp_path / "plan"
    proc = run("plan", "subsea_panel", "--task", "hot_stab", "--envelope", str(out),
               "--out", str(plan_dir), "--json")  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-2000:]
    plan = json.loads(proc.stdout)
    assert plan == json.loads((plan_dir / "plan.json").read_text())
    (prog,) = plan["programs"]
    assert prog["task"] == "hot_stab" and prog["report"]["verdict"] == "feasible"
    (lim,) = prog["limits"]
    assert lim["axis"] == "drift.sigma_mm" and lim["site_value"] == 10.0
    page = (plan_dir / "plan.html").read_text()
    twin = re.search(r'<script type="application/json" id="plan-data">(.*?)</script>', page, re.S)
    assert json.loads(twin.group(1).replace("<\\/", "</")) == plan
    assert page.count("data:image/png;base64,") >= 3  # the docking chart, the limit, the site
    assert "http://" not in page and "https://" not in page

    # An envelope of another site is refused, naming the flag.
    other = run("plan", "subsea_panel_turbid", "--task", "hot_stab", "--envelope", str(out),
                "--out", str(tmp_path / "p2"))  # fmt: skip
    assert other.returncode == 1 and "--envelope" in other.stderr
    assert "Traceback" not in other.stderr
