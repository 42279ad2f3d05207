"""The executor on the simulated site: one episode per mode, scored from ground truth; refusals
before the arm moves, the limits of every command, and a filmed episode."""

from __future__ import annotations

import numpy as np
import pytest
from campaign_helpers import without_timings
from sim_helpers import episode_runner

from ta40_task.apps.records import OutcomeClass
from ta40_task.apps.run import run_episode
from ta40_task.control.executor import Mode
from ta40_task.control.fixes import FixKind
from ta40_task.motion.trajectory import JointTrajectory, check_limits
from ta40_task.robot_interface import CommandRecorder


@pytest.mark.parametrize(
    "env, task, mode, expect",
    [
        ("subsea_panel_docked", "hot_stab", Mode.CLOSED, True),
        ("subsea_panel", "hot_stab", Mode.ORACLE, True),
        ("subsea_panel", "hot_stab", Mode.OPEN, False),
    ],
)
def test_episode_outcomes(env, task, mode, expect):
    r = run_episode(env, task, seed=1, mode=mode)
    assert r.success is expect, r
    if expect:
        assert r.reason == "none" and r.outcome["seated"]
        if mode is Mode.CLOSED:
            # The survey sees the whole panel: the base to a few mm. Up close only the working
            # point is well placed (the base's rotation is not): every fix puts the interface
            # within 3 mm, while the final base estimate may be 10 mm or more off.
            assert r.fixes[0].base_err_mm < 5.0
            assert max(f.iface_err_mm for f in r.fixes) < 3.0
            # The survey's fix searched the whole map; later ones start from the estimate.
            kinds = [f.kind for f in r.fixes]
            assert kinds[0] is FixKind.SURVEY and FixKind.TRACKED in kinds
            assert FixKind.SURVEY not in kinds[1:]
            # As written: each fix's "tracked" flag says what its kind says.
            assert all(f["tracked"] is (f["kind"] == "tracked") for f in r.to_json()["fixes"])
            refresh = r.fix_refresh_ms
            assert len(refresh) == len(kinds) and any(ms > 0 for ms in refresh)
            assert all(ms == 0 for ms, k in zip(refresh, kinds, strict=True)
                       if k is not FixKind.TRACKED)  # fmt: skip
            # Held on the bore's bottom, the cameras put the stab on it: a sound mount fits.
            (seat,) = r.seat_checks
            assert seat["fits"] and seat["fixes"] >= 2, seat
        else:
            assert r.base_err_mm < 5.0
    else:
        # Open loop misses the receptacle: the supervisor feels the nose stop and backs off.
        assert not r.outcome["damaged"], r
        assert r.outcome_class in (OutcomeClass.ABORTED, OutcomeClass.FAILED)
        assert r.reason in ("back_off", "plan_collision", "tolerance", "unreachable")
    assert r.sim_time_s > 5.0 and r.wall_time_s > 0


def test_a_program_through_the_panel_is_refused_before_it_moves_there(tmp_path):
    # The approach ends 40 mm behind the face beside the receptacle (whose mouth stands 120 mm
    # proud of the face): its line runs through the panel.
    path = _task_file(tmp_path, lambda r: r["poses"]["mouth"].update(xyz_m=[0.15, 0.0, -0.16]))
    r = run_episode("subsea_panel_docked", str(path), seed=1, mode=Mode.CLOSED)
    assert r.reason == "plan_collision", r
    assert r.outcome_class is OutcomeClass.ABORTED and r.true_clear_of_panel
    assert r.outcome["max_force_n"] < 50.0  # it never touched the panel
    assert r.detail.startswith("segment 1: the plan for the current estimate is not clear")


@pytest.mark.parametrize("task", ["hot_stab", "valve_turn"])
def test_every_command_sent_to_the_arm_is_within_its_limits(task):
    """Sample what the executor sent (joint moves, lines, on-the-fly corrections, holds) at the
    control rate and check positions, and the finite-difference speeds, accelerations and jerks,
    against the robot's limits."""
    recorders = []

    def wrap(robot):
        recorders.append(CommandRecorder(robot))
        return recorders[-1]

    with episode_runner("subsea_panel", task) as runner:
        r = runner.run(seed=4, mode=Mode.CLOSED, wrap=wrap)
    assert r.success, r
    assert r.relocalisations >= 4  # the on-the-fly corrections happened
    dt = runner.executor_config.control_dt_s
    t, q = recorders[0].commanded(dt)
    assert t[-1] > 5.0
    qd = np.diff(q, axis=0, prepend=q[:1]) / dt
    qdd = np.diff(qd, axis=0, prepend=qd[:1]) / dt
    report = check_limits(JointTrajectory(t, q, qd, qdd), runner.model)
    assert report.ok, report
    assert report.velocity_ratio > 0.1  # it did move


def _task_file(tmp_path, mutate):
    import yaml

    from ta40_task.tasks.schema import PROGRAMS_DIR

    raw = yaml.safe_load((PROGRAMS_DIR / "hot_stab.yaml").read_text())
    mutate(raw)
    path = tmp_path / "task.yaml"
    path.write_text(yaml.safe_dump(raw))
    return path


def test_unreachable_waypoint_stops_before_the_arm_moves(tmp_path):
    path = _task_file(tmp_path, lambda r: r["poses"]["seated"].update(xyz_m=[0.0, 0.0, 1.5]))
    recorders = []

    def wrap(robot):
        recorders.append(CommandRecorder(robot))
        return recorders[-1]

    with episode_runner("subsea_panel_docked", path) as runner:
        r = runner.run(seed=0, mode=Mode.CLOSED, wrap=wrap)
    assert not r.success and r.reason == "unreachable"
    assert r.outcome_class is OutcomeClass.ABORTED  # a refusal before anything moved, not a failure
    assert "'seated'" in r.detail and "arm not moved" in r.detail
    t, _ = recorders[0].commanded(1 / 60)
    assert len(t) == 0  # not one joint command was sent


@pytest.mark.slow
def test_video_films_the_episode_without_changing_it(tmp_path):
    import cv2

    with episode_runner("subsea_panel_docked", "hot_stab") as runner:
        plain = runner.run(seed=0, mode=Mode.OPEN)  # contact, a back-off and retries in 20 s
        filmed = runner.run(seed=0, mode=Mode.OPEN, video=tmp_path / "ep.mp4")
    assert without_timings(filmed) == without_timings(plain)  # the same episode, field by field
    cap = cv2.VideoCapture(str(tmp_path / "ep.mp4"))
    frames = 0
    while cap.read()[0]:
        frames += 1
    assert frames >= 10 * plain.sim_time_s - 1
    assert [p.name for p in tmp_path.iterdir()] == ["ep.mp4"]  # no temporary file left
