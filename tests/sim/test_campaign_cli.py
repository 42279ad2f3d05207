"""`ta40 campaign`'s bad arguments: one line on stderr, before any episode runs."""

from __future__ import annotations

import subprocess
import sys

import pytest

from ta40_task.apps.campaign import EPISODES_FILE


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
