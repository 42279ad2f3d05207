"""The simulated work site: lifetime, determinism, servos, encoders, drift, and task scoring (the
servo's and the interfaces' pure models in ``tests/unit/test_sim_models.py``)."""

from __future__ import annotations

import math
import multiprocessing as mp

import numpy as np
import pytest
from sim_oracle import T_iface_tool, line, move_to

from ta40_task.config import load_env
from ta40_task.kinematics.se3 import offset_to_transform, transform_to_offset
from ta40_task.panel.interfaces import HotStabSpec, ToolKind, ValveClass4Spec
from ta40_task.sim.world import SimulationError, SubseaWorld

ENV = load_env("subsea_panel")
DOCKED = load_env("subsea_panel_docked")


@pytest.fixture
def world():
    w = SubseaWorld(ENV, seed=5)
    try:
        yield w
    finally:
        w.close()


def test_close_is_idempotent_and_use_after_close_fails():
    w = SubseaWorld(ENV, seed=0)
    w.close()
    w.close()
    with pytest.raises(SimulationError, match="closed"):
        w.step()


def test_several_worlds_in_one_process_are_independent():
    with SubseaWorld(ENV, seed=1) as a, SubseaWorld(ENV, seed=1) as b:
        a.command_joints(a.q_survey + 0.1)
        a.step(120)
        b.step(120)
        assert np.abs(a.true_q() - b.true_q()).max() > 0.05
        assert a.client.id != b.client.id


def _episode_digest(seed: int) -> tuple:
    with SubseaWorld(ENV, seed=seed) as w:
        w.command_joints(w.q_survey + np.radians([5, -5, 5, 10, -10, 20]))
        w.step(240)
        frame = w.capture_stereo()
        return (w.true_docking_offset.tolist(), w.true_T_world_base().tolist(),
                w.read_joints().tolist(), int(frame.left.rgb.astype(np.int64).sum()))  # fmt: skip


def test_world_in_a_spawned_worker_process_matches_this_one():
    ctx = mp.get_context("spawn")
    with ctx.Pool(1) as pool:
        remote = pool.apply(_episode_digest, (9,))
    assert remote == _episode_digest(9)


def test_same_seed_same_episode_different_seed_different():
    assert _episode_digest(3) == _episode_digest(3)
    assert _episode_digest(3) != _episode_digest(4)


def test_docking_offset_stays_in_the_envelope():
    half = np.array([0.15, 0.15, 0.15, math.radians(2), math.radians(2), math.radians(5)])
    for seed in range(20):
        with SubseaWorld(DOCKED, seed=seed) as w:
            assert np.all(np.abs(w.true_docking_offset) <= half + 1e-12)


def test_servo_respects_speed_and_acceleration_limits_and_lags(world):
    robot = world.robot
    goal = np.clip(
        world.q_survey + np.radians([30, -25, 30, 60, -50, 90]), robot.q_min, robot.q_max
    )
    world.command_joints(goal)
    q_prev = world.true_q()
    qd_prev = np.zeros(6)
    lag = 0.0
    dt = world.dt_s
    for _ in range(int(2.0 / dt)):
        world.step()
        q = world.true_q()
        qd = (q - q_prev) / dt
        assert np.all(np.abs(qd) <= np.array(robot.qd_max_rad_s) * 1.05 + 1e-3)
        qdd = (qd - qd_prev) / dt
        assert np.all(np.abs(qdd) <= np.array(robot.qdd_max_rad_s2) * 1.5 + 0.5)
        lag = max(lag, float(np.abs(world._servo.q_ref - q).max()))
        q_prev, qd_prev = q, qd
    assert lag > 1e-4  # the PD servo trails its reference: hydraulic tracking lag
    world.step(int(8.0 / dt))
    assert np.abs(world.true_q() - goal).max() < math.radians(0.1)


def test_a_steps_worth_of_base_poses_has_the_bits_of_one_pose_at_a_time(world):
    """The stepping loop's batch of PyBullet base poses equals each pose converted alone, and
    a body put at one lands with its URDF base frame on the pose asked for."""
    from ta40_task.sim.bullet import BASE_LINK_INDEX, matrix_to_pose

    c = world.client
    rng = np.random.default_rng(3)
    T = world.true_T_world_base() @ np.array(
        [offset_to_transform(rng.normal(0.0, [0.05] * 3 + [0.1] * 3)) for _ in range(24)]
    )
    for body in (world.arm.body, world.rov_body):
        batch = c.base_poses(body, T)
        T_link_com = c._base_com_offsets[body]
        assert batch == [matrix_to_pose(T_k @ T_link_com) for T_k in T]
        c.reset_base_pose(body, batch[7])
        np.testing.assert_allclose(c.link_pose(body, BASE_LINK_INDEX), T[7], atol=1e-9)
    with pytest.raises(ValueError, match=r"\(n, 4, 4\)"):
        c.base_poses(world.arm.body, T[0])
    bad = T.copy()
    bad[3, 0, 3] = np.nan
    with pytest.raises(ValueError, match="finite"):
        c.base_poses(world.arm.body, bad)


def test_the_adapter_records_what_it_draws_with_the_colours_pybullet_draws(world):
    """Every body the world built through the adapter has its drawn geometry recorded, in the
    colour PyBullet has for that link; the rest draw nothing but a hidden speck (the floor,
    composited, and the solids a receptacle's mesh is drawn for)."""
    import pybullet

    from ta40_task.sim.bullet import BASE_LINK_INDEX

    c = world.client
    parts = c.drawn_parts()
    bodies = {p.body for p in parts}
    for body in {*world.site_bodies, world.rov_body, world.floor_body} - bodies:
        for v in pybullet.getVisualShapeData(body, physicsClientId=c.id):
            assert v[2] == pybullet.GEOM_BOX and max(v[3]) <= 2e-4, (body, v)
    assert world.rov_body in bodies and world.panel_body in bodies
    assert world.floor_body not in bodies and world.arm.body not in bodies
    for p in parts:
        assert bool(p.solids) != (p.mesh is not None)
        colours = {tuple(v[7]) for v in pybullet.getVisualShapeData(p.body, physicsClientId=c.id)
                   if v[1] == p.link}  # fmt: skip
        assert len(colours) == 1
        np.testing.assert_allclose(colours.pop(), p.rgba, atol=1e-6)
    receptacles = [p for p in parts if p.mesh is not None]
    assert len(receptacles) == len(world.interfaces)  # one drawn mesh each, its solids collide
    (rov,) = [p for p in parts if p.body == world.rov_body]
    assert rov.link == BASE_LINK_INDEX and len(rov.solids) == 1
    paddles = [p for p in parts if p.body == world.interfaces.get("V-101", {}).get("paddle")]
    assert [p.link for p in paddles] == [0]


def test_encoders_are_noisy_and_quantised(world):
    res = ENV.arm.encoder_resolution_rad
    readings = np.array([world.read_joints() for _ in range(400)])
    np.testing.assert_allclose(readings / res, np.round(readings / res), atol=1e-6)
    err = readings - world.true_q()
    assert 0.5 * ENV.arm.encoder_noise_rad < err.std() < 2.0 * ENV.arm.encoder_noise_rad


@pytest.mark.parametrize("env, moves", [("subsea_panel", True), ("subsea_panel_docked", False)])
def test_base_motion_follows_the_drift_profile(env, moves):
    cfg = load_env(env)
    with SubseaWorld(cfg, seed=2) as w:
        w.step(int(5.0 / w.dt_s))
        t, T = w.true_base_trajectory()
        assert len(t) == len(T) == int(5.0 / w.dt_s) + 1
        rel = transform_to_offset(np.linalg.inv(T[0]) @ T)
        spread = np.abs(rel[:, :3]).max()
        assert (spread > 1e-4) == moves
        # The base never leaves the docking envelope by more than the drift allows.
        dock = transform_to_offset(np.linalg.inv(w.T_world_dock) @ T[-1])
        assert np.all(np.abs(dock[:3]) < 0.15 + 0.08)


def test_base_moves_smoothly_from_the_first_step():
    # The drift starts from its stationary state at t = 0, not from zero: no jump at step 1.
    with SubseaWorld(ENV, seed=4) as w:
        w.step(240)
        _, T = w.true_base_trajectory()
        steps = np.linalg.norm(np.diff(T[:, :3, 3], axis=0), axis=1)
        assert steps.max() < 1e-4  # m per 1/240 s: under 24 mm/s
        assert np.linalg.norm(transform_to_offset(np.linalg.inv(w.T_world_dock) @ T[0])[:3]) > 0


def test_no_drift_profile_puts_the_base_at_the_nominal_dock():
    cfg = ENV.with_overrides({"drift": {"profile": "none"}})
    with SubseaWorld(cfg, seed=3) as w:
        w.step(100)
        np.testing.assert_allclose(w.true_T_world_base(), w.T_world_dock, atol=1e-12)


@pytest.mark.parametrize("env", [ENV, DOCKED], ids=["station_keeping", "docked"])
def test_oracle_inserts_the_hot_stab(env):
    with SubseaWorld(env, seed=3, tool=ToolKind.HOT_STAB) as w:
        move_to(w, "HS-1", T_iface_tool(z=0.06))
        line(w, "HS-1", lambda s: T_iface_tool(z=0.06 - s * (0.06 + 0.097)), 10.0)
        out = w.hot_stab_outcome("HS-1")
    assert out.success and out.seated and not out.damaged, out
    assert out.depth_fraction >= 0.95
    assert out.lateral_error_m < HotStabSpec().radial_clearance_m
    assert out.max_force_n < ENV.site.damage_force_n


def _contact_wrench_one_at_a_time(client, body, links, T_world_point) -> np.ndarray:
    """The wrench summed one contact at a time (the form ``contact_wrench`` must equal)."""
    import pybullet

    R, o = T_world_point[:3, :3], T_world_point[:3, 3]
    f_sum, m_sum = np.zeros(3), np.zeros(3)
    for pt in pybullet.getContactPoints(bodyA=body, physicsClientId=client.id):
        if pt[3] in set(links):
            f = pt[9] * np.asarray(pt[7]) + pt[10] * np.asarray(pt[11]) + pt[12] * np.asarray(
                pt[13])  # fmt: skip
            f_sum += f
            m_sum += np.cross(np.asarray(pt[5]) - o, f)
    return np.concatenate([R.T @ f_sum, R.T @ m_sum])


def test_the_tool_wrench_gives_the_bits_of_one_contact_at_a_time():
    """Pressed on the bore's bottom (dozens of contacts), and in free water (none)."""
    with SubseaWorld(DOCKED, seed=3, tool=ToolKind.HOT_STAB) as w:
        c, body, links = w._client, w.arm.body, w._tool_links
        seen = 0
        move_to(w, "HS-1", T_iface_tool(z=0.06))
        x, z = 0.0, 0.06
        # Free water, in the bore, pushed on its wall, on the bottom, pressed on it.
        for x_to, z_to in ((0.0, 0.06), (0.0, -0.05), (0.004, -0.05), (0.0, -0.105), (0.0, -0.12)):
            line(w, "HS-1", lambda s, x=x, z=z, x_to=x_to, z_to=z_to: T_iface_tool(
                x=x + s * (x_to - x), z=z + s * (z_to - z)), 1.0, 0.2)  # fmt: skip
            x, z = x_to, z_to
            T = w.true_T_world_tool()
            got = c.contact_wrench(body, links, T)
            assert np.array_equal(got, _contact_wrench_one_at_a_time(c, body, links, T))
            seen += bool(np.any(got))
        assert seen >= 3  # it was tried with contacts


def test_stab_outside_the_funnel_capture_collides_and_fails():
    with SubseaWorld(ENV, seed=3, tool=ToolKind.HOT_STAB) as w:
        move_to(w, "HS-1", T_iface_tool(x=0.015, z=0.06))
        line(w, "HS-1", lambda s: T_iface_tool(x=0.015, z=0.06 - s * (0.06 + 0.097)), 10.0)
        out = w.hot_stab_outcome("HS-1")
    # Outside the capture the stab lands on the face ring; the tool's float lets the arm force
    # it over the funnel's edge only at a force above the damage threshold.
    assert not out.success
    assert out.damaged and out.max_force_n > ENV.site.damage_force_n


def test_stab_past_the_mouth_beside_the_receptacle_is_not_seated():
    with SubseaWorld(DOCKED, seed=3, tool=ToolKind.HOT_STAB) as w:
        move_to(w, "HS-1", T_iface_tool(y=0.15, z=0.06))
        line(w, "HS-1", lambda s: T_iface_tool(y=0.15, z=0.06 - s * 0.16), 5.0)
        out = w.hot_stab_outcome("HS-1")
    assert out.depth_fraction > 0.95 and not out.damaged
    assert not out.seated and not out.success


def test_tool_float_yields_to_a_guide_and_recentres_when_free():
    # 6 mm off the axis, inside the funnel's capture: the float gives way and the stab seats.
    with SubseaWorld(DOCKED, seed=3, tool=ToolKind.HOT_STAB) as w:
        move_to(w, "HS-1", T_iface_tool(x=0.006, z=0.06))
        line(w, "HS-1", lambda s: T_iface_tool(x=0.006, z=0.06 - s * (0.06 + 0.097)), 6.0)
        out = w.hot_stab_outcome("HS-1")
        deflection = w.true_compliance_deflection()
        assert out.seated and not out.damaged, out
        assert deflection[:2] == pytest.approx([-0.006, 0.0], abs=0.002)  # took up the offset
        line(w, "HS-1", lambda s: T_iface_tool(x=0.006, z=-0.097 + s * 0.25), 4.0)
        free = w.true_compliance_deflection()
        np.testing.assert_allclose(free[:3], 0.0, atol=5e-4)  # metres
        np.testing.assert_allclose(free[3:], 0.0, atol=3e-3)  # radians: the tool's weight


def _turn_valve(slot_deg: float):
    spec = ValveClass4Spec()
    seat = -(spec.bucket_depth_m + spec.paddle_height_m) + 0.003
    a0 = math.radians(slot_deg)
    with SubseaWorld(ENV, seed=3, tool=ToolKind.TORQUE_TOOL) as w:
        move_to(w, "V-101", T_iface_tool(z=0.05, turn_rad=a0))
        line(w, "V-101", lambda s: T_iface_tool(z=0.05 + s * (seat - 0.05), turn_rad=a0), 8.0)
        line(w, "V-101", lambda s: T_iface_tool(z=seat, turn_rad=a0 + s * math.pi / 2), 12.0)
        return w.valve_outcome("V-101", math.pi / 2)


def test_oracle_turns_the_valve():
    out = _turn_valve(0.0)
    assert out.success, out
    assert math.degrees(out.angle_rad) >= 0.85 * 90.0
    assert not out.damaged


def test_torque_tool_outside_the_engage_tolerance_cannot_seat():
    out = _turn_valve(10.0)
    # It lands on the paddle; the tool's float takes up the push, and the paddle does not turn.
    assert not out.success
    assert abs(out.angle_rad) < 0.1 * out.commanded_rad


def test_velocity_control_tracks_and_brakes_at_the_limits(world):
    robot = world.robot
    qd = np.zeros(6)
    qd[0] = 0.2
    world.command_velocities(qd)
    world.step(int(1.0 / world.dt_s))
    q_a = world.true_q()
    world.step(int(0.5 / world.dt_s))
    rate = (world.true_q()[0] - q_a[0]) / 0.5
    assert rate == pytest.approx(0.2, rel=0.05)
    qd[0] = 5.0  # above the speed limit: clipped, then stops at the joint limit
    world.command_velocities(qd)
    world.step(int(8.0 / world.dt_s))
    assert world.true_q()[0] == pytest.approx(robot.q_max[0], abs=0.01)
    with pytest.raises(SimulationError, match="qd"):
        world.command_velocities(np.zeros(5))


def test_true_geometry_with_generalized_errors():
    from ta40_task.kinematics import fk
    from ta40_task.kinematics.gec import error_transform

    rng = np.random.default_rng(8)
    eps = np.hstack([rng.uniform(-2e-3, 2e-3, (7, 3)), rng.uniform(-2e-3, 2e-3, (7, 3))])
    with SubseaWorld(DOCKED, seed=1, true_frame_errors=eps) as w:
        E = error_transform(eps)
        for _ in range(5):
            q = rng.uniform(w.robot.q_min, w.robot.q_max)
            w.arm.set_q(q)
            T = E[0]
            for i in range(6):
                A = fk_frames_step(w.robot, q, i)
                T = T @ A @ E[i + 1]
            T_true = np.linalg.inv(w.true_T_world_base()) @ w.true_T_world_flange()
            np.testing.assert_allclose(T_true, T, atol=1e-9)
            nominal = fk(q, w.robot)
            assert np.linalg.norm(T_true[:3, 3] - nominal[:3, 3]) > 1e-3  # mm-level differences


def fk_frames_step(robot, q, i):
    """DH transform A_{i+1}(q_{i+1}) on its own."""
    from ta40_task.kinematics import fk_frames

    frames = fk_frames(q, robot)
    return np.linalg.inv(frames[i]) @ frames[i + 1]
