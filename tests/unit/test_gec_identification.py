"""GEC kinematic calibration: the error chain, its analytic Jacobian, ranks, identification,
compensation and bad input (`ta40 calibrate` on the simulated arm in
``tests/sim/test_calibrate_cli.py``)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from ta40_task.kinematics import TA40, fk
from ta40_task.kinematics.calibration import (
    ERROR_LABELS,
    IdentificationInputError,
    dissertation_columns,
    fk_with_errors,
    identification_jacobian,
    identify,
    independent_columns,
    numerical_rank,
)
from ta40_task.kinematics.gec import error_transform

RNG_SEED = 20061


def _poses(rng, n):
    return rng.uniform(TA40.q_min, TA40.q_max, (n, 6))


def _errors(rng, mm=3.0, mrad=3.0):
    return np.hstack([rng.uniform(-mm, mm, (7, 3)) * 1e-3, rng.uniform(-mrad, mrad, (7, 3)) * 1e-3])


def test_error_chain_is_the_dh_chain_with_error_transforms():
    rng = np.random.default_rng(RNG_SEED)
    q = _poses(rng, 20)
    np.testing.assert_allclose(fk_with_errors(q, None), fk(q), atol=1e-15)
    eps = _errors(rng)
    E = error_transform(eps)
    from ta40_task.kinematics.calibration import dh_transforms

    A = dh_transforms(q)
    T = np.broadcast_to(E[0], (20, 4, 4))
    for i in range(6):
        T = T @ A[:, i] @ E[i + 1]
    np.testing.assert_allclose(fk_with_errors(q, eps), T, atol=1e-15)


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**31 - 1))
def test_analytic_identification_jacobian_equals_finite_differences(seed):
    rng = np.random.default_rng(seed)
    q = _poses(rng, 2)
    eps = _errors(rng)
    point = rng.uniform(-0.1, 0.1, 3)
    J = identification_jacobian(q, eps, point_m=point, full_pose=True)
    h = 1e-7
    p = np.append(point, 1.0)
    for c in range(42):
        ep, em = eps.reshape(-1).copy(), eps.reshape(-1).copy()
        ep[c] += h
        em[c] -= h
        Tp, Tm = fk_with_errors(q, ep), fk_with_errors(q, em)
        dpos = ((Tp @ p) - (Tm @ p))[:, :3] / (2 * h)
        drot = np.stack([Rotation.from_matrix(Tp[b, :3, :3] @ Tm[b, :3, :3].T).as_rotvec()
                         for b in range(2)]) / (2 * h)  # fmt: skip
        np.testing.assert_allclose(J[:, :3, c], dpos, atol=1e-7)
        np.testing.assert_allclose(J[:, 3:, c], drot, atol=1e-7)


def test_independent_parameters_25_on_axis_27_off_axis_30_full_pose():
    q = _poses(np.random.default_rng(RNG_SEED), 40)
    on_axis = identification_jacobian(q).reshape(-1, 42)
    off_axis = identification_jacobian(q, point_m=[0.05, 0.03, 0.1]).reshape(-1, 42)
    full = identification_jacobian(q, full_pose=True).reshape(-1, 42)
    assert numerical_rank(on_axis) == 25
    assert numerical_rank(off_axis) == 27
    assert numerical_rank(full) == 30
    # The dissertation's analytic elimination agrees with the numerical rank: its 25 columns are
    # independent and span everything the 42 do.
    keep = list(dissertation_columns())
    assert len(keep) == 25 and numerical_rank(on_axis[:, keep]) == 25
    assert len(independent_columns(on_axis)) == 25
    names = [ERROR_LABELS[c] for c in keep]
    assert names[:4] == ["Ex0", "Ey0", "Es0", "Ep0"]  # as in its Table 3


def test_noise_free_identification_recovers_the_injected_errors():
    rng = np.random.default_rng(RNG_SEED)
    q = _poses(rng, 40)
    keep = list(dissertation_columns())
    truth = np.zeros(42)
    truth[keep] = rng.uniform(-3e-3, 3e-3, 25)
    # Linearised measurements: the linear solution is exact.
    J0 = identification_jacobian(q).reshape(-1, 42)
    p_lin = (fk(q)[:, :3, 3].reshape(-1) + J0 @ truth).reshape(-1, 3)
    lin = identify(q, p_lin, max_iterations=0)
    got = np.array([lin.errors[ERROR_LABELS[c]] for c in keep])
    assert np.abs(got - truth[keep]).max() <= 1e-9 * np.abs(truth).max()
    # Exact chain: after Levenberg-Marquardt the model is the simulator's arm.
    res = identify(q, fk_with_errors(q, truth)[:, :3, 3])
    assert res.n_params == 25 and res.iterations >= 1
    held = _poses(rng, 200)
    gap = np.linalg.norm(
        res.model.fk(held)[:, :3, 3] - fk_with_errors(held, truth)[:, :3, 3], axis=1
    )
    assert gap.max() < 1e-6
    assert res.residual_rms < 1e-9 and res.condition_number < 100 and res.observability > 0


def test_noisy_identification_reaches_the_noise_floor():
    rng = np.random.default_rng(RNG_SEED + 1)
    q = _poses(rng, 40)
    truth = _errors(rng)  # all 42, as a real arm has them
    meas = fk_with_errors(q, truth)[:, :3, 3] + rng.normal(0, 1e-4, (40, 3))
    res = identify(q, meas)
    held = _poses(rng, 300)
    true_p = fk_with_errors(held, truth)[:, :3, 3]
    before = np.sqrt(np.mean(np.sum((fk(held)[:, :3, 3] - true_p) ** 2, axis=1)))
    after = np.sqrt(np.mean(np.sum((res.model.fk(held)[:, :3, 3] - true_p) ** 2, axis=1)))
    assert before > 3e-3 and after < 0.15e-3
    assert all(s > 0 for s in res.std.values())


def test_full_pose_identification_recovers_the_flange_orientation():
    """A six-degree-of-freedom tracker: 30 errors, and the calibrated flange orientation is the
    true one. From positions alone the orientation stays wrong (the wrist cameras see that)."""
    rng = np.random.default_rng(RNG_SEED + 3)
    q = _poses(rng, 40)
    truth = _errors(rng)
    T_meas = fk_with_errors(q, truth)
    pose = identify(q, T_meas)
    assert pose.n_params == 30 and pose.residual_rot_rms < 1e-12
    held = _poses(rng, 200)
    T_true = fk_with_errors(held, truth)

    def rot_err(model):
        R = T_true[:, :3, :3] @ np.swapaxes(model.fk(held)[:, :3, :3], -1, -2)
        return Rotation.from_matrix(R).magnitude().max()

    assert rot_err(pose.model) < 1e-9
    assert np.abs(pose.model.fk(held)[:, :3, 3] - T_true[:, :3, 3]).max() < 1e-9
    position_only = identify(q, T_meas[:, :3, 3])
    assert np.isnan(position_only.residual_rot_rms)
    assert rot_err(position_only.model) > 1e-3
    # Noisy (0.1 mm, 0.1 mrad): both reach the noise floor.
    noisy = T_meas.copy()
    noisy[:, :3, 3] += rng.normal(0, 1e-4, (40, 3))
    noisy[:, :3, :3] = (
        Rotation.from_rotvec(rng.normal(0, 1e-4, (40, 3))).as_matrix() @ noisy[:, :3, :3]
    )
    fit = identify(q, noisy)
    assert rot_err(fit.model) < 0.5e-3
    assert (
        np.sqrt(np.mean(np.sum((fit.model.fk(held)[:, :3, 3] - T_true[:, :3, 3]) ** 2, 1)))
        < 0.15e-3
    )
    with pytest.raises(IdentificationInputError, match="point_m"):
        identify(q, T_meas, point_m=np.array([0.1, 0.0, 0.0]))
    with pytest.raises(IdentificationInputError, match="fewer than the 30"):
        identify(q[:4], T_meas[:4])


def test_compensated_ik_converges_on_the_calibrated_chain():
    rng = np.random.default_rng(RNG_SEED + 2)
    q = _poses(rng, 40)
    truth = _errors(rng)
    res = identify(q, fk_with_errors(q, truth)[:, :3, 3])
    for q_goal in _poses(rng, 20):
        T = res.model.fk(q_goal)
        q_sol, ok = res.model.ik(T, q_goal + 0.02)
        assert ok
        assert np.linalg.norm(res.model.fk(q_sol)[:3, 3] - T[:3, 3]) < 1e-9


def test_bad_calibration_data_is_refused():
    rng = np.random.default_rng(RNG_SEED)
    q = _poses(rng, 40)
    meas = fk(q)[:, :3, 3]
    with pytest.raises(IdentificationInputError, match="fewer than the 25 parameters"):
        identify(q[:8], meas[:8])
    bad = meas.copy()
    bad[3, 1] = np.nan
    with pytest.raises(IdentificationInputError, match="NaN"):
        identify(q, bad)
    with pytest.raises(IdentificationInputError, match="shape"):
        identify(q, meas[:, :2])
    # Poses clustered at one configuration cannot separate the errors.
    near = q[0] + rng.normal(0, 1e-5, (40, 6))
    with pytest.raises(IdentificationInputError, match="cannot separate"):
        identify(near, fk(near)[:, :3, 3])


def test_pose_selection_beats_random_poses():
    from ta40_task.kinematics.calibration import observability_o1, select_poses

    rng = np.random.default_rng(RNG_SEED)
    candidates = _poses(rng, 1500)
    keep = list(dissertation_columns())

    def o1(q):
        return observability_o1(identification_jacobian(q).reshape(-1, 42)[:, keep], len(q))

    chosen = candidates[select_poses(candidates, 40)]
    randoms = [o1(candidates[rng.choice(1500, 40, replace=False)]) for _ in range(5)]
    assert o1(chosen) > max(randoms)
    with pytest.raises(IdentificationInputError, match="m: expected"):
        select_poses(candidates, 0)


def test_a_calibrated_description_drives_fk_and_ik():
    rng = np.random.default_rng(RNG_SEED + 3)
    eps = _errors(rng)
    cal = TA40.with_frame_errors(eps)
    q = rng.uniform(TA40.q_min + 0.1, TA40.q_max - 0.1, (30, 6))
    np.testing.assert_allclose(fk(q, cal), fk_with_errors(q, eps), atol=1e-15)
    from ta40_task.kinematics import ik

    sol = ik(fk(q, cal), q + 0.01, cal)
    assert np.all(sol.ok)
    err = np.linalg.norm(fk(sol.q, cal)[:, :3, 3] - fk(q, cal)[:, :3, 3], axis=1)
    assert err.max() < 1e-9
    assert TA40.with_frame_errors(None) == TA40


def test_arm_model_files_round_trip_and_bad_ones_are_named(tmp_path):
    from ta40_task.arm_model import ArmModelError, load_arm_model, save_arm_model

    rng = np.random.default_rng(RNG_SEED)
    q = _poses(rng, 40)
    res = identify(q, fk(q)[:, :3, 3])
    path = save_arm_model(tmp_path / "m.json", res, {"note": "test"})
    np.testing.assert_array_equal(load_arm_model(path), res.model.eps)
    with pytest.raises(ArmModelError, match="not found"):
        load_arm_model(tmp_path / "missing.json")
    (tmp_path / "bad.json").write_text("{")
    with pytest.raises(ArmModelError, match=r"bad\.json: not a JSON"):
        load_arm_model(tmp_path / "bad.json")
    (tmp_path / "shape.json").write_text('{"format": "ta40_task arm model v1", "eps": [1, 2]}')
    with pytest.raises(ArmModelError, match=r"shape\.json: eps"):
        load_arm_model(tmp_path / "shape.json")


def test_camera_calibration_cache_follows_the_controllers_arm_model():
    from ta40_task.config import load_env
    from ta40_task.sim.calibration_site import calibration_cache_key

    cfg = load_env("subsea_panel_arm_errors")
    eps = np.full((7, 6), 1e-3)
    nominal = calibration_cache_key(cfg, 0)
    assert calibration_cache_key(cfg, 0, frame_errors=None) == nominal
    assert calibration_cache_key(cfg, 0, frame_errors=eps) != nominal
    assert calibration_cache_key(cfg, 0, frame_errors=eps) != calibration_cache_key(
        cfg, 0, frame_errors=2 * eps
    )
