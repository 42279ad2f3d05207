"""Benchmarks that print JSON: speed and accuracy figures, never asserted in tests."""

from __future__ import annotations

import dataclasses
import platform
import time
from collections.abc import Callable
from importlib.metadata import PackageNotFoundError, version

import numpy as np

from ta40_task.kinematics import TA40, RobotDescription, fk, ik, ik_all, pose_error

SOLVED_POS_M = 1e-4
"""A numerical IK answer counts as solved within 0.1 mm ..."""
SOLVED_ROT_RAD = 1e-3
"""... and 1 mrad of the target."""


def package_versions(*names: str) -> dict[str, str]:
    """Installed versions of the named distributions, plus Python's."""
    out = {"python": platform.python_version()}
    for name in names:
        try:
            out[name] = version(name)
        except PackageNotFoundError:
            out[name] = "not installed"
    return out


def _median_time(fn: Callable[[], object], repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


@dataclasses.dataclass(frozen=True)
class PyBulletIKSetting:
    """One way of calling ``calculateInverseKinematics``; ``None`` keeps PyBullet's default."""

    name: str
    max_iterations: int | None = None
    residual_threshold: float | None = None


PYBULLET_DEFAULT = PyBulletIKSetting("default")
PYBULLET_TUNED = PyBulletIKSetting("tuned", max_iterations=1000, residual_threshold=1e-12)


def _bench_pybullet(
    T: np.ndarray, q_seed: np.ndarray, setting: PyBulletIKSetting, robot: RobotDescription
) -> dict[str, float]:
    from ta40_task.sim.bullet import BulletClient, TA40Arm

    solved = 0
    elapsed = 0.0
    kw = {
        "max_iterations": setting.max_iterations,
        "residual_threshold": setting.residual_threshold,
    }
    with BulletClient() as client:
        arm = TA40Arm(client, robot)
        for T_i in T:
            arm.set_q(q_seed)  # every call starts from the same seed
            t0 = time.perf_counter()
            q = arm.flange_ik(T_i, **kw)
            elapsed += time.perf_counter() - t0
            pos, rot = pose_error(fk(q, robot), T_i)
            solved += bool(pos <= SOLVED_POS_M and rot <= SOLVED_ROT_RAD)
    return {"per_s": len(T) / elapsed, "solved_fraction": solved / len(T)}


def bench_ik(
    n: int = 100_000,
    seed: int = 0,
    pybullet_n: int = 1000,
    pybullet_tuned_n: int = 200,
    repeats: int = 5,
    robot: RobotDescription = TA40,
) -> dict[str, object]:
    """Analytic IK against PyBullet's numerical IK on the same random poses.

    Poses are FK of joint vectors drawn uniformly within the limits. The analytic solver runs in
    one batch of ``n`` poses (median of ``repeats`` timed runs after a warm-up, single thread);
    PyBullet solves the first ``pybullet_n`` (and ``pybullet_tuned_n``) poses one call at a time,
    each seeded at the middle of the joint limits.

    Returns:
        The JSON-ready summary; see the README for its keys.
    """
    rng = np.random.default_rng(seed)
    q_true = rng.uniform(robot.q_min, robot.q_max, size=(n, 6))
    T = fk(q_true, robot)

    ik_all(T, robot)  # warm-up: first-touch page faults of the output arrays
    t_batch = _median_time(lambda: ik_all(T, robot), repeats)
    branches = ik_all(T, robot)
    # Accuracy of every branch flagged exact, by independent FK.
    pos, rot = pose_error(fk(branches.q, robot), T[:, None])
    exact = branches.exact
    sol = ik(T, q_true, robot)
    roundtrip = np.abs((sol.q - q_true + np.pi) % (2 * np.pi) - np.pi).max(axis=-1)

    n_lat = min(n, 200)
    lat_all = [_median_time(lambda i=i: ik_all(T[i], robot), 1) for i in range(n_lat)]
    lat_ik = [_median_time(lambda i=i: ik(T[i], q_true[i], robot), 1) for i in range(n_lat)]

    q_seed = 0.5 * (robot.q_min + robot.q_max)
    pb_default = _bench_pybullet(T[:pybullet_n], q_seed, PYBULLET_DEFAULT, robot)
    pb_tuned = _bench_pybullet(T[:pybullet_tuned_n], q_seed, PYBULLET_TUNED, robot)

    analytic_per_s = n / t_batch
    return {
        "benchmark": "ik",
        "n": n,
        "seed": seed,
        "analytic_per_s": analytic_per_s,
        "analytic_branches_per_s": 8 * analytic_per_s,
        "analytic_latency_us": 1e6 * float(np.median(lat_all)),
        "ik_nearest_latency_us": 1e6 * float(np.median(lat_ik)),
        "max_pose_error_m": float(pos[exact].max()),
        "max_rot_error_rad": float(rot[exact].max()),
        "exact_branches_per_pose_mean": float(exact.sum(axis=-1).mean()),
        "all_solutions_exact": bool(np.all(sol.ok) and np.all(pos[exact] <= 1e-9)),
        "roundtrip_max_joint_error_rad": float(roundtrip.max()),
        "pybullet_n": pybullet_n,
        "pybullet_per_s": pb_default["per_s"],
        "pybullet_solved_fraction": pb_default["solved_fraction"],
        "pybullet_tuned_n": pybullet_tuned_n,
        "pybullet_tuned_per_s": pb_tuned["per_s"],
        "pybullet_tuned_solved_fraction": pb_tuned["solved_fraction"],
        "pybullet_tuned_setting": dataclasses.asdict(PYBULLET_TUNED),
        "solved_tolerance": {"pos_m": SOLVED_POS_M, "rot_rad": SOLVED_ROT_RAD},
        "speedup": analytic_per_s / pb_default["per_s"],
        "threads": 1,
        "versions": package_versions("ta40_task", "numpy", "pybullet"),
    }


def bench_sim(env: str = "subsea_panel", seed: int = 0, steps: int = 2400, pairs: int = 10) -> dict:
    """Physics and rendering speed of a work site.

    Physics: ``steps`` steps while the arm swings through a wide joint move (servos, drift,
    contact watching and all). Rendering: ``pairs`` stereo pairs at the survey pose, without and
    with the water model (median per pair).

    Returns:
        The JSON-ready summary.
    """
    from ta40_task.config import load_env
    from ta40_task.sim.world import SubseaWorld

    cfg = load_env(env)
    with SubseaWorld(cfg, seed) as world:
        pair_clear = _median_time(lambda: world.capture_stereo(water=False), pairs)
        pair_water = _median_time(lambda: world.capture_stereo(water=True), pairs)
        q0 = world.q_survey
        goal = q0 + np.radians([20.0, -15.0, 20.0, 40.0, -30.0, 60.0])
        world.command_joints(goal)
        t0 = time.perf_counter()
        world.step(steps)
        dt = time.perf_counter() - t0
        moved = float(np.abs(world.true_q() - q0).max())
    return {
        "benchmark": "sim",
        "env": cfg.id,
        "seed": seed,
        "physics_steps": steps,
        "physics_steps_per_s": steps / dt,
        "real_time_factor": steps * cfg.physics.time_step_s / dt,
        "arm_moved_rad": moved,
        "stereo_pairs": pairs,
        "stereo_pair_ms": 1e3 * pair_clear,
        "stereo_pair_water_ms": 1e3 * pair_water,
        "image_size_px": [cfg.cameras.left.width_px, cfg.cameras.left.height_px],
        "water": cfg.water.type.value,
        "versions": package_versions("ta40_task", "numpy", "pybullet", "opencv-python-headless"),
    }
