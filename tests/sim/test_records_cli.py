"""``ta40 campaign --resume`` reads its records through the typed record, and refuses another
schema version with one line, before any episode runs."""

from __future__ import annotations

import json
import subprocess
import sys

from campaign_helpers import make_record

from ta40_task.fileio import dumps_strict


def test_ta40_campaign_refuses_to_resume_records_of_another_version(tmp_path):
    out = tmp_path / "camp"
    out.mkdir()
    obj = json.loads(dumps_strict(make_record(env="SubseaPanelDocked-v0").to_json()))
    obj["schema_version"] = 99
    (out / "episodes.jsonl").write_text(json.dumps(obj) + "\n")
    cmd = [sys.executable, "-m", "ta40_task.apps.cli", "campaign", "--env", "subsea_panel_docked",
           "--task", "hot_stab", "--episodes", "1", "--out", str(out), "--resume"]  # fmt: skip
    got = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert got.returncode == 1
    lines = got.stderr.strip().splitlines()
    assert len(lines) == 1 and "line 1: schema_version: expected 1, got 99" in lines[0], got.stderr
    assert "Traceback" not in got.stderr
