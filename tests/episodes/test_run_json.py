"""`ta40 run --json` on one real episode: strict JSON, the record's keys, its schema version."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from ta40_task.apps.records import SCHEMA_VERSION, EpisodeRecord


def _strict_loads(text: str):
    def refuse(constant: str):
        raise ValueError(f"not strict JSON: {constant}")

    return json.loads(text, parse_constant=refuse)


@pytest.mark.slow
def test_run_json_is_strict():
    # One real valve episode (about 20 s with warm caches): its final_err_mm does not apply.
    proc = subprocess.run(
        [sys.executable, "-m", "ta40_task.apps.cli", "run", "--env", "subsea_panel", "--task",
         "valve_turn", "--seed", "0", "--json"],
        capture_output=True, text=True,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    record = _strict_loads(proc.stdout)
    assert record["final_err_mm"] is None
    assert "true_docking_offset" in record and "docking_offset" not in record
    for key in ("success", "reason", "base_err_mm", "sim_time_s", "wall_time_s",
                "relocalisations", "outcome_class", "decisions"):  # fmt: skip
        assert key in record
    assert isinstance(record["success"], bool) and (record["reason"] == "none") == record["success"]
    # The printed record is the typed one's JSON, of this schema version, and reads back.
    assert record["schema_version"] == SCHEMA_VERSION
    assert EpisodeRecord.from_json(record).to_json() == record
