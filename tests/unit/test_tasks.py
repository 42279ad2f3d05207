"""Task files: the schema, bad files, planning within the limits, programs that build on others
(`ta40 validate` in ``tests/sim/test_validate_cli.py``)."""

from __future__ import annotations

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
