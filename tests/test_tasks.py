"""Task programs: schema errors, planning against the panel CAD, and `ta40 validate`."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
import yaml

from ta40_task.config import load_env
from ta40_task.kinematics import fk
from ta40_task.motion.trajectory import check_limits
from ta40_task.panel.cad import PanelCAD
from ta40_task.panel.interfaces import ToolKind
from ta40_task.sim.urdf import robot_with_tool
from ta40_task.tasks.plan import plan_program, pose_in_panel
from ta40_task.tasks.schema import PROGRAMS_DIR, TaskFileError, available_tasks, load_task
from ta40_task.tasks.survey_plan import SurveyRig, survey_start

CFG = load_env("subsea_panel")
CAD = PanelCAD.from_config(CFG)
T_PANEL_DOCK = np.linalg.inv(CFG.site.panel.T_world_panel.T) @ CFG.rov.T_world_dock.T


def test_shipped_programs_load():
    assert {"hot_stab", "valve_turn"} <= set(available_tasks())
    hs, vt = load_task("hot_stab"), load_task("valve_turn")
    assert hs.tool.value == "hot_stab" and vt.tool.value == "torque_tool"
    assert vt.turn_rad == pytest.approx(np.pi / 2)
    assert any(getattr(s, "checkpoint", False) for s in hs.segments)


def _write(tmp_path, mutate):
    raw = yaml.safe_load((PROGRAMS_DIR / "hot_stab.yaml").read_text())
    mutate(raw)
    path = tmp_path / "task.yaml"
    path.write_text(yaml.safe_dump(raw))
    return path


@pytest.mark.parametrize(
    "mutate, match",
    [
        (lambda r: r["segments"][1].update(to="nowhere"), "segments.1.to: unknown pose 'nowhere'"),
        (lambda r: r["segments"][1].update(speed_m_s=0.0), "segments.1.speed_m_s"),
        (lambda r: r["segments"][1].update(speed_m_s=-0.02), "segments.1.speed_m_s"),
        (lambda r: r.pop("tool"), "tool: missing field"),
        (lambda r: r.update(colour="red"), "colour: unknown field"),
        (lambda r: r["segments"].append({"type": "fly", "to": "seated"}), "segments.3"),
    ],
)  # fmt: skip
def test_malformed_task_files_name_the_field(tmp_path, mutate, match):
    path = _write(tmp_path, mutate)
    with pytest.raises(TaskFileError, match=match) as info:
        load_task(path)
    assert str(path) in str(info.value)


def test_unknown_program_and_bad_yaml(tmp_path):
    with pytest.raises(TaskFileError, match="no such program"):
        load_task("juggle")
    bad = tmp_path / "bad.yaml"
    bad.write_text("segments: [1, 2\n")
    with pytest.raises(TaskFileError, match="not valid YAML"):
        load_task(bad)


@pytest.mark.parametrize("name, tool", [("hot_stab", ToolKind.HOT_STAB),
                                         ("valve_turn", ToolKind.TORQUE_TOOL)])  # fmt: skip
def test_programs_plan_within_limits_and_end_on_their_poses(name, tool):
    program = load_task(name)
    robot = robot_with_tool(tool)
    cams = CFG.cameras
    rig = SurveyRig.design(cams)
    q0 = survey_start(T_PANEL_DOCK, robot, rig, tuple(CFG.site.panel.size_m), 1.0,
                      np.radians([40, 40, 0, 0, 60, 0]))  # fmt: skip
    plans = plan_program(program, CAD, robot, T_PANEL_DOCK, q0, 1 / 60)
    assert [p.status.value for p in plans] == ["ok"] * len(program.segments)
    for p in plans:
        assert check_limits(p.trajectory, robot).ok
    # The last line segment ends on its pose, in the base frame the plan assumed.
    line = [s for s in program.segments if s.type == "line"][-1]
    T_goal = np.linalg.inv(T_PANEL_DOCK) @ pose_in_panel(program.poses[line.to], CAD)
    seg = [p for p in plans if p.kind == "line"][-1]
    np.testing.assert_allclose(fk(seg.trajectory.q[-1], robot) @ robot.tool, T_goal, atol=1e-9)


def test_pose_in_an_unknown_frame_is_refused(tmp_path):
    path = _write(tmp_path, lambda r: r["poses"]["seated"].update(frame="HS-9"))
    program = load_task(path)
    with pytest.raises(TaskFileError, match="HS-9"):
        pose_in_panel(program.poses["seated"], CAD)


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
    assert r["feasible"] and r["n"] == 65  # the corners and the nominal dock
    env = r["safe_envelope"]
    assert env["whole"] and env["scale"] == 1.0 and env["dockings_passed_inside"] == 65
    assert r["waypoint_pass_rate"] == {"standoff": 1.0, "mouth": 1.0, "seated": 1.0}
    assert r["duration_s"]["max"] > 5.0
    assert r["survey_preview"]["ok"] and r["survey_preview"]["localised"] == 3
    assert r["refusals"] == []


def test_validate_refuses_a_site_where_the_cameras_cannot_find_the_panel(tmp_path):
    """A plain painted face in murky water: every docking is reachable, but the simulated
    surveys of its CAD face do not localise, so the site is refused before anything moves."""
    env = tmp_path / "murky.yaml"
    env.write_text("base: subsea_panel_plain\nid: Murky-v0\n"
                   "water: {type: turbid_5c, turbidity: 3.0}\n")  # fmt: skip
    proc = run("validate", "hot_stab", "--env", str(env), "--samples", "0", "--json")
    assert proc.returncode == 1
    r = json.loads(proc.stdout)
    assert not r["feasible"] and r["feasible_fraction"] == 1.0  # the arm reaches everywhere
    assert not r["survey_preview"]["ok"] and r["survey_preview"]["localised"] < 3
    (why,) = r["refusals"]
    assert why.startswith("survey: the cameras localised the panel in only")
    assert "turbid_5c" in why and why in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1


def test_validate_infeasible_program_exits_1(tmp_path):
    path = _write(tmp_path, lambda r: r["poses"]["seated"].update(xyz_m=[0.0, 0.0, 1.5]))
    proc = run("validate", str(path), "--env", "subsea_panel", "--samples", "0", "--json")
    assert proc.returncode == 1
    r = json.loads(proc.stdout)
    assert not r["feasible"] and r["waypoint_pass_rate"]["seated"] == 0.0
    env = r["safe_envelope"]
    assert not env["whole"] and env["scale"] == 0.0 and env["dockings_passed_inside"] == 0
    assert any("seated" in why or "segment 1" in why for why in r["failures"][0]["reasons"])
    assert r["survey_preview"] is None and r["refusals"] == []  # not simulated: no use


def test_the_safe_envelope_stops_short_of_the_nearest_docking_that_fails(tmp_path):
    """A docking envelope too wide for the arm: the corners fail, the nominal dock passes. The
    safe envelope is no wider than the nearest failing docking (a bounding box of the passing
    ones would still have spanned all of it)."""
    env = tmp_path / "wide.yaml"
    env.write_text("base: subsea_panel\nid: Wide-v0\ndescription: a wide envelope\n"
                   "drift: {envelope: {pos_mm: [600.0, 600.0, 600.0], roll_deg: 2.0, "
                   "pitch_deg: 2.0, yaw_deg: 5.0}}\n")  # fmt: skip
    png = tmp_path / "envelope.png"
    proc = run("validate", "hot_stab", "--env", str(env), "--samples", "6", "--json",
               "--envelope-png", str(png))  # fmt: skip
    r = json.loads(proc.stdout)
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert proc.returncode == 1 and not r["feasible"]
    safe = r["safe_envelope"]
    assert not safe["whole"] and 0.0 <= safe["scale"] < 1.0
    half = np.array([0.6, 0.6, 0.6, *np.radians([2.0, 2.0, 5.0])])
    for f in r["failures"]:
        assert np.max(np.abs(f["offset"]) / half) > safe["scale"]
    np.testing.assert_allclose(safe["half_widths"], safe["scale"] * half)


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


def test_a_task_file_can_build_on_another(tmp_path):
    surge = load_task("hot_stab_surge")
    base = load_task("hot_stab")
    assert surge.retries == 5 and base.retries == 2
    assert surge.segments == base.segments and surge.poses == base.poses
    mine = tmp_path / "mine.yaml"
    mine.write_text("base: valve_turn\nname: mine\nposes:\n  standoff: {frame: V-101, xyz_m: "
                    "[0.0, 0.0, 0.25], rpy_deg: [180.0, 0.0, 0.0]}\n")  # fmt: skip
    p = load_task(mine)
    assert p.poses["standoff"].xyz_m[2] == 0.25 and "seated" in p.poses  # merged, not replaced
    (tmp_path / "a.yaml").write_text("base: b\n")
    (tmp_path / "b.yaml").write_text("base: a\n")
    with pytest.raises(TaskFileError, match="circular"):
        load_task(tmp_path / "a.yaml")
    (tmp_path / "c.yaml").write_text("base: nowhere\n")
    with pytest.raises(TaskFileError, match="base: no program 'nowhere'"):
        load_task(tmp_path / "c.yaml")
