"""The ta40 command: one-line errors for bad arguments (the JSON contracts of `ta40 bench ik` and
`ta40 bench env` in ``tests/sim/test_bench_cli.py``)."""

from __future__ import annotations

import shutil
import subprocess
import sys

import pytest

from ta40_task.apps.cli import main


def run_cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "ta40_task.apps.cli", *args], capture_output=True, text=True
    )


def test_console_script_is_installed():
    assert shutil.which("ta40"), "the `ta40` console script is not on PATH (pip install -e .)"


@pytest.mark.parametrize(
    "args, expect",
    [
        (["bench", "ik", "--n", "0"], "--n: expected a positive integer"),
        (["bench", "ik", "--n", "many"], "--n: expected a positive integer"),
        (["bench", "ik", "--seed", "-3"], "--seed: expected a non-negative integer"),
        (["bench", "ik", "--n", "10", "--pybullet-n", "20"], "must not exceed --n"),
        (["bench", "nope"], "invalid choice"),
        (["fly"], "invalid choice"),
        ([], "required"),
    ],
)
def test_bad_arguments_give_one_line_and_no_traceback(args, expect, capsys):
    assert main(args) == 2
    err = capsys.readouterr().err
    assert expect in err
    assert len(err.strip().splitlines()) == 1
    assert "Traceback" not in err


def test_bad_arguments_in_a_real_process():
    proc = run_cli("bench", "ik", "--n", "x")
    assert proc.returncode == 2
    assert len(proc.stderr.strip().splitlines()) == 1 and "Traceback" not in proc.stderr
