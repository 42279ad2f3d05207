"""Base motion: pose offsets, the docking envelope, the drift process and the base trajectory."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from ta40_task.errors import KinematicsInputError, TA40Error
from ta40_task.kinematics.se3 import offset_to_transform, transform_to_offset
from ta40_task.sim.drift import (
    BLOCK_STEPS,
    BaseMotion,
    BaseTrajectoryRecorder,
    DriftConfigError,
    DriftParams,
    DriftProcess,
    DriftProfile,
    simulate_base_trajectory,
)
from ta40_task.tasks.docking import DockingEnvelope, DockingEnvelopeError

P = DriftProfile
DT_S = 0.1
LONG_STEPS = 1_000_000  # 10^5 s, about 28 h, at dt = 0.1 s
"""Long enough that sigma and tau come out within ~2 % (1 std) for any seed, not just ours."""


def _T_nominal() -> np.ndarray:
    """A non-trivial nominal docked pose, so that composition order shows."""
    return offset_to_transform(np.array([1.5, -0.4, -2.0, 0.1, -0.05, 2.0]))


def _Rx(a):
    return np.array([[1, 0, 0], [0, math.cos(a), -math.sin(a)], [0, math.sin(a), math.cos(a)]])


def _Ry(a):
    return np.array([[math.cos(a), 0, math.sin(a)], [0, 1, 0], [-math.sin(a), 0, math.cos(a)]])


def _Rz(a):
    return np.array([[math.cos(a), -math.sin(a), 0], [math.sin(a), math.cos(a), 0], [0, 0, 1]])


def _acf(x: np.ndarray, max_lag: int) -> np.ndarray:
    """Autocorrelation of each column of x (n, m) at lags 0..max_lag -> (max_lag + 1, m)."""
    x = x - x.mean(axis=0)
    n = x.shape[0]
    ac = np.array([np.einsum("ij,ij->j", x[: n - lag], x[lag:]) for lag in range(max_lag + 1)])
    return ac / ac[0]


def _tau_from_acf(x: np.ndarray, tau_s: np.ndarray, dt_s: float, smoothing_s: float) -> np.ndarray:
    """Per-axis correlation time from a least-squares line fit of log ACF against lag.

    The fit starts at five vehicle response times (where the low-pass no longer shapes the ACF;
    the free intercept absorbs its gain) and spans tau / 4: longer lags add little but noise, as
    their ACF estimates are strongly correlated with the shorter ones.
    """
    taus = np.empty(x.shape[1])
    for i in range(x.shape[1]):
        start = max(1, round(5.0 * smoothing_s / dt_s))
        lags = np.arange(start, start + round(tau_s[i] / (4.0 * dt_s)) + 1)
        log_acf = np.log(_acf(x[:, i : i + 1], lags[-1])[lags, 0])
        slope, _ = np.polyfit(lags * dt_s, log_acf, 1)
        taus[i] = -1.0 / slope
    return taus


# --- pose offsets ----------------------------------------------------------------------------

offsets = st.tuples(
    *[st.floats(-5.0, 5.0) for _ in range(3)],
    st.floats(-3.1, 3.1),
    st.floats(-1.55, 1.55),
    st.floats(-3.1, 3.1),
)


@given(offsets)
def test_offset_transform_round_trip(offset):
    o = np.array(offset)
    T = offset_to_transform(o)
    R = T[:3, :3]
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0)
    np.testing.assert_allclose(transform_to_offset(T), o, atol=1e-9)
    np.testing.assert_allclose(offset_to_transform(transform_to_offset(T)), T, atol=1e-12)


def test_rotation_order_is_rz_ry_rx():
    roll, pitch, yaw = 0.3, -0.7, 1.9
    T = offset_to_transform([0.1, 0.2, 0.3, roll, pitch, yaw])
    np.testing.assert_allclose(T[:3, :3], _Rz(yaw) @ _Ry(pitch) @ _Rx(roll), atol=1e-15)
    # Intrinsic z-y'-x'' in scipy's terms.
    ref = Rotation.from_euler("ZYX", [yaw, pitch, roll]).as_matrix()
    np.testing.assert_allclose(T[:3, :3], ref, atol=1e-15)
    np.testing.assert_array_equal(T[:3, 3], [0.1, 0.2, 0.3])
    np.testing.assert_array_equal(T[3], [0, 0, 0, 1])


def test_offset_transform_is_batched_and_zero_is_identity():
    rng = np.random.default_rng(3)
    o = rng.uniform(-1, 1, (4, 5, 6))
    T = offset_to_transform(o)
    assert T.shape == (4, 5, 4, 4)
    np.testing.assert_array_equal(T[2, 3], offset_to_transform(o[2, 3]))
    np.testing.assert_allclose(transform_to_offset(T), o, atol=1e-12)
    np.testing.assert_array_equal(offset_to_transform(np.zeros(6)), np.eye(4))


def test_gimbal_lock_still_round_trips_the_transform():
    for pitch in (math.pi / 2, -math.pi / 2):
        T = offset_to_transform([0, 0, 0, 0.4, pitch, -1.1])
        o = transform_to_offset(T)
        assert o[3] == 0.0
        np.testing.assert_allclose(offset_to_transform(o), T, atol=1e-12)


# --- docking envelope ------------------------------------------------------------------------


def test_envelope_defaults():
    env = DockingEnvelope()
    assert env.pos_mm == (150.0, 150.0, 150.0)
    assert (env.roll_deg, env.pitch_deg, env.yaw_deg) == (2.0, 2.0, 5.0)
    np.testing.assert_allclose(env.half_widths, [0.15, 0.15, 0.15, *np.radians([2, 2, 5])])


def test_envelope_samples_stay_inside_and_cover_the_box(rng):
    env = DockingEnvelope()
    h = env.half_widths
    samples = np.array([env.sample(rng) for _ in range(10_000)])
    assert samples.shape == (10_000, 6)
    assert np.all(np.abs(samples) <= h)
    np.testing.assert_allclose(samples.max(axis=0), h, rtol=0.01)
    np.testing.assert_allclose(samples.min(axis=0), -h, rtol=0.01)


def test_envelope_corners():
    env = DockingEnvelope(pos_mm=(100, 150, 200), roll_deg=1, pitch_deg=2, yaw_deg=5)
    c = env.corners()
    assert c.shape == (64, 6)
    assert len({tuple(row) for row in c}) == 64
    np.testing.assert_array_equal(np.abs(c), np.broadcast_to(env.half_widths, (64, 6)))


# --- drift process ---------------------------------------------------------------------------


@pytest.mark.parametrize(
    "params",
    [
        DriftParams(P.STATION_KEEPING),
        DriftParams(P.STATION_KEEPING, sigma_mm=5.0, sigma_deg=0.5, tau_s=4.0),
        DriftParams(P.STATION_KEEPING, sigma_mm=(5, 10, 20), sigma_deg=(0.1, 0.2, 0.5), tau_s=6.0),
    ],
    ids=["default", "5mm-0.5deg-4s", "per-axis"],
)
def test_long_run_matches_sigma_and_tau(params):
    x = DriftProcess(params, DT_S, np.random.default_rng(7)).sample(LONG_STEPS)
    sigma_err = x.std(axis=0) / params.sigma - 1.0
    tau_err = _tau_from_acf(x, params.tau, DT_S, params.smoothing_s) / params.tau - 1.0
    assert np.all(np.abs(sigma_err) < 0.10), sigma_err
    assert np.all(np.abs(tau_err) < 0.10), tau_err
    assert np.all(np.abs(x.mean(axis=0)) < 0.2 * params.sigma)


def test_starts_in_the_stationary_distribution():
    params = DriftParams(P.STATION_KEEPING, sigma_mm=5.0, sigma_deg=0.5)
    x0 = np.array(
        [DriftProcess(params, DT_S, np.random.default_rng(s)).offset for s in range(2000)]
    )
    np.testing.assert_allclose(x0.std(axis=0) / params.sigma, 1.0, atol=0.06)


@pytest.mark.parametrize("profile", list(DriftProfile))
def test_step_equals_sample_for_the_same_seed(profile):
    params = DriftParams(profile, gust_rate_per_min=30.0, gust_duration_s=3.0)
    n = 2 * BLOCK_STEPS + 123  # crosses block boundaries
    batch = DriftProcess(params, 0.05, np.random.default_rng(11)).sample(n)
    stepper = DriftProcess(params, 0.05, np.random.default_rng(11))
    steps = np.array([stepper.step() for _ in range(n)])
    np.testing.assert_array_equal(steps, batch)
    # Any interleaving of step and sample reads the same sequence.
    mixed = DriftProcess(params, 0.05, np.random.default_rng(11))
    parts = [mixed.sample(5), mixed.step()[None], mixed.sample(BLOCK_STEPS), mixed.sample(0)]
    parts.append(mixed.sample(n - 6 - BLOCK_STEPS))
    np.testing.assert_array_equal(np.concatenate(parts), batch)
    assert mixed.t_s == pytest.approx(n * 0.05)
    np.testing.assert_array_equal(mixed.offset, batch[-1])


def test_step_returns_a_fresh_array():
    p = DriftProcess(DriftParams(P.STATION_KEEPING), DT_S, np.random.default_rng(0))
    a = p.step()
    a[:] = 99.0
    assert not np.any(p.offset == 99.0)
    assert p.step() is not p.step()


def test_determinism_and_seed_dependence():
    params = DriftParams(P.SURGE)
    a = DriftProcess(params, DT_S, np.random.default_rng(5)).sample(5000)
    b = DriftProcess(params, DT_S, np.random.default_rng(5)).sample(5000)
    c = DriftProcess(params, DT_S, np.random.default_rng(6)).sample(5000)
    np.testing.assert_array_equal(a, b)
    assert not np.any(np.all(a == c, axis=1))


def test_caller_stream_is_not_advanced_by_the_drift():
    rng_a, rng_b = np.random.default_rng(9), np.random.default_rng(9)
    DriftProcess(DriftParams(P.SURGE), DT_S, rng_a).sample(10_000)
    DriftProcess(DriftParams(P.NONE), DT_S, rng_b)
    assert rng_a.random() == rng_b.random()


@pytest.mark.parametrize("profile", [P.NONE, P.DOCKED])
def test_no_drift_profiles_give_zeros(profile):
    p = DriftProcess(DriftParams(profile), DT_S, np.random.default_rng(0))
    np.testing.assert_array_equal(p.offset, np.zeros(6))
    np.testing.assert_array_equal(p.step(), np.zeros(6))
    np.testing.assert_array_equal(p.sample(10_000), np.zeros((10_000, 6)))
    assert p.gust_start_times_s.size == 0


def test_surge_adds_gusts_to_the_same_gauss_markov_motion():
    amp_m, dur_s, yaw_deg = 0.040, 6.0, 1.0
    surge = DriftProcess(
        DriftParams(P.SURGE, gust_amplitude_mm=40.0, gust_duration_s=dur_s, gust_yaw_deg=yaw_deg),
        DT_S,
        np.random.default_rng(21),
    )
    keep = DriftProcess(DriftParams(P.STATION_KEEPING), DT_S, np.random.default_rng(21))
    n = 60_000  # 100 min
    gust = surge.sample(n) - keep.sample(n)
    # Gusts move x, y and yaw only.
    np.testing.assert_array_equal(gust[:, 2:5], 0.0)
    horizontal = np.hypot(gust[:, 0], gust[:, 1])
    assert horizontal.max() >= 0.95 * amp_m
    assert np.mean(horizontal == 0.0) > 0.5  # calm most of the time at 2 gusts/min of 6 s
    # An isolated gust peaks at the amplitude, at mid-pulse, and its yaw stays within bounds.
    t = np.arange(1, n + 1) * DT_S
    starts = surge.gust_start_times_s
    isolated = [
        s
        for s in starts[(starts > dur_s) & (starts < t[-1] - 2 * dur_s)]
        if np.sum(np.abs(starts - s) < dur_s) == 1
    ]
    assert len(isolated) > 50
    for s in isolated:
        window = (t >= s) & (t < s + dur_s)
        peak = np.argmax(horizontal * window)
        assert horizontal[peak] == pytest.approx(amp_m, rel=1e-3)
        assert abs(t[peak] - (s + dur_s / 2)) <= DT_S
        assert np.abs(gust[window, 5]).max() <= math.radians(yaw_deg)


def test_gust_count_matches_the_poisson_rate():
    rate_per_min = 2.0
    p = DriftProcess(
        DriftParams(P.SURGE, gust_rate_per_min=rate_per_min), DT_S, np.random.default_rng(4)
    )
    p.sample(LONG_STEPS)
    starts = p.gust_start_times_s
    n_gusts = np.sum(starts > 0.0)
    expected = rate_per_min * p.t_s / 60.0
    assert abs(n_gusts - expected) < 4.0 * math.sqrt(expected), (n_gusts, expected)
    assert np.all(starts <= p.t_s)
    assert np.all(starts > -6.0)


# --- base trajectory -------------------------------------------------------------------------


def test_none_gives_the_nominal_pose_exactly(rng):
    T_nom = _T_nominal()
    t, T, dock = simulate_base_trajectory(
        T_nom, DockingEnvelope(), DriftParams(P.NONE), 60, DT_S, rng
    )
    assert t.shape == (601,) and T.shape == (601, 4, 4)
    np.testing.assert_array_equal(dock, np.zeros(6))
    np.testing.assert_array_equal(T, np.broadcast_to(T_nom, T.shape))


def test_docked_gives_a_constant_offset_pose(rng):
    T_nom = _T_nominal()
    env = DockingEnvelope()
    _, T, dock = simulate_base_trajectory(T_nom, env, DriftParams(P.DOCKED), 60, DT_S, rng)
    assert np.all(np.abs(dock) <= env.half_widths) and np.all(dock != 0.0)
    np.testing.assert_array_equal(T, np.broadcast_to(T[0], T.shape))
    np.testing.assert_allclose(T[0], T_nom @ offset_to_transform(dock), atol=1e-15)


def test_docking_offset_does_not_depend_on_the_profile():
    T_nom, env = _T_nominal(), DockingEnvelope()
    docks = [
        simulate_base_trajectory(T_nom, env, DriftParams(p), 1.0, DT_S, np.random.default_rng(8))[2]
        for p in (P.DOCKED, P.STATION_KEEPING, P.SURGE)
    ]
    np.testing.assert_array_equal(docks[0], docks[1])
    np.testing.assert_array_equal(docks[0], docks[2])
    np.testing.assert_array_equal(docks[0], env.sample(np.random.default_rng(8)))


def test_trajectory_composes_nominal_docking_and_drift():
    T_nom, env, params = _T_nominal(), DockingEnvelope(), DriftParams(P.SURGE)
    t, T, dock = simulate_base_trajectory(T_nom, env, params, 100.0, DT_S, np.random.default_rng(2))
    rng = np.random.default_rng(2)
    env.sample(rng)  # the docking offset comes first
    drift = DriftProcess(params, DT_S, rng)
    drift_offsets = np.concatenate([drift.offset[None], drift.sample(len(t) - 1)])
    expected = T_nom @ offset_to_transform(dock) @ offset_to_transform(drift_offsets)
    np.testing.assert_allclose(T, expected, atol=1e-14)
    np.testing.assert_allclose(t, np.arange(1001) * DT_S)
    # Read back as offsets from nominal: the docking offset plus small drift.
    back = transform_to_offset(np.linalg.inv(T_nom) @ T)
    assert np.abs(back - dock).max() < 0.2


def test_base_motion_steps_match_the_trajectory():
    T_nom, env, params = _T_nominal(), DockingEnvelope(), DriftParams(P.SURGE)
    _, T, dock = simulate_base_trajectory(T_nom, env, params, 30.0, DT_S, np.random.default_rng(3))
    motion = BaseMotion(T_nom, env, params, DT_S, np.random.default_rng(3))
    np.testing.assert_array_equal(motion.docking_offset, dock)
    poses = [motion.T_world_base] + [motion.step() for _ in range(len(T) - 1)]
    np.testing.assert_array_equal(np.array(poses), T)
    assert motion.t_s == pytest.approx(30.0)


def test_recorder_returns_what_was_appended():
    T_nom = _T_nominal()
    motion = BaseMotion(
        T_nom, DockingEnvelope(), DriftParams(P.STATION_KEEPING), DT_S, np.random.default_rng(1)
    )
    rec = BaseTrajectoryRecorder(capacity=4)
    expected = []
    for _ in range(50):  # grows past the initial capacity
        T = motion.step()
        rec.append(motion.t_s, T)
        expected.append(T)
    t, T_rec = rec.arrays()
    assert len(rec) == 50 and t.shape == (50,) and T_rec.shape == (50, 4, 4)
    np.testing.assert_allclose(t, np.arange(1, 51) * DT_S)
    np.testing.assert_array_equal(T_rec, np.array(expected))
    np.testing.assert_allclose(
        rec.offsets(T_nom), transform_to_offset(np.linalg.inv(T_nom) @ T_rec), atol=1e-15
    )
    with pytest.raises(DriftConfigError, match="t_s"):
        rec.append(t[-1], T_rec[-1])
    with pytest.raises(DriftConfigError, match="T_world_base"):
        rec.append(t[-1] + 1.0, np.eye(3))


# --- validation ------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"sigma_mm": -1.0}, "sigma_mm"),
        ({"sigma_mm": (1.0, 2.0)}, "sigma_mm"),
        ({"sigma_mm": (1.0, 2.0, 3.0, 4.0)}, "sigma_mm"),
        ({"sigma_mm": float("nan")}, "sigma_mm"),
        ({"sigma_deg": -0.1}, "sigma_deg"),
        ({"sigma_deg": (0.1, -0.2, 0.3)}, "sigma_deg"),
        ({"sigma_deg": (0.1, 0.2)}, "sigma_deg"),
        ({"tau_s": 0.0}, "tau_s"),
        ({"tau_s": -3.0}, "tau_s"),
        ({"tau_s": (1.0, 2.0, 3.0)}, "tau_s"),
        ({"gust_rate_per_min": -1.0}, "gust_rate_per_min"),
        ({"gust_amplitude_mm": -1.0}, "gust_amplitude_mm"),
        ({"gust_duration_s": 0.0}, "gust_duration_s"),
        ({"gust_yaw_deg": -1.0}, "gust_yaw_deg"),
    ],
)
def test_bad_drift_params_raise_naming_the_field(kwargs, field):
    with pytest.raises(DriftConfigError, match=field) as info:
        DriftParams(P.STATION_KEEPING, **kwargs)
    assert isinstance(info.value, TA40Error) and isinstance(info.value, ValueError)


def test_profile_must_be_the_enum():
    with pytest.raises(DriftConfigError, match="profile"):
        DriftParams("station_keeping")  # type: ignore[arg-type]


def test_per_axis_values_are_stored_as_tuples():
    p = DriftParams(P.SURGE, sigma_mm=(1, 2, 3), sigma_deg=0.2, tau_s=(1, 2, 3, 4, 5, 6))
    assert p.sigma_mm == (1.0, 2.0, 3.0) and p.sigma_deg == (0.2, 0.2, 0.2)
    np.testing.assert_allclose(p.sigma, [1e-3, 2e-3, 3e-3, *np.radians([0.2] * 3)])
    np.testing.assert_array_equal(p.tau, [1, 2, 3, 4, 5, 6])
    assert hash(p) == hash(DriftParams(P.SURGE, (1, 2, 3), 0.2, (1, 2, 3, 4, 5, 6)))


@pytest.mark.parametrize("dt_s", [0.0, -0.1, float("nan"), float("inf")])
def test_bad_dt_raises(dt_s):
    with pytest.raises(DriftConfigError, match="dt_s"):
        DriftProcess(DriftParams(P.STATION_KEEPING), dt_s, np.random.default_rng(0))
    with pytest.raises(DriftConfigError, match="dt_s"):
        simulate_base_trajectory(
            np.eye(4), DockingEnvelope(), DriftParams(P.NONE), 1.0, dt_s, np.random.default_rng(0)
        )


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"pos_mm": (1.0, 2.0)}, "pos_mm"),
        ({"pos_mm": (1.0, -2.0, 3.0)}, "pos_mm"),
        ({"roll_deg": -1.0}, "roll_deg"),
        ({"pitch_deg": 90.0}, "pitch_deg"),
        ({"yaw_deg": 181.0}, "yaw_deg"),
    ],
)
def test_bad_envelope_raises_naming_the_field(kwargs, field):
    with pytest.raises(DockingEnvelopeError, match=field):
        DockingEnvelope(**kwargs)


def test_bad_arguments_raise_naming_them():
    params = DriftParams(P.STATION_KEEPING)
    with pytest.raises(DriftConfigError, match="rng"):
        DriftProcess(params, DT_S, 42)  # type: ignore[arg-type]
    with pytest.raises(DriftConfigError, match="n_steps"):
        DriftProcess(params, DT_S, np.random.default_rng(0)).sample(-1)
    with pytest.raises(KinematicsInputError, match="offset"):
        offset_to_transform(np.zeros(5))
    with pytest.raises(KinematicsInputError, match="T"):
        transform_to_offset(np.eye(3))
    with pytest.raises(DockingEnvelopeError, match="rng"):
        DockingEnvelope().sample(42)  # type: ignore[arg-type]
    with pytest.raises(DriftConfigError, match="T_world_dock_nominal"):
        BaseMotion(
            np.diag([2.0, 1, 1, 1]), DockingEnvelope(), params, DT_S, np.random.default_rng()
        )
    with pytest.raises(DriftConfigError, match="duration_s"):
        simulate_base_trajectory(
            np.eye(4), DockingEnvelope(), params, -1.0, DT_S, np.random.default_rng(0)
        )
