"""``ta40 plan``: the dive plan, one self-contained page an engineer reads before the dive.

It gathers what the other commands say of a site and its programs into ``plan.json``, and
renders that JSON, and nothing else, into ``plan.html`` (the JSON inline as its twin, the charts
inline as images):

- the site (``ta40 site``): survey views, calibration views, reach, features, warnings;
- the rig's calibration: its session's figures against the gate, its repairs, or its refusal;
- per program (``ta40 validate``): the verdict, the docking box drawn over the envelope, the
  predicted closed-loop success with its interval;
- the operability limits (``ta40 envelope``, searched now or read from an earlier search): the
  design and operational limit of each sea-state axis, with its chart, against the site's own
  sea state;
- what to watch for: every warning and reason above, gathered.
"""

from __future__ import annotations

import base64
import html
import json
import math
from pathlib import Path

from ta40_task.apps.envelope import ENVELOPE_FILE, EnvelopeSpec, run_envelope
from ta40_task.config import load_env
from ta40_task.errors import TA40Error
from ta40_task.fileio import dumps_strict, write_atomic
from ta40_task.versions import package_versions

PLAN_FORMAT = 1
"""The layout of ``plan.json``."""


class PlanError(TA40Error, ValueError):
    """A plan cannot be made as asked; the message names the argument or file."""


def _field(cfg_dump: dict, path: str):
    node = cfg_dump
    for key in path.split("."):
        if not isinstance(node, dict) or key not in node:
            return None
        node = node[key]
    return node


def _limits(envelope: dict, env_dir: Path, dump: dict) -> list[dict]:
    """Each axis's limits from an ``envelope.json``, against the site's own value of the field."""
    out = []
    for a in envelope.get("axes", []):
        chart = env_dir / f"envelope_{a['axis'].replace('.', '_')}.png"
        here = _field(dump, a["axis"])
        op = a["operational_limit"]
        out.append({**{k: a[k] for k in ("axis", "design_limit", "operational_limit",
                                         "first_failing", "beyond_grid", "below_grid",
                                         "episodes", "damaged")},
                    "alpha": envelope["alpha"], "site_value": here,
                    "within_operational": None if here is None or op is None else bool(here <= op),
                    "chart": str(chart) if chart.is_file() else None})  # fmt: skip
    return out


def _earlier_searches(dirs: tuple[Path, ...], env_id: str) -> dict[str, tuple[dict, Path]]:
    """The ``envelope.json`` of each directory, by the program it searched.

    Raises:
        PlanError: For a directory without one, or one that searched another site.
    """
    found: dict[str, tuple[dict, Path]] = {}
    for d in dirs:
        path = Path(d) / ENVELOPE_FILE
        if not path.is_file():
            raise PlanError(f"--envelope {d}: no {ENVELOPE_FILE} there (run ta40 envelope "
                            "first, or give --axis)")  # fmt: skip
        try:
            report = json.loads(path.read_text())
            name, env_of = report["task_name"], report["env"]
        except (ValueError, KeyError, TypeError):
            raise PlanError(f"--envelope {d}: {ENVELOPE_FILE} is not a ta40 envelope "
                            "report") from None  # fmt: skip
        if env_of != env_id:
            raise PlanError(f"--envelope {d}: a search of {env_of}, not of this site {env_id}")
        found[name] = (report, Path(d))
    return found


def make_plan(
    env: str,
    tasks: tuple[str, ...],
    out: Path,
    *,
    envelope_dirs: tuple[Path, ...] = (),
    search: EnvelopeSpec | None = None,
    seed: int = 0,
    cache_dir: Path | None = None,
) -> dict:
    """Run the plan's commands for a site and its programs and write ``plan.json`` and
    ``plan.html`` into ``out``.

    Args:
        env: The site (environment id, name or YAML path).
        tasks: Its programs (names or YAML paths), one at least.
        out: Output directory.
        envelope_dirs: Directories holding earlier ``ta40 envelope`` searches of this site, a
            program each.
        search: The axes, rule and workers of a search to run now for every program without an
            earlier one (into ``out/envelope/PROGRAM``; its ``env``, ``task`` and ``out`` are
            replaced). None: no search; the programs without one have no limits.
        seed: Seed of validate's dockings.
        cache_dir: Cache root; None is the default.

    Returns:
        The plan (as written to ``plan.json``).

    Raises:
        PlanError: For a bad argument; the commands' own errors for bad files.
    """
    import dataclasses

    from ta40_task.apps.site_report import site_report
    from ta40_task.apps.validate import validate_program
    from ta40_task.sim.calibration_site import CalibrationRefusedError, session_report
    from ta40_task.tasks.schema import load_task

    if not tasks:
        raise PlanError("--task: expected at least one program")
    cfg = load_env(env)
    names = [load_task(t).name for t in tasks]  # a bad program is refused before any work
    earlier = _earlier_searches(tuple(envelope_dirs), cfg.id)
    unused = sorted(set(earlier) - set(names))
    if unused:
        raise PlanError(f"--envelope: a search of {unused[0]}, which is not among the --task "
                        "programs")  # fmt: skip
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    site = site_report(env, out / "site", cache_dir=cache_dir, tasks=tasks)
    try:
        _, report = session_report(cfg, 0, cache_dir)
        calibration = {"accepted": True, "report": report}
    except CalibrationRefusedError as exc:
        calibration = {"accepted": False, "refusal": str(exc), "gate": exc.gate,
                       "repairs": list(exc.repairs)}  # fmt: skip
    dump = cfg.model_dump(mode="json")
    warnings = [f"site: {w}" for w in site.get("warnings", [])]
    if not calibration["accepted"]:
        warnings.append(f"calibration: {calibration['refusal']}")
    else:
        warnings += [f"calibration repaired: {r}" for r in calibration["report"].get("repairs", [])]
    programs = []
    for task, name in zip(tasks, names, strict=True):
        png = out / f"validate_{name}.png"
        rep = validate_program(task, env, seed=seed, envelope_png=png, cache_dir=cache_dir)
        if name in earlier:
            envelope, env_dir = earlier[name]
        elif search is not None:
            env_dir = out / "envelope" / name
            envelope = run_envelope(dataclasses.replace(search, env=env, task=task, out=env_dir,
                                                        resume=True))  # fmt: skip
        else:
            envelope, env_dir = None, None
        limits = [] if envelope is None else _limits(envelope, env_dir, dump)
        programs.append({"task": name, "report": rep, "chart": png.name, "limits": limits,
                         "envelope": None if envelope is None else {
                             k: envelope[k] for k in ("alpha", "alpha_source", "rule", "seed",
                                                      "episodes", "damaged")}})  # fmt: skip
        warnings += [f"{name}: {w}" for w in rep["verdict_reasons"] + rep["warnings"]]
        if envelope is None:
            warnings.append(f"{name}: no operability search: the sea state it holds up to is "
                            "unknown (ta40 envelope, or ta40 plan --axis)")  # fmt: skip
        for lim in limits:
            if lim["below_grid"]:
                warnings.append(f"{name}: it does not hold even at the lowest {lim['axis']} "
                                "searched")  # fmt: skip
            elif lim["within_operational"] is False:
                warnings.append(f"{name}: the site's {lim['axis']} {lim['site_value']:g} is "
                                f"beyond its operational limit "
                                f"{lim['operational_limit']:.3g}")  # fmt: skip
            if lim["damaged"]:
                warnings.append(f"{name}: {lim['damaged']} episodes of its {lim['axis']} search "
                                "were damaged")  # fmt: skip
    plan = {
        "format": PLAN_FORMAT,
        "command": "plan",
        "env": cfg.id,
        "description": cfg.description,
        "tasks": names,
        "site": site,
        "calibration": calibration,
        "programs": programs,
        "warnings": warnings,
        "versions": package_versions("ta40_task", "numpy", "pybullet", "opencv-python-headless"),
    }
    text = dumps_strict(plan, indent=2)
    write_atomic(out / "plan.json", lambda p: p.write_text(text))
    page = render_plan(json.loads(text), _images(plan, out))
    write_atomic(out / "plan.html", lambda p: p.write_text(page, encoding="utf-8"))
    return plan


def _images(plan: dict, out: Path) -> dict[str, str]:
    """The charts the plan names, as data URIs, by the name the plan gives them."""
    names = [("site/reach_map.png", out / "site" / "reach_map.png"),
             ("site/feature_density.png", out / "site" / "feature_density.png")]  # fmt: skip
    names += [(p["chart"], out / p["chart"]) for p in plan["programs"]]
    names += [(lim["chart"], Path(lim["chart"])) for p in plan["programs"] for lim in p["limits"]
              if lim["chart"]]  # fmt: skip
    found = {}
    for key, path in names:
        if path.is_file():
            found[key] = "data:image/png;base64," + base64.b64encode(path.read_bytes()).decode()
    return found


# --- the page: the plan's JSON in, HTML out ----------------------------------------------------

_CSS = """
body{font-family:system-ui,sans-serif;max-width:60rem;margin:2rem auto;padding:0 1rem;
color:#1d2733;line-height:1.4}
h1{margin-bottom:.2rem}h2{border-bottom:2px solid #d0d7de;padding-bottom:.2rem;margin-top:2rem}
table{border-collapse:collapse;margin:.5rem 0}td,th{border:1px solid #d0d7de;padding:.25rem .6rem;
text-align:left}th{background:#f3f5f7}.verdict{font-size:1.2rem;font-weight:600;padding:.4rem .8rem;
border-radius:.3rem;display:inline-block}.feasible{background:#dff5e1}.box{background:#fff4cc}
.infeasible{background:#fde2e1}img{max-width:100%;border:1px solid #d0d7de;margin:.5rem 0}
.warn li{margin:.2rem 0}.muted{color:#57606a;font-size:.9rem}
"""


def _e(x) -> str:
    return html.escape(str(x))


def _num(x, fmt: str = ".3g", unit: str = "") -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "n/a"
    return f"{x:{fmt}}{unit}"


def _pct(x) -> str:
    return "n/a" if x is None else f"{100 * x:.0f} %"


def _table(head: tuple[str, ...], rows: list[tuple]) -> str:
    th = "".join(f"<th>{_e(h)}</th>" for h in head)
    body = "".join("<tr>" + "".join(f"<td>{c}</td>" for c in row) + "</tr>" for row in rows)
    return f"<table><tr>{th}</tr>{body}</table>"


def _img(images: dict[str, str], key: str | None, alt: str) -> str:
    if key is None or key not in images:
        return f'<p class="muted">({_e(alt)}: no chart)</p>'
    return f'<img src="{images[key]}" alt="{_e(alt)}">'


def render_plan(plan: dict, images: dict[str, str]) -> str:
    """The dive plan's page: a pure function of the plan's JSON (and its charts, as data URIs).

    Args:
        plan: ``plan.json``'s content.
        images: Data URIs of the charts, by the names the plan gives them.

    Returns:
        One self-contained HTML page, with the plan's JSON inline (``<script
        type="application/json" id="plan-data">``).
    """
    parts = [f"<h1>Dive plan: {_e(plan['env'])}</h1>",
             f'<p class="muted">{_e(plan["description"])}; programs '
             f'{_e(", ".join(plan["tasks"]))}</p>']  # fmt: skip
    # What to watch for, first: it is what the engineer must act on.
    parts.append("<h2>What to watch for</h2>")
    if plan["warnings"]:
        parts.append('<ul class="warn">' + "".join(f"<li>{_e(w)}</li>" for w in plan["warnings"])
                     + "</ul>")  # fmt: skip
    else:
        parts.append("<p>No warnings.</p>")
    parts.append("<h2>Verdicts and expected success</h2>")
    for p in plan["programs"]:
        r = p["report"]
        css = {"feasible": "feasible", "infeasible": "infeasible"}.get(r["verdict"], "box")
        box = r["docking_box"]
        x, y, z, roll, pitch, yaw = box["half_widths_mm_deg"]
        pred = r["predicted_success"]
        parts.append(f"<h3>{_e(p['task'])}</h3>")
        parts.append(f'<p><span class="verdict {css}">{_e(r["verdict"])}</span></p>')
        rows = [
            ("predicted closed-loop success", f"{_pct(pred['p'])} (95 % {_pct(pred['interval'][0])}"
                                              f" to {_pct(pred['interval'][1])})"),
            ("docking box (half-widths)", f"{x:.0f}, {y:.0f}, {z:.0f} mm; {roll:.1f}, {pitch:.1f}, "
                                          f"{yaw:.1f} deg ({box['scale']:.0%} of the envelope)"),
            ("dockings the executor can carry out",
             f"{r['envelope_reach']['passed']} of {r['envelope_reach']['of']} drawn"),
            ("... with the margins", f"{r['envelope_pass']['passed']} of "
                                     f"{r['envelope_pass']['of']} drawn"),
        ]  # fmt: skip
        loop = pred["factors"]["loop"]
        rows.append(("the loop's record", f"{loop['passed']} of {loop['of']} on "
                                          f"{loop['source']}: {loop['share']:.3f} for its next "
                                          "episode"))  # fmt: skip
        sp = r["survey_preview"]
        if sp is not None:
            rows.append(("survey preview", f"{sp['localised']} of {sp['surveys']} localised, "
                                           f"{_e(sp['water'])} water, {_e(sp['calibration'])}"))
        parts.append(_table(("figure", "value"), [(_e(a), _e(b)) for a, b in rows]))
        if r["verdict_reasons"]:
            parts.append("<ul>" + "".join(f"<li>{_e(w)}</li>" for w in r["verdict_reasons"])
                         + "</ul>")  # fmt: skip
        parts.append(_img(images, p["chart"], f"the dockings tried for {p['task']}"))
    parts.append("<h2>Operability limits</h2>")
    for p in plan["programs"]:
        parts.append(f"<h3>{_e(p['task'])}</h3>")
        if not p["limits"]:
            parts.append("<p>No operability search for this program.</p>")
        for lim in p["limits"]:
            rows = [("design limit", _num(lim["design_limit"])
                     + (" (the top of the search: it holds there)" if lim["beyond_grid"] else "")),
                    ("operational limit", f"{_num(lim['operational_limit'])} (alpha "
                                          f"{_num(lim['alpha'])}, DNV-ST-N001)"),
                    ("first level that failed", _num(lim["first_failing"])),
                    ("the site's own value", _num(lim["site_value"])),
                    ("episodes searched; damaged",
                     f"{lim['episodes']}; {lim['damaged']}")]  # fmt: skip
            parts.append(f"<h4>{_e(lim['axis'])}</h4>")
            parts.append(_table(("figure", "value"), [(_e(a), _e(b)) for a, b in rows]))
            alt = f"success of {p['task']} against {lim['axis']}"
            parts.append(_img(images, lim["chart"], alt))
    parts.append("<h2>Calibration</h2>")
    cal = plan["calibration"]
    gate = cal["report"].get("gate") if cal["accepted"] else cal.get("gate")
    parts.append("<p>" + ("The rig passed its calibration gate." if cal["accepted"] else
                          f"The rig was refused: {_e(cal['refusal'])}") + "</p>")  # fmt: skip
    if gate:
        rows = [(_e(name), _num(f["value"], ".4g"), _num(f["limit"], "g"),
                 "ok" if f["ok"] else "FAIL") for name, f in gate["figures"].items()]  # fmt: skip
        parts.append(_table(("figure", "value", "limit", ""), rows))
    repairs = cal["report"].get("repairs", []) if cal["accepted"] else cal.get("repairs", [])
    if repairs:
        parts.append("<p>Repairs: " + _e("; ".join(repairs)) + "</p>")
    parts.append("<h2>The site</h2>")
    s = plan["site"]
    sv, cv = s["survey_views"], s["calibration_views"]
    rows = [("survey views feasible", f"{sv['feasible']} of {sv['searched']}"),
            ("calibration views planned", f"{cv['views_planned']} of {cv['asked']}")]
    for name, r in s["interfaces"].items():
        rows.append((f"{name} ({r['program']})",
                     f"reached from {_pct(r['reachable_fraction'])} of the envelope"))  # fmt: skip
    parts.append(_table(("figure", "value"), [(_e(a), _e(b)) for a, b in rows]))
    parts.append(_img(images, "site/reach_map.png", "reach over the face"))
    parts.append(_img(images, "site/feature_density.png", "mapped features per cell"))
    twin = json.dumps(plan).replace("</", "<\\/")
    versions = ", ".join(f"{k} {v}" for k, v in plan["versions"].items())
    return (
        "<!DOCTYPE html><html lang=\"en\"><head><meta charset=\"utf-8\">"
        f"<title>Dive plan: {_e(plan['env'])}</title><style>{_CSS}</style></head><body>"
        + "".join(parts)
        + f'<p class="muted">Generated by ta40 plan from plan.json ({_e(versions)}).</p>'
        + f'<script type="application/json" id="plan-data">{twin}</script>'
        + "</body></html>"
    )
