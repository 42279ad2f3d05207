"""The supervisor's rules and the float follower, driven without a simulator."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ta40_task.control.supervisor import (
    Decision,
    EngagementMonitor,
    Phase,
    Supervisor,
    SupervisorConfig,
    drift_velocity,
)
from ta40_task.motion.compliance import FloatFollowConfig, FloatFollower
from ta40_task.panel.interfaces import ToolCompliance
from ta40_task.robot_interface import ToolReading

CFG = SupervisorConfig()


def reading(stroke_mm=(0.0, 0.0, 0.0), force_n=(0.0, 0.0, 0.0), t_s=0.0) -> ToolReading:
    wrench = np.concatenate([np.asarray(force_n, float), np.zeros(3)])
    return ToolReading(1e-3 * np.asarray(stroke_mm, float), wrench, t_s)


# --- entry ------------------------------------------------------------------------------------


def test_entry_goes_on_a_fresh_certain_estimate_of_a_slow_base():
    sup = Supervisor(CFG, retries=2)
    v = sup.entry(10.0, 9.8, 0.0005, np.array([0.005, 0.0, 0.0]), 0.0)
    assert v.decision is Decision.GO


@pytest.mark.parametrize(
    ("last_fix_s", "sigma_m", "drift", "why"),
    [
        (5.0, 0.0005, (0.0, 0.0, 0.0), "too old"),
        (None, 0.0005, (0.0, 0.0, 0.0), "too old"),
        (9.9, 0.01, (0.0, 0.0, 0.0), "uncertain"),
        (9.9, 0.0005, None, "unknown"),
        (9.9, 0.0005, (0.04, 0.02, 0.0), "drifting at 45 mm/s"),
    ],
)
def test_entry_holds_and_says_why(last_fix_s, sigma_m, drift, why):
    sup = Supervisor(CFG, retries=2)
    v = sup.entry(10.0, last_fix_s, sigma_m, None if drift is None else np.array(drift), 1.0)
    assert v.decision is Decision.HOLD
    assert why in v.reason


def test_entry_aborts_once_the_hold_budget_is_spent():
    sup = Supervisor(CFG, retries=2)
    v = sup.entry(50.0, 49.9, 0.0005, np.array([0.06, 0.0, 0.0]), CFG.hold_budget_s)
    assert v.decision is Decision.ABORT
    assert "drifting" in v.reason


def test_retries_run_out_into_an_abort():
    sup = Supervisor(CFG, retries=2)
    assert sup.after_back_off("load").decision is Decision.RETRY
    assert sup.after_back_off("load").decision is Decision.RETRY
    v = sup.after_back_off("load")
    assert v.decision is Decision.ABORT and "no retries" in v.reason
    assert sup.retries_used == 2


def test_the_log_keeps_every_decision_but_plain_go():
    sup = Supervisor(CFG, retries=0)
    sup.note(1.0, Phase.HOLD, sup.entry(1.0, None, None, None, 0.0))
    sup.note(2.0, Phase.HOLD, sup.entry(2.0, 1.9, 0.0005, np.zeros(3), 1.0))
    assert [d.decision for d in sup.log] == [Decision.HOLD]
    assert sup.log[0].to_json()["phase"] == "hold"


# --- drift from fixes ---------------------------------------------------------------------------


@settings(max_examples=30, deadline=None)
@given(
    v=st.lists(st.floats(-0.08, 0.08), min_size=3, max_size=3),
    seed=st.integers(0, 2**16),
)
def test_drift_velocity_recovers_a_steady_drift(v, seed):
    rng = np.random.default_rng(seed)
    t = np.sort(rng.uniform(7.0, 10.0, 8))
    p = np.array([0.3, 0.1, 1.2]) + np.outer(t, v) + rng.normal(0.0, 2e-4, (8, 3))
    est = drift_velocity(t, p, 10.0, 3.0, 3)
    assert est is not None
    # 0.2 mm of noise over ~3 s of fixes: the slope is good to a few mm/s.
    np.testing.assert_allclose(est, v, atol=0.004)


def test_drift_velocity_needs_enough_recent_fixes():
    t = np.array([1.0, 2.0, 9.9])
    p = np.zeros((3, 3))
    assert drift_velocity(t, p, 10.0, 3.0, 3) is None  # two are too old
    assert drift_velocity(np.array([9.8, 9.85, 9.9]), p, 10.0, 3.0, 3) is None  # too close


# --- engagement ---------------------------------------------------------------------------------


def test_monitor_lets_a_clean_insertion_and_its_press_go():
    mon = EngagementMonitor(CFG, reading(force_n=(1.0, -2.0, 15.0)))  # bias and weight
    assert mon.update(reading(force_n=(1.0, -2.0, 15.0)), 0.0).decision is Decision.GO
    # Pressing 20 mm on a stop: the float takes it up at its 400 N breakaway.
    press = reading(stroke_mm=(0.3, -0.2, -19.0), force_n=(20.0, 10.0, -385.0))
    assert mon.update(press, 0.020).decision is Decision.GO
    np.testing.assert_allclose(mon.load(press)[:3], [19.0, 12.0, -400.0])


@pytest.mark.parametrize(
    ("stroke_mm", "force_n", "press_m", "why"),
    [
        ((0.0, 0.0, -20.0), (0.0, 0.0, -950.0), 0.02, "load"),
        ((0.0, 0.0, 0.0), (300.0, 250.0, 0.0), 0.0, "lateral load"),
        ((20.0, 18.0, 0.0), (60.0, 0.0, 0.0), 0.0, "across"),
        ((0.0, 0.0, -13.0), (0.0, 0.0, -400.0), 0.0, "nose stopped"),
        ((0.0, 0.0, -34.0), (0.0, 0.0, -400.0), 0.02, "nose stopped"),
    ],
)
def test_monitor_backs_off_out_of_band(stroke_mm, force_n, press_m, why):
    mon = EngagementMonitor(CFG, reading())
    v = mon.update(reading(stroke_mm, force_n), press_m)
    assert v.decision is Decision.BACK_OFF
    assert why in v.reason


@pytest.mark.parametrize("rate_mm_s", [10.0, 25.0, 45.0, 80.0])
def test_monitor_backs_off_before_a_fast_compression_reaches_the_hard_stop(rate_mm_s):
    """Pressing as planned (the stall rule satisfied), the float compressing at a steady rate:
    the back-off comes while the compression, run on for the stop time, is within the limit."""
    mon = EngagementMonitor(CFG, reading())
    dt = 1.0 / 60.0
    for k in range(600):
        t = k * dt
        comp_mm = 5.0 + rate_mm_s * t
        v = mon.update(reading((0.0, 0.0, -comp_mm), (0.0, 0.0, -400.0), t), 1e-3 * comp_mm)
        if v.decision is not Decision.GO:
            break
    assert v.decision is Decision.BACK_OFF and "float compressed" in v.reason
    limit_mm = 1e3 * CFG.compression_limit_m
    ahead_mm = comp_mm + rate_mm_s * CFG.stop_time_s
    assert limit_mm < ahead_mm <= limit_mm + rate_mm_s * dt * 1.01
    assert comp_mm <= limit_mm


def test_a_slow_press_to_the_limit_is_left_to_the_stall_rule():
    mon = EngagementMonitor(CFG, reading())
    for k in range(10):  # 20 mm, still: as a seated stab held by the follower
        v = mon.update(reading((0.0, 0.0, -20.0), (0.0, 0.0, -400.0), k / 60.0), 0.020)
        assert v.decision is Decision.GO


def test_only_consecutive_readings_can_show_an_encoder_jump():
    sup = Supervisor(CFG, 0)
    q = np.zeros(6)
    far = q + 0.5  # where the arm was before a retreat that was not watched
    assert sup.tracking(q, q, None).decision is Decision.GO and sup.encoders_trusted
    assert sup.tracking(q, q, far + 0.0).decision is Decision.GO
    assert not sup.encoders_trusted  # 0.5 rad in one control step: no joint moves so fast
    sup = Supervisor(CFG, 0)
    step = q.copy()
    step[4] = 0.015  # a fast joint, within what it can do in a step
    assert sup.tracking(step, step, q).decision is Decision.GO and sup.encoders_trusted
    v = sup.tracking(q, step + 0.02, step)
    assert v.decision is Decision.BACK_OFF and "joint 5" in v.reason


def test_a_fix_that_jumps_backs_off():
    mon = EngagementMonitor(CFG, reading())
    assert mon.fix(0.004).decision is Decision.GO
    assert mon.fix(0.035).decision is Decision.BACK_OFF


def test_a_fix_the_gate_turned_away_is_judged_as_a_jump():
    """A surge faster than the gate widens: every fix is turned away, and the estimate falls
    behind the base (8414 of the gusty campaign met none for 2.4 s, and the stab bottomed)."""
    mon = EngagementMonitor(CFG, reading())
    assert mon.fix(0.015, turned_away=True).decision is Decision.GO
    v = mon.fix(0.042, turned_away=True)
    assert v.decision is Decision.BACK_OFF and "turned away by the gate" in v.reason
    assert "gate" not in mon.fix(0.042).reason


def test_the_monitor_reports_the_compression_rate_it_backed_off_on():
    """The retreat must outrun what closes in on the tool: the monitor says how fast."""
    mon = EngagementMonitor(CFG, reading())
    dt = 1.0 / 60.0
    for k in range(60):
        v = mon.update(reading((0.0, 0.0, -(2.0 + 120.0 * k * dt)), t_s=k * dt), 0.0)
        if v.decision is not Decision.GO:
            break
    assert v.decision is Decision.BACK_OFF
    assert mon.closing_m_s == pytest.approx(0.120, rel=1e-6)



@pytest.mark.parametrize(("compression_mm", "seated"),
                         [(19.0, True), (4.0, True), (2.0, False), (0.0, False)])  # fmt: skip
def test_a_press_that_met_no_stop_is_not_seated(compression_mm, seated):
    """A line pressed 20 mm past the seat: a float still near rest means the nose never got
    there (8406 of the gusty campaign ended so, 16 mm short, believed done)."""
    mon = EngagementMonitor(CFG, reading())
    v = mon.seated(reading(stroke_mm=(0.0, 0.0, -compression_mm)), 0.020)
    assert (v.decision is Decision.GO) is seated
    if not seated:
        assert v.decision is Decision.BACK_OFF and "not seated" in v.reason

# --- the seat check -----------------------------------------------------------------------------

STOP_M = 0.100  # a hot stab's bore bottom, behind the mouth


def _noses(offset_mm, n: int, seed: int) -> np.ndarray:
    """``n`` fixes' placing of a nose on the stop, ``offset_mm`` (x, y, z) off it, with the
    scatter of calm fixes (0.2 mm along, 1 mm across: the nose moves in its bore)."""
    g = np.random.default_rng(seed)
    p = np.array([0.0, 0.0, -STOP_M]) + 1e-3 * np.asarray(offset_mm, float)
    return p + g.normal(0.0, [1e-3, 1e-3, 2e-4], (n, 3))


@pytest.mark.parametrize("seed", range(5))
def test_a_sound_mount_fits_its_seat(seed):
    sup = Supervisor(CFG, retries=1)
    check = sup.new_seat_check("HS-1", STOP_M)
    verdicts = [check.add(p) for p in _noses((1.0, -1.0, 0.3), 4, seed)]
    assert all(v.decision is Decision.GO and not v.reason for v in verdicts)
    assert check.axial_m < CFG.seat_axial_m and sup.calibration_doubt == ""
    assert check.to_json()["fits"] and check.to_json()["fixes"] == 4


@pytest.mark.parametrize(("offset_mm", "what"), [
    ((0.0, 0.0, 2.0), "2.0 mm short of its stop along the axis"),
    ((0.0, 0.0, -2.0), "2.0 mm past its stop along the axis"),
    ((4.6, 0.0, 0.0), "4.6 mm across"),
])  # fmt: skip
def test_a_knocked_mount_puts_the_seated_tool_off_its_stop(offset_mm, what):
    """Said once, with the figures, and the calibration doubted from then on."""
    sup = Supervisor(CFG, retries=1)
    check = sup.new_seat_check("HS-1", STOP_M)
    p = np.array([0.0, 0.0, -STOP_M]) + 1e-3 * np.asarray(offset_mm)
    first = check.add(p)
    assert first.decision is Decision.GO and not first.reason  # one fix is not enough
    said = [check.add(p) for _ in range(3)]
    assert [bool(v.reason) for v in said] == [True, False, False]
    assert said[0].decision is Decision.GO and what in said[0].reason
    assert "camera mount no longer fits its calibration" in said[0].reason
    assert sup.calibration_doubt == said[0].reason and not check.to_json()["fits"]


def test_the_median_seat_shrugs_off_one_wild_fix():
    check = Supervisor(CFG, retries=0).new_seat_check("HS-1", STOP_M)
    p = np.array([0.0, 0.0, -STOP_M])
    for q in (p, p + [0.0, 0.0, 0.01], p):
        assert not check.add(q).reason
    assert check.axial_m == pytest.approx(0.0, abs=1e-12)


def test_bad_rules_are_refused_by_name():
    with pytest.raises(ValueError, match="force_limit_n"):
        SupervisorConfig(force_limit_n=0.0)
    with pytest.raises(ValueError, match="retries"):
        Supervisor(CFG, retries=-1)
    with pytest.raises(ValueError, match="gain"):
        FloatFollowConfig(gain=1.5)
    with pytest.raises(ValueError, match="surge_gain"):
        FloatFollowConfig(surge_gain=0.0)
    with pytest.raises(ValueError, match="surge_stroke_m"):
        FloatFollowConfig(surge_stroke_m=-0.01)


# --- the float follower -------------------------------------------------------------------------


def _follow(true_offset_m, press_m, steps: int, R=None, cfg=None):
    """A stiff interface holding the tool at ``true_offset_m`` (base frame; or a function of
    the step giving it) from where the arm put the float's centre: the stroke is what the
    follower has not yet taken up."""
    R = np.eye(3) if R is None else R
    f = FloatFollower(FloatFollowConfig() if cfg is None else cfg, 1 / 60)
    at = true_offset_m if callable(true_offset_m) else (lambda k: true_offset_m)
    strokes = []
    for k in range(steps):
        stroke_tool = R.T @ (at(k) - f.offset_base_m)
        strokes.append(stroke_tool)
        f.update(stroke_tool, R, press_m)
    return f, np.array(strokes)


def test_follower_centres_a_lateral_offset_smoothly():
    cfg = FloatFollowConfig()
    R = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])  # tool turned 90 deg
    f, strokes = _follow(np.array([0.0, 0.012, 0.0]), None, 240, R)
    across = np.hypot(strokes[:, 0], strokes[:, 1])
    assert across[60:].max() < 0.004  # most of it taken up within a second
    assert across[-60:].max() <= cfg.deadband_m  # centred, to the deadband
    assert f.offset_base_m[2] == 0.0  # nothing along the axis before a press
    # Smooth: the offset's third difference (its jerk) stays small.
    o = 0.012 - strokes[:, 0]  # the base y error is the turned tool's x
    jerk = np.diff(o, 3) * 60**3
    assert np.abs(jerk).max() < 5.0  # m/s^3, for a 12 mm step at once: the programs' lines use 5


def test_follower_moves_no_faster_than_its_limit():
    cfg = FloatFollowConfig()
    f, _ = _follow(np.array([0.3, 0.0, 0.0]), None, 10)  # far across: the surge settings
    assert np.linalg.norm(f.offset_base_m) <= 10 * cfg.surge_max_speed_m_s / 60 + 1e-12
    f, _ = _follow(np.array([0.0, 0.0, -0.3]), 0.0, 10)  # along the axis, too
    assert np.linalg.norm(f.offset_base_m) <= 10 * cfg.surge_max_speed_m_s / 60 + 1e-12
    gentle = FloatFollowConfig(surge_stroke_m=1.0)
    f, _ = _follow(np.array([0.3, 0.0, 0.0]), None, 10, cfg=gentle)
    assert np.linalg.norm(f.offset_base_m) <= 10 * gentle.max_speed_m_s / 60 + 1e-12


@pytest.mark.parametrize(
    ("offset_m", "press_m"), [((0.03, 0.0, 0.0), None), ((0.0, 0.0, -0.03), 0.0)]
)
def test_follower_goal_accelerates_within_what_the_servos_follow(offset_m, press_m):
    """A float thrown 30 mm off at once (across, or compressed on a retreat's zero press), taken
    up at the surge settings: the goal's speed changes by at most ``accel_m_s2`` a second
    before its two smoothing stages, which add under half to it as they move between the
    gentle and the surge settings; so the servos, each joint within its own acceleration,
    follow it in phase (it jumped to the surge speed in one step, 12 m/s^2)."""
    cfg = FloatFollowConfig()
    f, strokes = _follow(np.array(offset_m), press_m, 120)
    offsets = np.array(offset_m) - strokes  # the offset before each step, base = tool frame
    accel = np.linalg.norm(np.diff(offsets, 2, axis=0), axis=1) * 60**2
    assert f.surged and accel.max() <= 1.5 * cfg.accel_m_s2
    # Still taken up within two seconds (along the axis, to its band).
    band = cfg.axial_band_m if press_m is not None else cfg.deadband_m
    assert np.linalg.norm(strokes[-1]) < band + 1e-3


def test_a_press_on_a_stop_the_nose_has_not_met_creeps_in():
    """The plan presses 20 mm past a stop that the nose has not met (the float at its free
    length: the vehicle carrying the interface away, or the estimate short): the goal moves in
    along the axis no faster than ``free_inward_speed_m_s``, with the gentle settings, so that
    the nose meets the stop at about an engagement's own speed. Once the float is compressed,
    the press is held as before."""
    cfg = FloatFollowConfig()
    f = FloatFollower(cfg, 1 / 60)
    for _ in range(60):
        f.update(np.zeros(3), np.eye(3), 0.020)
    assert 0.0 < f.offset_base_m[2] <= cfg.free_inward_speed_m_s * 1.0 + 1e-12
    assert not f.surged and np.array_equal(f.offset_base_m[:2], np.zeros(2))
    # In contact (3.5 mm), a shortfall under the press is taken up at the follower's speed.
    f = FloatFollower(cfg, 1 / 60)
    for _ in range(60):
        f.update(np.array([0.0, 0.0, -0.0035]), np.eye(3), 0.020)
    assert f.offset_base_m[2] > 1.5 * cfg.free_inward_speed_m_s * 1.0


def test_a_tool_pushed_back_where_it_should_push_on_nothing_backs_out_to_a_light_touch():
    """A turn's tool bottomed 4 mm deep on a stiff stop, the float rigid (its stroke reads 0):
    the goal backs out until the load is under ``free_load_n``, and not off the stop."""
    cfg = FloatFollowConfig()
    stiffness_n_m, breakaway_n = 1e5, 400.0  # the arm's servo against the stop, the float's yield
    f = FloatFollower(cfg, 1 / 60)
    loads = []
    for _ in range(180):
        depth = 0.004 + f.offset_base_m[2]  # tool z = base z, into the stop
        push = min(breakaway_n, stiffness_n_m * max(depth, 0.0))
        loads.append(push)
        f.update(np.zeros(3), np.eye(3), 0.0, None, push)
    assert loads[0] == breakaway_n and loads[-1] <= cfg.free_load_n
    assert 0.004 + f.offset_base_m[2] > 0.0  # still touching: backed out to a light push
    assert np.allclose(f.offset_base_m[:2], 0.0)  # nothing across
    # A light touch, and no load reading: nothing along the axis.
    for push in (cfg.free_load_n, None):
        g = FloatFollower(cfg, 1 / 60)
        for _ in range(60):
            g.update(np.zeros(3), np.eye(3), 0.0, None, push)
        assert np.allclose(g.offset_base_m, 0.0)


def _gust(amplitude_m: float, duration_s: float):
    """A raised-cosine gust across the tool (the drift model's pulse), as a function of the
    control step: the base frame offset (3,) m the interface carries the tool to."""

    def at(k: int) -> np.ndarray:
        t = min(k / 60, duration_s)
        return np.array([0.0, amplitude_m * 0.5 * (1 - np.cos(2 * np.pi * t / duration_s)), 0])

    return at


@pytest.mark.parametrize("amplitude_m", [0.06, 0.2])
def test_follower_keeps_a_strong_gust_inside_the_float(amplitude_m):
    """A 3 s gust of 200 mm peaks at 0.21 m/s: the gentle law alone lags it past the float's
    40 mm stop; with the surge settings the float keeps a quarter of its travel spare."""
    travel = ToolCompliance().lateral_travel_m
    f, strokes = _follow(_gust(amplitude_m, 3.0), None, 240)
    assert np.abs(strokes[:, 1]).max() < 0.75 * travel
    assert f.surged  # what makes a back-off leave at once
    gentle = FloatFollowConfig(surge_stroke_m=1.0)
    _, strokes = _follow(_gust(amplitude_m, 3.0), None, 240, cfg=gentle)
    if amplitude_m > 0.1:
        assert np.abs(strokes[:, 1]).max() > travel


def test_a_float_pushed_far_along_the_axis_is_followed_with_the_surge_settings():
    """A gust that closes the vehicle in on a held press compresses the float past its band:
    that too is followed fast (the gentle law lets it reach the float's stop)."""
    pushed = np.array([0.0, 0.0, -0.030 - FloatFollowConfig().axial_band_m])
    f, strokes = _follow(pushed, 0.0, 30)
    g, gentle = _follow(pushed, 0.0, 30, cfg=FloatFollowConfig(surge_stroke_m=1.0))
    assert f.surged and not g.surged
    # A tenth of a second on, the surge settings have taken up over twice what the gentle did.
    assert 36.0 + 1e3 * strokes[6, 2] > 2 * (36.0 + 1e3 * gentle[6, 2])


def test_follower_surge_settings_act_only_far_across():
    """Below ``surge_stroke_m`` the gentle law alone acts: the same offsets, bit for bit."""
    cfg = FloatFollowConfig()
    slow = FloatFollowConfig(surge_gain=0.5, surge_max_speed_m_s=1.0, surge_smoothing_s=0.01)
    small = _gust(0.02, 6.0)  # peaks at 10 mm/s: a few millimetres of stroke
    a, sa = _follow(small, None, 400, cfg=cfg)
    b, _ = _follow(small, None, 400, cfg=slow)
    assert np.hypot(sa[:, 0], sa[:, 1]).max() < cfg.surge_stroke_m
    np.testing.assert_array_equal(a.offset_base_m, b.offset_base_m)
    assert not a.surged


def test_follower_holds_the_planned_press_both_ways():
    cfg = FloatFollowConfig()
    # Pushed 40 mm into the float where 20 are planned, or pulled off its stop: either way the
    # float ends holding the press, within its band.
    for push in (-0.040, 0.0):
        _, strokes = _follow(np.array([0.0, 0.0, push]), 0.020, 600)
        assert np.abs(-strokes[-120:, 2] - 0.020).max() <= cfg.axial_band_m


def test_follower_leaves_noise_alone():
    f, _ = _follow(np.array([0.0003, -0.0002, 0.0]), None, 60)
    np.testing.assert_array_equal(f.offset_base_m, np.zeros(3))


def _follow_braking_arm(offset_m: float, arm_accel_m_s2: float, encoders: bool, steps=240):
    """A stiff interface ``offset_m`` across from the arm, whose tool follows the follower's
    goal as a servo does: the fastest approach that can still stop on it, within
    ``arm_accel_m_s2`` and 0.5 m/s. The strokes read, (steps, 3) m; ``encoders``: the
    follower is told where the arm has the tool."""
    dt, sub = 1 / 60, 4
    f = FloatFollower(FloatFollowConfig(), dt)
    interface = np.array([0.0, offset_m, 0.0])
    arm, v = np.zeros(3), np.zeros(3)
    strokes = []
    for _ in range(steps):
        strokes.append(interface - arm)
        goal = f.update(interface - arm, np.eye(3), None, arm.copy() if encoders else None)
        for _ in range(sub):
            h = dt / sub
            e = goal - arm
            n = float(np.linalg.norm(e))
            v_want = np.zeros(3) if n < 1e-12 else e / n * min(
                np.sqrt(2 * arm_accel_m_s2 * n), 0.5, n / h)  # fmt: skip
            dv = v_want - v
            m = float(np.linalg.norm(dv))
            if m > arm_accel_m_s2 * h:
                dv *= arm_accel_m_s2 * h / m
            v = v + dv
            arm = arm + v * h
    return np.array(strokes)


def test_follower_does_not_swing_an_arm_that_brakes_within_its_limits():
    """A 30 mm surge across, taken up by an arm that brakes at twice ``brake_m_s2``: the goal
    comes up no faster than it could stop in the stroke left, so the arm does not run past
    the centre and swing the float to its other side (an integrator at the surge gain, unbraked,
    did: 17 mm past; the gradual switch of the smoothing stages' setting leaves it 5.8 mm past).
    Told where the arm has the tool, the follower aims at where the stroke puts the interface,
    and never runs past it."""
    cfg = FloatFollowConfig()
    blind = _follow_braking_arm(0.03, 2 * cfg.brake_m_s2, encoders=False)
    assert blind[:, 1].min() > -0.006
    assert np.abs(blind[-30:, 1]).max() < 0.001  # taken up within 3.5 s
    told = _follow_braking_arm(0.03, cfg.brake_m_s2, encoders=True)
    assert told[:, 1].min() > -cfg.deadband_m
    assert np.abs(told[-30:, 1]).max() <= cfg.deadband_m


def test_follower_leaves_the_servos_lag_along_a_free_axis_alone():
    """In free water the float reads nothing: an arm lagging its plan along the path (the
    servo's lag, 1 mm here) must not walk the goal after it, step by step."""
    f = FloatFollower(FloatFollowConfig(), 1 / 60)
    lag = np.array([0.0, 0.0, -0.001])  # base frame; the tool's axis is the base z here
    for _ in range(180):
        arm = f.offset_base_m + lag  # where the encoders have the tool, from its plan
        f.update(np.zeros(3), np.eye(3), None, arm)
    np.testing.assert_array_equal(f.offset_base_m, np.zeros(3))
    # Pressed on its stop, the axis is corrected: the lag then counts, as a stroke would.
    f = FloatFollower(FloatFollowConfig(), 1 / 60)
    for _ in range(60):
        f.update(np.array([0.0, 0.0, -0.030]), np.eye(3), 0.020, f.offset_base_m + lag)
    assert f.offset_base_m[2] < -0.001


def test_follower_keeps_the_goal_with_the_interface_when_the_arm_runs_off():
    """Told where the arm has the tool, the goal goes where the stroke puts the interface: an
    arm that runs on across (braking from a retreat's speed) does not drag the goal after it,
    whose speed the servo would then take up and run on further."""
    f = FloatFollower(FloatFollowConfig(), 1 / 60)
    goal = []
    for k in range(60):
        arm = np.array([0.0, -0.2 * min(k, 12) / 60, 0.0])  # 40 mm off at 0.2 m/s, then held
        goal.append(f.update(-arm, np.eye(3), None, arm.copy()))  # the interface stays at 0
    goal = np.array(goal)
    assert np.abs(goal[:, 1]).max() < 0.002
