"""Every ``--json`` output is strict JSON and the only thing on stdout (one real episode's in
``tests/episodes/test_run_json.py``)."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest
from campaign_helpers import make_record

from ta40_task.apps.campaign import _Appender, read_records
from ta40_task.apps.cli import _print_json
from ta40_task.apps.records import OutcomeClass
from ta40_task.fileio import dumps_strict


def _strict_loads(text: str):
    def refuse(constant: str):
        raise ValueError(f"not strict JSON: {constant}")

    return json.loads(text, parse_constant=refuse)


NON_STRICT = {
    "final_err_mm": float("nan"),
    "big": float("inf"),
    "small": -math.inf,
    "np_nan": np.float64("nan"),
    "array": np.array([1.0, np.nan, np.inf]),
    "nested": [{"v": (np.float32(2.5), np.int64(3))}],
    "ok": True,
}


def test_printer_turns_non_finite_numbers_into_null(capsys):
    _print_json(NON_STRICT)
    out = _strict_loads(capsys.readouterr().out)
    assert out["final_err_mm"] is None and out["big"] is None and out["small"] is None
    assert out["np_nan"] is None and out["array"] == [1.0, None, None]
    assert out["nested"] == [{"v": [2.5, 3]}] and out["ok"] is True


def test_strict_dump_refuses_what_json_has_no_form_for():
    with pytest.raises(TypeError, match="object"):
        dumps_strict({"x": object()})


def test_campaign_records_are_strict_and_read_back(tmp_path):
    path = tmp_path / "episodes.jsonl"
    appender = _Appender(path)
    # A valve's final error does not apply (None); NaN and NumPy scalars must not leak either.
    appender.add(make_record(success=False, reason="tolerance", outcome_class=OutcomeClass.FAILED,
                             final_err_mm=float("nan"), real_time_factor=np.float64(2.0)))
    appender.close()
    _strict_loads(path.read_text())
    [record] = read_records(path)
    assert record.final_err_mm is None and record.real_time_factor == 2.0
    assert type(record.real_time_factor) is float and record.reason == "tolerance"


def test_stdout_holds_only_the_json_while_c_code_prints(tmp_path):
    # PyBullet's GUI prints on file descriptor 1 from C, buffered when stdout is a pipe.
    code = (
        "import ctypes, os\n"
        "from ta40_task.apps import cli\n"
        "with cli._stdout_for_json_only():\n"
        "    os.write(1, b'raw noise\\n')\n"
        "    ctypes.CDLL(None).printf(b'buffered C noise\\n')\n"
        "    print('python noise is held back', flush=True)\n"
        "    cli._print_json({'final_err_mm': float('nan')})\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          check=True, cwd=tmp_path)  # fmt: skip
    assert "raw noise" in proc.stderr and "buffered C noise" in proc.stderr
    # What Python printed comes after the redirect is undone, in order; the JSON is last.
    held, _, js = proc.stdout.partition("\n")
    assert held == "python noise is held back"
    assert _strict_loads(js) == {"final_err_mm": None}
