"""Multi-step programs and dense tool paths in closed-loop episodes: each step scored, a path
followed and re-localised along its way, a path through the panel refused before the arm moves."""

from __future__ import annotations

import pytest
import yaml
from sim_helpers import episode_runner

from ta40_task.apps.records import OutcomeClass
from ta40_task.control.executor import Mode
from ta40_task.tasks.schema import PROGRAMS_DIR


def test_a_multi_step_episode_scores_each_step():
    with episode_runner("subsea_panel_manifold", "valves_v12_v13") as runner:
        r = runner.run(3, Mode.ORACLE)
    assert [s.name for s in r.steps] == ["close V-12", "open V-13"]
    assert all(s.completed and s.success for s in r.steps), r.steps
    assert r.success and r.outcome_class is OutcomeClass.SUCCESS
    v12, v13 = (s.outcome for s in r.steps)
    assert v12["angle_rad"] < -1.3 and v13["angle_rad"] > 1.3  # each valve turned its own way


def _csv(tmp_path, text, name="path.csv"):
    path = tmp_path / name
    path.write_text(text)
    return path


HEADER = "x_m,y_m,z_m,roll_deg,pitch_deg,yaw_deg"


def _path_task(tmp_path, rows, extra=None):
    _csv(tmp_path, "\n".join(rows) + "\n")
    raw = yaml.safe_load((PROGRAMS_DIR / "valve_curved_guide.yaml").read_text())
    raw["segments"][1].update(file="path.csv", **(extra or {}))
    path = tmp_path / "task.yaml"
    path.write_text(yaml.safe_dump(raw))
    return path


@pytest.mark.slow
def test_a_path_program_validates_and_runs_closed_loop():
    from ta40_task.apps.validate import validate_program

    report = validate_program("valve_curved_guide", "subsea_panel", samples=0, seed=0)
    assert report["feasible"], report["failures"][:1]
    # Seeds 0 to 9 give 9 successes; the other (3) backs off three times with the torque
    # tool's slot landed on the paddle and aborts, the arm clear. Seed 0 succeeded before and
    # after the engaged rule of the drift extrapolation.
    with episode_runner("subsea_panel", "valve_curved_guide") as runner:
        r = runner.run(0, Mode.CLOSED)
    assert r.success and r.outcome_class is OutcomeClass.SUCCESS, r.detail
    assert r.tracked_fixes > 5  # the path is re-localised along its way


def test_a_path_through_the_panel_is_refused_before_the_arm_moves_along_it(tmp_path):
    # Half-way, 40 mm behind the face beside V-101 (whose mouth stands 120 mm proud of it).
    rows = [HEADER, "0,0,0.2,180,0,0", "-0.15,0,-0.16,180,0,0", "0,0,0.04,180,0,0"]
    path = _path_task(tmp_path, rows)
    from ta40_task.apps.validate import validate_program

    report = validate_program(str(path), "subsea_panel", samples=0, seed=0)
    assert not report["feasible"]
    assert any("segment 1 (path)" in why for f in report["failures"] for why in f["reasons"])
    with episode_runner("subsea_panel", str(path)) as runner:
        r = runner.run(1, Mode.CLOSED)
    assert r.reason == "plan_collision" and r.outcome_class is OutcomeClass.ABORTED, r.detail
    assert r.true_clear_of_panel and not r.outcome["damaged"]
