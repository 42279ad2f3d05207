"""The sea state in closed-loop episodes: in gusts beyond what an engagement survives the arm
never goes in and aborts with cause ``sea_state``, clear of the panel; in the site's own gusts
it watches the sea first and goes on."""

from __future__ import annotations

import re

from sim_helpers import episode_runner

from ta40_task.apps.records import OutcomeClass
from ta40_task.config import load_env
from ta40_task.control.executor import Mode
from ta40_task.control.supervisor import SupervisorConfig


def test_gusts_beyond_the_survivable_abort_with_the_arm_clear():
    # 250 mm gusts over 3 s peak at 262 mm/s, 2.6 times the speed an engagement survives.
    cfg = load_env("subsea_panel_surge").with_overrides({"drift": {"gust_amplitude_mm": 250.0}})
    with episode_runner(cfg, "hot_stab") as runner:
        r = runner.run(4, Mode.CLOSED)
    assert r.outcome_class is OutcomeClass.ABORTED and r.reason == "sea_state", r.detail
    assert r.true_clear_of_panel and not r.outcome["damaged"]
    held = [d for d in r.decisions if d["reason"].startswith("sea state")]
    assert held and held[-1]["decision"] == "abort"
    assert "mm/s" in r.detail and "held" in r.detail
    # It never went in: no approach left the stand-off after the watch began.
    assert not any(d["phase"] == "engage" for d in r.decisions)


def test_the_first_approach_waits_for_the_sea_to_be_watched():
    c = SupervisorConfig()
    with episode_runner("subsea_panel_surge", "hot_stab") as runner:
        r = runner.run(2, Mode.CLOSED)
    assert r.outcome_class is not OutcomeClass.DAMAGED
    watch = [d for d in r.decisions if d["reason"].startswith("watching the sea")]
    went = next(d for d in r.decisions if d["reason"].startswith("sea watched"))
    assert watch and went["decision"] == "go" and watch[0]["t_s"] < went["t_s"]
    # Gone once enough gusts were seen to trust their median, or after the whole watch.
    m = re.search(r"gusts of (\d+) mm/s \((\d+) seen in (\d+) s\)", went["reason"])
    speed_mm_s, seen, observed_s = (int(g) for g in m.groups())
    assert seen >= c.sea_min_gusts or observed_s >= round(c.sea_watch_s)
    assert speed_mm_s <= 1e3 * c.sea_survivable_m_s


def test_a_gust_that_meets_the_turn_unannounced_leaves_the_bucket_undamaged():
    """200 mm gusts at 1.5 a minute, yet none in the first 59 s of seed 31700973: the watch
    sees a still sea, the torque tool goes in and turns, and a gust (from 59.7 s, 0.21 m/s at
    its peak) meets it there. The float is followed, and the bucket is not damaged: the tool
    finishes its turn, or leaves with the arm clear. (With the float followed only in a
    segment, braking for a back-off damaged the bucket at 7.0 kN.)"""
    cfg = load_env("subsea_panel_surge").with_overrides(
        {"drift": {"gust_amplitude_mm": 200.0, "gust_rate_per_min": 1.5}})  # fmt: skip
    with episode_runner(cfg, "valve_turn") as runner:
        r = runner.run(31700973, Mode.CLOSED)
    went = next(d for d in r.decisions if d["reason"].startswith("sea watched"))
    assert "0 seen" in went["reason"]  # the watch saw nothing
    assert r.outcome_class in (OutcomeClass.SUCCESS, OutcomeClass.ABORTED), r.detail
    assert not r.outcome["damaged"]
    assert r.outcome["max_force_n"] < cfg.site.damage_force_n
    if r.outcome_class is OutcomeClass.ABORTED:
        assert r.reason == "back_off" and r.true_clear_of_panel, r.detail
