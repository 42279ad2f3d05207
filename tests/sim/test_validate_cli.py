"""`ta40 validate`: a feasible program and its replay file, a site whose cameras cannot find the
panel, an infeasible program, the safe envelope, and one-line refusals of bad files."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
import yaml

from ta40_task.config import load_env
from ta40_task.kinematics import fk
from ta40_task.panel.cad import PanelCAD
from ta40_task.panel.interfaces import ToolKind
from ta40_task.sim.urdf import robot_with_tool
from ta40_task.tasks.plan import plan_program, pose_in_panel
from ta40_task.tasks.schema import PROGRAMS_DIR, load_task
from ta40_task.tasks.survey_plan import SurveyRig, survey_start

CFG = load_env("subsea_panel")
CAD = PanelCAD.from_config(CFG)
T_PANEL_DOCK = np.linalg.inv(CFG.site.panel.T_world_panel.T) @ CFG.rov.T_world_dock.T


def _write(tmp_path, mutate):
    raw = yaml.safe_load((PROGRAMS_DIR / "hot_stab.yaml").read_text())
    mutate(raw)
    path = tmp_path / "task.yaml"
    path.write_text(yaml.safe_dump(raw))
    return path


def run(*args):
    return subprocess.run(
        [sys.executable, "-m", "ta40_task.apps.cli", *args], capture_output=True, text=True
    )


def test_validate_feasible_program(tmp_path):
    out = tmp_path / "plan.csv"
    proc = run("validate", "hot_stab", "--env", "subsea_panel", "--samples", "0", "--json",
               "--trajectory", str(out))  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    check_replay_file(out, tmp_path)
    r = json.loads(proc.stdout)
    assert r["verdict"] == "feasible" and r["feasible"]
    assert r["n"] == 65  # the corners and the nominal dock
    box = r["docking_box"]
    assert box["scale"] == 1.0 and box["dockings_inside"] == 65 and box["share_of_envelope"] == 1.0
    assert r["waypoint_pass_rate"] == {"standoff": 1.0, "mouth": 1.0, "seated": 1.0}
    assert r["duration_s"]["max"] > 5.0
    preview = r["survey_preview"]
    assert preview["ok"] and preview["localised"] == preview["surveys"] == 5
    assert preview["calibration"] in ("the calibrated rig", "the rig's design values "
                                      "(no calibration session has run for this rig)")
    # No drawn dockings: the survey's share times the loop's record, interval from Wilson.
    # The chance of the loop's next success from its record: (k + 1) / (n + 2).
    pred, loop = r["predicted_success"], r["loop_record"]
    k, n = loop["successes"], loop["episodes"]
    assert pred["p"] == pytest.approx(preview["share"] * (k + 1) / (n + 2)) and pred["p"] < 1.0
    assert pred["factors"]["reach"]["share"] is None  # no drawn dockings: no factor
    assert 0.5 < pred["interval"][0] < pred["p"] <= pred["interval"][1] <= 1.0
    assert r["refusals"] == [] and r["verdict_reasons"] == []


@pytest.mark.slow
def test_validate_refuses_a_site_where_the_cameras_cannot_find_the_panel(tmp_path):
    """A plain painted face in murky water: every docking is reachable, but the simulated
    surveys of its CAD face do not localise, so the site is refused before anything moves."""
    env = tmp_path / "murky.yaml"
    env.write_text("base: subsea_panel_plain\nid: Murky-v0\n"
                   "water: {type: turbid_5c, turbidity: 3.0}\n")  # fmt: skip
    proc = run("validate", "hot_stab", "--env", str(env), "--samples", "0", "--json")
    assert proc.returncode == 1
    r = json.loads(proc.stdout)
    assert r["verdict"] == "infeasible" and r["feasible_fraction"] == 1.0  # reach everywhere
    preview = r["survey_preview"]
    assert not preview["ok"] and preview["localised"] < preview["surveys"] / 2
    pred = r["predicted_success"]
    assert pred["factors"]["survey"]["share"] == preview["share"] < 0.5
    assert pred["p"] == pytest.approx(preview["share"] * pred["factors"]["loop"]["share"])
    (why,) = r["refusals"]
    assert why.startswith("predicted success") and "below 50%" in why
    assert "survey: the cameras localised the panel in only" in why and "turbid_5c" in why
    assert why in proc.stderr and len(proc.stderr.strip().splitlines()) == 1


def test_validate_infeasible_program_exits_1(tmp_path):
    path = _write(tmp_path, lambda r: r["poses"]["seated"].update(xyz_m=[0.0, 0.0, 1.5]))
    proc = run("validate", str(path), "--env", "subsea_panel", "--samples", "0", "--json")
    assert proc.returncode == 1
    r = json.loads(proc.stdout)
    assert r["verdict"] == "infeasible" and r["waypoint_pass_rate"]["seated"] == 0.0
    box = r["docking_box"]
    assert box["scale"] == 0.0 and box["dockings_inside"] == 0
    assert any("seated" in why or "segment 1" in why for why in r["failures"][0]["reasons"])
    assert r["survey_preview"] is None  # not simulated: no use
    (why,) = r["refusals"]
    assert why.startswith("the program fails at the nominal dock")
    assert r["predicted_success"]["p"] == 0.0


def test_the_docking_box_stops_short_of_the_nearest_docking_that_fails(tmp_path):
    """A docking envelope too wide for the arm: the corners fail, the nominal dock passes, so
    the program is feasible if docked within a box. The box is no wider than the nearest
    docking the executor cannot carry out (a bounding box of the passing ones would still have
    spanned all of it)."""
    env = tmp_path / "wide.yaml"
    env.write_text("base: subsea_panel\nid: Wide-v0\ndescription: a wide envelope\n"
                   "drift: {envelope: {pos_mm: [600.0, 600.0, 600.0], roll_deg: 2.0, "
                   "pitch_deg: 2.0, yaw_deg: 5.0}}\n")  # fmt: skip
    png = tmp_path / "envelope.png"
    proc = run("validate", "hot_stab", "--env", str(env), "--samples", "6", "--json",
               "--envelope-png", str(png))  # fmt: skip
    r = json.loads(proc.stdout)
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert proc.returncode == 0 and r["verdict"] == "feasible if docked within BOX"
    box = r["docking_box"]
    assert 0.0 < box["scale"] < 1.0
    half = np.array([0.6, 0.6, 0.6, *np.radians([2.0, 2.0, 5.0])])
    for f in r["failures"]:
        if not f["reach"]:
            assert np.max(np.abs(f["offset"]) / half) > box["scale"]
    np.testing.assert_allclose(box["half_widths"], box["scale"] * half)
    assert any(f"dock within {box['scale']:.0%}" in why for why in r["verdict_reasons"])
    assert r["refusals"] == []


def test_validate_bad_task_is_one_line(tmp_path):
    path = _write(tmp_path, lambda r: r["segments"][1].update(speed_m_s=0))
    proc = run("validate", str(path), "--env", "subsea_panel")
    assert proc.returncode == 1
    lines = [ln for ln in proc.stderr.splitlines() if not ln.startswith("pybullet build")]
    assert len(lines) == 1 and "segments.1.speed_m_s" in lines[0] and "Traceback" not in proc.stderr


def check_replay_file(out, tmp_path):
    """``validate --trajectory``'s CSV: the nominal dock's plan, as the planner gives it."""
    from ta40_task.apps.validate import write_trajectory
    from ta40_task.tasks.survey_plan import Q_REF

    program = load_task("hot_stab")
    robot = robot_with_tool(ToolKind.HOT_STAB)
    assert out.read_text().splitlines()[0].startswith("segment,kind,t_s,q1")
    rows = np.genfromtxt(out, delimiter=",", skip_header=1, dtype=float)
    # The same plan as JSON, from the planner directly.
    cams = CFG.cameras
    rig = SurveyRig.design(cams)
    q0 = survey_start(T_PANEL_DOCK, robot, rig, tuple(CFG.site.panel.size_m), 1.0, Q_REF)
    plans = plan_program(program, CAD, robot, T_PANEL_DOCK, q0, 1 / 60)
    segs = json.loads(write_trajectory(plans, tmp_path / "plan.json").read_text())["segments"]
    assert [s["status"] for s in segs] == ["ok"] * len(program.segments)
    t = np.concatenate([s["t_s"] for s in segs])
    q = np.concatenate([s["q"] for s in segs])
    np.testing.assert_allclose(rows[:, 2], t, atol=1e-6)
    np.testing.assert_allclose(rows[:, 3:9], q, atol=1e-8)
    assert np.all(np.diff(t) >= -1e-12)  # time runs on across segments
    assert np.all(robot.within_limits(q))
    # It ends on the seated pose, for the nominal dock.
    T_goal = np.linalg.inv(T_PANEL_DOCK) @ pose_in_panel(program.poses["seated"], CAD)
    np.testing.assert_allclose(fk(q[-1], robot) @ robot.tool, T_goal, atol=1e-6)


def test_validate_refuses_another_trajectory_file_type(tmp_path):
    proc = run("validate", "hot_stab", "--env", "subsea_panel", "--trajectory",
               str(tmp_path / "plan.txt"))  # fmt: skip
    assert proc.returncode != 0 and "--trajectory" in proc.stderr and "Traceback" not in proc.stderr
    assert not (tmp_path / "plan.txt").exists()


def test_a_pose_only_the_envelope_sweep_finds_infeasible_is_one_line(tmp_path, capsys):
    """The seated pose 0.5 m deep in HS-1, far behind the panel: only the envelope sweep (IK,
    planning and collisions on the posed arm) can say so; `ta40 validate` exits 1, with the
    first failing waypoint or segment on one line of stderr, and writes nothing (the hostile
    input that needs the simulator, from ``tests/unit/test_hostile_input.py``)."""
    from ta40_task.apps.cli import main

    path = _write(tmp_path, lambda r: r["poses"]["seated"].update(xyz_m=[0.0, 0.0, -0.5]))
    before = {p: p.read_bytes() for p in tmp_path.rglob("*") if p.is_file()}
    code = main(["validate", str(path), "--env", "subsea_panel", "--samples", "0"])
    err = capsys.readouterr().err
    lines = err.splitlines()
    assert code != 0 and len(lines) == 1 and "Traceback" not in err, err
    assert str(path) in lines[0] and "infeasible" in lines[0] and "seated" in lines[0], lines
    assert {p: p.read_bytes() for p in tmp_path.rglob("*") if p.is_file()} == before
