"""``ta40 validate``: is an offline program feasible everywhere the ROV may dock?

The docking envelope's 64 corners, the nominal dock and N seeded samples. For each docking the
program is planned from the survey pose (as the executor would, with the design camera mount),
and checked:
- every waypoint reachable, with a joint-limit margin and a singularity margin;
- every segment planned (Ruckig durations, the sampled trajectory within all limits);
- no collision of the arm or tool with the panel, the receptacles, the ROV or the sea floor
  (``CadPlanChecker``, the check the executor makes before every motion), except the tool on
  the valve's bucket and paddle while turning, or the interface a line leaves, which the task
  expects.

The safe envelope reported is the largest scaled copy of the envelope in which every docking
tried passed (up to the farthest passing one nearer than the nearest that failed).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from ta40_task.config import load_env
from ta40_task.errors import TA40Error
from ta40_task.fileio import write_atomic
from ta40_task.kinematics import fk
from ta40_task.kinematics.se3 import offset_to_transform
from ta40_task.panel.cad import PanelCAD
from ta40_task.panel.interfaces import ToolKind
from ta40_task.tasks.docking import DockingEnvelope
from ta40_task.tasks.plan import check_frames, check_waypoints, plan_program, tool_in_interface
from ta40_task.tasks.schema import load_task
from ta40_task.tasks.survey_plan import Q_REF, SurveyRig, survey_start
from ta40_task.versions import package_versions

CONTROL_DT_S = 1 / 60
NOMINAL_INDEX = 64
"""The nominal dock's place among the dockings tried (after the 64 corners)."""


def _replay_suffix(path: Path) -> str:
    """The replay file's format from its name, ``.csv`` or ``.json``; else ``ValidateError``."""
    suffix = path.suffix.lower()
    if suffix not in (".csv", ".json"):
        raise ValidateError(f"--trajectory {path}: expected a .csv or .json file name")
    return suffix


def write_trajectory(plans: list, path: Path) -> Path:
    """Write the planned joint trajectory for replay by an arm controller: one row per control
    sample, time running on from segment to segment.

    ``.csv``: columns ``segment, kind, t_s, q1..q6`` (rad) and ``qd1..qd6`` (rad/s). ``.json``:
    ``{"control_dt_s", "segments": [{"index", "kind", "status", "t_s", "q", "qd"}]}``. A
    segment that could not be planned is a row-less (``csv``) or sample-less (``json``) entry.

    Raises:
        ValidateError: For another file extension.
    """
    suffix = _replay_suffix(path)
    t0 = 0.0
    segments = []
    for p in plans:
        tr = p.trajectory
        t = [] if tr is None else (t0 + tr.t_s).tolist()
        segments.append({"index": p.index, "kind": p.kind, "status": p.status.value, "t_s": t,
                         "q": [] if tr is None else tr.q.tolist(),
                         "qd": [] if tr is None else tr.qd.tolist()})  # fmt: skip
        if tr is not None:
            t0 += tr.duration_s
    if suffix == ".json":
        text = json.dumps({"control_dt_s": CONTROL_DT_S, "segments": segments})
    else:
        head = ["segment", "kind", "t_s", *(f"q{j}" for j in range(1, 7)),
                *(f"qd{j}" for j in range(1, 7))]  # fmt: skip
        rows = [",".join(head)]
        for seg in segments:
            for t, q, qd in zip(seg["t_s"], seg["q"], seg["qd"], strict=True):
                rows.append(",".join([str(seg["index"]), seg["kind"], f"{t:.6f}",
                                      *(f"{v:.9f}" for v in (*q, *qd))]))  # fmt: skip
        text = "\n".join(rows) + "\n"
    return write_atomic(path, lambda tmp: Path(tmp).write_text(text))


def draw_envelope(offsets: np.ndarray, ok: np.ndarray, half: np.ndarray, scale: float,
                  path: Path) -> Path:
    """The dockings tried and the safe envelope, as a PNG: x-y, x-z and yaw-z views of the
    docking offsets (mm and degrees), passing ones green, failing ones red; the envelope's box
    dashed, the safe envelope's box solid.

    Args:
        offsets: Dockings tried, (N, 6): x, y, z m; roll, pitch, yaw rad (docked base frame).
        ok: Whether each passed, (N,).
        half: The envelope's half-widths, (6,), same units.
        scale: The safe envelope's scale (``safe_envelope.scale``).
        path: The PNG to write.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    to_units = np.array([1e3, 1e3, 1e3, *(np.degrees(1.0),) * 3])
    o, h = offsets * to_units, half * to_units
    views = ((0, 1, "x (mm)", "y (mm)"), (0, 2, "x (mm)", "z (mm)"), (5, 2, "yaw (deg)", "z (mm)"))
    fig, axes = plt.subplots(1, 3, figsize=(12, 4), constrained_layout=True)
    for ax, (i, j, xl, yl) in zip(axes, views, strict=True):
        ax.scatter(o[ok, i], o[ok, j], c="tab:green", s=18, label="passed")
        ax.scatter(o[~ok, i], o[~ok, j], c="tab:red", s=18, marker="x", label="failed")
        for k, style in ((1.0, "--"), (scale, "-")):
            ax.add_patch(plt.Rectangle((-k * h[i], -k * h[j]), 2 * k * h[i], 2 * k * h[j],
                                       fill=False, ls=style, ec="k"))  # fmt: skip
        ax.set_xlabel(xl)
        ax.set_ylabel(yl)
        ax.set_xlim(-1.2 * h[i], 1.2 * h[i])
        ax.set_ylim(-1.2 * h[j], 1.2 * h[j])
    axes[0].legend(loc="upper right", fontsize=8)
    fig.suptitle(f"dockings tried; safe envelope (solid) {scale:.0%} of the envelope (dashed)")
    write_atomic(path, lambda tmp: fig.savefig(tmp, dpi=100))
    plt.close(fig)
    return path


class ValidateError(TA40Error, ValueError):
    """An argument of ``ta40 validate`` is invalid; the message names it."""


PREVIEW_SURVEYS = 3
"""Simulated surveys of the CAD face a site must localise every one of."""


def survey_preview(
    cfg, seed: int, task: str | Path | None = None, cache_dir: Path | None = None
) -> dict:
    """Will the cameras find the base at this site? Before any dive, the survey is simulated
    ``PREVIEW_SURVEYS`` times as the executor would fly it (its planned views, its fall-backs,
    fused weak views), with the rig's design values, in the site's water, on the panel's CAD
    face (not as built: the wear is not known before the dive, and only makes it harder), the
    vehicle docked anywhere in the envelope and still.

    Args:
        cfg: The environment.
        seed: First seed of the simulated surveys.
        task: The program whose tool the arm carries; None is the environment's own.
        cache_dir: Cache root; None is the default.

    Returns:
        ``{"surveys", "localised", "water", "ok", "why"}``: ``ok`` if every survey localised;
        ``why`` says what failed ("" if none did).
    """
    from ta40_task.apps.localise import run_localise
    from ta40_task.control.localiser import design_calibration
    from ta40_task.faults import FaultsConfig

    flat = cfg.with_overrides({"site": {"panel": {"as_built": {"level": 0.0}}},
                               "drift": {"profile": "docked"}})  # fmt: skip
    flat = flat.model_copy(update={"faults": FaultsConfig()})
    design = design_calibration(SurveyRig.design(cfg.cameras))
    got = run_localise(flat, PREVIEW_SURVEYS, 10_000 + seed, design, "the rig's design values",
                       cache_dir=cache_dir, task=task)  # fmt: skip
    n, k = PREVIEW_SURVEYS, int(got["localised"])
    why = "" if k == n else (
        f"survey: the cameras localised the panel in only {k} of {n} simulated surveys of "
        f"its CAD face in {cfg.water.type.value} water (failures: "
        + ", ".join(f"{v} {r}" for r, v in got["failures_by_reason"].items())
        + "); the face as built can only be harder to see"
    )  # fmt: skip
    return {"surveys": n, "localised": k, "water": cfg.water.type.value, "ok": k == n,
            "why": why}  # fmt: skip


def validate_program(
    task: str, env: str, samples: int = 50, seed: int = 0, margin_deg: float = 5.0,
    singular_deg: float = 5.0, trajectory_out: Path | None = None,
    envelope_png: Path | None = None,
) -> dict:  # fmt: skip
    """Sweep the docking envelope and report per-waypoint pass rates and the safe envelope.

    With ``trajectory_out`` (``.csv`` or ``.json``), the plan for the nominal dock is written
    there (``write_trajectory``), whether or not the program is feasible. With
    ``envelope_png``, the dockings tried and the safe envelope are drawn there
    (``draw_envelope``).

    Returns:
        The JSON-ready report; ``feasible`` is True only if every docking passes and every
        simulated survey localised (``survey_preview``, None when a docking failed and the
        surveys were not simulated; a failed preview's reason is in ``refusals``).
    """
    from ta40_task.sim.plan_check import CadPlanChecker
    from ta40_task.sim.urdf import robot_with_tool, tool_spec

    if trajectory_out is not None:
        _replay_suffix(Path(trajectory_out))  # refused before the sweep, not after
    if envelope_png is not None and Path(envelope_png).suffix.lower() != ".png":
        raise ValidateError(f"--envelope-png {envelope_png}: expected a .png file name")
    program = load_task(task)
    cfg = load_env(env)
    cad = PanelCAD.from_config(cfg)
    check_frames(program, cad)
    tool = ToolKind(program.tool.value)
    robot = robot_with_tool(tool)
    envelope = DockingEnvelope.from_config(cfg.drift.envelope)
    rng = np.random.default_rng(seed)
    # The corners, the nominal dock, then the random dockings.
    nominal_plans: list = []
    offsets = np.vstack([envelope.corners(), np.zeros((1, 6)),
                         *([envelope.sample(rng)] for _ in range(samples))])  # fmt: skip
    T_world_panel = cfg.site.panel.T_world_panel.T
    T_world_dock = cfg.rov.T_world_dock.T
    T_panel_dock = np.linalg.inv(T_world_panel) @ T_world_dock
    q_ref = Q_REF
    cams = cfg.cameras
    rig = SurveyRig.design(cams)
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
            if k == NOMINAL_INDEX:
                nominal_plans = plans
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
                    p.trajectory.q, T_panel_base,
                    in_interface=p.kind == "turn" or tool_in_interface(
                        T_panel_base @ fk(p.trajectory.q[0], robot) @ robot.tool, cad),
                )
                if hit is not None:
                    reasons.append(f"segment {p.index} ({p.kind}): {hit}")
                    break
            results.append({"offset": off.tolist(), "corner": k < 64, "ok": not reasons,
                            "duration_s": duration, "reasons": reasons})  # fmt: skip
    if trajectory_out is not None:
        write_trajectory(nominal_plans, Path(trajectory_out))
    ok = np.array([r["ok"] for r in results])
    n = len(results)
    # The largest scaled copy of the envelope in which every docking tried passed: a bounding
    # box of the passing dockings would still span the whole envelope with corners failing.
    half = envelope.half_widths
    with np.errstate(divide="ignore", invalid="ignore"):
        norm = np.where(half > 0, np.abs(offsets) / half, 0.0).max(axis=1)
    first_fail = float(norm[~ok].min()) if (~ok).any() else math.inf
    passed_below = norm[ok & (norm < first_fail)]
    # Up to the largest docking tried that passed, nearer than the nearest that failed.
    scale = 1.0 if not (~ok).any() else (float(passed_below.max()) if len(passed_below) else 0.0)
    inside = (norm <= scale) & ok
    if envelope_png is not None:
        draw_envelope(offsets, ok, half, scale, Path(envelope_png))
    # Only worth its few seconds if the arm can do the program at all.
    preview = survey_preview(cfg, seed, program.source) if ok.all() else None
    refusals = [] if preview is None or preview["ok"] else [preview["why"]]
    return {
        "command": "validate",
        "task": program.name,
        "env": cfg.id,
        "seed": seed,
        "n": n,
        "corners": 64,
        "samples": samples,
        "feasible": bool(ok.all()) and not refusals,
        "feasible_fraction": float(ok.mean()),
        "survey_preview": preview,
        "refusals": refusals,
        "waypoint_pass_rate": {name: passes[name] / n for name in names},
        "duration_s": {
            "median": float(np.median([r["duration_s"] for r in results])),
            "max": float(max(r["duration_s"] for r in results)),
        },
        "safe_envelope": {
            "whole": bool(ok.all()),
            "scale": scale,
            "half_widths": (scale * half).tolist(),
            "dockings_passed_inside": int(inside.sum()),
            "units": "x, y, z m; roll, pitch, yaw rad (docked base frame)",
        },
        "failures": [r for r in results if not r["ok"]][:20],
        "margins_deg": {"joint_limit": margin_deg, "singularity": singular_deg},
        "versions": package_versions("ta40_task", "numpy", "ruckig", "pybullet"),
    }
