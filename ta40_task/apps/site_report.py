"""``ta40 site``: what a new site offers before anything moves, and what will be hard there.

From the environment file alone (the panel CAD, the rig's design values, the arm's model and the
docking envelope) it reports:
- the survey views found (``tasks.survey_plan``), and what ruled the others out;
- the calibration views the rig's session can plan where it runs, this site or the one its
  ``cameras.calibrated_at`` names (``sim.calibration_site.plan_views``);
- for each interface, from how much of the docking envelope the arm reaches the shipped
  program's poses for its kind, with the joint-limit and singularity margins (``reach_map.png``
  draws it over the face); and the same for each of the user's own programs, per interface it
  works on (``reach_<program>.png``);
- the face's mapped features per 10 cm cell at a survey's resolution (``feature_density.png``);
- the survey view as the cameras would see it: the share of saturated pixels;
- warnings: an interface in a low-texture region, an interface out of reach from part of the
  envelope or near a limit, lamps that saturate, no survey view, too few calibration views.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import cv2
import numpy as np

from ta40_task.config import load_env
from ta40_task.fileio import write_atomic
from ta40_task.kinematics.se3 import offset_to_transform
from ta40_task.panel.cad import PanelCAD
from ta40_task.panel.interfaces import InterfaceKind, ToolKind
from ta40_task.panel.texture import panel_xy_to_px
from ta40_task.tasks.docking import DockingEnvelope
from ta40_task.tasks.plan import check_frames, check_waypoints
from ta40_task.tasks.schema import TaskProgram, load_task
from ta40_task.tasks.survey_plan import Q_REF, SurveyRig, SurveySearch, plan_survey
from ta40_task.versions import package_versions
from ta40_task.vision.panel_map import PanelMapSpec, load_or_build_panel_map

CELL_M = 0.10
"""Side of the feature-density cells on the face."""
SURVEY_PX_PER_MM = 0.62
"""The map level counted for density: about a survey from 1 m."""
LOW_TEXTURE_FEATURES = 15
"""An interface whose neighbouring cells average fewer features than this is in a low-texture
region (the tracker follows points near the working point)."""
SATURATED_SHARE = 0.05
"""A survey view with more saturated pixels than this share is flagged."""
LIMIT_MARGIN_RAD = math.radians(5.0)
SINGULAR_MARGIN_RAD = math.radians(5.0)
PROGRAMS = {InterfaceKind.HOT_STAB: ("hot_stab", ToolKind.HOT_STAB),
            InterfaceKind.VALVE_CLASS4: ("valve_turn", ToolKind.TORQUE_TOOL)}  # fmt: skip


def _density(points_panel: np.ndarray, size_m: tuple[float, float]) -> np.ndarray:
    """Mapped features per ``CELL_M`` cell, (rows, cols); row 0 is the face's top."""
    w, h = size_m
    cols, rows = max(1, round(w / CELL_M)), max(1, round(h / CELL_M))
    c = np.clip(((points_panel[:, 0] + w / 2) / w * cols).astype(int), 0, cols - 1)
    r = np.clip(((h / 2 - points_panel[:, 1]) / h * rows).astype(int), 0, rows - 1)
    grid = np.zeros((rows, cols), dtype=int)
    np.add.at(grid, (r, c), 1)
    return grid


def _reach_program(cad: PanelCAD, T_panel_dock: np.ndarray, program: TaskProgram,
                   offsets: np.ndarray) -> dict[str, dict]:  # fmt: skip
    """Per interface a program's poses are given in: from how much of the envelope the arm
    reaches all of them, and the least joint-limit or singularity margin where it does."""
    from ta40_task.sim.urdf import robot_with_tool

    robot = robot_with_tool(ToolKind(program.tool.value))
    frames = sorted({ref.frame for ref in program.poses.values()} & set(cad.interfaces))
    ok = dict.fromkeys(frames, 0)
    margins: dict[str, list[float]] = {f: [] for f in frames}
    for off in offsets:
        checks = check_waypoints(program, cad, robot, T_panel_dock @ offset_to_transform(off),
                                 Q_REF)  # fmt: skip
        for f in frames:
            mine = [c for c in checks if program.poses[c.name].frame == f]
            if all(c.reachable for c in mine):
                ok[f] += 1
                margins[f].append(min(min(c.limit_margin_rad for c in mine), min(
                    min(c.wrist_margin_rad, c.elbow_margin_rad) for c in mine)))  # fmt: skip
    return {f: {"program": program.name, "reachable_fraction": ok[f] / len(offsets),
                "least_margin_deg": math.degrees(min(margins[f])) if margins[f] else None}
            for f in frames}  # fmt: skip


def _reach(cad: PanelCAD, T_panel_dock: np.ndarray, name: str, kind: InterfaceKind,
           offsets: np.ndarray) -> dict:  # fmt: skip
    """How much of the envelope the shipped program for ``kind`` reaches ``name`` from."""
    program = load_task(PROGRAMS[kind][0])
    poses = {k: v.model_copy(update={"frame": name}) for k, v in program.poses.items()}
    program = program.model_copy(update={"poses": poses})
    return _reach_program(cad, T_panel_dock, program, offsets)[name]


def _face(texture: np.ndarray) -> tuple[np.ndarray, float]:
    """The face drawn 800 px wide (BGR), and its scale from texture pixels."""
    scale = 800.0 / texture.shape[1]
    face = cv2.resize(texture, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)
    return cv2.cvtColor(face, cv2.COLOR_RGB2BGR), scale


def _draw_reach(texture: np.ndarray, cad: PanelCAD, reach: dict, path: Path) -> None:
    """A reach map: a disc per interface, green (reached from the whole envelope) to red
    (never); grey where ``reach`` has no entry (a program that does not work there)."""
    face, scale = _face(texture)
    spec = cad.texture_spec
    img = (0.6 * face).astype(np.uint8)
    for name, iface in cad.interfaces.items():
        x, y = iface.center_m
        if spec is not None:
            u, v = panel_xy_to_px(spec, np.array([[x, y]]))[0] * scale
        else:
            u = (x / cad.size_m[0] + 0.5) * face.shape[1]
            v = (0.5 - y / cad.size_m[1]) * face.shape[0]
        if name not in reach:
            cv2.circle(img, (int(u), int(v)), 28, (128, 128, 128), 2)
            continue
        f = reach[name]["reachable_fraction"]
        colour = (0, int(255 * f), int(255 * (1 - f)))
        cv2.circle(img, (int(u), int(v)), 28, colour, -1)
        cv2.putText(img, f"{name} {f:.0%}", (int(u) - 40, int(v) - 34),
                    cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 1, cv2.LINE_AA)  # fmt: skip
    write_atomic(path, lambda p: cv2.imwrite(str(p), img))


def _draw(texture: np.ndarray, cad: PanelCAD, grid: np.ndarray, reach: dict, out: Path) -> None:
    """``reach_map.png`` and ``feature_density.png``, drawn over the face."""
    _draw_reach(texture, cad, reach, out / "reach_map.png")
    face, _ = _face(texture)
    # Density: the cells' feature counts as a heat map over the face.
    norm = np.clip(grid / max(1, np.percentile(grid, 95)), 0, 1)
    heat = cv2.applyColorMap((255 * norm).astype(np.uint8), cv2.COLORMAP_VIRIDIS)
    heat = cv2.resize(heat, (face.shape[1], face.shape[0]), interpolation=cv2.INTER_NEAREST)
    mix = cv2.addWeighted(face, 0.45, heat, 0.55, 0)
    ch, cw = face.shape[0] / grid.shape[0], face.shape[1] / grid.shape[1]
    for r in range(grid.shape[0]):
        for c in range(grid.shape[1]):
            cv2.putText(mix, str(grid[r, c]), (int(c * cw + 4), int(r * ch + ch / 2)),
                        cv2.FONT_HERSHEY_SIMPLEX, 0.35, (255, 255, 255), 1, cv2.LINE_AA)
    write_atomic(out / "feature_density.png", lambda p: cv2.imwrite(str(p), mix))


def site_report(
    env: str, out: Path, cache_dir: Path | None = None, tasks: tuple[str | Path, ...] = ()
) -> dict:
    """Report on a site (see the module), writing ``site.json`` and the PNGs into ``out``.

    Args:
        env: The environment (id, name or YAML path).
        out: Directory for the report.
        cache_dir: Cache root; None is the default.
        tasks: The user's own programs (names or YAML paths): for each, the reach over the
            envelope per interface it works on (``programs`` in the report), and
            ``reach_<name>.png``.

    Raises:
        ta40_task.errors.TA40Error: For a bad environment file (one line naming the file and
            field).
    """
    from ta40_task.sim.calibration_site import (
        CalibrationSiteError,
        calibration_session_config,
        plan_views,
    )
    from ta40_task.sim.urdf import robot_with_tool
    from ta40_task.sim.world import SubseaWorld, default_cache_dir

    cfg = load_env(env)
    cache = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    cad = PanelCAD.from_config(cfg)
    programs = [load_task(t) for t in tasks]
    for program in programs:  # before any work: a bad program is one line
        check_frames(program, cad)
    texture = cad.texture(cache / "textures")
    spec = PanelMapSpec(size_m=cad.size_m, exclusions=cad.map_exclusions())
    panel_map = load_or_build_panel_map(texture, spec, cache / "panel_maps")
    warnings: list[str] = []
    # Survey views, with the rig's design values.
    c = cfg.cameras
    rig = SurveyRig.design(c)
    T_panel_dock = np.linalg.inv(cfg.site.panel.T_world_panel.T) @ cfg.rov.T_world_dock.T
    robot = robot_with_tool(ToolKind.HOT_STAB)
    plan = plan_survey(T_panel_dock, robot, rig, cad.size_m, panel_map.points_panel,
                       panel_map.scale_px_per_mm, Q_REF,
                       SurveySearch(preferred_distance_m=c.survey_distance_m))  # fmt: skip
    survey = {"feasible": len(plan.viewpoints), "searched": plan.candidates,
              "rejected": plan.rejected,
              "best": [v.describe() for v in plan.viewpoints[:5]]}  # fmt: skip
    if not plan.ok:
        warnings.append(plan.why_none())
    # Calibration views, planned as the session plans them, where the session runs: in this
    # site's world, which then also gives the survey view, or at the site the rig names.
    own = cfg.cameras.calibrated_at is None
    session = cfg if own else calibration_session_config(cfg)
    with SubseaWorld(session, 0, cache_dir=cache) as world:
        try:
            qs = plan_views(session, world.robot, world.read_joints(), 30,
                            np.random.default_rng(0))  # fmt: skip
            calibration = {"views_planned": len(qs), "asked": 30}
        except CalibrationSiteError as e:
            calibration = {"views_planned": 0, "asked": 30, "refused": str(e)}
            warnings.append(f"calibration: {e}")
        if own:
            view = world.capture_stereo().left.rgb
    calibration["at"] = "this site" if own else session.id
    if not own:
        with SubseaWorld(cfg, 0, cache_dir=cache) as world:
            view = world.capture_stereo().left.rgb
    grey = cv2.cvtColor(view, cv2.COLOR_RGB2GRAY)
    saturated = float(np.mean(grey >= 250))
    if saturated > SATURATED_SHARE:
        warnings.append(f"the lamps saturate {saturated:.0%} of the survey view")
    # Reach over the docking envelope, per interface.
    envelope = DockingEnvelope.from_config(cfg.drift.envelope)
    offsets = np.vstack([envelope.corners(), np.zeros((1, 6))])
    reach = {n: _reach(cad, T_panel_dock, n, i.kind, offsets) for n, i in cad.interfaces.items()}
    # Feature density, at a survey's resolution.
    level = panel_map.scale_px_per_mm
    at = np.unique(level)[np.argmin(np.abs(np.log(np.unique(level) / SURVEY_PX_PER_MM)))]
    grid = _density(panel_map.points_panel[level == at], cad.size_m)
    for name, iface in cad.interfaces.items():
        r = reach[name]
        if r["reachable_fraction"] < 1.0:
            warnings.append(f"{name}: the {r['program']} poses are out of reach from "
                            f"{1 - r['reachable_fraction']:.0%} of the docking envelope")
        elif r["least_margin_deg"] is not None and r["least_margin_deg"] < math.degrees(
            min(LIMIT_MARGIN_RAD, SINGULAR_MARGIN_RAD)
        ):
            warnings.append(f"{name}: within {r['least_margin_deg']:.1f} deg of a joint limit "
                            "or singularity somewhere in the envelope")  # fmt: skip
        x, y = iface.center_m
        w, h = cad.size_m
        col = int(np.clip((x + w / 2) / w * grid.shape[1], 0, grid.shape[1] - 1))
        row = int(np.clip((h / 2 - y) / h * grid.shape[0], 0, grid.shape[0] - 1))
        around = grid[max(0, row - 1):row + 2, max(0, col - 1):col + 2]
        r["features_around"] = float(around.mean())
        if around.mean() < LOW_TEXTURE_FEATURES:
            warnings.append(f"{name} is in a low-texture region: {around.mean():.0f} mapped "
                            f"features per {100 * CELL_M:.0f} cm cell around it")  # fmt: skip
    per_program = {}
    files = {"reach_map": str(out / "reach_map.png"),
             "feature_density": str(out / "feature_density.png")}  # fmt: skip
    for program in programs:
        r = _reach_program(cad, T_panel_dock, program, offsets)
        per_program[program.name] = r
        for name, got in r.items():
            if got["reachable_fraction"] < 1.0:
                warnings.append(f"{program.name}: its poses at {name} are out of reach from "
                                f"{1 - got['reachable_fraction']:.0%} of the docking envelope")
    out.mkdir(parents=True, exist_ok=True)
    _draw(texture, cad, grid, reach, out)
    for program in programs:
        path = out / f"reach_{program.name}.png"
        _draw_reach(texture, cad, per_program[program.name], path)
        files[f"reach_{program.name}"] = str(path)
    report = {
        "command": "site",
        "env": cfg.id,
        "survey_views": survey,
        "calibration_views": calibration,
        "interfaces": reach,
        "programs": per_program,
        "feature_density": {"cell_m": CELL_M, "px_per_mm": float(at), "per_cell": grid.tolist(),
                            "median": float(np.median(grid)), "min": int(grid.min())},
        "survey_view_saturated_share": saturated,
        "warnings": warnings,
        "files": files,
        "versions": package_versions("ta40_task", "numpy", "opencv-python-headless"),
    }  # fmt: skip
    text = json.dumps(report, indent=2)
    write_atomic(out / "site.json", lambda p: Path(p).write_text(text))
    return report

