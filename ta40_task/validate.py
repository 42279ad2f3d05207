"""``ta40 validate``: is an offline program feasible everywhere the ROV may dock?

The docking envelope's 64 corners plus N seeded samples. For each docking the program is planned
from the survey pose (as the executor would, with the design camera mount), and checked:
- every waypoint reachable, with a joint-limit margin and a singularity margin;
- every segment planned (Ruckig durations, the sampled trajectory within all limits);
- no collision of the arm or tool with the panel, the receptacles, the ROV or the sea floor
  (``CadPlanChecker``, the check the executor makes before every motion), except the tool on
  the valve's bucket and paddle while turning, which the task expects.
"""

from __future__ import annotations

import math

import numpy as np

from ta40_task.bench import package_versions
from ta40_task.config import load_env
from ta40_task.panel.cad import PanelCAD
from ta40_task.panel.interfaces import ToolKind, translate
from ta40_task.tasks.plan import check_frames, check_waypoints, plan_program
from ta40_task.tasks.schema import load_task
from ta40_task.tasks.survey_plan import Q_REF, SurveyRig, survey_start

CONTROL_DT_S = 1 / 60


def validate_program(
    task: str, env: str, samples: int = 50, seed: int = 0, margin_deg: float = 5.0,
    singular_deg: float = 5.0,
) -> dict:  # fmt: skip
    """Sweep the docking envelope and report per-waypoint pass rates and the safe envelope.

    Returns:
        The JSON-ready report; ``feasible`` is True only if every docking passes.
    """
    from ta40_task.sim.drift import DockingEnvelope, offset_to_transform
    from ta40_task.sim.plan_check import CadPlanChecker
    from ta40_task.sim.urdf import robot_with_tool, tool_spec

    program = load_task(task)
    cfg = load_env(env)
    cad = PanelCAD.from_config(cfg)
    check_frames(program, cad)
    tool = ToolKind(program.tool.value)
    robot = robot_with_tool(tool)
    d = cfg.drift.envelope
    envelope = DockingEnvelope(pos_mm=d.pos_mm, roll_deg=d.roll_deg, pitch_deg=d.pitch_deg,
                               yaw_deg=d.yaw_deg)  # fmt: skip
    rng = np.random.default_rng(seed)
    offsets = np.vstack([envelope.corners(), *([envelope.sample(rng)] for _ in range(samples))])
    T_world_panel = cfg.site.panel.T_world_panel.T
    T_world_dock = cfg.rov.T_world_dock.T
    T_panel_dock = np.linalg.inv(T_world_panel) @ T_world_dock
    q_ref = Q_REF
    cams = cfg.cameras
    rig = SurveyRig.from_cameras(cams.T_flange_left.T, translate(x=cams.baseline_m), cams.left,
                                 cams.right)  # fmt: skip
    survey_q = survey_start(T_panel_dock, robot, rig, tuple(cfg.site.panel.size_m),
                            cams.survey_distance_m, q_ref)  # fmt: skip
    margin, singular = math.radians(margin_deg), math.radians(singular_deg)
    names = list(program.poses)
    passes = {n: 0 for n in names}
    results = []
    with CadPlanChecker(cfg, tool) as checker:
        # A press past a line's pose must stay within the tool float's axial travel.
        float_travel = tool_spec(tool).compliance.axial_travel_m
        press_reasons = [
            f"segment {i} (line): press_m {seg.press_m} exceeds the tool float's travel "
            f"{float_travel}"
            for i, seg in enumerate(program.segments)
            if getattr(seg, "press_m", 0.0) >= float_travel
        ]
        for k, off in enumerate(offsets):
            T_panel_base = T_panel_dock @ offset_to_transform(off)
            reasons = []
            for w in check_waypoints(program, cad, robot, T_panel_base, survey_q):
                ok = w.reachable and w.limit_margin_rad >= margin and min(
                    w.wrist_margin_rad, w.elbow_margin_rad) >= singular  # fmt: skip
                passes[w.name] += ok
                if not ok:
                    why = "unreachable" if not w.reachable else "limit or singularity margin"
                    reasons.append(f"waypoint {w.name}: {why}")
            plans = plan_program(program, cad, robot, T_panel_base, survey_q, CONTROL_DT_S)
            duration = sum(p.trajectory.duration_s for p in plans if p.trajectory is not None)
            for p in plans:
                if p.status.value != "ok":
                    reasons.append(f"segment {p.index} ({p.kind}): {p.status.value} {p.detail}")
            reasons += press_reasons
            # Collisions on the posed arm, base where this docking puts it: the executor's check.
            for p in plans:
                if p.trajectory is None:
                    continue
                hit = checker.first_collision(
                    p.trajectory.q, T_panel_base, turning=p.kind == "turn"
                )
                if hit is not None:
                    reasons.append(f"segment {p.index} ({p.kind}): {hit}")
                    break
            results.append({"offset": off.tolist(), "corner": k < 64, "ok": not reasons,
                            "duration_s": duration, "reasons": reasons})  # fmt: skip
    ok = np.array([r["ok"] for r in results])
    good = offsets[ok]
    n = len(results)
    return {
        "command": "validate",
        "task": program.name,
        "env": cfg.id,
        "seed": seed,
        "n": n,
        "corners": 64,
        "samples": samples,
        "feasible": bool(ok.all()),
        "feasible_fraction": float(ok.mean()),
        "waypoint_pass_rate": {name: passes[name] / n for name in names},
        "duration_s": {
            "median": float(np.median([r["duration_s"] for r in results])),
            "max": float(max(r["duration_s"] for r in results)),
        },
        "safe_envelope": {
            "min_offset": good.min(axis=0).tolist() if len(good) else None,
            "max_offset": good.max(axis=0).tolist() if len(good) else None,
            "units": "x, y, z m; roll, pitch, yaw rad (docked base frame)",
        },
        "failures": [r for r in results if not r["ok"]][:20],
        "margins_deg": {"joint_limit": margin_deg, "singularity": singular_deg},
        "versions": package_versions("ta40_task", "numpy", "ruckig", "pybullet"),
    }
