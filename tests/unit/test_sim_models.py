"""The simulator's models without a world: the ideal servo's step, bit for bit against its NumPy
form, and the interfaces' proportions."""

from __future__ import annotations

import numpy as np
import pytest

from ta40_task.kinematics import TA40
from ta40_task.panel.interfaces import HotStabSpec, ValveClass4Spec
from ta40_task.sim.servo import IdealServo, ServoMode


def _servo_advance_numpy(s: IdealServo) -> tuple[np.ndarray, np.ndarray]:
    """The servo's step as it was written in NumPy: the reference for its float form."""
    if s.mode is ServoMode.VELOCITY:
        v_des = np.clip(s.qd_goal, -s.vmax, s.vmax)
        room_hi = np.sqrt(2 * s.amax * np.maximum(s.q_max - s.q_ref, 0.0))
        room_lo = -np.sqrt(2 * s.amax * np.maximum(s.q_ref - s.q_min, 0.0))
        v_des = np.clip(v_des, room_lo, room_hi)
    else:
        e = s.q_goal - s.q_ref
        approach = np.sign(e) * np.minimum(np.abs(e) / s.dt, np.sqrt(2 * s.amax * np.abs(e)))
        v_des = np.clip(s.qd_goal + approach, -s.vmax, s.vmax)
    dv = np.clip(v_des - s.qd_ref, -s.amax * s.dt, s.amax * s.dt)
    qd = s.qd_ref + dv
    return np.clip(s.q_ref + qd * s.dt, s.q_min, s.q_max), qd


def test_servo_step_gives_the_bits_of_its_numpy_form():
    """Goals far, near, reached and past the limits, in both modes, over many steps (and a
    degraded servo's lower limits): every step equals the NumPy form exactly."""
    rng = np.random.default_rng(7)
    lo, hi = np.asarray(TA40.q_min), np.asarray(TA40.q_max)
    for trial in range(60):
        s = IdealServo(TA40, 1 / 240, rng.uniform(lo, hi))
        if trial % 3 == 0:
            s.vmax, s.amax = s.vmax * 0.3, s.amax * 0.3
        if trial % 2:
            s.set_velocity(rng.uniform(-2.0, 2.0, 6))
        else:
            goal = rng.uniform(lo - 0.2, hi + 0.2)
            goal[:2] = s.q_ref[:2]  # some joints already there
            s.set_goal(goal, rng.uniform(-0.1, 0.1, 6) if trial % 4 == 0 else None)
        for _ in range(200):
            q_want, qd_want = _servo_advance_numpy(s)
            s.advance()
            assert np.array_equal(s.q_ref, q_want) and np.array_equal(s.qd_ref, qd_want)


# --- interfaces and scoring, driven by an oracle that reads the true base pose ------------------


def test_interface_proportions():
    hs = HotStabSpec()
    assert hs.radial_clearance_m <= 0.0015
    assert hs.insertion_depth_m == pytest.approx(0.100)
    assert hs.mouth_radius_m - hs.nose_radius_m >= 0.010  # catches +-10 mm at the nose
    assert hs.mouth_radius_m - hs.nose_radius_m < 0.015  # but not 15 mm
    v = ValveClass4Spec()
    assert v.capture_m == pytest.approx(0.010)
    assert v.slot_play_deg <= v.engage_tol_deg
    with pytest.raises(ValueError, match="radial_clearance_m"):
        HotStabSpec(radial_clearance_m=0.003)
