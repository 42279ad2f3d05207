"""The ta40 command: JSON contracts of `ta40 bench ik` and `ta40 bench env`, and one-line
errors."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys

import pytest

from ta40_task.apps.cli import main

IK_KEYS = {
    "analytic_per_s",
    "analytic_latency_us",
    "pybullet_per_s",
    "pybullet_solved_fraction",
    "speedup",
    "max_pose_error_m",
}


def run_cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "ta40_task.apps.cli", *args], capture_output=True, text=True
    )


def test_console_script_is_installed():
    assert shutil.which("ta40"), "the `ta40` console script is not on PATH (pip install -e .)"


def test_bench_ik_json_contract():
    proc = run_cli(
        "bench", "ik", "--json", "--n", "3000", "--seed", "7", "--pybullet-n", "30",
        "--pybullet-tuned-n", "5", "--repeats", "1",
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    result = json.loads(proc.stdout)
    assert result.keys() >= IK_KEYS
    assert result["n"] == 3000 and result["seed"] == 7 and result["pybullet_n"] == 30
    assert result["all_solutions_exact"] is True
    assert result["max_pose_error_m"] <= 1e-9
    assert 0.0 <= result["pybullet_solved_fraction"] <= 1.0
    assert result["speedup"] == pytest.approx(result["analytic_per_s"] / result["pybullet_per_s"])
    assert {"python", "numpy", "pybullet", "ta40_task"} <= result["versions"].keys()


def test_bench_env_json_contract():
    """Our environment's figures always; panda-gym's only where it is installed."""
    proc = run_cli("bench", "env", "--json", "--steps", "3", "--rounds", "2", "--seed", "4")
    assert proc.returncode == 0, proc.stderr
    result = json.loads(proc.stdout)
    assert result["benchmark"] == "env" and result["rounds"] == 2 and result["seed"] == 4
    ours = result["envs"]["SubseaPanel-v0"]
    assert ours["control_period_s"] == pytest.approx(0.1)
    assert ours["sim_s_per_wall_s"] == pytest.approx(ours["steps_per_s"] * 0.1)
    panda = result["envs"].get("PandaPush-v3")
    if panda is None:
        assert result["sim_s_per_wall_s_vs_panda"] is None
    else:
        assert result["sim_s_per_wall_s_vs_panda"] == pytest.approx(
            ours["sim_s_per_wall_s"] / panda["sim_s_per_wall_s"])  # fmt: skip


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
