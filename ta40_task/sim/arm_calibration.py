"""A kinematic calibration session of the simulated arm with an external tracker (``ta40
calibrate --method tracker``).

The simulated arm is built from a seeded "true" set of generalized errors. At each pose the arm
is held still, its encoders are read (averaged over a short wait), and a tracker registered to
the base frame measures the flange origin (on the joint-6 axis) with Gaussian noise. The nominal
model is identified from the selected poses and judged on held-out poses against the true
positions. Nothing here feeds ground truth to the identification: it sees encoder readings and
tracker measurements only.
"""

from __future__ import annotations

import numpy as np

from ta40_task.config import EnvConfig
from ta40_task.faults import FaultsConfig
from ta40_task.kinematics import TA40
from ta40_task.kinematics.calibration import (
    ERROR_LABELS,
    CalibratedModel,
    Identification,
    fk_with_errors,
    identification_jacobian,
    identify,
    observability_o1,
    select_poses,
)
from ta40_task.kinematics.gec import N_FRAMES
from ta40_task.sim.arm_errors import true_error_set

ENCODER_SAMPLES = 16
"""Encoder readings averaged at each still pose."""
CANDIDATES = 2000
HELD_OUT = 100


def _session_errors(cfg: EnvConfig, rng: np.random.Generator) -> np.ndarray:
    """The arm being calibrated: the environment's own (``arm.true_errors_seed``), else one drawn
    from ``rng`` (drawn either way, so that the rest of the session's draws do not shift)."""
    eps = true_error_set(rng)
    if cfg.arm.true_errors_seed is not None:
        eps = true_error_set(np.random.default_rng(cfg.arm.true_errors_seed))
    return eps


def _in_limits(rng: np.random.Generator, n: int, margin_rad: float = 0.05) -> np.ndarray:
    lo, hi = TA40.q_min + margin_rad, TA40.q_max - margin_rad
    return rng.uniform(lo, hi, (n, 6))


def run_tracker_session(
    cfg: EnvConfig, seed: int, n_poses: int, noise_mm: float, measure_pose: bool = False
) -> tuple[Identification, dict]:
    """Calibrate the simulated arm from tracker measurements.

    Args:
        cfg: The environment (its arm and encoders; the vehicle is held still for the session).
            Its arm's true errors (``arm.true_errors_seed``) are calibrated; without them the
            arm gets true errors seeded by ``seed``.
        seed: Seeds the poses and the noise (and the true errors, see ``cfg``).
        n_poses: Poses to measure, chosen from random candidates for observability.
        noise_mm: Tracker noise, 1 sigma per axis, mm (and, with ``measure_pose``, the same
            number in mrad about each axis).
        measure_pose: A six-degree-of-freedom probe on the flange: the tracker measures its
            orientation too, which identifies the flange's orientation errors (30 errors
            instead of 25). Wrist cameras need those: a position-only model leaves the camera
            mount's orientation as wrong as the nominal model does.

    Returns:
        The identification and the JSON-ready report.
    """
    from scipy.spatial.transform import Rotation

    from ta40_task.sim.world import SubseaWorld

    rng = np.random.default_rng(seed)
    eps_true = _session_errors(cfg, rng)
    candidates = _in_limits(rng, CANDIDATES)
    chosen = candidates[select_poses(candidates, n_poses)]
    random_pick = candidates[rng.choice(CANDIDATES, n_poses, replace=False)]
    held_out = _in_limits(rng, HELD_OUT)
    # A still vehicle, and no injected faults (a calibration session is before the dive).
    still = cfg.with_overrides({"drift": {"profile": "none"}}).model_copy(
        update={"faults": FaultsConfig()}
    )
    noise = noise_mm * 1e-3
    with SubseaWorld(still, seed, true_frame_errors=eps_true) as w:
        T_base_world = np.linalg.inv(w.true_T_world_base())

        def measure(q_set: np.ndarray, noisy: bool) -> tuple[np.ndarray, np.ndarray]:
            q_enc, T = [], []
            for q in q_set:
                w.arm.set_q(q)
                q_enc.append(np.mean([w.read_joints() for _ in range(ENCODER_SAMPLES)], axis=0))
                T_m = T_base_world @ w.true_T_world_flange()
                if noisy:
                    T_m[:3, 3] += rng.normal(0.0, noise, 3)
                    if measure_pose:
                        dR = Rotation.from_rotvec(rng.normal(0.0, noise, 3)).as_matrix()
                        T_m[:3, :3] = dR @ T_m[:3, :3]
                T.append(T_m)
            return np.array(q_enc), np.array(T)

        q_meas, T_meas = measure(chosen, noisy=True)
        q_held, T_held = measure(held_out, noisy=False)
    result = identify(q_meas, T_meas if measure_pose else T_meas[:, :3, 3], w.robot)
    nominal = CalibratedModel(w.robot, np.zeros((N_FRAMES, 6)))

    def rms_max(model: CalibratedModel) -> tuple[float, float, float]:
        T = model.fk(q_held)
        d = np.linalg.norm(T[:, :3, 3] - T_held[:, :3, 3], axis=1)
        rot = Rotation.from_matrix(T_held[:, :3, :3] @ np.swapaxes(T[:, :3, :3], -1, -2))
        a = rot.magnitude()
        return (1e3 * float(np.sqrt(np.mean(d**2))), 1e3 * float(d.max()),
                1e3 * float(np.sqrt(np.mean(a**2))))  # fmt: skip

    before, before_max, rot_before = rms_max(nominal)
    after, after_max, rot_after = rms_max(result.model)
    # The independent errors absorb the eliminated ones, so the truth to compare them with is
    # the true arm's equivalent: identified from its exact kinematics at many poses.
    truth_q = candidates[:200]
    T_exact = fk_with_errors(truth_q, eps_true, w.robot)
    equivalent = identify(truth_q, T_exact if measure_pose else T_exact[:, :3, 3], w.robot)
    keep = [ERROR_LABELS.index(name) for name in result.names]
    err = 1e3 * (result.model.eps.reshape(-1)[keep] - equivalent.model.eps.reshape(-1)[keep])

    def o1(q: np.ndarray) -> float:
        J = identification_jacobian(q, full_pose=measure_pose)
        return observability_o1(J.reshape(-1, len(ERROR_LABELS))[:, keep], len(q))

    report = {
        "command": "calibrate",
        "method": "tracker",
        "measure": "pose" if measure_pose else "position",
        "env": cfg.id,
        "seed": int(seed),
        "poses": int(n_poses),
        "noise_mm": float(noise_mm),
        "n_params": result.n_params,
        "condition_number": result.condition_number,
        "observability_o1": result.observability,
        "observability_o1_random_poses": o1(random_pick),
        "rms_before_mm": before,
        "max_before_mm": before_max,
        "rms_after_mm": after,
        "max_after_mm": after_max,
        "rot_rms_before_mrad": rot_before,
        "rot_rms_after_mrad": rot_after,
        "held_out_poses": HELD_OUT,
        "residual_rms_mm": 1e3 * result.residual_rms,
        "param_err_rms": float(np.sqrt(np.mean(err**2))),
        "param_err_units": "mm and mrad, against the true arm's equivalent independent errors",
        "iterations": result.iterations,
    }
    return result, report


MIN_CORNERS = 12
"""ChArUco corners a view needs for its board pose to count as a measurement."""


def run_camera_session(
    cfg: EnvConfig, seed: int, n_poses: int, calib
) -> tuple[Identification, dict]:
    """Calibrate the simulated arm with its own wrist camera (Zhuang and Roth's camera-aided
    procedure): the left camera views the ChArUco board bolted to the ROV at its design mount,
    and the board's pose in the camera (PnP with the calibrated intrinsics) puts the camera
    centre in the base frame. That point is off the joint-6 axis, so 27 errors are identified,
    with the design camera mount as the measured point (its error goes into them too).

    Args:
        cfg: The environment (the vehicle is held still for the session).
        seed: Seeds the poses and the image noise (and the true errors, see
            ``run_tracker_session``).
        n_poses: Board views to measure (the view planner's, chosen to see the board).
        calib: The calibrated rig (``StereoCalibration``): intrinsics and distortion.

    Returns:
        The identification and the JSON-ready report (as ``run_tracker_session``'s; held-out
        poses are judged at the camera centre).
    """
    import cv2

    from ta40_task.sim.calibration_site import (
        CalibrationSettings,
        capture_views,
        plan_views,
    )
    from ta40_task.sim.world import SubseaWorld

    rng = np.random.default_rng(seed)
    eps_true = _session_errors(cfg, rng)
    settings = CalibrationSettings()
    spec = settings.spec
    T_base_face = settings.mount.T_base_face(cfg)
    T_base_board = T_base_face @ spec.T_face_board
    point = np.asarray(cfg.cameras.T_flange_left.T)[:3, 3]  # the design mount
    # A still vehicle, and no injected faults (a calibration session is before the dive).
    still = cfg.with_overrides({"drift": {"profile": "none"}}).model_copy(
        update={"faults": FaultsConfig()}
    )
    held_out = _in_limits(rng, HELD_OUT)
    with SubseaWorld(still, seed, true_frame_errors=eps_true) as w:
        board = w.add_textured_plate(settings.mount.texture(spec), spec.size_m,
                                     w.true_T_world_base() @ T_base_face)  # fmt: skip
        qs = plan_views(still, w.robot, w.read_joints(), n_poses, rng, spec=spec,
                        mount=settings.mount, params=settings.plan)  # fmt: skip
        captures = capture_views(w, board, T_base_face, qs, spec, water=True)
        T_base_world = np.linalg.inv(w.true_T_world_base())
        q_held, p_held = [], []
        for q in held_out:
            w.arm.set_q(q)
            q_held.append(np.mean([w.read_joints() for _ in range(ENCODER_SAMPLES)], axis=0))
            p_held.append((T_base_world @ w.true_T_world_cameras()[0])[:3, 3])
    q_meas, p_meas = [], []
    for cap in captures:
        det = cap.left
        if det.ids.size < MIN_CORNERS:
            continue
        ok, rvec, tvec = cv2.solvePnP(
            spec.object_points(det.ids), det.corners_px.astype(np.float64), calib.left.K,
            calib.dist_left, flags=cv2.SOLVEPNP_ITERATIVE,
        )  # fmt: skip
        if not ok:
            continue
        R, _ = cv2.Rodrigues(rvec)
        # Camera centre in the board frame, then in the base frame.
        centre_board = -R.T @ tvec.reshape(3)
        q_meas.append(cap.q_rad)
        p_meas.append((T_base_board @ np.append(centre_board, 1.0))[:3])
    q_meas, p_meas = np.array(q_meas), np.array(p_meas)
    result = identify(q_meas, p_meas, w.robot, point_m=point)
    q_held, p_held = np.array(q_held), np.array(p_held)

    def rms_max(eps: np.ndarray) -> tuple[float, float]:
        T = fk_with_errors(q_held, eps, w.robot)
        d = np.linalg.norm(T[:, :3, :3] @ point + T[:, :3, 3] - p_held, axis=1)
        return 1e3 * float(np.sqrt(np.mean(d**2))), 1e3 * float(d.max())

    before, before_max = rms_max(np.zeros((N_FRAMES, 6)))
    after, after_max = rms_max(result.model.eps)
    report = {
        "command": "calibrate",
        "method": "camera",
        "env": cfg.id,
        "seed": int(seed),
        "poses": int(n_poses),
        "poses_used": len(q_meas),
        "n_params": result.n_params,
        "condition_number": result.condition_number,
        "observability_o1": result.observability,
        "rms_before_mm": before,
        "max_before_mm": before_max,
        "rms_after_mm": after,
        "max_after_mm": after_max,
        "held_out_poses": HELD_OUT,
        "residual_rms_mm": 1e3 * result.residual_rms,
        "iterations": result.iterations,
    }
    return result, report
