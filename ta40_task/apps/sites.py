"""Seeded random work sites, and the trial that judges the tool on them (``ta40 sites``).

Sites the team has never seen judge the setup: the survey, the calibration, ``ta40 validate``'s
verdict and the closed loop. ``generate_site`` draws one from a ``numpy.random.Generator``
around a base environment, varying what differs from site to site and rig to rig:

| drawn | range |
|---|---|
| panel position (world, face centre) | x 1.75 to 2.0 m (reference 1.9), y ±0.2, z 1.05 to 1.35 |
| panel orientation | turned ±10 deg about the vertical, tipped ±5 deg |
| panel size | 1.0 to 1.5 m by 0.7 to 1.0 m |
| interfaces | 1 to 6 hot stabs and class-4 valves, 0.3 m apart; always the program's |
| face texture | style rich, plain or fouled (a third each), any seed, grime 0.3 to 0.9 |
| the face as built | the default wear level (``site.panel.as_built``), any seed |
| stereo baseline | 40 to 120 mm |
| camera mount | the reference's offsets ±15 mm, its tilt ±5 deg |
| intrinsics | fx 540 to 720 px, principal point ±8 px; the right within 1 % and 4 px |
| water | clear oceanic, coastal 1C or turbid 5C (a third each) |

A site is an environment file (YAML) like any other: ``ta40 campaign --env site.yaml`` runs it.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import time
from pathlib import Path

import numpy as np
import yaml

from ta40_task.apps.campaign import exit_with_parent, wilson95
from ta40_task.config import EnvConfig, TaskName, load_env
from ta40_task.errors import TA40Error
from ta40_task.fileio import write_atomic

TEXTURE_STYLES = ("rich", "plain", "fouled")
WATERS = ("clear_oceanic", "coastal_1c", "turbid_5c")
INTERFACE_SPACING_M = 0.3
"""Least distance between two interfaces' centres on a generated face."""
EDGE_M = 0.12
"""Least distance of an interface's centre from the face's edge (the schema asks 0.1)."""


class SiteTrialError(TA40Error, ValueError):
    """A site trial's arguments are invalid; the message names the argument."""


def _interfaces(g: np.random.Generator, size_m: tuple[float, float], task: TaskName) -> list[dict]:
    """1 to 6 interfaces spread over the face, the program's own first."""
    w, h = size_m
    n = int(g.integers(1, 7))
    needed = "hot_stab" if task is TaskName.HOT_STAB else "valve_class4"
    kinds = [needed] + [str(g.choice(["hot_stab", "valve_class4"])) for _ in range(n - 1)]
    centres: list[np.ndarray] = []
    out: list[dict] = []
    counts = {"hot_stab": 0, "valve_class4": 0}
    for kind in kinds:
        for _ in range(200):
            c = g.uniform([-w / 2 + EDGE_M, -h / 2 + EDGE_M], [w / 2 - EDGE_M, h / 2 - EDGE_M])
            if all(np.linalg.norm(c - o) >= INTERFACE_SPACING_M for o in centres):
                break
        else:
            continue  # the face is full
        centres.append(c)
        counts[kind] += 1
        k = counts[kind]
        # The shipped programs name HS-1 and V-101: the first of each kind carries that name.
        name = f"HS-{k}" if kind == "hot_stab" else f"V-{100 + k}"
        item = {"name": name, "kind": kind, "center_m": [round(float(c[0]), 4),
                                                          round(float(c[1]), 4)]}  # fmt: skip
        if kind == "valve_class4":
            item |= {"breakout_torque_nm": round(float(g.uniform(100.0, 180.0)), 1),
                     "running_torque_nm": round(float(g.uniform(50.0, 90.0)), 1)}  # fmt: skip
        out.append(item)
    return out


def draw_rig(g: np.random.Generator, base: EnvConfig) -> dict:
    """Draw one stereo rig around ``base``'s (see the module's table).

    Returns:
        The ``cameras`` overrides of an environment file, JSON- and YAML-ready.
    """
    cams = base.cameras
    m = cams.T_flange_left
    mount_xyz = [float(v + g.uniform(-0.015, 0.015)) for v in m.xyz_m]
    mount_rpy = [m.rpy_deg[0] + float(g.uniform(-5.0, 5.0)), m.rpy_deg[1], m.rpy_deg[2]]
    baseline = round(float(g.uniform(0.04, 0.12)), 4)
    fx = float(g.uniform(540.0, 720.0))
    left = {"fx": round(fx, 2), "fy": round(fx * float(g.uniform(0.998, 1.002)), 2),
            "cx": round(319.5 + float(g.uniform(-8, 8)), 2),
            "cy": round(239.5 + float(g.uniform(-8, 8)), 2), "width_px": 640, "height_px": 480}
    right = dict(left)
    right.update(fx=round(fx * float(g.uniform(0.99, 1.01)), 2),
                 cx=round(left["cx"] + float(g.uniform(-4, 4)), 2),
                 cy=round(left["cy"] + float(g.uniform(-4, 4)), 2))  # fmt: skip
    right["fy"] = right["fx"]
    return {
        "baseline_m": baseline,
        "T_flange_left": {"xyz_m": [round(v, 4) for v in mount_xyz],
                          "rpy_deg": [round(v, 3) for v in mount_rpy]},
        "left": left, "right": right,
    }  # fmt: skip


def generate_site(
    g: np.random.Generator, task: TaskName, index: int, base: EnvConfig, rig: dict | None = None
) -> dict:
    """Draw one site: the overrides of ``base`` that make it (see the module's table).

    Every site's rig is calibrated at ``base``'s site (``cameras.calibrated_at``), so that the
    sites sharing a rig and a water share one calibration.

    Args:
        g: The only source of randomness.
        task: The program the site must serve (its interface is always on the face).
        index: The site's number, for its id.
        base: The environment the site varies.
        rig: The site's rig (``draw_rig``), from a fleet that sites share; ``None`` draws the
            site's own. Either way ``g`` draws the same numbers, so the rest of the site is the
            same.

    Returns:
        The environment file's content: ``base``, ``id``, ``description`` and the overrides,
        JSON- and YAML-ready, plus ``site_params``: what was drawn, for the trial's records
        (not part of the environment file).
    """
    base_name = Path(base.source).stem if base.source else "subsea_panel"
    p = base.site.panel.T_world_panel
    xyz = [float(g.uniform(1.75, 2.0)), float(g.uniform(-0.2, 0.2)), float(g.uniform(1.05, 1.35))]
    rpy = [p.rpy_deg[0] + float(g.uniform(-5.0, 5.0)), p.rpy_deg[1],
           p.rpy_deg[2] + float(g.uniform(-10.0, 10.0))]  # fmt: skip
    size = (round(float(g.uniform(1.0, 1.5)), 3), round(float(g.uniform(0.7, 1.0)), 3))
    style = str(g.choice(TEXTURE_STYLES))
    texture = {"seed": int(g.integers(0, 2**31 - 1)), "px_per_mm": 2.0,
               "grime": round(float(g.uniform(0.3, 0.9)), 3), "style": style}  # fmt: skip
    own_rig = draw_rig(g, base)  # drawn even from a fleet, so that g's later draws are the same
    rig = own_rig if rig is None else rig
    baseline = rig["baseline_m"]
    water = str(g.choice(WATERS))
    interfaces = _interfaces(g, size, task)
    site_id = f"Site{index:04d}-v0"
    description = (f"generated site {index}: {style} face, {len(interfaces)} interfaces, "
                   f"{1e3 * baseline:.0f} mm baseline, {water} water")  # fmt: skip
    panel = {
        "T_world_panel": {"xyz_m": [round(v, 4) for v in xyz],
                          "rpy_deg": [round(v, 3) for v in rpy]},
        "size_m": list(size), "texture": texture, "interfaces": interfaces,
        "as_built": {"seed": int(g.integers(0, 2**31 - 1))},
    }  # fmt: skip
    cameras = {**rig, "calibrated_at": base_name}
    params = {
        "style": style, "baseline_mm": 1e3 * baseline, "water": water,
        "interfaces": len(interfaces), "fx_px": rig["left"]["fx"], "panel_xyz_m": xyz,
        "panel_yaw_deg": rpy[2] - p.rpy_deg[2],
    }  # fmt: skip
    return {
        "base": base_name,
        "id": site_id,
        "description": description,
        "site": {"panel": panel},
        "cameras": cameras,
        "water": {"type": water},
        "site_params": params,
    }


def write_site(site: dict, directory: Path) -> Path:
    """Write a generated site's environment file (without its ``site_params``)."""
    directory.mkdir(parents=True, exist_ok=True)
    path = directory / f"{site['id'].split('-')[0].lower()}.yaml"
    content = {k: v for k, v in site.items() if k != "site_params"}
    text = yaml.safe_dump(content, sort_keys=False)
    write_atomic(path, lambda tmp: Path(tmp).write_text(text))
    return path


def rig_label(params: dict) -> str:
    """A coarse rig class for the summary: the baseline's band."""
    b = params["baseline_mm"]
    if b < 70:
        return "baseline < 70 mm"
    return "baseline 70-95 mm" if b < 95 else "baseline >= 95 mm"


def trial_site(path: Path, params: dict, task: str, seed: int, closed: int, open_: int) -> dict:
    """Judge one site: ``validate``'s verdict, then seeded closed- and open-loop episodes.

    Episodes run whatever the verdict says, so the verdict itself is judged: success on sites
    by verdict, and against the success it predicted. A site whose setup refuses (the survey or
    the calibration) is recorded with the reason; its episodes did not run.
    """
    from ta40_task.apps.run import EpisodeRunner
    from ta40_task.apps.validate import validate_program
    from ta40_task.control.executor import Mode

    t0 = time.perf_counter()
    rec: dict = {"site": str(path.name), **params, "task": task}
    try:
        report = validate_program(task, str(path), seed=seed)
        rec["verdict"] = report["verdict"]
        rec["predicted_success"] = report["predicted_success"]["p"]
        rec["predicted_factors"] = {k: None if f is None else f["share"]
                                    for k, f in report["predicted_success"]["factors"].items()}
        rec["loop_source"] = report["predicted_success"]["factors"]["loop"]["source"]
        rec["docking_box_scale"] = report["docking_box"]["scale"]
        rec["validate_reasons"] = report["verdict_reasons"][:5]
    except TA40Error as e:
        rec["verdict"] = "refused"
        rec["predicted_success"] = 0.0
        rec["docking_box_scale"] = 0.0
        rec["validate_reasons"] = [str(e)]
    rec["feasible"] = rec["verdict"] == "feasible"
    rec["closed_planned"] = closed
    episodes = []
    try:
        with EpisodeRunner(str(path), task) as runner:
            for k in range(closed):
                r = runner.run(seed + k, Mode.CLOSED)
                episodes.append({"mode": "closed", "seed": seed + k,
                                 "outcome": r.outcome_class.value, "reason": r.reason})  # fmt: skip
            for k in range(open_):
                r = runner.run(seed + k, Mode.OPEN)
                episodes.append({"mode": "open", "seed": seed + k,
                                 "outcome": r.outcome_class.value, "reason": r.reason})  # fmt: skip
        rec["setup"] = "ok"
    except TA40Error as e:
        rec["setup"] = str(e)
    rec["episodes"] = episodes
    rec["wall_s"] = time.perf_counter() - t0
    return rec


def _trial(args: tuple) -> dict:
    return trial_site(*args)


def _session_key(path: Path) -> str:
    """The calibration a site's rig shares (its cache file's name)."""
    from ta40_task.sim.calibration_site import calibration_cache_key, calibration_session_config

    return calibration_cache_key(calibration_session_config(load_env(path)), 0)


def _calibrate(path: Path) -> None:
    """Calibrate a site's rig into the cache; a refusal is the site's, recorded by its trial."""
    from ta40_task.sim.calibration_site import calibration_for_env

    with contextlib.suppress(TA40Error):
        calibration_for_env(str(path), seed=0)


def site_outcomes(record: dict) -> list[bool]:
    """Each planned closed-loop episode of a site's record: succeeded or not. Episodes planned on
    a site whose setup then refused did not run, and count as failures."""
    got = [e["outcome"] == "success" for e in record["episodes"] if e["mode"] == "closed"]
    return got + [False] * (record.get("closed_planned", len(got)) - len(got))


def _judged(recs: list[dict]) -> dict:
    """The planned closed-loop episodes of some site records: how many succeeded, with the
    Wilson interval, and the sites whose setup refused."""
    ys = [y for r in recs for y in site_outcomes(r)]
    k, n = sum(ys), len(ys)
    lo, hi = wilson95(k, n)
    return {"sites": len(recs), "episodes": n, "successes": k,
            "success_rate": k / n if n else None, "wilson95": [lo, hi],
            "setup_failed": sum(r["setup"] != "ok" for r in recs)}  # fmt: skip


def loop_on_sites(records: list[dict], trial: dict) -> dict:
    """The closed loop's record over a trial's sites that ``validate`` called feasible (every
    docking tried carried out, every simulated survey localised): what the loop achieves where
    the arm reaches and the cameras localise, on sites like those the tool meets, in all and
    by the face's texture style (``validate.loop_factor``).

    Args:
        records: The trial's site records (``sites.jsonl``).
        trial: The trial's settings as its summary names them (``seed``, ``count``, ``rigs``,
            ``closed_per_site``, ``task``).

    Returns:
        ``{"what", "trial", "sites", "episodes", "successes", "damaged", "wilson95",
        "by_style"}``, JSON-ready.
    """

    def block(recs: list[dict]) -> dict:
        j = _judged(recs)
        damaged = sum(e["outcome"] == "damaged" for r in recs for e in r["episodes"]
                      if e["mode"] == "closed")  # fmt: skip
        return {"sites": j["sites"], "episodes": j["episodes"], "successes": j["successes"],
                "damaged": damaged, "wilson95": j["wilson95"]}  # fmt: skip

    feasible = [r for r in records if r["verdict"] == "feasible"]
    styles = sorted({r["style"] for r in feasible})
    return {
        "what": "closed-loop episodes on the generated sites ta40 validate called feasible",
        "trial": {k: trial[k] for k in ("seed", "count", "rigs", "closed_per_site", "task")},
        **block(feasible),
        "by_style": {st: block([r for r in feasible if r["style"] == st]) for st in styles},
    }


def summarise(records: list[dict]) -> dict:
    """The trial's figures: success by verdict and against the predicted success, damage,
    refusals, per class of site.

    A closed-loop episode planned on a site whose setup then refused did not run: it counts as
    a failure of that site's verdict and prediction (``setup_failed``), as it would at sea.
    """

    def rate(eps: list[dict], cls: str) -> float | None:
        return sum(e["outcome"] == cls for e in eps) / len(eps) if eps else None

    def block(recs: list[dict]) -> dict:
        feas = [r for r in recs if r["feasible"]]
        closed_f = [e for r in feas for e in r["episodes"] if e["mode"] == "closed"]
        closed_all = [e for r in recs for e in r["episodes"] if e["mode"] == "closed"]
        open_all = [e for r in recs for e in r["episodes"] if e["mode"] == "open"]
        return {
            "sites": len(recs),
            "feasible": len(feas),
            "feasible_fraction": len(feas) / len(recs) if recs else None,
            "closed_success_on_feasible": rate(closed_f, "success"),
            "closed_episodes_on_feasible": len(closed_f),
            "closed_success_all": rate(closed_all, "success"),
            "open_success_all": rate(open_all, "success"),
            "damaged_closed": sum(e["outcome"] == "damaged" for e in closed_all),
            "damaged_open": sum(e["outcome"] == "damaged" for e in open_all),
            "setup_refused": sum(r["setup"] != "ok" for r in recs),
            "infeasible_without_reason": sum(
                r["verdict"] in ("infeasible", "refused") and not r["validate_reasons"]
                for r in recs
            ),
        }

    out = {"all": block(records)}
    verdicts = ("feasible", "feasible if docked within BOX", "infeasible", "refused")
    out["by_verdict"] = {v: _judged([r for r in records if r["verdict"] == v]) for v in verdicts}
    bins = (("p >= 0.9", 0.9, 1.01), ("0.5 <= p < 0.9", 0.5, 0.9), ("p < 0.5", -0.01, 0.5))
    calibration = {}
    for name, lo_p, hi_p in bins:
        sel = [r for r in records if lo_p <= r["predicted_success"] < hi_p]
        block_b = _judged(sel)
        ps = [r["predicted_success"] for r in sel for _ in site_outcomes(r)]
        mean_p = float(np.mean(ps)) if ps else None
        lo, hi = block_b["wilson95"]
        block_b["mean_predicted"] = mean_p
        # A hair of tolerance: the interval's bound at 1 is computed, not exact.
        block_b["prediction_inside_wilson95"] = (
            None if mean_p is None else bool(lo - 1e-9 <= mean_p <= hi + 1e-9))  # fmt: skip
        calibration[name] = block_b
    pairs = [(r["predicted_success"], y) for r in records for y in site_outcomes(r)]
    out["prediction"] = {
        "bins": calibration,
        "brier": float(np.mean([(p - y) ** 2 for p, y in pairs])) if pairs else None,
        "episodes": len(pairs),
    }
    for key, label in (("style", lambda r: r["style"]), ("water", lambda r: r["water"]),
                       ("rig", rig_label)):  # fmt: skip
        groups: dict[str, list[dict]] = {}
        for r in records:
            groups.setdefault(label(r), []).append(r)
        out[f"by_{key}"] = {k: block(v) for k, v in sorted(groups.items())}
    out["infeasible_reasons"] = sorted({x for r in records if not r["feasible"]
                                        for x in r["validate_reasons"]})[:20]  # fmt: skip
    out["setup_refusals"] = sorted({r["setup"] for r in records if r["setup"] != "ok"})
    return out


@dataclasses.dataclass(frozen=True)
class SiteTrial:
    """A trial over generated sites.

    Attributes:
        count: Sites.
        seed: Seeds the sites (site ``i`` from ``[seed, i]``) and their episodes.
        task: The program every site serves.
        closed: Closed-loop episodes per site.
        open: Open-loop episodes per site.
        workers: Processes.
        base: The environment the sites vary.
        rigs: A fleet of this many rigs that the sites share in turn (site ``i`` has rig
            ``i % rigs``, drawn from ``[seed, 1, i % rigs]``), calibrated once per rig and water;
            0 gives every site its own rig.
    """

    count: int
    seed: int
    task: TaskName
    closed: int = 1
    open: int = 1
    workers: int = 1
    base: str = "subsea_panel"
    rigs: int = 0

    def __post_init__(self) -> None:
        for name in ("count", "closed", "workers"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise SiteTrialError(f"--{name}: expected a whole number >= 1, got {v!r}")
        for name in ("open", "rigs"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 0:
                raise SiteTrialError(f"--{name}: expected a whole number >= 0, got {v!r}")


def run_trial(trial: SiteTrial, out: Path) -> dict:
    """Generate the sites into ``out/sites/``, judge each, append its record to
    ``out/sites.jsonl`` (sites already recorded there are kept, not re-run) and write
    ``out/summary.json``.

    Returns:
        The summary (``summarise``), with the trial's settings.
    """
    base = load_env(trial.base)
    out.mkdir(parents=True, exist_ok=True)
    log = out / "sites.jsonl"
    done = {}
    if log.exists():
        for line in log.read_text().splitlines():
            try:
                r = json.loads(line)
                done[r["site"]] = r
            except (json.JSONDecodeError, KeyError):
                continue  # a line cut short by a kill: that site runs again
    fleet = [draw_rig(np.random.default_rng([trial.seed, 1, r]), base) for r in range(trial.rigs)]
    jobs = []
    sessions: dict[str, Path] = {}
    for i in range(trial.count):
        rig = fleet[i % trial.rigs] if fleet else None
        site = generate_site(np.random.default_rng([trial.seed, i]), trial.task, i, base, rig)
        path = write_site(site, out / "sites")
        sessions.setdefault(_session_key(path), path)
        if path.name not in done:
            jobs.append((path, site["site_params"], trial.task.value, trial.seed * 1000 + i,
                         trial.closed, trial.open))  # fmt: skip
    records = list(done.values())
    # One calibration session per rig and water, before the sites, not once per site.
    todo = list(sessions.values()) if jobs else []
    with log.open("a") as f:
        if trial.workers == 1:
            list(map(_calibrate, todo))
            results = map(_trial, jobs)
        else:
            import multiprocessing as mp

            pool = mp.get_context("spawn").Pool(trial.workers, initializer=exit_with_parent)
            pool.map(_calibrate, todo, chunksize=1)
            results = pool.imap_unordered(_trial, jobs)
        for rec in results:
            f.write(json.dumps(rec) + "\n")
            f.flush()
            records.append(rec)
        if trial.workers != 1:
            pool.close()
            pool.join()
    summary = {"command": "sites", "count": trial.count, "seed": trial.seed,
               "task": trial.task.value, "closed_per_site": trial.closed,
               "open_per_site": trial.open, "rigs": trial.rigs,
               "calibration_sessions": len(sessions), **summarise(records)}  # fmt: skip
    text = json.dumps(summary, indent=2)
    write_atomic(out / "summary.json", lambda tmp: Path(tmp).write_text(text))
    return summary

