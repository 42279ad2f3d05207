"""`ta40 bench episode` on one episode: its JSON, and its own output as the baseline."""

from __future__ import annotations

import json
import subprocess
import sys

from ta40_task.apps.bench import STAGES, baseline_figures, compare_budget


def _bench(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "ta40_task.apps.cli", "bench", "episode", *args],
                          capture_output=True, text=True)  # fmt: skip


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
