"""The executor on the simulated site: one episode per mode, scored from ground truth."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from ta40_task.executor import Mode
from ta40_task.run import run_episode


@pytest.mark.parametrize(
    "env, task, mode, expect",
    [
        ("subsea_panel_docked", "hot_stab", Mode.CLOSED, True),
        ("subsea_panel", "hot_stab", Mode.ORACLE, True),
        ("subsea_panel", "hot_stab", Mode.OPEN, False),
    ],
)
def test_episode_outcomes(env, task, mode, expect):
    r = run_episode(env, task, seed=1, mode=mode)
    assert r["success"] is expect, r
    if expect:
        assert r["reason"] == "none" and r["outcome"]["seated"]
        assert r["base_err_mm"] < 5.0
    else:
        assert r["reason"] in ("collision", "tolerance", "unreachable")
    assert r["sim_time_s"] > 5.0 and r["wall_time_s"] > 0


def test_ta40_run_json_keys():
    proc = subprocess.run(
        [sys.executable, "-m", "ta40_task.cli", "run", "--env", "subsea_panel_docked",
         "--task", "valve_turn", "--seed", "0", "--json"],
        capture_output=True, text=True,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    r = json.loads(proc.stdout)
    for key in ("success", "reason", "base_err_mm", "final_err_mm", "sim_time_s", "wall_time_s",
                "relocalisations"):  # fmt: skip
        assert key in r
    assert isinstance(r["success"], bool) and (r["reason"] == "none") == r["success"]
