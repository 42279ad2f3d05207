"""Campaigns across processes: records survive kill -9 and a resume runs each seed once; Ray
gives the local backend's records."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import pytest
from campaign_helpers import spec as _spec
from campaign_helpers import without_timings as _without_timings

from ta40_task.apps.campaign import EPISODES_FILE, Backend, read_records, run_campaign


@pytest.mark.slow
def test_kill_9_then_resume_holds_each_seed_once(tmp_path):
    out = tmp_path / "c"
    cmd = [sys.executable, "-m", "ta40_task.apps.cli", "campaign", "--env", "subsea_panel_docked",
           "--task", "hot_stab", "--episodes", "4", "--mode", "open", "--workers", "1",
           "--out", str(out)]  # fmt: skip
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)  # fmt: skip
    path = out / EPISODES_FILE
    try:
        deadline = time.monotonic() + 240
        while len(read_records(path)) < 2:
            assert proc.poll() is None, "the campaign ended before it could be killed"
            assert time.monotonic() < deadline
            time.sleep(0.2)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    killed_at = len(read_records(path))
    assert 2 <= killed_at < 4
    done = subprocess.run([*cmd, "--resume", "--json"], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    summary = json.loads(done.stdout)
    seeds = [r.seed for r in read_records(path)]
    assert sorted(seeds) == list(range(4))  # each exactly once
    assert summary["episodes"] == 4 and summary["episodes_run_now"] == 4 - killed_at


@pytest.mark.slow
def test_ray_backend_gives_the_local_records(tmp_path):
    pytest.importorskip("ray")
    local = run_campaign(_spec(tmp_path, out=tmp_path / "local"), progress=False)  # in-process
    ray_summary = run_campaign(_spec(tmp_path, out=tmp_path / "ray", workers=2,
                                     backend=Backend.RAY), progress=False)  # fmt: skip
    assert local["successes"] == ray_summary["successes"]

    def by_seed(name):
        return {
            r.seed: _without_timings(r) for r in read_records(tmp_path / name / EPISODES_FILE)
        }

    assert by_seed("local") == by_seed("ray")
