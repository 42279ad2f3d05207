"""Multi-step programs and dense tool paths: the schema and the planning (their episodes in
``tests/episodes/test_program_episodes.py``)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st

from ta40_task.config import load_env
from ta40_task.control.supervisor import Decision, Supervisor, SupervisorConfig
from ta40_task.kinematics import fk
from ta40_task.motion.cartesian import plan_path
from ta40_task.motion.trajectory import MotionStatus, check_limits
from ta40_task.panel.cad import PanelCAD
from ta40_task.panel.interfaces import ToolKind
from ta40_task.sim.urdf import robot_with_tool
from ta40_task.tasks.plan import check_frames, path_in_panel, plan_program
from ta40_task.tasks.schema import PROGRAMS_DIR, TaskFileError, load_task, read_path_csv
from ta40_task.tasks.survey_plan import Q_REF

ROBOT = robot_with_tool(ToolKind.TORQUE_TOOL)
DT = 1 / 60
MANIFOLD = load_env("subsea_panel_manifold")
REF = load_env("subsea_panel")


def _T_panel_dock(cfg):
    return np.linalg.inv(cfg.site.panel.T_world_panel.T) @ cfg.rov.T_world_dock.T


# --- multi-step programs ---------------------------------------------------------------------


def test_a_multi_step_program_spans_its_steps():
    p = load_task("valves_v12_v13")
    assert [s.name for s in p.spans] == ["close V-12", "open V-13"]
    assert p.interfaces == ("V-12", "V-13")
    assert p.spans[0].first == 0 and p.spans[0].stop == p.spans[1].first == 5
    assert p.spans[1].stop == len(p.segments) == 9
    assert p.turn_rad_at("V-12") == pytest.approx(-math.pi / 2)
    assert p.turn_rad_at("V-13") == pytest.approx(math.pi / 2)
    assert p.success == p.steps[-1].success
    assert p.step_of(4) == 0 and p.step_of(5) == 1
    # A one-step file is one span over all its segments.
    one = load_task("valve_turn")
    assert len(one.spans) == 1 and one.spans[0].stop == len(one.segments)
    check_frames(p, PanelCAD.from_config(MANIFOLD))
    with pytest.raises(TaskFileError, match="V-12"):
        check_frames(p, PanelCAD.from_config(REF))


def _multi(tmp_path, mutate):
    raw = yaml.safe_load((PROGRAMS_DIR / "valves_v12_v13.yaml").read_text())
    mutate(raw)
    path = tmp_path / "task.yaml"
    path.write_text(yaml.safe_dump(raw))
    return path


@pytest.mark.parametrize(
    "mutate, match",
    [
        (lambda r: r.update(segments=[{"type": "turn", "angle_deg": 10}]),
         "either steps, or segments and success"),
        (lambda r: r["steps"][0]["success"].update(kind="hot_stab"), "only the last step"),
        (lambda r: r["steps"][1]["segments"][1].update(to="nowhere"),
         "steps.1.segments.1.to: unknown pose"),
        (lambda r: r["steps"][0]["success"].pop("angle_deg"), "steps.0.success.angle_deg"),
        (lambda r: r["steps"][0].update(segments=[]), "steps.0.segments"),
        (lambda r: r["steps"][0].pop("name"), "steps.0.name: missing field"),
    ],
)  # fmt: skip
def test_malformed_steps_name_the_field(tmp_path, mutate, match):
    path = _multi(tmp_path, mutate)
    with pytest.raises(TaskFileError, match=match) as info:
        load_task(path)
    assert str(path) in str(info.value)


def test_retries_are_counted_per_step():
    sup = Supervisor(SupervisorConfig(), retries=1)
    assert sup.after_back_off("nose stopped").decision is Decision.RETRY
    assert sup.after_back_off("nose stopped").decision is Decision.ABORT
    sup.new_step()
    assert sup.after_back_off("lateral load").decision is Decision.RETRY
    assert sup.retries_used == 2


def test_the_multi_step_program_plans_and_validates_on_the_manifold():
    p = load_task("valves_v12_v13")
    plans = plan_program(p, PanelCAD.from_config(MANIFOLD), ROBOT, _T_panel_dock(MANIFOLD),
                         Q_REF, DT)  # fmt: skip
    assert [x.status for x in plans] == [MotionStatus.OK] * len(p.segments)
    for x in plans:
        assert check_limits(x.trajectory, ROBOT).ok


# --- tool paths --------------------------------------------------------------------------------


def _csv(tmp_path, text, name="path.csv"):
    path = tmp_path / name
    path.write_text(text)
    return path


HEADER = "x_m,y_m,z_m,roll_deg,pitch_deg,yaw_deg"


@pytest.mark.parametrize(
    "text, match",
    [
        ("", "empty"),
        ("x,y,z\n1,2,3\n", "row 1: expected the header"),
        (f"{HEADER}\n0,0,0.2,180,0,0\n0,0,0.1,180,0\n", "row 3: expected 6 values"),
        (f"{HEADER}\n0,0,0.2,180,0,0\n0,zero,0.1,180,0,0\n", "row 3: expected numbers"),
        (f"{HEADER}\n0,0,0.2,180,0,0\n0,nan,0.1,180,0,0\n", "row 3: NaN or infinity"),
    ],
)
def test_bad_path_files_name_the_row(tmp_path, text, match):
    path = _csv(tmp_path, text)
    with pytest.raises(TaskFileError, match=match) as info:
        read_path_csv(path)
    assert str(path) in str(info.value)


def test_a_binary_or_missing_path_file_is_one_error(tmp_path):
    path = tmp_path / "bin.csv"
    path.write_bytes(b"\xff\xfe\x00\x01" * 50)
    with pytest.raises(TaskFileError, match="UTF-8"):
        read_path_csv(path)
    with pytest.raises(TaskFileError, match="not found"):
        read_path_csv(tmp_path / "none.csv")


def _path_task(tmp_path, rows, extra=None):
    _csv(tmp_path, "\n".join(rows) + "\n")
    raw = yaml.safe_load((PROGRAMS_DIR / "valve_curved_guide.yaml").read_text())
    raw["segments"][1].update(file="path.csv", **(extra or {}))
    path = tmp_path / "task.yaml"
    path.write_text(yaml.safe_dump(raw))
    return path


def test_path_times_must_increase_and_file_and_points_exclude(tmp_path):
    rows = [f"{HEADER},t_s", "0,0,0.2,180,0,0,0", "0,0,0.1,180,0,0,0"]
    with pytest.raises(TaskFileError, match=r"segments\.1: points\.1: t_s must increase"):
        load_task(_path_task(tmp_path, rows))
    rows = [HEADER, "0,0,0.2,180,0,0", "0,0,0.1,180,0,0"]
    with pytest.raises(TaskFileError, match="file or points, not both"):
        load_task(_path_task(tmp_path, rows, {"points": [[0, 0, 0, 0, 0, 0]] * 2}))
    with pytest.raises(TaskFileError, match=r"beyond 5\.0 m"):
        load_task(_path_task(tmp_path, [HEADER, "0,0,0.2,180,0,0", "9,0,0.1,180,0,0"]))


def test_the_shipped_curved_guide_loads_with_its_times():
    p = load_task("valve_curved_guide")
    seg = p.segments[1]
    assert seg.type == "path" and seg.timed and len(seg.points) == 41
    T = path_in_panel(seg, PanelCAD.from_config(REF))
    assert T.shape == (41, 4, 4)
    # It swings 60 mm aside and ends 40 mm in front of V-101's mouth, on its axis.
    assert max(r[0] for r in seg.points) == pytest.approx(0.06, abs=1e-4)
    assert seg.points[-1][:3] == pytest.approx((0.0, 0.0, 0.04), abs=1e-6)


def _arc(n: int, T0: np.ndarray, bulge_m: float, length_m: float) -> np.ndarray:
    u = np.linspace(0.0, 1.0, n)
    T = np.broadcast_to(T0, (n, 4, 4)).copy()
    T[:, :3, 3] += (np.outer(bulge_m * np.sin(np.pi * u) ** 2, T0[:3, 0])
                    + np.outer(length_m * u, T0[:3, 2]))  # fmt: skip
    return T


T_START = fk(np.radians([40.0, 40.0, -10.0, 0.0, 60.0, 0.0]), ROBOT) @ ROBOT.tool
Q_START = np.radians([40.0, 40.0, -10.0, 0.0, 60.0, 0.0])


@settings(max_examples=12, deadline=None, derandomize=True)
@given(
    n=st.integers(2, 60),
    bulge=st.floats(-0.05, 0.05),
    length=st.floats(0.02, 0.15),
    timed=st.booleans(),
)
def test_a_path_passes_through_its_poses_from_rest_to_rest_within_the_limits(
    n, bulge, length, timed
):
    T = _arc(n, T_START, bulge, length)
    times = np.linspace(0.0, 3.0, n) if timed else None
    plan = plan_path(T, Q_START, ROBOT, DT, speed_m_s=0.05, accel_m_s2=0.5, jerk_m_s3=5.0,
                     times_s=times)  # fmt: skip
    assert plan.ok, plan.detail
    traj = plan.trajectory
    assert check_limits(traj, ROBOT).ok
    np.testing.assert_array_equal(traj.qd[[0, -1]], 0.0)
    T_tool = fk(traj.q, ROBOT) @ ROBOT.tool
    np.testing.assert_allclose(T_tool[0], T[0], atol=1e-9)
    np.testing.assert_allclose(T_tool[-1], T[-1], atol=1e-9)
    # Every given pose lies on the sampled path, within what one sample moves.
    d = np.linalg.norm(T_tool[None, :, :3, 3] - T[:, None, :3, 3], axis=-1).min(axis=1)
    assert d.max() < 0.05 * DT + 1e-6
    speed = np.linalg.norm(np.diff(T_tool[:, :3, 3], axis=0), axis=-1) / DT
    if timed:  # the export's clock, ramps at each end, stretched only if a limit needed it
        assert traj.duration_s >= 3.0
    else:
        assert speed.max() <= 0.05 * 1.02


def test_a_timed_path_keeps_its_export_timing_when_the_limits_allow():
    T = _arc(41, T_START, 0.04, 0.12)
    plan = plan_path(T, Q_START, ROBOT, DT, speed_m_s=0.05, accel_m_s2=0.2, jerk_m_s3=1.0,
                     times_s=np.linspace(0.0, 8.0, 41))  # fmt: skip
    assert plan.ok
    # 8 s of export, plus the start and stop ramps at 0.2 m/s^2 and 1 m/s^3: not stretched
    # (a stretch slows the whole by STRETCH = 0.8).
    assert 8.0 < plan.trajectory.duration_s < 8.0 / 0.8


def test_a_path_is_refused_when_its_times_do_not_increase():
    T = _arc(5, T_START, 0.0, 0.05)
    plan = plan_path(T, Q_START, ROBOT, DT, speed_m_s=0.05, times_s=np.array([0, 1, 1, 2, 3.0]))
    assert plan.status is MotionStatus.INVALID_INPUT


# --- the shipped torque-tool programs --------------------------------------------------------

AXIAL_ERROR_BUDGET_M = 0.008
"""How far along the tool axis an engaged estimate may be off: a fix is 0.3 to 0.5 s old when
it lands, and the station-keeping drift moves the panel 3 to 5 mm in that time."""


@pytest.mark.parametrize("name", ["valve_turn", "valve_curved_guide", "valves_v12_v13"])
def test_a_shipped_valve_program_turns_with_the_tool_clear_of_the_rim_and_over_the_paddle(name):
    """Seated for its turn, the torque tool's wide body stays clear of the bucket's rim by the
    estimate's axial error, so that a deep estimate does not press it on the rim (where the
    turn's friction loads the tool across), and its jaws still hold most of the paddle."""
    from ta40_task.panel.interfaces import Cyl
    from ta40_task.tasks.schema import Line, Turn

    p = load_task(name)
    cfg = MANIFOLD if name == "valves_v12_v13" else REF
    cad = PanelCAD.from_config(cfg)
    turns = [i for i, s in enumerate(p.segments) if isinstance(s, Turn)]
    assert turns
    for i in turns:
        seat = p.segments[i - 1]
        assert isinstance(seat, Line)
        pose = p.poses[seat.to]
        spec = cad.interfaces[pose.frame].spec
        T_iface_tool = pose.T
        wide = [s for s in spec.tool_solids()
                if isinstance(s, Cyl) and s.radius_m > spec.bucket_radius_m]  # fmt: skip
        assert wide
        for s in wide:  # the face towards the jaw tips (tool z = 0)
            face = T_iface_tool @ np.array([0.0, 0.0, s.T[2, 3] + s.length_m / 2, 1.0])
            assert face[2] >= AXIAL_ERROR_BUDGET_M, f"{seat.to}: {1e3 * face[2]:.1f} mm"
        over_paddle = -T_iface_tool[2, 3] - spec.bucket_depth_m
        assert over_paddle >= spec.paddle_height_m / 2 + AXIAL_ERROR_BUDGET_M
