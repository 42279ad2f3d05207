"""``ta40 validate``: can this program run at this site, how well must the pilot dock, and how
likely is the closed loop to succeed?

The docking envelope's 64 corners, the nominal dock and N seeded samples (drawn as the simulator
docks). For each docking the program is planned from the survey pose (as the executor would,
with the design camera mount), and checked:
- every waypoint reachable, with a joint-limit margin and a singularity margin;
- every segment planned (Ruckig durations, the sampled trajectory within all limits);
- no collision of the arm or tool with the panel, the receptacles, the ROV or the sea floor
  (``CadPlanChecker``, the check the executor makes before every motion), except the tool on
  the valve's bucket and paddle while turning, or the interface a line leaves, which the task
  expects.

The survey is then simulated in the site's water with the calibrated rig (or its design values
before any calibration). The verdict (``Verdict``) is graded: feasible; feasible if docked within
the docking box (the largest scaled copy of the envelope in which the executor can carry out
every docking tried); or infeasible. The predicted closed-loop success for a docking drawn from
the envelope is the share of drawn dockings the executor can carry out, times the share of
surveys that localise, times the chance of the loop's next success from its own record with
the tool on the sites most like this one (``loop_factor``). Dockings that keep less than the
margins are warnings, not refusals: the executor carries them out.
"""

from __future__ import annotations

import enum
import json
import math
from pathlib import Path

import numpy as np

from ta40_task.apps.campaign import wilson95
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
        scale: The docking box's scale (``docking_box.scale``).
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


DEFAULT_SAMPLES = 50
"""Dockings drawn from the envelope, besides its 64 corners and the nominal dock: the
command's default, and the pytest plugin's."""
PREVIEW_SURVEYS = 5
"""Simulated surveys of the CAD face: the share that localises is the survey's part of the
predicted success."""
MIN_PREDICTED = 0.5
"""Below this predicted success a program is infeasible at the site."""
LOOP_RECORD = Path(__file__).with_name("loop_record.json")
"""The closed loop's record per tool: on the reference site, and over generated sites
(``scripts/measure_loop.py``)."""
LOOP_RECORD_FORMAT = 2
MIN_STYLE_EPISODES = 40
"""Fewest episodes on generated sites with a face style for the loop's record there to be the
prediction's factor for a site with that face (else the record over all generated sites)."""


def loop_record(tool: ToolKind, path: Path = LOOP_RECORD) -> dict:
    """The closed loop's record with ``tool``: what the loop itself achieves where the arm
    reaches and the cameras localise (``scripts/measure_loop.py``).

    Returns:
        ``{"env", "task", "episodes", "successes", "damaged", "wilson95", "seeds", ...}`` on the
        reference site, with ``"sites"`` where a site trial was folded in: the same counts over
        the closed-loop episodes on the generated sites ``validate`` called feasible, in all
        and ``"by_style"`` (the face's texture style).

    Raises:
        ValidateError: If the record is missing, of another format, or lacks the tool.
    """
    try:
        record = json.loads(Path(path).read_text())
        if record.get("format") != LOOP_RECORD_FORMAT:
            raise ValidateError(f"{path}: format {record.get('format')!r}, expected "
                                f"{LOOP_RECORD_FORMAT} (run scripts/measure_loop.py)")  # fmt: skip
        entry = record["by_tool"][tool.value]
        int(entry["episodes"]), int(entry["successes"])
        sites = entry.get("sites")
        if sites is not None:
            int(sites["trial"]["seed"])
            for block in (sites, *sites["by_style"].values()):
                int(block["episodes"]), int(block["successes"])
    except (OSError, ValueError, KeyError, TypeError, AttributeError) as exc:
        if isinstance(exc, ValidateError):
            raise
        raise ValidateError(f"{path}: no loop record for the {tool.value} tool "
                            f"({type(exc).__name__}; run scripts/measure_loop.py)") from None
    return {**entry, "commit": record.get("commit"), "command": record.get("command")}


class Verdict(str, enum.Enum):
    """What ``ta40 validate`` says of a program at a site."""

    FEASIBLE = "feasible"
    """Every docking tried passes with the margins, and every simulated survey localised."""
    WITHIN_BOX = "feasible if docked within BOX"
    """The program passes wherever the vehicle docks inside the docking box (a scaled copy of
    the envelope around the nominal dock); outside it, some dockings fail."""
    INFEASIBLE = "infeasible"
    """No go: the predicted success is below ``MIN_PREDICTED``, the rig failed its calibration,
    or the program fails at the nominal dock."""


def survey_preview(
    cfg, seed: int, task: str | Path | None = None, cache_dir: Path | None = None
) -> dict:
    """Will the cameras find the base at this site? Before any dive, the survey is simulated
    ``PREVIEW_SURVEYS`` times as the executor flies it (``Executor.survey``: its planned views,
    its fall-backs, fused weak views), in the site's water, on the panel's CAD face (not as
    built: the wear is not known before the dive, and only makes it harder), the vehicle
    docked anywhere in the envelope and still. The rig is the calibrated one where its session
    has run (``calibration_site.cached_calibration``), else its design values; which one is
    said.

    Args:
        cfg: The environment.
        seed: First seed of the simulated surveys.
        task: The program whose tool the arm carries; None is the environment's own.
        cache_dir: Cache root; None is the default.

    Returns:
        ``{"surveys", "localised", "share", "water", "calibration", "ok", "why"}``: ``ok`` if
        every survey localised; ``why`` says what failed ("" if none did); ``calibration``
        names the rig used.

    Raises:
        CalibrationRefusedError: If the rig's calibration session ran and failed its gate.
    """
    from ta40_task.apps.localise import run_localise
    from ta40_task.control.localiser import design_calibration
    from ta40_task.faults import FaultsConfig
    from ta40_task.sim.calibration_site import cached_calibration

    calib = cached_calibration(cfg, seed=0, cache_dir=cache_dir)
    if calib is None:
        calib = design_calibration(SurveyRig.design(cfg.cameras))
        which = "the rig's design values (no calibration session has run for this rig)"
    else:
        which = "the calibrated rig"
    flat = cfg.with_overrides({"site": {"panel": {"as_built": {"level": 0.0}}},
                               "drift": {"profile": "docked"}})  # fmt: skip
    flat = flat.model_copy(update={"faults": FaultsConfig()})
    got = run_localise(flat, PREVIEW_SURVEYS, 10_000 + seed, calib, which, cache_dir=cache_dir,
                       task=task)  # fmt: skip
    n, k = PREVIEW_SURVEYS, int(got["localised"])
    why = "" if k == n else (
        f"survey: the cameras localised the panel in only {k} of {n} simulated surveys of "
        f"its CAD face in {cfg.water.type.value} water with {which} (failures: "
        + ", ".join(f"{v} {r}" for r, v in got["failures_by_reason"].items())
        + "); the face as built can only be harder to see"
    )  # fmt: skip
    return {"surveys": n, "localised": k, "share": k / n, "water": cfg.water.type.value,
            "calibration": which, "ok": k == n, "why": why}  # fmt: skip


def _sea_warnings(cfg) -> list[str]:
    """What the site's own current gusts mean for the loop: the prediction assumes a sea the
    task holds in, and the executor does not engage in gusts faster than it survives."""
    from ta40_task.config import DriftProfileName
    from ta40_task.control.supervisor import SupervisorConfig

    d = cfg.drift
    if d.profile is not DriftProfileName.SURGE or d.gust_rate_per_min <= 0:
        return []
    peak = math.pi * d.gust_amplitude_mm / d.gust_duration_s
    survivable = 1e3 * SupervisorConfig().sea_survivable_m_s
    out = [f"the site has current gusts ({d.gust_amplitude_mm:g} mm over {d.gust_duration_s:g} s, "
           f"{d.gust_rate_per_min:g} a minute, {peak:.0f} mm/s at their peak): the predicted "
           "success holds only within the task's operability limit (ta40 envelope)"]  # fmt: skip
    if peak > survivable:
        out.append(f"the site's gusts peak at {peak:.0f} mm/s, faster than the {survivable:.0f} "
                   "mm/s the executor engages in: expect aborts with cause sea_state")  # fmt: skip
    return out


def loop_factor(loop: dict, cfg) -> dict:
    """The loop's part of a site's predicted success: the chance that its next episode there
    succeeds, from the record of the sites most like it.

    The record taken: the reference site's, for the reference site itself; elsewhere the
    record on generated sites with the same face style (with at least
    ``MIN_STYLE_EPISODES`` episodes), else over all generated sites, else (no site trial
    folded in) the reference site's. From its ``k`` successes in ``n`` episodes the chance is
    ``(k + 1) / (n + 2)`` (Laplace's rule of succession: a uniform prior on the loop's
    success): a record without a failure does not promise certainty, 200 of 200 gives 0.995.

    Args:
        loop: The tool's record (``loop_record``).
        cfg: The site's environment (its id, and its face's style from the CAD).

    Returns:
        ``_share(k, n)`` of the record taken, with ``share`` that chance (None without
        episodes), ``rate`` ``k / n`` (``wilson95`` is its interval) and ``source``, which
        record it is.
    """
    sites = loop.get("sites")
    block, source = loop, f"the reference site ({loop['env']})"
    if sites is not None and cfg.id != load_env(loop["env"]).id:
        style = cfg.site.panel.texture.style.value
        trial = f"site trial seed {sites['trial']['seed']}"
        same = sites["by_style"].get(style)
        if same is not None and same["episodes"] >= MIN_STYLE_EPISODES:
            block, source = same, f"generated sites with a {style} face ({trial})"
        else:
            block, source = sites, f"generated sites ({trial})"
    k, n = int(block["successes"]), int(block["episodes"])
    out = _share(k, n)
    return {**out, "rate": out["share"], "share": (k + 1) / (n + 2) if n else None,
            "source": source}  # fmt: skip


def _box_scale(norm: np.ndarray, good: np.ndarray) -> float:
    """The scale of the largest copy of the envelope (its ``norm``: each docking's largest
    offset as a share of the half-widths) that holds only ``good`` dockings: up to the largest
    good one nearer than the nearest bad one; 1 if none is bad."""
    if good.all():
        return 1.0
    first_bad = float(norm[~good].min())
    below = norm[good & (norm < first_bad)]
    return float(below.max()) if len(below) else 0.0


def _share(k: int, n: int) -> dict:
    lo, hi = wilson95(k, n)
    return {"passed": int(k), "of": int(n), "share": k / n if n else None, "wilson95": [lo, hi]}


def validate_program(
    task: str, env: str, samples: int = DEFAULT_SAMPLES, seed: int = 0, margin_deg: float = 5.0,
    singular_deg: float = 5.0, trajectory_out: Path | None = None,
    envelope_png: Path | None = None, cache_dir: Path | None = None,
) -> dict:  # fmt: skip
    """A program checked over the site's docking envelope, with a graded verdict and the
    closed-loop success it predicts.

    Every docking tried (the envelope's 64 corners, the nominal dock, ``samples`` drawn
    uniformly, as the simulator docks) is planned from the survey pose, as the executor would
    plan it, and checked twice: whether the executor can carry it out at all (every pose
    reachable, every segment planned within the limits, no collision: ``reach``), and whether
    it does so with the joint-limit and singularity margins (``pass``). The predicted
    success of a docking drawn from the envelope is the share of drawn dockings the executor
    can carry out, times the share of simulated surveys that localise, times the chance of the
    loop's next success from its record with this tool on the sites most like this one
    (``loop_factor``); each share has its Wilson interval (the loop's, of its rate), and the
    prediction the product of their bounds.

    With ``trajectory_out`` (``.csv`` or ``.json``), the plan for the nominal dock is written
    there (``write_trajectory``), whether or not the program is feasible. With
    ``envelope_png``, the dockings tried and the docking box are drawn there
    (``draw_envelope``).

    Returns:
        The JSON-ready report: ``verdict`` (a ``Verdict`` value) and ``verdict_reasons``,
        ``predicted_success``, ``envelope_reach`` and ``envelope_pass`` (shares of the drawn
        dockings), ``docking_box`` (the largest scaled copy of the envelope in which every
        docking tried passed), ``survey_preview``, ``feasible`` (the verdict is ``feasible``),
        the per-waypoint pass rates and the failures.
    """
    from ta40_task.sim.calibration_site import CalibrationRefusedError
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
    with CadPlanChecker(cfg, tool, cache_dir) as checker:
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
            blocking, marginal = [], []
            for w in check_waypoints(program, cad, robot, T_panel_base, survey_q):
                ok = w.reachable and w.limit_margin_rad >= margin and min(
                    w.wrist_margin_rad, w.elbow_margin_rad) >= singular  # fmt: skip
                passes[w.name] += ok
                if not w.reachable:
                    blocking.append(f"waypoint {w.name}: unreachable")
                elif not ok:
                    marginal.append(f"waypoint {w.name}: limit or singularity margin")
            plans = plan_program(program, cad, robot, T_panel_base, survey_q, CONTROL_DT_S)
            if k == NOMINAL_INDEX:
                nominal_plans = plans
            duration = sum(p.trajectory.duration_s for p in plans if p.trajectory is not None)
            for p in plans:
                if p.status.value != "ok":
                    blocking.append(f"segment {p.index} ({p.kind}): {p.status.value} {p.detail}")
            blocking += press_reasons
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
                    blocking.append(f"segment {p.index} ({p.kind}): {hit}")
                    break
            reasons = blocking + marginal
            results.append({"offset": off.tolist(), "corner": k < 64, "ok": not reasons,
                            "reach": not blocking, "duration_s": duration,
                            "reasons": reasons})  # fmt: skip
    if trajectory_out is not None:
        write_trajectory(nominal_plans, Path(trajectory_out))
    ok = np.array([r["ok"] for r in results])
    reach = np.array([r["reach"] for r in results])
    n = len(results)
    drawn = slice(NOMINAL_INDEX + 1, n)
    half = envelope.half_widths
    with np.errstate(divide="ignore", invalid="ignore"):
        norm = np.where(half > 0, np.abs(offsets) / half, 0.0).max(axis=1)
    # The docking box: the largest scaled copy of the envelope in which the executor can carry
    # out every docking tried (a bounding box of the good dockings would still span the whole
    # envelope with corners failing), up to the largest good one nearer than the nearest bad.
    scale = _box_scale(norm, reach)
    margin_scale = _box_scale(norm, ok)
    inside = (norm <= scale) & reach
    if envelope_png is not None:
        draw_envelope(offsets, reach, half, scale, Path(envelope_png))
    reasons: list[str] = []
    preview = None
    if not reach[NOMINAL_INDEX]:
        reasons.append("the program fails at the nominal dock: "
                       + results[NOMINAL_INDEX]["reasons"][0])  # fmt: skip
    else:
        try:  # only worth its seconds if the arm can carry the program out somewhere
            preview = survey_preview(cfg, seed, program.source, cache_dir)
        except CalibrationRefusedError as exc:
            reasons.append(f"the rig's {exc}")
    reach_share = _share(int(reach[drawn].sum()), n - NOMINAL_INDEX - 1)
    pass_share = _share(int(ok[drawn].sum()), n - NOMINAL_INDEX - 1)
    loop = loop_record(tool)
    loop_share = loop_factor(loop, cfg)
    warnings: list[str] = []
    survey_share = None
    if preview is not None:
        survey_share = _share(preview["localised"], preview["surveys"])
        # Independent factors: reached, localised, then carried out as the loop does.
        shares = (reach_share, survey_share, loop_share)
        shares = [f for f in shares if f["share"] is not None]  # no trials: no factor
        p = math.prod(f["share"] for f in shares)
        interval = [math.prod(f["wilson95"][0] for f in shares),
                    math.prod(f["wilson95"][1] for f in shares)]  # fmt: skip
    else:
        p, interval = 0.0, [0.0, 0.0]
    if reasons:
        verdict = Verdict.INFEASIBLE
    elif p < MIN_PREDICTED:
        verdict = Verdict.INFEASIBLE
        reasons.append(f"predicted success {p:.0%} is below {MIN_PREDICTED:.0%}"
                       + (f": {preview['why']}" if not preview["ok"] else ""))  # fmt: skip
    elif reach.all() and preview["ok"]:
        verdict = Verdict.FEASIBLE
    else:
        verdict = Verdict.WITHIN_BOX
        if not reach.all():
            first = next(r for r in results if not r["reach"])["reasons"][0]
            reasons.append(f"the executor cannot carry out {int((~reach).sum())} of {n} "
                           f"dockings tried (the first: {first}); dock within {scale:.0%} of "
                           "the envelope")  # fmt: skip
        if not preview["ok"]:
            reasons.append(preview["why"])
    warnings += _sea_warnings(cfg)
    marginal = int((reach & ~ok).sum())
    if marginal:
        first = next(r for r in results if r["reach"] and not r["ok"])["reasons"][0]
        warnings.append(f"{marginal} of {n} dockings tried keep less than the {margin_deg:g} deg "
                        f"joint-limit or {singular_deg:g} deg singularity margin (the first: "
                        f"{first}); with the margins, dock within {margin_scale:.0%} of the "
                        "envelope")  # fmt: skip
    box = {
        "scale": scale,
        "half_widths": (scale * half).tolist(),
        "half_widths_mm_deg": [*(1e3 * scale * half[:3]).tolist(),
                               *np.degrees(scale * half[3:]).tolist()],
        "dockings_inside": int(inside.sum()),
        "share_of_envelope": float(min(scale, 1.0) ** int((half > 0).sum())),
        "with_margins_scale": margin_scale,
        "units": "x, y, z m; roll, pitch, yaw rad (docked base frame)",
    }  # fmt: skip
    return {
        "command": "validate",
        "task": program.name,
        "env": cfg.id,
        "seed": seed,
        "n": n,
        "corners": 64,
        "samples": samples,
        "verdict": verdict.value,
        "verdict_reasons": reasons,
        "warnings": warnings,
        "feasible": verdict is Verdict.FEASIBLE,
        "predicted_success": {
            "p": p, "interval": interval,
            "from": "share of drawn dockings the executor can carry out x share of simulated "
                    "surveys that localise x the chance of the loop's next success from its "
                    "record on the sites most like this one (loop_record: the reference "
                    "site's for itself, else generated sites' with the same face; (k + 1) / "
                    "(n + 2))",
            "factors": {"reach": reach_share, "survey": survey_share, "loop": loop_share},
        },
        "loop_record": loop,
        "envelope_reach": reach_share,
        "envelope_pass": pass_share,
        "feasible_fraction": float(ok.mean()),
        "docking_box": box,
        "survey_preview": preview,
        "refusals": [] if verdict is not Verdict.INFEASIBLE else reasons,
        "waypoint_pass_rate": {name: passes[name] / n for name in names},
        "duration_s": {
            "median": float(np.median([r["duration_s"] for r in results])),
            "max": float(max(r["duration_s"] for r in results)),
        },
        "failures": [r for r in results if not r["ok"]][:20],
        "margins_deg": {"joint_limit": margin_deg, "singularity": singular_deg},
        "versions": package_versions("ta40_task", "numpy", "ruckig", "pybullet"),
    }
