"""Localisation surveys: seeded dockings, each localised from the survey pose and scored.

This is ``ta40 localise``. The localiser is built from what a real system has: the calibration
file, the panel CAD and the nominal kinematic model. The simulator's truth is read only to score
each estimate.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ta40_task.config import EnvConfig, TaskName, load_env
from ta40_task.control.executor import ExecutorConfig
from ta40_task.control.localiser import build_localiser
from ta40_task.motion.joint import plan_joint_move
from ta40_task.motion.trajectory import JointTrajectory
from ta40_task.panel.cad import PanelCAD
from ta40_task.panel.interfaces import ToolKind
from ta40_task.tasks.survey_plan import (
    Q_REF,
    SurveyOrder,
    SurveyRig,
    SurveySite,
    survey_planner,
)
from ta40_task.versions import package_versions
from ta40_task.vision.rig import StereoCalibration

SILENT_WRONG_M = 0.020
"""An accepted estimate this far off is a silent wrong pose."""
SETTLE_S = 0.5
"""Time the arm holds the survey pose before the capture."""



def _rot_deg(A: np.ndarray, B: np.ndarray) -> float:
    R = A[:3, :3].T @ B[:3, :3]
    return math.degrees(math.acos(float(np.clip((np.trace(R) - 1) / 2, -1.0, 1.0))))


def _stats(values: list[float], keys=("median", "p95", "max")) -> dict[str, float | None]:
    if not values:
        return {k: None for k in keys}
    a = np.asarray(values)
    out = {"median": float(np.median(a)), "p95": float(np.percentile(a, 95)), "max": float(a.max())}
    return {k: out[k] for k in keys}


def _stream(world, traj: JointTrajectory, control_dt_s: float) -> None:
    """Stream a joint trajectory to the simulated arm at the control rate."""
    steps = max(1, round(control_dt_s / world.dt_s))
    for k in range(len(traj.q)):
        world.command_joints(traj.q[k], traj.qd[k])
        world.step(steps)


def run_localise(
    env: str | EnvConfig,
    episodes: int,
    seed: int,
    calibration: StereoCalibration | None = None,
    calibration_source: str = "",
    cache_dir: Path | None = None,
) -> dict:
    """Localise the base in ``episodes`` seeded dockings and score against the truth.

    Args:
        env: Environment id, name, path, or a loaded config.
        episodes: Number of dockings; episode ``i`` uses seed ``seed + i``.
        seed: First seed.
        calibration: The rig calibration to use; None runs (or reuses) the site's calibration.
        calibration_source: Where ``calibration`` came from, for the summary.
        cache_dir: Cache for textures, maps and calibrations.

    Returns:
        The JSON-ready summary (keys in the README).
    """
    from ta40_task.sim.plan_check import CadPlanChecker
    from ta40_task.sim.urdf import robot_with_tool
    from ta40_task.sim.world import SubseaWorld, default_cache_dir

    cfg = env if isinstance(env, EnvConfig) else load_env(env)
    cache = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    if calibration is None:
        from ta40_task.sim.calibration_site import calibration_for_env

        calibration = calibration_for_env(cfg, seed=0, cache_dir=cache)
        calibration_source = calibration_source or calibration.source
    tool = ToolKind.HOT_STAB if cfg.task is TaskName.HOT_STAB else ToolKind.TORQUE_TOOL
    robot = robot_with_tool(tool)
    cad = PanelCAD.from_config(cfg)
    loc = build_localiser(cad, calibration, robot, cache)
    pos, rot, lat, inliers = [], [], [], []
    split: dict[str, list[float]] = {"features": [], "matching": [], "estimation": []}
    iface_pos: dict[str, list[float]] = {n: [] for n in cad.interfaces}
    iface_rot: dict[str, list[float]] = {n: [] for n in cad.interfaces}
    failures: dict[str, int] = {}
    silent = 0
    ex_cfg = ExecutorConfig()
    rig = SurveyRig.from_cameras(calibration.T_flange_left, calibration.T_left_right,
                                 calibration.left, calibration.right)  # fmt: skip
    T_panel_dock = np.linalg.inv(cfg.site.panel.T_world_panel.T) @ cfg.rov.T_world_dock.T
    site = SurveySite(T_panel_dock, robot, rig, cad.size_m, loc.map.points_panel,
                      loc.map.scale_px_per_mm, Q_REF)  # fmt: skip
    planner = survey_planner(site, ex_cfg.survey_search, cfg.cameras.survey_distance_m)
    views_used, distances = [], []
    fused = 0
    with CadPlanChecker(cfg, tool, cache) as checker:
        for i in range(episodes):
            with SubseaWorld(cfg, seed + i, tool=tool, cache_dir=cache) as world:
                # The executor's survey order: the same views, the same fall-backs.
                order = SurveyOrder(planner, ex_cfg.survey_attempts)
                q = world.read_joints()
                res = None
                weak: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
                while (view := order.next()) is not None:
                    move = plan_joint_move(q, view.q, robot, ex_cfg.control_dt_s, speed_scale=0.5)
                    if not move.ok or checker.first_collision(move.trajectory.q,
                                                              T_panel_dock) is not None:
                        continue  # fmt: skip
                    _stream(world, move.trajectory, ex_cfg.control_dt_s)
                    q = view.q
                    world.step(max(1, round(SETTLE_S / world.dt_s)))
                    frame = world.capture_stereo()
                    q_read = world.read_joints()
                    res = loc.localise(frame.left.rgb, frame.right.rgb, q_read)
                    lat.append(res.timings_ms["total"])
                    for k in split:
                        split[k].append(res.timings_ms[k])
                    order.localised(view, res.ok)
                    if not res.ok:
                        # The executor's fall-back: weak views fused, once there are two.
                        weak.append((frame.left.rgb, frame.right.rgb, q_read))
                        if len(weak) >= 2:
                            res = loc.localise_views(weak)
                            fused += res.ok
                    if res.ok:
                        distances.append(view.distance_m)
                        break
                views_used.append(order.localised_from)
                if res is None or not res.ok:
                    why = "no feasible survey view" if res is None else res.reason
                    failures[why] = failures.get(why, 0) + 1
                    continue
                # Truth, for scoring only.
                T_world_base = world.true_T_world_base()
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
