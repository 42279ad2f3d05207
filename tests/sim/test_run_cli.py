"""`ta40 run` refuses a bad task file or video name in one line, before any episode."""

from __future__ import annotations

import subprocess
import sys

import pytest


def _task_file(tmp_path, mutate):
    import yaml

    from ta40_task.tasks.schema import PROGRAMS_DIR

    raw = yaml.safe_load((PROGRAMS_DIR / "hot_stab.yaml").read_text())
    mutate(raw)
    path = tmp_path / "task.yaml"
    path.write_text(yaml.safe_dump(raw))
    return path


@pytest.mark.parametrize(
    "mutate, field",
    [
        (lambda r: r["segments"][1].update(speed_m_s=0.0), "segments.1.speed_m_s"),
        (lambda r: r["segments"][1].update(speed_m_s=-0.05), "segments.1.speed_m_s"),
        (lambda r: r["segments"][1].update(to="nowhere"), "segments.1.to: unknown pose"),
        (lambda r: r["segments"][0].pop("to"), "segments.0.to: missing field"),
    ],
)  # fmt: skip
def test_ta40_run_rejects_a_bad_task_file_in_one_line(tmp_path, mutate, field):
    path = _task_file(tmp_path, mutate)
    proc = subprocess.run(
        [sys.executable, "-m", "ta40_task.apps.cli", "run", "--env", "subsea_panel_docked",
         "--task", str(path), "--json"],
        capture_output=True, text=True,
    )  # fmt: skip
    assert proc.returncode == 1 and proc.stdout == ""
    lines = [ln for ln in proc.stderr.splitlines() if not ln.startswith("pybullet build")]
    assert len(lines) == 1 and field in lines[0] and str(path) in lines[0], proc.stderr
    assert "Traceback" not in proc.stderr


def test_ta40_run_rejects_a_video_name_that_is_not_mp4(tmp_path):
    proc = subprocess.run(
        [sys.executable, "-m", "ta40_task.apps.cli", "run", "--env", "subsea_panel_docked",
         "--task", "hot_stab", "--video", str(tmp_path / "ep.avi")],
        capture_output=True, text=True,
    )  # fmt: skip
    assert proc.returncode == 2 and "--video" in proc.stderr and "Traceback" not in proc.stderr
    assert not (tmp_path / "ep.avi").exists()
