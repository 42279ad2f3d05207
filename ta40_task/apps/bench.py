"""Benchmarks that print JSON: speed and accuracy figures, never asserted in tests."""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np

from ta40_task.errors import TA40Error
from ta40_task.kinematics import TA40, RobotDescription, fk, ik, ik_all, pose_error
from ta40_task.versions import package_versions

if TYPE_CHECKING:
    from ta40_task.apps.records import EpisodeRecord
    from ta40_task.control.fixes import FixKind

SOLVED_POS_M = 1e-4
"""A numerical IK answer counts as solved within 0.1 mm ..."""
SOLVED_ROT_RAD = 1e-3
"""... and 1 mrad of the target."""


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
    from ta40_task.sim.arm import TA40Arm
    from ta40_task.sim.bullet import BulletClient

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


# --- env.step against panda-gym -------------------------------------------------------------------


def _time_steps(env, steps: int, rng: np.random.Generator, seed: int) -> float:
    """Wall time of ``steps`` random-action ``env.step`` calls (resets excluded), seconds."""
    env.reset(seed=seed)
    elapsed = 0.0
    for _ in range(steps):
        action = rng.uniform(-1.0, 1.0, env.action_space.shape).astype(env.action_space.dtype)
        t0 = time.perf_counter()
        _, _, terminated, truncated, _ = env.step(action)
        elapsed += time.perf_counter() - t0
        if terminated or truncated:
            env.reset()
    return elapsed


def bench_env(env: str = "subsea_panel", seed: int = 0, steps: int = 200, rounds: int = 5) -> dict:
    """``env.step`` with state observations and random actions, against panda-gym's
    ``PandaPush-v3`` in the same process where it is installed (``pip install .[bench]``).

    Each round times ``steps`` steps of each environment in turn (resets not counted); the
    figures are the medians over the rounds.

    Returns:
        The JSON-ready summary: per environment its steps/s and simulated seconds per wall
        second, and their ratio to PandaPush-v3 (None without panda-gym).
    """
    import gymnasium as gym

    from ta40_task.config import load_env
    from ta40_task.env import SubseaPanelEnv

    rng = np.random.default_rng(seed)
    cfg = load_env(env)
    # Resets are not timed: they need not localise (the steps are the same without it).
    ours = SubseaPanelEnv(cfg, obs_mode="state", localise_on_reset=False)
    envs: dict[str, gym.Env] = {cfg.id: ours}
    periods = {cfg.id: ours.control_period_s}
    try:
        import panda_gym  # noqa: F401  (registers PandaPush-v3)

        panda = gym.make("PandaPush-v3")
        envs["PandaPush-v3"] = panda
        periods["PandaPush-v3"] = float(panda.unwrapped.sim.dt)
    except ImportError:
        pass
    times: dict[str, list[float]] = {name: [] for name in envs}
    try:
        for r in range(rounds):
            for name, e in envs.items():
                times[name].append(_time_steps(e, steps, rng, seed + r))
    finally:
        for e in envs.values():
            e.close()
    out: dict[str, dict] = {}
    for name, ts in times.items():
        wall = float(np.median(ts))
        out[name] = {
            "control_period_s": periods[name],
            "steps_per_s": steps / wall,
            "sim_s_per_wall_s": steps * periods[name] / wall,
        }
    ref = out.get("PandaPush-v3")
    ratio = out[cfg.id]["sim_s_per_wall_s"] / ref["sim_s_per_wall_s"] if ref else None
    return {
        "benchmark": "env",
        "seed": seed,
        "steps_per_round": steps,
        "rounds": rounds,
        "envs": out,
        "sim_s_per_wall_s_vs_panda": ratio,
        "versions": package_versions("ta40_task", "numpy", "pybullet", "gymnasium", "panda-gym"),
    }


# --- the episode's stage budget -----------------------------------------------------------------

STAGES = ("physics", "render", "composite", "water", "sim_other", "controller",
          "setup_and_scoring")  # fmt: skip
"""Where an episode's wall time goes (``wall_breakdown_s`` of every episode record)."""

REGRESSION_FLOOR_S = 0.02
"""A stage is a regression only if it grew by more than this too (seconds per episode): a
stage that costs a few milliseconds varies by more than any tolerance between runs."""


class BenchBaselineError(TA40Error, ValueError):
    """A baseline file given to ``ta40 bench episode`` is unreadable or not one of its
    outputs; the message names the file and the field."""


def episode_budget(records: list[EpisodeRecord], budgets_s: dict[FixKind, float]) -> dict:
    """The stage budget of a set of episode records.

    Args:
        records: Episode records (``EpisodeRunner.run``).
        budgets_s: The processing time the executor allows each kind of fix (simulated time
            from its capture to its use), seconds (``FixConfig.budgets_s``).

    Returns:
        ``stages_s``: per stage of ``STAGES``, the median, 95th percentile and maximum over the
        episodes, seconds per episode; ``wall_time_s``, ``sim_time_s`` and
        ``real_time_factor`` likewise; ``fixes``: per kind (its value) the number of fixes, their
        processing time's median, p95, p99 and maximum (ms), the budget (ms), and every fix
        that overran it (``overruns``: seed, time s, ms); ``tracker_refreshes``: the feature
        searches that gave the tracker new points after a tracked fix's estimate (ms; each
        must be done before the next tracked capture, a track period later).
    """
    from ta40_task.apps.campaign import fixes_of_kind, summary_stats

    out: dict = {"episodes": len(records), "successes": int(sum(r.success for r in records))}
    out["stages_s"] = {k: summary_stats([r.wall_breakdown_s[k] for r in records])
                       for k in STAGES}  # fmt: skip
    for key in ("wall_time_s", "sim_time_s", "real_time_factor"):
        out[key] = summary_stats([getattr(r, key) for r in records])
    fixes = {}
    for kind, budget in budgets_s.items():
        found = fixes_of_kind(records, kind)
        overruns = [{"seed": r.seed, "t_s": fix.t_s, "ms": ms}
                    for r, fix, ms in found if ms > 1e3 * budget]  # fmt: skip
        fixes[kind.value] = {**_ms_spread([ms for _, _, ms in found]), "budget_ms": 1e3 * budget,
                             "overruns": overruns}  # fmt: skip
    out["fixes"] = fixes
    out["tracker_refreshes"] = _ms_spread(
        [ms for r in records for ms in r.fix_refresh_ms if ms > 0])
    return out


def _ms_spread(times: list[float]) -> dict:
    """``n`` and the median, p95, p99 and maximum of some times, ms (None without any)."""
    from ta40_task.apps.campaign import tail_stats

    spread = tail_stats(times)
    return {"n": spread.pop("n"), **{f"{k}_ms": v for k, v in spread.items()}}


def baseline_figures(baseline: dict) -> dict[str, tuple[float, float]]:
    """Each stage's (and the wall time's) median and 95th percentile in a baseline, seconds.

    Raises:
        BenchBaselineError: If the baseline lacks a stage or a figure, naming it.
    """
    out = {}
    for stage in (*STAGES, "wall_time_s"):
        where = f"stages_s.{stage}" if stage in STAGES else stage
        try:
            spread = baseline["stages_s"][stage] if stage in STAGES else baseline[stage]
            out[stage] = (float(spread["median"]), float(spread["p95"]))
        except (KeyError, TypeError, ValueError):
            raise BenchBaselineError(f"{where}: expected its median and p95") from None
    return out


def compare_budget(result: dict, baseline: dict[str, tuple[float, float]], tolerance: float
                   ) -> list[dict]:  # fmt: skip
    """The stages whose median or 95th percentile grew past a baseline's.

    Args:
        result: ``bench_episode``'s output now.
        baseline: An earlier output's figures (``baseline_figures``).
        tolerance: Share a figure may grow by before it is flagged (0.2 is 20 %); it must also
            grow by ``REGRESSION_FLOOR_S``.

    Returns:
        One entry per regression: the stage, the figure, the baseline's value and now's.
    """
    flagged = []
    for stage, (median, p95) in baseline.items():
        now = result["stages_s"][stage] if stage in STAGES else result[stage]
        for fig, old in (("median", median), ("p95", p95)):
            new = now[fig]
            if new > old * (1.0 + tolerance) and new - old > REGRESSION_FLOOR_S:
                flagged.append({"stage": stage, "figure": fig, "baseline_s": old, "now_s": new})
    return flagged


def bench_episode(env: str, task: str, episodes: int, seed: int, mode: str) -> dict:
    """Run seeded episodes one after another in this process (the timings then share nothing
    with other work of the benchmark) and report their stage budget (``episode_budget``).

    Args:
        env: Environment id, name or YAML path.
        task: Task name or YAML path.
        episodes: How many, seeds ``seed`` on.
        seed: Seed of the first.
        mode: ``closed``, ``open`` or ``oracle``.
    """
    from ta40_task.apps.run import EpisodeRunner
    from ta40_task.control.executor import Mode

    with EpisodeRunner(env, task) as runner:
        records = [runner.run(s, Mode(mode)) for s in range(seed, seed + episodes)]
    return {
        "benchmark": "episode",
        "env": runner.cfg.id,
        "task": runner.program.name,
        "mode": mode,
        "seed": seed,
        "setup_s": runner.setup_s,
        **episode_budget(records, runner.executor_config.fixes.budgets_s),
        "versions": package_versions("ta40_task", "numpy", "pybullet", "opencv-python-headless"),
    }
