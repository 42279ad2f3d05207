"""``scripts/measure_loop.py --keep-reference --sites DIR``: a finished site trial folded into
the loop's record, and one-line refusals of what is not one."""

from __future__ import annotations

import importlib.util
import json
import shutil
from pathlib import Path

import pytest

from ta40_task.apps.validate import LOOP_RECORD, loop_record
from ta40_task.panel.interfaces import ToolKind

SCRIPT = Path(__file__).resolve().parents[2] / "scripts" / "measure_loop.py"


@pytest.fixture(scope="module")
def measure_loop():
    spec = importlib.util.spec_from_file_location("measure_loop", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _site(i, style, verdict, outcomes):
    return {"site": f"site{i:04d}.yaml", "style": style, "verdict": verdict, "setup": "ok",
            "closed_planned": len(outcomes),
            "episodes": [{"mode": "closed", "outcome": o} for o in outcomes]}  # fmt: skip


def _trial_dir(tmp_path, task="hot_stab", count=3):
    d = tmp_path / "trial"
    d.mkdir()
    sites = [_site(0, "plain", "feasible", ["success", "aborted"]),
             _site(1, "rich", "feasible", ["success", "success"]),
             _site(2, "plain", "infeasible", ["aborted", "aborted"])]  # fmt: skip
    (d / "sites.jsonl").write_text("".join(json.dumps(s) + "\n" for s in sites))
    (d / "summary.json").write_text(json.dumps({
        "command": "sites", "count": count, "seed": 99, "task": task, "closed_per_site": 2,
        "open_per_site": 0, "rigs": 1}))  # fmt: skip
    return d


def test_a_trial_is_folded_into_its_tools_record(tmp_path, measure_loop, capsys):
    record = tmp_path / "loop_record.json"
    shutil.copy(LOOP_RECORD, record)
    before = json.loads(record.read_text())
    assert measure_loop.main(["--keep-reference", "--record", str(record),
                              "--sites", str(_trial_dir(tmp_path))]) == 0  # fmt: skip
    capsys.readouterr()
    got = loop_record(ToolKind.HOT_STAB, record)
    sites = got["sites"]
    assert (sites["episodes"], sites["successes"], sites["sites"]) == (4, 3, 2)  # feasible only
    assert sites["trial"]["seed"] == 99 and "--seed 99" in sites["command"]
    assert sites["by_style"]["plain"]["successes"] == 1
    # The reference record is kept as it was, and the other tool has no site trial.
    ref = {k: v for k, v in got.items() if k not in ("sites", "commit", "command")}
    assert ref == {k: v for k, v in before["by_tool"]["hot_stab"].items() if k != "sites"}
    assert "sites" not in loop_record(ToolKind.TORQUE_TOOL, record)


@pytest.mark.parametrize(("mutate", "needle"), [
    (lambda d: (d / "summary.json").unlink(), "no finished ta40 sites trial"),
    (lambda d: _rewrite(d, count=5), "3 site records of 5: finish the trial first"),
    (lambda d: _rewrite(d, task="weld"), "task 'weld', expected one of"),
])  # fmt: skip
def test_what_is_not_a_finished_trial_is_refused_in_one_line(
    tmp_path, measure_loop, capsys, mutate, needle
):
    record = tmp_path / "loop_record.json"
    shutil.copy(LOOP_RECORD, record)
    d = _trial_dir(tmp_path)
    mutate(d)
    with pytest.raises(SystemExit) as exc:
        measure_loop.main(["--keep-reference", "--record", str(record), "--sites", str(d)])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert f"--sites {d}" in err and needle in err
    assert record.read_bytes() == LOOP_RECORD.read_bytes()  # nothing written


def _rewrite(d, **fields):
    summary = json.loads((d / "summary.json").read_text())
    (d / "summary.json").write_text(json.dumps({**summary, **fields}))
