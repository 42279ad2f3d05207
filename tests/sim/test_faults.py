"""Injected faults in the simulator: each fault's effect within its window (and not outside it), and
the schedule the world reports (the schema, the seeded schedule and the image health checks in
``tests/unit/test_fault_config.py``)."""

from __future__ import annotations

import hashlib
import math

import numpy as np
import pytest

from ta40_task.config import load_env
from ta40_task.faults import FaultKind
from ta40_task.sim.world import SubseaWorld
from ta40_task.vision.image_health import image_health

ENV = load_env("subsea_panel")
FAULTS_ENV = load_env("subsea_panel_faults")


def faulty(**faults) -> object:
    """The reference site with the given faults."""
    return ENV.with_overrides({"faults": faults})


def run_until(world: SubseaWorld, t_s: float) -> None:
    """Step the world to just past ``t_s``."""
    n = math.ceil((t_s - world.time_s) / world.dt_s)
    if n > 0:
        world.step(n)


def test_the_world_reports_the_same_schedule_for_the_same_seed():
    with SubseaWorld(FAULTS_ENV, seed=3) as w:
        first = w.true_fault_log()
    with SubseaWorld(FAULTS_ENV, seed=3) as w:
        assert w.true_fault_log() == first
    assert [e["kind"] for e in first] == [k.value for k in FaultKind]
    with SubseaWorld(ENV, seed=3) as w:
        assert w.true_fault_log() == []


# --- the faults in the simulator -------------------------------------------------------------


def test_camera_blackout_gives_black_frames_in_its_window_only():
    cfg = faulty(camera_blackout={"start_s": 0.2, "duration_s": 0.3, "cameras": "right"})
    with SubseaWorld(cfg, seed=1) as w:
        before = w.capture_stereo()
        run_until(w, 0.3)
        during = w.capture_stereo()
        run_until(w, 0.6)
        after = w.capture_stereo()
    assert not np.any(during.right.rgb) and image_health(during.right.rgb).black
    for img in (before.left, before.right, during.left, after.left, after.right):
        assert not image_health(img.rgb).black


def test_frozen_frame_repeats_the_last_frame_while_the_arm_moves():
    cfg = faulty(frozen_frame={"start_s": 0.2, "duration_s": 0.4, "cameras": "left"})
    with SubseaWorld(cfg, seed=2) as w:
        w.command_joints(w.q_survey + np.radians([8.0, 0, 0, 0, 0, 8.0]))
        run_until(w, 0.1)
        last = w.capture_stereo()
        q_last = w.true_q()
        run_until(w, 0.3)
        frozen = w.capture_stereo()
        run_until(w, 0.5)
        still_frozen = w.capture_left()
        q_frozen = w.true_q()
        run_until(w, 0.7)
        live = w.capture_left()
    assert np.abs(q_frozen - q_last).max() > math.radians(2.0)  # the arm moved
    np.testing.assert_array_equal(frozen.left.rgb, last.left.rgb)
    np.testing.assert_array_equal(still_frozen.rgb, last.left.rgb)
    assert image_health(frozen.left.rgb, last.left.rgb).frozen
    assert not image_health(frozen.right.rgb, last.right.rgb).frozen  # the right one is live
    assert not image_health(live.rgb, still_frozen.rgb).frozen


def test_occlusion_covers_part_of_the_view_in_its_window_only():
    cfg = faulty(occlusion={"start_s": 0.2, "duration_s": 1.0, "coverage": 0.3})
    frames = []
    for config in (ENV, cfg):
        with SubseaWorld(config, seed=4) as w:
            shots = [w.capture_stereo()]
            run_until(w, 0.7)
            shots.append(w.capture_stereo())
            run_until(w, 1.3)
            shots.append(w.capture_stereo())
            frames.append(shots)
    clean, occluded = frames
    for k in (0, 2):  # before and after the window: bit for bit the clean images
        np.testing.assert_array_equal(occluded[k].left.rgb, clean[k].left.rgb)
        np.testing.assert_array_equal(occluded[k].right.rgb, clean[k].right.rgb)
    for side in ("left", "right"):
        diff = np.abs(
            getattr(occluded[1], side).rgb.astype(int) - getattr(clean[1], side).rgb.astype(int)
        ).max(axis=-1)
        covered = float(np.mean(diff > 10))
        assert 0.1 < covered < 0.45, (side, covered)


def test_lamp_failure_darkens_the_images_and_moves_the_shadows():
    cfg = faulty(lamp_failure={"start_s": 0.2, "duration_s": 0.3, "side": "port"})
    with SubseaWorld(cfg, seed=5) as w:
        before = w.capture_stereo()
        dry_before = w.capture_left(water=False)
        run_until(w, 0.3)
        during = w.capture_stereo()
        dry_during = w.capture_left(water=False)
        run_until(w, 0.6)
        after = w.capture_stereo()
    # Without the water model, the image loses the failed lamps' share of the light: half.
    assert dry_during.rgb.mean() == pytest.approx(0.5 * dry_before.rgb.mean(), rel=0.02)

    def grey(img) -> np.ndarray:
        return img.rgb.astype(float).mean(axis=-1)

    def left_right_ratio(img) -> float:
        g = grey(img)
        w = g.shape[1]
        return float(g[:, : w // 3].mean() / g[:, -w // 3 :].mean())

    for side in ("left", "right"):
        b, d, a = (getattr(f, side) for f in (before, during, after))
        assert grey(d).mean() < 0.8 * grey(b).mean()
        assert grey(a).mean() == pytest.approx(grey(b).mean(), rel=0.05)
        # Only the starboard lamps are left: the port side of the view darkens most.
        assert left_right_ratio(d) < left_right_ratio(b) - 0.05


def test_gusts_move_the_base_in_their_pulses_only():
    gusts = {"start_s": 0.3, "duration_s": 1.0, "rate_per_min": 240.0, "amplitude_mm": 50.0,
             "gust_duration_s": 0.5}  # fmt: skip
    # Without the site's own drift and docking offset the docked frame is the level nominal one.
    still = ENV.with_overrides({"drift": {"profile": "none"}})
    trajectories = []
    for config in (still, still.with_overrides({"faults": {"gusts": gusts}})):
        with SubseaWorld(config, seed=6) as w:
            for _ in range(48):
                w.step(10)
            trajectories.append(w.true_base_trajectory())
            log = w.true_fault_log()
    (t, T_clean), (t2, T_gust) = trajectories
    np.testing.assert_array_equal(t, t2)
    pulses = [(g["t0_s"], g["t0_s"] + 0.5) for g in log[0]["gusts"]] if log else []
    assert pulses and all(0.3 <= t0 < 1.3 for t0, _ in pulses)
    in_pulse = np.zeros(t.shape, bool)
    for t0, t1 in pulses:
        in_pulse |= (t >= t0) & (t < t1)
    shift = np.linalg.norm(T_gust[:, :3, 3] - T_clean[:, :3, 3], axis=-1)
    assert shift[~in_pulse].max() < 1e-9
    assert shift[in_pulse].max() > 0.02
    # Horizontal in the docked frame: no heave.
    assert np.abs(T_gust[:, 2, 3] - T_clean[:, 2, 3]).max() < 1e-9


def test_servo_degradation_makes_its_joint_lag_its_command():
    cfg = faulty(servo_degradation={"start_s": 0.0, "duration_s": 1.0, "joint": 2,
                                    "gain_factor": 0.2})  # fmt: skip
    lag = {}
    for name, config in (("healthy", ENV), ("degraded", cfg)):
        with SubseaWorld(config, seed=7) as w:
            goal = w.q_survey + np.radians([5.0, 10.0, 0, 0, 0, 0])
            w.command_joints(goal)
            run_until(w, 0.8)
            in_window = np.abs(w.true_q() - goal)
            run_until(w, 3.0)
            lag[name] = (in_window, np.abs(w.true_q() - goal))
    healthy, degraded = lag["healthy"], lag["degraded"]
    assert healthy[0][1] < math.radians(1.0)
    assert degraded[0][1] > math.radians(5.0)  # joint 2 lags in the window
    assert degraded[0][0] < math.radians(1.0)  # joint 1 does not
    assert degraded[1][1] < math.radians(0.5)  # and it catches up after the window


def test_encoder_jump_offsets_its_joint_in_the_window_only():
    cfg = faulty(encoder_glitch={"start_s": 0.2, "duration_s": 0.3, "joint": 3, "mode": "jump",
                                 "jump_rad": 0.05})  # fmt: skip
    with SubseaWorld(cfg, seed=8) as w:
        errors = []
        for t in (0.1, 0.3, 0.6):
            run_until(w, t)
            errors.append(w.read_joints() - w.true_q())
    before, during, after = (np.abs(e) for e in errors)
    assert during[2] == pytest.approx(0.05, abs=1e-3)
    assert np.delete(during, 2).max() < 1e-3
    assert before.max() < 1e-3 and after.max() < 1e-3


def test_encoder_stick_holds_the_last_reading_while_the_joint_moves():
    cfg = faulty(encoder_glitch={"start_s": 0.2, "duration_s": 0.4, "joint": 1, "mode": "stick"})
    with SubseaWorld(cfg, seed=9) as w:
        w.command_joints(w.q_survey + np.radians([10.0, 0, 0, 0, 0, 0]))
        run_until(w, 0.15)
        last = w.read_joints()
        readings, truths = [], []
        for t in (0.3, 0.4, 0.5):
            run_until(w, t)
            readings.append(w.read_joints())
            truths.append(w.true_q())
        run_until(w, 0.7)
        after = w.read_joints() - w.true_q()
    assert all(r[0] == last[0] for r in readings)
    assert truths[-1][0] - last[0] > math.radians(2.0)  # the joint moved on
    assert np.abs(readings[-1][1:] - truths[-1][1:]).max() < 1e-3  # the others read true
    assert np.abs(after).max() < 1e-3


def test_mount_shift_moves_the_cameras_on_the_flange_for_good():
    cfg = faulty(mount_shift={"start_s": 0.2, "shift_mm": 3.0, "rotation_deg": 0.3})
    with SubseaWorld(cfg, seed=10) as w:

        def cameras_on_flange() -> tuple[np.ndarray, np.ndarray]:
            T_flange_world = np.linalg.inv(w.true_T_world_flange())
            T_world_left, T_world_right = w.true_T_world_cameras()
            return T_flange_world @ T_world_left, T_flange_world @ T_world_right

        before_left, before_right = cameras_on_flange()
        run_until(w, 0.3)
        after_left, after_right = cameras_on_flange()
        run_until(w, 1.0)
        later_left, _ = cameras_on_flange()
        rig = w.rig
    np.testing.assert_allclose(before_left, rig.T_flange_left, atol=1e-9)
    shift_mm = 1e3 * np.linalg.norm(after_left[:3, 3] - before_left[:3, 3])
    R = before_left[:3, :3].T @ after_left[:3, :3]
    angle_deg = math.degrees(math.acos(np.clip((np.trace(R) - 1) / 2, -1, 1)))
    # The rotation about the camera also moves the right camera; the left one moves 3 mm.
    assert shift_mm == pytest.approx(3.0, abs=1e-6)
    assert angle_deg == pytest.approx(0.3, abs=1e-6)
    # The rig moves as one body: the stereo extrinsics still hold.
    np.testing.assert_allclose(
        np.linalg.inv(after_left) @ after_right, np.linalg.inv(before_left) @ before_right,
        atol=1e-12,
    )  # fmt: skip
    np.testing.assert_allclose(later_left, after_left, atol=1e-12)  # a step, permanent


def test_faults_outside_their_windows_change_nothing():
    late = {kind.value: {"start_s": 1000.0} for kind in FaultKind}
    late["occlusion"]["duration_s"] = 1.0
    digests = []
    for config in (ENV, faulty(**late)):
        with SubseaWorld(config, seed=11) as w:
            w.command_joints(w.q_survey + np.radians([3.0, -3.0, 3.0, 5.0, -5.0, 10.0]))
            w.step(120)
            frame = w.capture_stereo()
            h = hashlib.sha256()
            arrays = (frame.left.rgb, frame.right.rgb, w.capture_left().rgb, w.read_joints())
            arrays += (w.true_base_trajectory()[1], *w.true_T_world_cameras(), w.true_q())
            for a in arrays:
                h.update(np.ascontiguousarray(a).tobytes())
            digests.append(h.hexdigest())
    assert digests[0] == digests[1]
