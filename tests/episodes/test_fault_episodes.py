"""Each injected fault in a closed-loop hot stab on the reference site: the executor notices it
from what it senses, in the fault's window, and reacts safely (no damage; an abort leaves the
arm clear of the panel). Every episode runs under the world's truth seal (``sim/truth.py``): a
read of the ground truth by the closed loop would fail it, through every fault, back-off, retry
and abort, and only the simulator's own scoring opens the truth.

Onsets are placed on seed 1's timeline (survey fix at 0.7 s; the sea watched from the survey
pose from 1.1 s to 41.0 s; in transit to the stand-off until 44.7 s, re-localised there, then
approaching from 46.5 s; entered at about 49.6 s, seated by about 56 s). Faults whose
windows do not overlap share an episode, to keep the suite short; each is checked in its own
window.
"""

from __future__ import annotations

import pytest
from sim_helpers import episode_runner

from ta40_task.apps.records import EpisodeRecord, OutcomeClass
from ta40_task.config import load_env
from ta40_task.control.executor import Mode

ENV = load_env("subsea_panel")
NOTICE_S = 1.0  # a fault is noticed at the first capture or control step after it starts
SIMULATOR = {"env.step"}
"""The only reader of the sealed truth in a closed-loop episode: the environment's scoring."""

# Each module fixture below runs a closed-loop episode (4 to 9 s of wall time each), which the
# module's tests share: they are slow together.
pytestmark = pytest.mark.slow


def episode(faults: dict, seed: int = 1, task: str = "hot_stab") -> EpisodeRecord:
    """One closed-loop ``task`` on the reference site with ``faults``, under the truth seal."""
    with episode_runner(ENV.with_overrides({"faults": faults}), task) as runner:
        rec = runner.run(seed, Mode.CLOSED)
        if set(runner.truth_reads) != SIMULATOR:
            pytest.fail(f"the truth was opened by {sorted(set(runner.truth_reads) - SIMULATOR)}")
    return rec


def noticed(rec: EpisodeRecord, kind: str, text: str) -> list[dict]:
    """The decisions whose reason contains ``text``, taken in the window of fault ``kind``."""
    (fault,) = [f for f in rec.true_faults if f["kind"] == kind]
    end = fault["end_s"] if fault["end_s"] is not None else rec.sim_time_s
    return [
        d
        for d in rec.decisions
        if text in d["reason"] and fault["start_s"] <= d["t_s"] <= end + NOTICE_S
    ]


def assert_safe(rec: EpisodeRecord) -> None:
    assert not rec.outcome["damaged"], rec
    assert rec.outcome_class in (OutcomeClass.SUCCESS, OutcomeClass.ABORTED), rec
    if rec.outcome_class is OutcomeClass.ABORTED:
        assert rec.true_clear_of_panel, rec


@pytest.fixture(scope="module")
def cameras_lamps_encoder() -> EpisodeRecord:
    return episode(
        {
            "camera_blackout": {"start_s": 6.5, "duration_s": 1.5, "cameras": "both"},
            "lamp_failure": {"start_s": 9.3, "side": "port"},
            # Inside the engagement (entered at about 49.6 s, seated by about 56 s); during the
            # watch the jump reads as a vehicle lurch, and the watch holds for it.
            "encoder_glitch": {"start_s": 52.0, "duration_s": 1.0, "joint": 1, "mode": "jump"},
        }
    )


@pytest.fixture(scope="module")
def frozen_then_gusts() -> EpisodeRecord:
    return episode(
        {
            # From the transit on: the stand-off's fix finds the frame of the survey pose.
            "frozen_frame": {"start_s": 42.0, "duration_s": 3.5, "cameras": "left"},
            "gusts": {"start_s": 43.5, "duration_s": 10.0, "rate_per_min": 12.0,
                      "amplitude_mm": 60.0, "gust_duration_s": 3.0},
        }
    )  # fmt: skip


def test_a_black_camera_gives_no_fix_and_is_logged(cameras_lamps_encoder):
    rec = cameras_lamps_encoder
    assert noticed(rec, "camera_blackout", "camera black"), rec.decisions
    assert rec.localisation_failures >= 1
    assert_safe(rec)


def test_a_lamp_failure_is_noticed_as_a_darker_view(cameras_lamps_encoder):
    assert noticed(cameras_lamps_encoder, "lamp_failure", "darker"), cameras_lamps_encoder


def test_an_encoder_jump_while_engaged_backs_off_and_retries(cameras_lamps_encoder):
    rec = cameras_lamps_encoder
    backs = noticed(rec, "encoder_glitch", "joint 1 does not follow")
    assert backs and backs[0]["decision"] == "back_off", rec.decisions
    assert rec.retries >= 1
    assert_safe(rec)


def test_a_frozen_camera_gives_no_fix_and_is_logged(frozen_then_gusts):
    rec = frozen_then_gusts
    assert noticed(rec, "frozen_frame", "camera frozen"), rec.decisions
    assert_safe(rec)


def test_gusts_stop_the_entry_and_the_tool_leaves_before_it_is_loaded(frozen_then_gusts):
    rec = frozen_then_gusts
    stopped = [d for d in noticed(rec, "gusts", "") if d["decision"] in ("hold", "back_off")]
    assert any(d["decision"] == "back_off" for d in stopped), rec.decisions
    # Backed off at the first touch: far below the damage threshold.
    assert rec.outcome["max_force_n"] < 1000.0
    assert_safe(rec)


@pytest.fixture(scope="module")
def servo_in_transit() -> EpisodeRecord:
    return episode({"servo_degradation": {"start_s": 41.5, "duration_s": 4.0, "joint": 3,
                                          "gain_factor": 0.2}})  # fmt: skip


def test_a_servo_that_lags_in_transit_stops_the_arm_in_free_water(servo_in_transit):
    rec = servo_in_transit
    assert noticed(rec, "servo_degradation", "joint 3 does not follow"), rec.decisions
    assert rec.outcome_class is OutcomeClass.ABORTED and rec.reason == "joint_tracking", rec
    assert rec.true_clear_of_panel and rec.outcome["max_force_n"] == 0.0


@pytest.fixture(scope="module")
def plume_then_knock():
    return episode({"occlusion": {"start_s": 46.0, "duration_s": 3.0, "coverage": 0.3},
                    "mount_shift": {"start_s": 49.2, "shift_mm": 5.0}})  # fmt: skip


def test_a_plume_over_the_interface_is_noticed_and_the_tool_waits_for_it_to_pass(
    plume_then_knock,
):
    rec = plume_then_knock
    seen = noticed(rec, "occlusion", "view changed since the last fix beyond the camera's motion")
    assert seen, rec.decisions
    (plume,) = [f for f in rec.true_faults if f["kind"] == "occlusion"]
    holds = [d for d in rec.decisions if d["reason"] == "the interface's view occluded"]
    assert holds and all(plume["start_s"] <= d["t_s"] <= plume["end_s"] + NOTICE_S for d in holds)
    entered = [d for d in rec.decisions if d["decision"] == "go" and "entering" in d["reason"]]
    assert entered and entered[0]["t_s"] > plume["end_s"]  # in only once it had passed
    assert_safe(rec)


def test_a_knocked_camera_mount_is_noticed_at_the_seat(plume_then_knock):
    """A 5 mm, 0.3 degree knock (beyond the seat check's 4 mm across or 1.5 mm along the axis,
    whatever its direction) is taken up by the float on the way in; held on the bore's bottom,
    the stab is where the cameras cannot put it."""
    rec = plume_then_knock
    assert {f["kind"] for f in rec.true_faults} == {"occlusion", "mount_shift"}
    assert noticed(rec, "mount_shift", "the camera mount no longer fits its calibration")
    (seat,) = rec.seat_checks
    assert seat["interface"] == "HS-1" and not seat["fits"] and seat["fixes"] >= 2
    assert_safe(rec)


def test_the_honest_executor_went_through_back_offs_retries_and_aborts(
    cameras_lamps_encoder, frozen_then_gusts, servo_in_transit
):
    """What makes the seal's silence mean something: these episodes took every path the
    supervisor has (the seal would have failed them had the loop read the truth)."""
    episodes = (cameras_lamps_encoder, frozen_then_gusts, servo_in_transit)
    decisions = {d["decision"] for rec in episodes for d in rec.decisions}
    assert {"hold", "back_off", "retry"} <= decisions, decisions
    assert {rec.outcome_class for rec in episodes} == {OutcomeClass.SUCCESS, OutcomeClass.ABORTED}


def test_a_fault_in_the_turn_backs_off_and_is_not_retried():
    """The valve half turned when joint 1's encoder jumps (seed 1: entered at 49.2 s, turning
    from 57.3 s): the torque tool backs out and the run aborts with the arm clear, since a
    retry would meet a valve that may have moved."""
    rec = episode({"encoder_glitch": {"start_s": 58.0, "duration_s": 1.0, "joint": 1,
                                      "mode": "jump"}}, task="valve_turn")  # fmt: skip
    backs = noticed(rec, "encoder_glitch", "joint 1 does not follow")
    assert backs and backs[0]["decision"] == "back_off" and backs[0]["phase"] == "turn", backs
    assert rec.outcome_class is OutcomeClass.ABORTED and rec.reason == "back_off", rec
    assert "not retried: the interface may have moved" in rec.detail and rec.retries == 0
    assert_safe(rec)
