"""Localisation surveys: seeded dockings, each surveyed as the executor surveys, and scored.

This is ``ta40 localise``, and the survey preview of ``ta40 validate``. Each docking is an
episode of the site in which the executor runs its survey alone (``Executor.survey``: the
planned views, their order and fall-backs, the image checks, fused weak views), through the
same robot interface as a task episode, with a localiser built from what a real system has:
the calibration, the panel CAD and the nominal kinematic model. The simulator's truth is read
only afterwards, to score the estimate.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ta40_task.config import EnvConfig, load_env
from ta40_task.control.executor import Executor, ExecutorConfig
from ta40_task.control.localiser import build_localiser
from ta40_task.kinematics.se3 import pose_error
from ta40_task.panel.cad import PanelCAD
from ta40_task.versions import package_versions
from ta40_task.vision.rig import StereoCalibration

SILENT_WRONG_M = 0.020
"""An accepted estimate this far off is a silent wrong pose."""


def _rot_deg(A: np.ndarray, B: np.ndarray) -> float:
    return math.degrees(float(pose_error(A, B)[1]))


def _stats(values: list[float], keys=("median", "p95", "max")) -> dict[str, float | None]:
    if not values:
        return {k: None for k in keys}
    a = np.asarray(values)
    out = {"median": float(np.median(a)), "p95": float(np.percentile(a, 95)), "max": float(a.max())}
    return {k: out[k] for k in keys}


def run_localise(
    env: str | EnvConfig,
    episodes: int,
    seed: int,
    calibration: StereoCalibration | None = None,
    calibration_source: str = "",
    cache_dir: Path | None = None,
    task: str | Path | None = None,
) -> dict:
    """Survey ``episodes`` seeded dockings as the executor does and score each estimate.

    Args:
        env: Environment id, name, path, or a loaded config.
        episodes: Number of dockings; episode ``i`` uses seed ``seed + i`` (the same docking
            and drift as a campaign episode of that seed).
        seed: First seed.
        calibration: The rig calibration to use; None runs (or reuses) the site's calibration.
        calibration_source: Where ``calibration`` came from, for the summary.
        cache_dir: Cache for textures, maps and calibrations.
        task: The program whose tool the arm carries (name or path); None is the environment's
            own task.

    Returns:
        The JSON-ready summary (keys in ``docs/localisation.md``).
    """
    from ta40_task.env import ActionMode, EnvRobot, SubseaPanelEnv
    from ta40_task.sim.plan_check import CadPlanChecker
    from ta40_task.sim.urdf import robot_with_tool
    from ta40_task.sim.world import default_cache_dir

    cfg = env if isinstance(env, EnvConfig) else load_env(env)
    cache = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    if calibration is None:
        from ta40_task.sim.calibration_site import calibration_for_env

        calibration = calibration_for_env(cfg, seed=0, cache_dir=cache)
        calibration_source = calibration_source or calibration.source
    ex_cfg = ExecutorConfig()
    sim = SubseaPanelEnv(
        cfg, task, action_mode=ActionMode.JOINT_DELTA.value, control_hz=1.0 / ex_cfg.control_dt_s,
        localise_on_reset=False, cache_dir=cache,
    )  # fmt: skip
    tool = sim.tool
    robot = robot_with_tool(tool)
    cad = PanelCAD.from_config(cfg)
    loc = build_localiser(cad, calibration, robot, cache)
    pos, rot, lat, inliers = [], [], [], []
    split: dict[str, list[float]] = {"features": [], "matching": [], "estimation": []}
    iface_pos: dict[str, list[float]] = {n: [] for n in cad.interfaces}
    iface_rot: dict[str, list[float]] = {n: [] for n in cad.interfaces}
    failures: dict[str, int] = {}
    silent = 0
    T_panel_dock = np.linalg.inv(cfg.site.panel.T_world_panel.T) @ cfg.rov.T_world_dock.T
    views_used, distances = [], []
    fused = 0
    try:
        with CadPlanChecker(cfg, tool, cache) as checker:
            for i in range(episodes):
                obs, _ = sim.reset(seed=seed + i)
                world = sim.world
                with sim.sealed():
                    ex = Executor(EnvRobot(sim, obs), robot, loc, cad, calibration, T_panel_dock,
                                  cfg.cameras.survey_distance_m, ex_cfg,
                                  plan_checker=checker)  # fmt: skip
                    got = ex.survey()
                    t_fix = ex.fix_source.log[-1].time_s if got.fix is not None else None
                for res in got.attempts:
                    lat.append(res.timings_ms["total"])
                    for k in split:
                        split[k].append(res.timings_ms[k])
                views_used.append(got.views_localised)
                res = got.fix
                if res is None:
                    if got.failure is not None:
                        why = got.failure.detail
                    elif got.attempts:
                        why = got.attempts[-1].reason
                    elif got.views_localised:
                        why = "the cameras' images were unusable"
                    else:
                        why = "no feasible survey view"
                    failures[why] = failures.get(why, 0) + 1
                    continue
                fused += got.fused
                distances.append(got.view.distance_m)
                # Truth, for scoring only: the base when the fix's images were taken.
                t_log, T_log = world.true_base_trajectory()
                T_world_base = T_log[min(int(np.searchsorted(t_log, t_fix - 1e-9)),
                                         len(t_log) - 1)]  # fmt: skip
                T_est = world.T_world_panel @ res.T_panel_base
                e = float(np.linalg.norm(T_est[:3, 3] - T_world_base[:3, 3]))
                pos.append(1e3 * e)
                rot.append(_rot_deg(T_est, T_world_base))
                inliers.append(res.panel.inliers_left + res.panel.inliers_right)
                silent += e > SILENT_WRONG_M
                for name, iface in cad.interfaces.items():
                    T_base_iface_est = np.linalg.inv(res.T_panel_base) @ iface.T_panel_iface
                    T_base_iface = np.linalg.inv(T_world_base) @ world.T_world_interface(name)
                    iface_pos[name].append(
                        1e3 * float(np.linalg.norm(T_base_iface_est[:3, 3] - T_base_iface[:3, 3]))
                    )
                    iface_rot[name].append(_rot_deg(T_base_iface_est, T_base_iface))
    finally:
        sim.close()
    n_fail = sum(failures.values())
    return {
        "command": "localise",
        "env": cfg.id,
        "water": cfg.water.type.value,
        "seed": seed,
        "n": episodes,
        "localised": episodes - n_fail,
        "localised_fraction": (episodes - n_fail) / episodes if episodes else None,
        "failures": n_fail,
        "failures_by_reason": failures,
        "silent_wrong_poses": int(silent),
        "silent_wrong_threshold_mm": 1e3 * SILENT_WRONG_M,
        "pos_err_mm": _stats(pos),
        "rot_err_deg": _stats(rot),
        "interface_pos_err_mm": {n: _stats(v) for n, v in iface_pos.items()},
        "interface_rot_err_deg": {n: _stats(v) for n, v in iface_rot.items()},
        "latency_ms": _stats(lat, ("median", "p95")),
        "latency_split_ms_median": {
            k: float(np.median(v)) if v else None for k, v in split.items()
        },
        "inliers": {"median": float(np.median(inliers)) if inliers else None},
        "survey_views": {
            "localised_from_per_episode": _stats([float(v) for v in views_used]),
            "fused": fused,
            "distance_m_of_the_fix": _stats(distances, ("median", "max")) | {
                "min": float(min(distances)) if distances else None},
        },
        "calibration": calibration_source or calibration.source,
        "versions": package_versions("ta40_task", "numpy", "opencv-python-headless", "pybullet"),
    }
