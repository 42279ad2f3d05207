"""The sea state from the controller's own fixes, and the supervisor's rules on it: a gust's
speed is read back from the positions it carries the working point through; the arm does not
leave the stand-off before the sea is watched, nor into gusts faster than it survives."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ta40_task.control.sea_state import SeaState, sea_state
from ta40_task.control.supervisor import Decision, Supervisor, SupervisorConfig
from ta40_task.motion.compliance import FloatFollowConfig
from ta40_task.panel.interfaces import ToolCompliance

C = SupervisorConfig()
CONTROL_DT_S = 1 / 60


def _read(t: np.ndarray, p: np.ndarray, memory_s: float = C.sea_memory_s) -> SeaState:
    return sea_state(t, p, t[-1], memory_s, C.sea_calm_m_s, C.sea_max_gap_s, C.sea_separation_s,
                     C.sea_min_gusts)


def _gust(t: np.ndarray, t0: float, amplitude_m: float, duration_s: float,
          direction=(1.0, 0.0, 0.0)) -> np.ndarray:  # fmt: skip
    """A raised-cosine displacement pulse: the drift model's gust."""
    s = np.clip((t - t0) / duration_s, 0.0, 1.0)
    x = 0.5 * amplitude_m * (1.0 - np.cos(2.0 * math.pi * s))
    return x[:, None] * np.asarray(direction, dtype=float)


@settings(max_examples=40, deadline=None)
@given(amplitude_mm=st.floats(100.0, 300.0), duration_s=st.floats(2.0, 5.0),
       period_s=st.floats(0.3, 0.5))  # fmt: skip
def test_a_gusts_speed_is_read_back_from_fixes(amplitude_mm, duration_s, period_s):
    t = np.arange(0.0, 30.0, period_s)
    a = 1e-3 * amplitude_mm
    got = _read(t, _gust(t, 10.0, a, duration_s))
    # Its peak speed is pi A / T; between fixes p apart, centred within p / 2 of the peak, the
    # mean speed is at least (A / 2p) sin(2 pi p / T).
    peak = math.pi * a / duration_s
    assert got.gusts == 1  # its rising and falling halves are one gust
    assert a / (2 * period_s) * math.sin(2 * math.pi * period_s / duration_s) - 1e-12 \
        <= got.gust_speed_m_s <= peak + 1e-12  # fmt: skip
    assert got.observed_s == pytest.approx(t[-1] - t[0]) and got.n == len(t)


def test_station_keeping_reads_calm_and_old_gusts_are_forgotten():
    rng = np.random.default_rng(7)
    t = np.arange(0.0, 60.0, 0.5)
    p = np.cumsum(rng.normal(0.0, 0.0005, (len(t), 3)), axis=0) + rng.normal(0.0, 0.001,
                                                                              (len(t), 3))
    calm = _read(t, p)
    assert calm.gusts == 0 and calm.gust_speed_m_s == 0.0 and calm.peak_speed_m_s < C.sea_calm_m_s
    p = p + _gust(t, 5.0, 0.15, 3.0)
    assert _read(t, p).gust_speed_m_s > 0.12
    assert _read(t, p, memory_s=40.0).gusts == 0  # the gust of t = 5 s is forgotten
    assert _read(t[:1], p[:1]) == SeaState(0.0, 0, 0.0, 0.0, 0.0, 1)


def test_the_median_gust_is_not_thrown_by_an_overlap_or_a_bad_fix():
    t = np.arange(0.0, 60.0, 0.5)
    single = [_gust(t, t0, 0.1, 3.0, (math.cos(t0), math.sin(t0), 0.0)) for t0 in (5, 15, 25, 50)]
    p = sum(single) + _gust(t, 35.0, 0.1, 3.0) + _gust(t, 35.5, 0.1, 3.0)  # two at once at 35 s
    p[84] += (0.06, 0.0, 0.0)  # a fix 60 mm off, at 42 s
    got = _read(t, p)
    one = _read(t, single[0])
    assert got.gusts == 6 and got.peak_speed_m_s > 1.4 * one.gust_speed_m_s
    assert got.gust_speed_m_s == pytest.approx(one.gust_speed_m_s, rel=0.1)


def test_a_gap_in_the_fixes_gives_no_speed():
    t = np.array([0.0, 0.5, 1.0, 1.0 + 2 * C.sea_max_gap_s, 5.0])
    p = np.zeros((5, 3))
    p[3:] = 0.2  # moved 200 mm while the cameras did not look: no speed is made up
    got = _read(t, p)
    assert got.gusts == 0 and got.peak_speed_m_s == 0.0


def test_the_survivable_gust_is_one_the_float_follower_keeps_within_the_float():
    """The follower's steady lag at speed v is v (dt / gain + 2 smoothing): at the survivable
    speed it stays inside the float's stroke, with room, and it passes the back-off limit."""
    f, travel = FloatFollowConfig(), ToolCompliance().lateral_travel_m
    lag_m = C.sea_survivable_m_s * (CONTROL_DT_S / f.gain + 2 * f.smoothing_s)
    assert C.lateral_stroke_limit_m < lag_m < 0.8 * travel
    assert C.sea_survivable_m_s < f.max_speed_m_s


def test_the_stand_off_watch():
    sup = Supervisor(C, retries=2)
    calm = SeaState(25.0, C.sea_min_gusts, 0.05, 0.0, 0.08, 40)
    rough = SeaState(25.0, 4, 0.12, 0.0, 0.2, 40)
    quiet_so_far = SeaState(5.0, 0, 0.0, 0.0, 0.01, 8)
    assert sup.sea_watch(quiet_so_far, 0.0, first=True).decision is Decision.HOLD
    assert sup.sea_watch(dataclasses.replace(quiet_so_far, observed_s=C.sea_watch_s), 0.0,
                         first=True).decision is Decision.GO  # fmt: skip
    assert sup.sea_watch(calm, 0.0, first=True).decision is Decision.GO
    assert sup.sea_watch(quiet_so_far, 0.0, first=False).decision is Decision.GO
    held = sup.sea_watch(rough, 10.0, first=False)
    assert held.decision is Decision.HOLD and held.reason.startswith("sea state")
    out = sup.sea_watch(rough, C.sea_hold_budget_s, first=False)
    assert out.decision is Decision.ABORT and out.reason.startswith("sea state")
    assert "gusts of 120 mm/s (4 seen in 25 s)" in out.reason
    assert sup.engaged_sea(rough).decision is Decision.BACK_OFF
    assert sup.engaged_sea(calm).decision is Decision.GO
    # A gust going on, faster than survivable: hold, or withdraw.
    rising = dataclasses.replace(calm, current_m_s=0.15)
    assert sup.sea_watch(rising, 0.0, first=False).decision is Decision.HOLD
    assert sup.engaged_sea(rising).decision is Decision.BACK_OFF
    assert "one going on at 150 mm/s" in sup.engaged_sea(rising).reason
    # Far beyond survivable, seen in enough gusts: abort at once, no lull will do.
    wild = dataclasses.replace(rough, gust_speed_m_s=C.sea_abort_factor * C.sea_survivable_m_s
                               + 0.01)  # fmt: skip
    assert sup.sea_watch(wild, 0.0, first=True).decision is Decision.ABORT


def test_a_gusty_sea_gets_retries_beyond_the_programs():
    sup = Supervisor(C, retries=1)
    sup.new_step()
    gusty = SeaState(30.0, 2, 0.05, 0.0, 0.07, 40)
    assert sup.after_back_off("load 950 N", gusty).decision is Decision.RETRY  # the program's
    got = [sup.after_back_off("fix jumped 40 mm", gusty) for _ in range(C.sea_retries)]
    assert all(v.decision is Decision.RETRY for v in got) and "sea retry" in got[-1].reason
    assert sup.after_back_off("fix jumped", gusty).decision is Decision.ABORT
    assert sup.retries_used == 1 + C.sea_retries
    # A calm sea: only the program's own retries.
    sup2 = Supervisor(C, retries=1)
    sup2.new_step()
    calm = SeaState(30.0, 0, 0.0, 0.0, 0.01, 40)
    assert sup2.after_back_off("load", calm).decision is Decision.RETRY
    assert sup2.after_back_off("load", calm).decision is Decision.ABORT


def test_a_gust_cut_by_the_first_fix_or_still_going_on_is_not_whole():
    t = np.arange(0.0, 40.0, 0.5)
    whole = _gust(t, 10.0, 0.1, 3.0) + _gust(t, 20.0, 0.1, 3.0)
    p = whole + _gust(t, -1.0, 0.3, 3.0) + _gust(t, 39.0, 0.3, 3.0)  # cut at both ends
    got = _read(t, p)
    assert got.gusts == 2
    assert got.gust_speed_m_s == pytest.approx(_read(t, whole).gust_speed_m_s)
    assert got.current_m_s > 0.12  # the one rising at the last fix, 0.3 m over 3 s
    assert _read(t, whole).current_m_s == 0.0


def test_with_few_gusts_seen_the_fastest_counts_then_their_median():
    t = np.arange(0.0, 80.0, 0.5)
    slow, fast = _gust(t, 10.0, 0.06, 3.0), _gust(t, 25.0, 0.15, 3.0, (0.0, 1.0, 0.0))
    two = _read(t, slow + fast)
    assert two.gusts == 2 and two.gust_speed_m_s > 0.12  # the fastest: pi 150 mm / 3 s is 157
    three = _read(t, slow + fast + _gust(t, 45.0, 0.06, 3.0, (0.0, 0.0, 1.0)))
    assert three.gusts == C.sea_min_gusts == 3 and three.gust_speed_m_s < 0.07  # the median
