"""``ta40 run``: one episode of a task on the simulated site, scored from ground truth."""

from __future__ import annotations

import time

import numpy as np

from ta40_task.config import load_env
from ta40_task.executor import Executor, Mode
from ta40_task.panel.cad import PanelCAD
from ta40_task.panel.interfaces import ToolKind
from ta40_task.survey import build_localiser
from ta40_task.tasks.schema import load_task


def run_episode(env: str, task: str, seed: int, mode: Mode, *, gui: bool = False) -> dict:
    """Run one seeded episode and score it.

    Returns:
        The JSON-ready outcome: ``success``, ``reason``, ``base_err_mm``, ``final_err_mm``,
        ``sim_time_s``, ``wall_time_s``, ``relocalisations``.
    """
    from ta40_task.sim.calibration_site import calibration_for_env
    from ta40_task.sim.robot import SimRobot
    from ta40_task.sim.urdf import robot_with_tool
    from ta40_task.sim.world import SubseaWorld, default_cache_dir

    t0 = time.perf_counter()
    cfg = load_env(env)
    program = load_task(task)
    tool = ToolKind(program.tool.value)
    model = robot_with_tool(tool)
    calib = calibration_for_env(cfg, seed=0)
    localiser = build_localiser(cfg, calib, model, default_cache_dir())
    cad = PanelCAD.from_config(cfg)
    T_world_panel = cfg.site.panel.T_world_panel.T
    T_panel_dock = np.linalg.inv(T_world_panel) @ cfg.rov.T_world_dock.T
    with SubseaWorld(cfg, seed, tool=tool, gui=gui) as world:

        def oracle() -> np.ndarray:
            return np.linalg.inv(T_world_panel) @ world.true_T_world_base()

        ex = Executor(SimRobot(world), model, localiser, cad, calib, T_panel_dock,
                      cfg.cameras.survey_distance_m, base_oracle=oracle)  # fmt: skip
        result = ex.run(program, mode)
        T_true = np.linalg.inv(T_world_panel) @ world.true_T_world_base()
        base_err = 1e3 * float(np.linalg.norm(result.T_panel_base[:3, 3] - T_true[:3, 3]))
        crit = program.success
        if crit.kind == "hot_stab":
            outcome = world.hot_stab_outcome(crit.interface)
            final_err = 1e3 * outcome.lateral_error_m
        else:
            outcome = world.valve_outcome(crit.interface, program.turn_rad)
            final_err = float("nan")
        success = result.completed and outcome.success
        if success:
            reason = "none"
        elif not result.completed:
            reason = result.cause.value
        elif outcome.damaged:
            reason = "collision"
        else:
            reason = "tolerance"
        sim_time = world.time_s
    wall = time.perf_counter() - t0
    return {
        "env": cfg.id, "task": program.name, "seed": seed, "mode": mode.value,
        "success": bool(success), "reason": reason, "detail": result.detail,
        "base_err_mm": base_err, "final_err_mm": final_err, "outcome": outcome.__dict__,
        "sim_time_s": sim_time, "wall_time_s": wall, "real_time_factor": sim_time / wall,
        "relocalisations": result.relocalisations,
        "localisation_failures": result.localisation_failures,
    }  # fmt: skip
