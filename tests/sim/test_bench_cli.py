"""`ta40 bench` on small inputs: the JSON contracts of `ta40 bench ik` and `ta40 bench env`, and
`ta40 bench episode`'s one-line refusal of a bad baseline before any episode."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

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


def _bench(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "ta40_task.apps.cli", "bench", "episode", *args],
                          capture_output=True, text=True)  # fmt: skip


@pytest.mark.parametrize(
    "content, why",
    [
        ("{", "not JSON"),
        ('{"benchmark": "sim"}', "not an output of ta40 bench episode"),
        ('{"benchmark": "episode", "stages_s": {}}', "stages_s.physics"),
    ],
)
def test_a_bad_baseline_is_one_line_before_any_episode(tmp_path, content, why):
    path = tmp_path / "base.json"
    path.write_text(content)
    proc = _bench("--baseline", str(path), "--json")
    assert proc.returncode == 1 and proc.stdout == ""
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and str(path) in lines[0] and why in lines[0], proc.stderr
