"""Regenerate ``docs/results.md``, the one page of measured figures, from the project's commands.

Every figure on the page comes from the JSON that the project's own commands print: the
``ta40`` benchmarks, ``ta40 localise``, the two calibrations, campaigns and site trials, and the
dissertation scripts. This script runs them as subprocesses, stores each JSON output in the
results directory, and renders the page from those files only.

Usage:
    python scripts/make_results.py --profile full             # the reference figures (hours)
    python scripts/make_results.py --profile quick            # a few samples each, to try it
    python scripts/make_results.py --profile quick --only bench_ik,table3
    python scripts/make_results.py --render-only runs/results  # re-render, run nothing
    python scripts/make_results.py --list                      # the jobs and their commands

The results directory (``--out``, default ``runs/results``) holds, per job, ``NAME.json`` (the
command's JSON output, as strict JSON), ``logs/NAME.stderr.txt``, and ``manifest.json``: for
each job its command, exit status, the one-line reason of a failure, its timing and the stamp
of the run (commit, dirty tree, date, CPU, Python, profile). Campaign and site-trial
directories live below it (``campaigns/``, ``sites/``); without ``--resume`` a job's own
directory is emptied before it runs, so that its figures are of this run alone.

Strict: a command that fails, or prints no JSON, is shown on the page as failed with its
reason, and a job never run as not run; the script then exits with status 1. It exits 0 only
when every job on the page has its output.
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime as dt
import json
import math
import os
import platform
import re
import shlex
import shutil
import subprocess
import sys
import time
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

from ta40_task.apps.campaign import wilson95

REPO = Path(__file__).resolve().parents[1]
DEFAULT_OUT = REPO / "runs" / "results"
DEFAULT_PAGE = REPO / "docs" / "results.md"
MANIFEST = "manifest.json"
MANIFEST_FORMAT = 1
PROFILES = ("full", "quick")
OUT = "{out}"
"""Placeholder for the results directory in a job's arguments."""


# --- the jobs -------------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class Job:
    """One command whose JSON output feeds the page.

    Attributes:
        name: Its name: the JSON file's stem and the key in the manifest.
        group: The page section it belongs to (a key of ``GROUPS``).
        title: Its heading on the page.
        program: ``"ta40"`` for the command, else a script under ``scripts/``.
        args: Arguments per profile, with ``OUT`` standing for the results directory.
        first_json: The program prints a JSON object followed by other text (take the first
            object); otherwise stdout must be exactly one JSON document.
        workdir: A directory below the results directory that the job owns (emptied before it
            runs, unless resumed).
    """

    name: str
    group: str
    title: str
    program: str
    args: dict[str, tuple[str, ...]]
    first_json: bool = False
    workdir: str | None = None


def _both(*args: str) -> dict[str, tuple[str, ...]]:
    return {"full": tuple(args), "quick": tuple(args)}


def _campaign(name: str, title: str, env: str, task: str, seed: int) -> Job:
    def args(episodes: int) -> tuple[str, ...]:
        return (
            "campaign",
            "--env",
            env,
            "--task",
            task,
            "--episodes",
            str(episodes),
            "--seed",
            str(seed),
            "--workers",
            "2",
            "--out",
            f"{OUT}/campaigns/{name}",
            "--json",
        )

    return Job(
        name,
        "campaigns",
        title,
        "ta40",
        {"full": args(200), "quick": args(4)},
        workdir=f"campaigns/{name}",
    )


def _sites(name: str, title: str, task: str, seed: int) -> Job:
    def args(count: int, rigs: int) -> tuple[str, ...]:
        return (
            "sites",
            "--count",
            str(count),
            "--seed",
            str(seed),
            "--task",
            task,
            "--rigs",
            str(rigs),
            "--workers",
            "2",
            "--out",
            f"{OUT}/sites/{name}",
            "--json",
        )

    return Job(
        name,
        "sites",
        title,
        "ta40",
        {"full": args(100, 20), "quick": args(2, 1)},
        workdir=f"sites/{name}",
    )


def _localise(name: str, env: str, seed: int) -> Job:
    def args(episodes: int) -> tuple[str, ...]:
        return (
            "localise",
            "--env",
            env,
            "--episodes",
            str(episodes),
            "--seed",
            str(seed),
            "--json",
        )

    return Job(
        name, "localise", f"Localisation on {env}", "ta40", {"full": args(50), "quick": args(3)}
    )


def _arm(name: str, measure: str) -> Job:
    args = (
        "calibrate",
        "--env",
        "subsea_panel_arm_errors",
        "--method",
        "tracker",
        "--measure",
        measure,
        "--out",
        f"{OUT}/arm_models/{name}.json",
        "--json",
    )
    return Job(name, "arm", f"Tracker, {measure} measured", "ta40", _both(*args))


JOBS: tuple[Job, ...] = (
    Job(
        "bench_ik",
        "ik",
        "Inverse kinematics",
        "ta40",
        {
            "full": ("bench", "ik", "--json"),
            "quick": (
                "bench",
                "ik",
                "--n",
                "5000",
                "--pybullet-n",
                "200",
                "--pybullet-tuned-n",
                "50",
                "--repeats",
                "3",
                "--json",
            ),
        },
    ),
    Job(
        "bench_sim",
        "sim",
        "Simulator speed",
        "ta40",
        {
            "full": ("bench", "sim", "--json"),
            "quick": ("bench", "sim", "--steps", "480", "--pairs", "3", "--json"),
        },
    ),
    Job(
        "bench_env",
        "env",
        "Environment steps",
        "ta40",
        {
            "full": ("bench", "env", "--json"),
            "quick": ("bench", "env", "--steps", "50", "--rounds", "2", "--json"),
        },
    ),
    Job(
        "bench_episode",
        "episode",
        "Episode time and fix budgets",
        "ta40",
        {
            "full": ("bench", "episode", "--json"),
            "quick": ("bench", "episode", "--episodes", "1", "--json"),
        },
    ),
    _localise("localise_subsea_panel", "subsea_panel", 9970),
    _localise("localise_turbid", "subsea_panel_turbid", 9400),
    _localise("localise_plain", "subsea_panel_plain", 9400),
    Job(
        "calibrate_cameras",
        "cameras",
        "Camera calibration",
        "ta40",
        {
            "full": ("calibrate-cameras", "--env", "subsea_panel", "--json"),
            "quick": ("calibrate-cameras", "--env", "subsea_panel", "--views", "16", "--json"),
        },
    ),
    _arm("arm_calibration_position", "position"),
    _arm("arm_calibration_pose", "pose"),
    _campaign("campaign_hot_stab", "Hot stab on subsea_panel", "subsea_panel", "hot_stab", 9900),
    _campaign(
        "campaign_valve_turn", "Valve turn on subsea_panel", "subsea_panel", "valve_turn", 9900
    ),
    _campaign("campaign_surge", "Hot stab in surge", "subsea_panel_surge", "hot_stab_surge", 9300),
    _campaign(
        "campaign_turbid", "Hot stab in turbid water", "subsea_panel_turbid", "hot_stab", 9900
    ),
    _campaign("campaign_plain", "Hot stab on a plain face", "subsea_panel_plain", "hot_stab", 9900),
    _sites("sites_hot_stab", "Hot stab on generated sites", "hot_stab", 2029),
    _sites("sites_valve_turn", "Valve turn on generated sites", "valve_turn", 2030),
    Job(
        "table3",
        "dissertation",
        "Table 3, identification",
        "table3_identification.py",
        {"full": ("--runs", "500", "--json"), "quick": ("--runs", "10", "--json")},
    ),
    Job(
        "table4",
        "dissertation",
        "Table 4, triangulation against distance",
        "triangulation_tables.py",
        {
            "full": ("--table", "4", "--out", f"{OUT}/tables"),
            "quick": ("--table", "4", "--points", "50", "--out", f"{OUT}/tables"),
        },
        first_json=True,
    ),
    Job(
        "table5",
        "dissertation",
        "Table 5, triangulation against resolution",
        "triangulation_tables.py",
        {
            "full": ("--table", "5", "--out", f"{OUT}/tables"),
            "quick": ("--table", "5", "--points", "50", "--out", f"{OUT}/tables"),
        },
        first_json=True,
    ),
    Job(
        "table6",
        "dissertation",
        "Table 6, base calibration at four arm poses",
        "table6_base_calibration.py",
        _both("--out", f"{OUT}/tables"),
    ),
)
JOB_BY_NAME = {j.name: j for j in JOBS}

GROUPS: tuple[tuple[str, str, str], ...] = (
    ("ik", "Inverse kinematics",
     "The analytic 8-branch IK against PyBullet's numerical IK on the same random in-limit "
     "poses ([kinematics.md](kinematics.md))."),
    ("sim", "Simulator speed",
     "Physics steps with the arm moving, and a stereo pair rendered with and without the water "
     "model ([site.md](site.md))."),
    ("env", "Environment steps",
     "`env.step` with state observations and random actions, against panda-gym's "
     "`PandaPush-v3` in the same process where it is installed "
     "([environment.md](environment.md))."),
    ("episode", "Episode time and fix budgets",
     "Seeded episodes one after another in one process: where the wall time goes, and every "
     "fix's processing time against the budget the executor allows it "
     "([executor.md](executor.md))."),
    ("localise", "Localisation",
     "Seeded dockings, each surveyed as the executor surveys and scored against the truth "
     "([localisation.md](localisation.md)). An accepted estimate more than the threshold off "
     "is a silent wrong pose."),
    ("cameras", "Camera calibration",
     "The ChArUco stereo and hand-eye session, scored against the true rig after it is done "
     "([calibration.md](calibration.md))."),
    ("arm", "Arm calibration",
     "The GEC identification of `subsea_panel_arm_errors` from an external tracker, scored on "
     "held-out poses ([calibration.md](calibration.md))."),
    ("campaigns", "Campaigns",
     "Closed-loop episodes on consecutive seeds, two worker processes "
     "([campaigns.md](campaigns.md), [executor.md](executor.md)). Success is judged from the "
     "simulator's truth; the Wilson interval is 95 %."),
    ("sites", "Sites never seen",
     "Seeded random sites, each judged by `ta40 validate`, then closed-loop and open-loop "
     "episodes ([campaigns.md](campaigns.md#site-trials))."),
    ("dissertation", "Dissertation tables",
     "The dissertation's experiments run again; its own figures are quoted beside ours "
     "([kinematics.md](kinematics.md), [localisation.md](localisation.md))."),
)  # fmt: skip


def job_argv(job: Job, profile: str, out: str) -> list[str]:
    """A job's arguments for a profile, with the results directory filled in."""
    return [a.replace(OUT, out) for a in job.args[profile]]


def display_command(job: Job, profile: str, out_display: str) -> str:
    """The command as a user types it from the repository root."""
    head = ["ta40"] if job.program == "ta40" else ["python", f"scripts/{job.program}"]
    return shlex.join(head + job_argv(job, profile, out_display))


# --- the stamp ------------------------------------------------------------------------------------


def _git(*args: str) -> str | None:
    try:
        done = subprocess.run(
            ["git", "-C", str(REPO), *args], capture_output=True, text=True, timeout=30, check=False
        )
    except (OSError, subprocess.SubprocessError):
        return None
    return done.stdout if done.returncode == 0 else None


def cpu_info(cpuinfo: str | None = None) -> dict[str, Any]:
    """The CPU: model name, logical CPUs, physical cores and the SIMD levels that matter here.

    Args:
        cpuinfo: The text of ``/proc/cpuinfo``; ``None`` reads it (where there is one).

    Returns:
        ``model``, ``logical_cpus``, ``physical_cores`` (None where unknown) and ``simd`` (the
        flags among sse4_2, avx, avx2, avx512f the CPU has; None where unknown). OpenCV picks
        its code paths from these, which is why an episode can differ between machines.
    """
    if cpuinfo is None:
        try:
            cpuinfo = Path("/proc/cpuinfo").read_text()
        except OSError:
            cpuinfo = ""
    model, flags, cores = None, None, set()
    phys = core = None
    for line in cpuinfo.splitlines():
        key, _, value = (s.strip() for s in line.partition(":"))
        if key == "model name" and model is None:
            model = value
        elif key == "flags" and flags is None:
            flags = set(value.split())
        elif key == "physical id":
            phys = value
        elif key == "core id":
            core = value
            cores.add((phys, core))
    simd = (
        None if flags is None else [f for f in ("sse4_2", "avx", "avx2", "avx512f") if f in flags]
    )
    return {
        "model": model or platform.processor() or platform.machine() or None,
        "logical_cpus": os.cpu_count(),
        "physical_cores": len(cores) or None,
        "simd": simd,
    }


def machine_stamp(profile: str) -> dict[str, Any]:
    """What the figures of a run depend on: the code, the machine, the interpreter."""
    commit = _git("rev-parse", "HEAD")
    status = _git("status", "--porcelain", "--", ".", ":(exclude)docs/results.md")
    return {
        "commit": commit.strip() if commit else None,
        "dirty": None if status is None else bool(status.strip()),
        "profile": profile,
        "python": platform.python_version(),
        "os": f"{platform.system()} {platform.release()}".strip() or None,
        "cpu": cpu_info(),
    }


# --- running --------------------------------------------------------------------------------------


def _now() -> str:
    return dt.datetime.now(dt.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")


def strict(obj: Any) -> Any:
    """``obj`` with every non-finite float replaced by None, as strict JSON has it."""
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, dict):
        return {k: strict(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [strict(v) for v in obj]
    return obj


def parse_output(stdout: str, first_json: bool) -> dict:
    """The JSON object a command printed.

    Args:
        stdout: What it printed.
        first_json: Take the first JSON object and ignore the text after it.

    Raises:
        ValueError: If there is no JSON object (the message says what was found).
    """
    text = stdout.strip()
    if not text:
        raise ValueError("printed nothing on stdout")
    try:
        if first_json:
            obj, _ = json.JSONDecoder().raw_decode(text)
        else:
            obj = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ValueError(f"stdout is not JSON ({exc.msg}, line {exc.lineno})") from None
    if not isinstance(obj, dict):
        raise ValueError(f"stdout is JSON but not an object ({type(obj).__name__})")
    return obj


def _one_line(text: str, limit: int = 300) -> str:
    line = " ".join(text.split())
    return line if len(line) <= limit else line[: limit - 3] + "..."


def _scrub(text: str, out: Path) -> str:
    """Machine paths out of a message: the results directory, the repository and home."""
    for path, name in ((out.resolve(), "OUT"), (REPO, "."), (Path.home(), "~")):
        text = text.replace(str(path), name)
    return text


def _ta40_program() -> str | None:
    beside = Path(sys.executable).with_name("ta40")
    if beside.is_file():
        return str(beside)
    return shutil.which("ta40")


def run_job(
    job: Job, profile: str, out: Path, out_arg: str, resume: bool
) -> tuple[dict, dict | None]:
    """Run one job and store its output.

    Args:
        job: The job.
        profile: ``full`` or ``quick``.
        out: The results directory.
        out_arg: How the commands are given the results directory (relative to the
            repository root where it lies inside it). The manifest records the command with
            the directory as the page names it (``_out_display``), never a machine path.
        resume: Continue a campaign or site trial left in its directory instead of emptying it.

    Returns:
        The manifest entry and the parsed output (None if the job failed).
    """
    if job.program == "ta40":
        program = _ta40_program()
        head = [program] if program else None
    else:
        head = [sys.executable, str(REPO / "scripts" / job.program)]
    if job.workdir and not resume:
        shutil.rmtree(out / job.workdir, ignore_errors=True)
    for sub in ("logs", "tables", "arm_models", "campaigns", "sites"):
        (out / sub).mkdir(parents=True, exist_ok=True)
    entry: dict[str, Any] = {
        "name": job.name,
        "command": display_command(job, profile, _out_display(out)),
        "profile": profile,
        "started_utc": _now(),
        "stamp": machine_stamp(profile),
    }
    data = None
    t0 = time.monotonic()
    if head is None:
        entry.update(
            status="failed",
            exit_code=None,
            reason="the ta40 command is not installed (pip install .)",
        )
    else:
        try:
            done = subprocess.run(
                head + job_argv(job, profile, out_arg),
                cwd=REPO,
                capture_output=True,
                text=True,
                check=False,
            )
        except OSError as exc:
            entry.update(status="failed", exit_code=None, reason=_one_line(str(exc)))
        else:
            (out / "logs" / f"{job.name}.stderr.txt").write_text(done.stderr)
            entry["exit_code"] = done.returncode
            lines = [ln for ln in done.stderr.splitlines() if ln.strip()]
            if done.returncode != 0:
                why = lines[-1] if lines else "no message on stderr"
                entry.update(
                    status="failed", reason=f"exit status {done.returncode}: {_one_line(why)}"
                )
            else:
                try:
                    data = strict(parse_output(done.stdout, job.first_json))
                    entry.update(status="ok", reason=None)
                except ValueError as exc:
                    entry.update(status="failed", reason=str(exc))
    entry["duration_s"] = round(time.monotonic() - t0, 1)
    entry["ended_utc"] = _now()
    if entry.get("reason"):
        entry["reason"] = _scrub(entry["reason"], out)
    target = out / f"{job.name}.json"
    if data is not None:
        _write_json(target, data)
    else:
        target.unlink(missing_ok=True)  # never leave an earlier run's figures under a failure
    return entry, data


def _write_json(path: Path, obj: Any) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(json.dumps(obj, indent=2, allow_nan=False) + "\n")
    os.replace(tmp, path)


def load_manifest(out: Path) -> dict:
    """The manifest of a results directory (an empty one if there is none)."""
    path = out / MANIFEST
    if not path.is_file():
        return {"format": MANIFEST_FORMAT, "jobs": {}}
    data = json.loads(path.read_text())
    if not isinstance(data, dict) or data.get("format") != MANIFEST_FORMAT:
        raise ValueError(f"{MANIFEST}: not a manifest of format {MANIFEST_FORMAT}")
    return data


def load_outputs(out: Path, manifest: dict) -> tuple[dict, dict[str, dict]]:
    """The outputs of a results directory, and the manifest completed for files it lacks.

    A job's JSON counts only where the manifest says it succeeded, or, in a directory without
    a manifest entry for it, where its file is there (its command and stamp then unknown).
    """
    jobs = dict(manifest.get("jobs", {}))
    outputs: dict[str, dict] = {}
    for job in JOBS:
        path = out / f"{job.name}.json"
        entry = jobs.get(job.name)
        if entry is not None and entry.get("status") != "ok":
            continue
        if not path.is_file():
            if entry is not None:
                jobs[job.name] = {
                    **entry,
                    "status": "failed",
                    "reason": f"{job.name}.json is missing from the results directory",
                }
            continue
        try:
            data = json.loads(path.read_text())
        except (OSError, ValueError) as exc:
            jobs[job.name] = {
                **(entry or {"name": job.name}),
                "status": "failed",
                "reason": f"{job.name}.json is unreadable ({exc})",
            }
            continue
        if not isinstance(data, dict):
            jobs[job.name] = {
                **(entry or {"name": job.name}),
                "status": "failed",
                "reason": f"{job.name}.json is not a JSON object",
            }
            continue
        outputs[job.name] = strict(data)
        if entry is None:
            jobs[job.name] = {
                "name": job.name,
                "status": "ok",
                "command": None,
                "stamp": None,
                "reason": None,
            }
    return {**manifest, "jobs": jobs}, outputs


# --- rendering: JSON in, markdown out -------------------------------------------------------------


class _Missing:
    def __repr__(self) -> str:
        return "MISSING"


MISSING = _Missing()
"""A key the output does not have (rendered "missing"; None, a value that does not apply, is
rendered "n/a")."""


def get(obj: Any, path: str) -> Any:
    """``obj["a"]["b"]`` for ``path`` ``"a.b"``; ``MISSING`` where a key is absent."""
    for key in path.split("."):
        if not isinstance(obj, dict) or key not in obj:
            return MISSING
        obj = obj[key]
    return obj


def num(x: Any, fmt: str = ".3g", unit: str = "") -> str:
    """A number for the page: ``missing``, ``n/a`` (null) or the formatted value."""
    if x is MISSING:
        return "missing"
    if x is None:
        return "n/a"
    if isinstance(x, bool):
        return "yes" if x else "no"
    if not isinstance(x, int | float):
        return _cell(str(x))
    text = format(x, fmt)
    return f"{text} {unit}".rstrip() if unit else text


def _cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def count(x: Any) -> str:
    """An integer count (or missing / n/a)."""
    if isinstance(x, int | float) and not isinstance(x, bool):
        return f"{int(x):,}".replace(",", " ")
    return num(x)


def ident(x: Any) -> str:
    """A seed or another identifier: the integer as it is, no thousands separator."""
    if isinstance(x, int) and not isinstance(x, bool):
        return str(x)
    return num(x)


def pct(x: Any, digits: int = 1) -> str:
    """A fraction as a percentage."""
    if isinstance(x, int | float) and not isinstance(x, bool):
        return f"{100 * x:.{digits}f} %"
    return num(x)


def of(k: Any, n: Any, interval: Any = MISSING) -> str:
    """``k of n (share; Wilson 95 % lo to hi)``; the interval computed where not given."""
    if not all(isinstance(v, int | float) and not isinstance(v, bool) for v in (k, n)) or not n:
        return f"{count(k)} of {count(n)}"
    if interval is MISSING or not isinstance(interval, list | tuple) or len(interval) != 2:
        interval = wilson95(int(k), int(n))
    lo, hi = interval
    return (
        f"{count(k)} of {count(n)} ({100 * k / n:.1f} %; Wilson 95 % {num(100 * lo, '.1f')} "
        f"to {num(100 * hi, '.1f')} %)"
    )


def table(head: Iterable[str], rows: Iterable[Iterable[str]]) -> list[str]:
    """A markdown table."""
    head = list(head)
    out = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    out += ["| " + " | ".join(_cell(str(c)) for c in row) + " |" for row in rows]
    return out


def spread(block: Any, unit: str, fmt: str = ".3g", keys=("median", "p95", "max")) -> str:
    """``median X, p95 Y, max Z unit`` of a stats block."""
    parts = [f"{k} {num(get(block, k), fmt)}" for k in keys]
    return ", ".join(parts) + (f" {unit}" if unit else "")


def _counts(d: Any) -> str:
    if d is MISSING:
        return "missing"
    if not isinstance(d, dict):
        return num(d)
    return (
        ", ".join(f"`{k}` {count(v)}" for k, v in sorted(d.items(), key=lambda kv: -kv[1]))
        or "none"
    )


def render_ik(d: dict) -> list[str]:
    """``ta40 bench ik --json``: the analytic IK's speed and exactness against PyBullet's."""
    n, pn, tn = get(d, "n"), get(d, "pybullet_n"), get(d, "pybullet_tuned_n")
    trip = get(d, "roundtrip_max_joint_error_rad")
    trip_deg = math.degrees(trip) if isinstance(trip, int | float) else trip
    tol = get(d, "solved_tolerance")
    rows = [
        (
            "analytic IK, all 8 branches, one batch",
            num(get(d, "analytic_per_s"), ",.0f", "poses/s"),
            f"{count(n)} poses",
        ),
        (
            "analytic IK, one pose",
            num(get(d, "analytic_latency_us"), ".0f", "µs"),
            f"median of {count(min(n, 200)) if isinstance(n, int) else 'missing'} poses",
        ),
        (
            "`ik` (nearest branch), one pose",
            num(get(d, "ik_nearest_latency_us"), ".0f", "µs"),
            "the same poses",
        ),
        (
            "largest position error of an exact branch",
            num(get(d, "max_pose_error_m"), ".2e", "m"),
            f"{count(n)} poses",
        ),
        (
            "largest rotation error of an exact branch",
            num(get(d, "max_rot_error_rad"), ".2e", "rad"),
            f"{count(n)} poses",
        ),
        (
            "exact branches per pose (mean)",
            num(get(d, "exact_branches_per_pose_mean"), ".2f"),
            f"{count(n)} poses",
        ),
        ("every pose solved exactly", num(get(d, "all_solutions_exact")), f"{count(n)} poses"),
        (
            "FK then IK round trip, largest joint error",
            num(trip_deg, ".2e", "deg"),
            f"{count(n)} poses (the dissertation's Table 2: under 0.3 deg on 500)",
        ),
        (
            "PyBullet IK at its defaults",
            f"{num(get(d, 'pybullet_per_s'), ',.0f', 'poses/s')}, "
            f"{pct(get(d, 'pybullet_solved_fraction'))} solved",
            f"{count(pn)} poses",
        ),
        (
            "PyBullet IK tuned (1000 iterations, threshold 1e-12)",
            f"{num(get(d, 'pybullet_tuned_per_s'), ',.0f', 'poses/s')}, "
            f"{pct(get(d, 'pybullet_tuned_solved_fraction'))} solved",
            f"{count(tn)} poses",
        ),
        ("analytic over PyBullet at its defaults", num(get(d, "speedup"), ",.0f", "x"), ""),
    ]
    out = table(("figure", "value", "samples"), rows)
    out.append("")
    out.append(
        f"A PyBullet answer counts as solved within {num(get(tol, 'pos_m'), 'g', 'm')} "
        f"and {num(get(tol, 'rot_rad'), 'g', 'rad')}; timings on "
        f"{count(get(d, 'threads'))} thread."
    )
    return out


def render_sim(d: dict) -> list[str]:
    """``ta40 bench sim --json``: physics steps per second and the stereo render times."""
    size = get(d, "image_size_px")
    size = f"{size[0]}x{size[1]}" if isinstance(size, list) and len(size) == 2 else num(size)
    rows = [
        (
            "physics steps per second, the arm moving",
            num(get(d, "physics_steps_per_s"), ",.0f"),
            f"{count(get(d, 'physics_steps'))} steps",
        ),
        ("real-time factor of those steps", num(get(d, "real_time_factor"), ".1f"), ""),
        (
            "stereo pair, clear render",
            num(get(d, "stereo_pair_ms"), ".1f", "ms"),
            f"median of {count(get(d, 'stereo_pairs'))} pairs, {size}",
        ),
        (
            f"stereo pair with the water model ({num(get(d, 'water'))})",
            num(get(d, "stereo_pair_water_ms"), ".1f", "ms"),
            f"median of {count(get(d, 'stereo_pairs'))} pairs",
        ),
    ]
    return [
        f"Environment `{num(get(d, 'env'))}`.",
        "",
        *table(("figure", "value", "samples"), rows),
    ]


def render_env(d: dict) -> list[str]:
    """``ta40 bench env --json``: ``env.step`` per environment, against PandaPush-v3."""
    envs = get(d, "envs")
    rows = []
    if isinstance(envs, dict):
        for name, f in envs.items():
            rows.append(
                (
                    f"`{name}`",
                    num(get(f, "control_period_s"), "g", "s"),
                    num(get(f, "steps_per_s"), ",.0f"),
                    num(get(f, "sim_s_per_wall_s"), ".1f"),
                )
            )
    ratio = get(d, "sim_s_per_wall_s_vs_panda")
    out = [
        f"Median over {count(get(d, 'rounds'))} alternated rounds of "
        f"{count(get(d, 'steps_per_round'))} steps each.",
        "",
    ]
    out += table(("environment", "control period", "steps/s", "simulated s per wall s"), rows)
    out.append("")
    out.append(
        "Simulated seconds per wall second against `PandaPush-v3`: "
        + (
            "panda-gym not installed (`pip install .[bench]`)"
            if ratio is None
            else num(ratio, ".2f", "x")
        )
        + "."
    )
    return out


def render_episode(d: dict) -> list[str]:
    """``ta40 bench episode --json``: the stage budget and the fixes against theirs."""
    n = get(d, "episodes")
    out = [
        f"`{num(get(d, 'task'))}` on `{num(get(d, 'env'))}` ({num(get(d, 'mode'))}): "
        f"episodes: {count(n)}, of which {count(get(d, 'successes'))} succeeded; setup "
        f"(calibration, map, localiser) {num(get(d, 'setup_s'), '.1f', 's')}.",
        "",
    ]
    stages = get(d, "stages_s")
    rows = []
    if isinstance(stages, dict):
        for stage, s in stages.items():
            rows.append(
                (
                    stage,
                    num(get(s, "median"), ".3f"),
                    num(get(s, "p95"), ".3f"),
                    num(get(s, "max"), ".3f"),
                )
            )
    for key in ("wall_time_s", "sim_time_s"):
        s = get(d, key)
        rows.append(
            (
                f"**{key.removesuffix('_s').replace('_', ' ')}**",
                num(get(s, "median"), ".3f"),
                num(get(s, "p95"), ".3f"),
                num(get(s, "max"), ".3f"),
            )
        )
    out += table(("stage (s per episode)", "median", "p95", "max"), rows)
    rtf = get(d, "real_time_factor")
    out += ["", f"Real-time factor per episode: {spread(rtf, '', '.2f')}.", ""]
    fixes = get(d, "fixes")
    rows = []
    if isinstance(fixes, dict):
        for kind, f in fixes.items():
            over = get(f, "overruns")
            rows.append(
                (
                    kind,
                    count(get(f, "n")),
                    num(get(f, "median_ms"), ".0f"),
                    num(get(f, "p95_ms"), ".0f"),
                    num(get(f, "p99_ms"), ".0f"),
                    num(get(f, "max_ms"), ".0f"),
                    num(get(f, "budget_ms"), ".0f"),
                    count(len(over)) if isinstance(over, list) else num(over),
                )
            )
    ref = get(d, "tracker_refreshes")
    rows.append(
        (
            "tracker refresh (after its fix's estimate)",
            count(get(ref, "n")),
            num(get(ref, "median_ms"), ".0f"),
            num(get(ref, "p95_ms"), ".0f"),
            num(get(ref, "p99_ms"), ".0f"),
            num(get(ref, "max_ms"), ".0f"),
            "before the next capture",
            "",
        )
    )
    out += table(("fix (ms)", "n", "median", "p95", "p99", "max", "budget", "over budget"), rows)
    return out


def render_localise(d: dict) -> list[str]:
    """``ta40 localise --json``: localised share, errors, latency, the survey's views."""
    n, ok = get(d, "n"), get(d, "localised")
    views = get(d, "survey_views")
    rows = [
        ("localised", of(ok, n), "dockings"),
        ("failures by reason", _counts(get(d, "failures_by_reason")), ""),
        (
            f"silent wrong poses (over {num(get(d, 'silent_wrong_threshold_mm'), 'g', 'mm')})",
            count(get(d, "silent_wrong_poses")),
            f"{count(ok)} estimates",
        ),
        (
            "base position error",
            spread(get(d, "pos_err_mm"), "mm", ".2f"),
            f"{count(ok)} estimates",
        ),
        (
            "base rotation error",
            spread(get(d, "rot_err_deg"), "deg", ".3f"),
            f"{count(ok)} estimates",
        ),
        (
            "latency per localisation",
            spread(get(d, "latency_ms"), "ms", ".0f", ("median", "p95")),
            "every view localised from",
        ),
        (
            "of which features, matching, estimation (medians)",
            ", ".join(
                num(get(d, f"latency_split_ms_median.{k}"), ".0f")
                for k in ("features", "matching", "estimation")
            )
            + " ms",
            "",
        ),
        ("inliers, both images (median)", num(get(d, "inliers.median"), ".0f"), ""),
        (
            "views localised from per docking",
            spread(get(views, "localised_from_per_episode"), "", ".2g"),
            f"{count(n)} dockings",
        ),
        ("fixes from fused views", count(get(views, "fused")), ""),
        (
            "distance of the view that gave the fix",
            spread(get(views, "distance_m_of_the_fix"), "m", ".2f", ("min", "median", "max")),
            "",
        ),
    ]
    iface = get(d, "interface_pos_err_mm")
    if isinstance(iface, dict):
        for name, s in iface.items():
            rows.append(
                (f"error at interface {name}", spread(s, "mm", ".2f"), f"{count(ok)} estimates")
            )
    cal = get(d, "calibration")
    cal = Path(cal).name if isinstance(cal, str) and "/" in cal else cal
    return [
        f"Water `{num(get(d, 'water'))}`; calibration: {num(cal)}.",
        "",
        *table(("figure", "value", "samples"), rows),
    ]


def render_cameras(d: dict) -> list[str]:
    """``ta40 calibrate-cameras --json``: the session's errors against the true rig."""
    rows = [
        ("stereo reprojection RMS", num(get(d, "reprojection_rms_px"), ".3f", "px")),
        ("focal length error (worse camera)", num(get(d, "fx_err_px"), ".3f", "px")),
        ("principal point error (worse camera)", num(get(d, "cx_err_px"), ".3f", "px")),
        ("baseline error", num(get(d, "baseline_err_mm"), ".3f", "mm")),
        ("stereo yaw error", num(get(d, "stereo_yaw_err_deg"), ".4f", "deg")),
        ("hand-eye error, position", num(get(d, "handeye_err_mm"), ".3f", "mm")),
        ("hand-eye error, rotation", num(get(d, "handeye_err_deg"), ".4f", "deg")),
    ]
    out = [
        f"{count(get(d, 'n_views'))} views asked, {count(get(d, 'n_views_planned'))} planned "
        f"along clear paths, {count(get(d, 'n_views_used'))} used; water "
        f"{num(get(d, 'water'))}; seed {ident(get(d, 'seed'))}.",
        "",
    ]
    out += table(("figure", "value"), rows)
    methods = get(d, "handeye_method_errors")
    if isinstance(methods, dict):
        out += [
            "",
            "Hand-eye by method (the closed-form solvers, and the refinement that "
            "starts from the best of them):",
            "",
        ]
        out += table(
            ("method", "position error", "rotation error"),
            [
                (m, num(get(e, "mm"), ".3f", "mm"), num(get(e, "deg"), ".4f", "deg"))
                for m, e in methods.items()
            ],
        )
    return out


def render_arm(d: dict) -> list[str]:
    """``ta40 calibrate --json``: the identification's held-out errors before and after."""
    held = get(d, "held_out_poses")
    rows = [
        ("errors identified", count(get(d, "n_params")), ""),
        (
            "measured poses; tracker noise",
            f"{count(get(d, 'poses'))}; {num(get(d, 'noise_mm'), 'g', 'mm')}",
            "",
        ),
        (
            "condition number; observability O1",
            f"{num(get(d, 'condition_number'), '.1f')}; {num(get(d, 'observability_o1'), '.3g')}",
            "",
        ),
        (
            "held-out position RMS, nominal model",
            num(get(d, "rms_before_mm"), ".3f", "mm"),
            f"{count(held)} poses",
        ),
        (
            "held-out position RMS, identified",
            num(get(d, "rms_after_mm"), ".4f", "mm"),
            f"{count(held)} poses",
        ),
        (
            "held-out position error, identified, largest",
            num(get(d, "max_after_mm"), ".4f", "mm"),
            f"{count(held)} poses",
        ),
        (
            "held-out flange rotation RMS, nominal → identified",
            f"{num(get(d, 'rot_rms_before_mrad'), '.3f')} → "
            f"{num(get(d, 'rot_rms_after_mrad'), '.3f')} mrad",
            f"{count(held)} poses",
        ),
        ("parameter error RMS (mm and mrad)", num(get(d, "param_err_rms"), ".3g"), ""),
    ]
    return [
        f"`{num(get(d, 'env'))}`, method {num(get(d, 'method'))}; seed {ident(get(d, 'seed'))}.",
        "",
        *table(("figure", "value", "samples"), rows),
    ]


CLASSES = ("success", "aborted", "failed", "damaged")


def render_campaign(d: dict) -> list[str]:
    """``ta40 campaign --json``: success, classes, causes, errors, fixes, throughput."""
    n = get(d, "episodes")
    ranges = get(d, "seed_ranges")
    seeds = (
        ", ".join(f"{a}..{b}" if b > a else f"{a}" for a, b in ranges)
        if isinstance(ranges, list)
        else num(ranges)
    )
    classes = get(d, "outcome_classes")
    cls = (
        ", ".join(f"{c} {count(classes.get(c, 0))}" for c in CLASSES)
        if isinstance(classes, dict)
        else num(classes)
    )
    fix = get(d, "base_err_mm.survey_fix")
    rows = [
        ("success", of(get(d, "successes"), n, get(d, "wilson95")), f"{count(n)} episodes"),
        ("outcome classes", cls, ""),
        ("failures by cause", _counts(get(d, "failures_by_cause")), ""),
        ("aborted by cause", _counts(get(d, "aborted_by_cause")), ""),
        (
            "retries",
            f"{count(get(d, 'retries'))}; time per retry "
            f"{spread(get(d, 'retry_time_s'), 's', '.1f')}",
            "",
        ),
        (
            "seats checked; doubted",
            f"{count(get(d, 'seat_checks'))}; {count(get(d, 'seats_doubted'))}",
            "",
        ),
        ("survey fix error at the base", spread(fix, "mm", ".2f"), f"{count(get(fix, 'n'))} fixes"),
        (
            "final estimate's error at the base",
            spread(get(d, "base_err_mm.final_estimate"), "mm", ".2f"),
            f"{count(get(d, 'base_err_mm.final_estimate.n'))} episodes",
        ),
        (
            "every fix's error at the interface",
            spread(get(d, "iface_err_mm_all_fixes"), "mm", ".2f"),
            f"{count(get(d, 'iface_err_mm_all_fixes.n'))} fixes",
        ),
    ]
    steps = get(d, "steps")
    if isinstance(steps, list) and len(steps) > 1:
        for k, st in enumerate(steps):
            rows.append(
                (
                    f"step {k + 1}, {num(get(st, 'name'))} ({num(get(st, 'interface'))})",
                    f"{count(get(st, 'successes'))} succeeded, {count(get(st, 'completed'))}"
                    " carried out",
                    f"{count(n)} episodes",
                )
            )
    ran = get(d, "episodes_run_now")
    rows.append(
        (
            "throughput",
            f"{num(get(d, 'episodes_per_min'), '.1f')} episodes/min, "
            f"real-time factor {num(get(d, 'real_time_factor'), '.1f')}, "
            f"{num(get(d, 'elapsed_s'), '.0f')} s elapsed",
            f"{count(ran)} episodes run by this command, {count(get(d, 'workers'))} "
            f"{num(get(d, 'backend'))} workers",
        )
    )
    out = [
        f"`{num(get(d, 'task'))}` on `{num(get(d, 'env'))}`, mode {num(get(d, 'mode'))}, "
        f"seeds {seeds}.",
        "",
        *table(("figure", "value", "samples"), rows),
        "",
    ]
    budgets = get(d, "fix_processing_ms")
    if isinstance(budgets, dict):
        out.append(
            "Fix processing under the campaign's load, against the budgets of one idle "
            "process (simulated time, so an overrun does not change the episode):"
        )
        out.append("")
        out += table(
            ("fix (ms)", "n", "median", "p95", "p99", "max", "budget", "over budget"),
            [
                (
                    kind,
                    count(get(f, "n")),
                    num(get(f, "median"), ".0f"),
                    num(get(f, "p95"), ".0f"),
                    num(get(f, "p99"), ".0f"),
                    num(get(f, "max"), ".0f"),
                    num(get(f, "budget_ms"), ".0f"),
                    count(get(f, "over_budget")),
                )
                for kind, f in budgets.items()
            ],
        )
    return out


def _site_rows(blocks: Any) -> list[tuple[str, ...]]:
    rows = []
    if isinstance(blocks, dict):
        for name, b in blocks.items():
            rows.append(
                (
                    name,
                    count(get(b, "sites")),
                    count(get(b, "feasible")),
                    _share(
                        get(b, "closed_success_on_feasible"), get(b, "closed_episodes_on_feasible")
                    ),
                    count(get(b, "damaged_closed")),
                )
            )
    return rows


def _share(rate: Any, n: Any) -> str:
    if n == 0:
        return "no episodes"
    if isinstance(rate, int | float) and isinstance(n, int) and n:
        return of(round(rate * n), n)
    return f"{num(rate)} of {count(n)}"


def render_sites(d: dict) -> list[str]:
    """``ta40 sites --json``: verdicts and success on the sites, per style, water, rig."""
    a = get(d, "all")
    closed_n = get(a, "closed_episodes_on_feasible")
    rows = [
        (
            "sites; calibration sessions",
            f"{count(get(a, 'sites'))}; {count(get(d, 'calibration_sessions'))}",
        ),
        (
            "`validate` calls feasible",
            f"{count(get(a, 'feasible'))} ({pct(get(a, 'feasible_fraction'))})",
        ),
        (
            "closed-loop success on the feasible sites",
            _share(get(a, "closed_success_on_feasible"), closed_n),
        ),
        ("closed-loop success on every site", pct(get(a, "closed_success_all"))),
        ("open-loop success on every site", pct(get(a, "open_success_all"))),
        (
            "damaged, closed loop; open loop",
            f"{count(get(a, 'damaged_closed'))}; {count(get(a, 'damaged_open'))}",
        ),
        ("sites whose setup was refused", count(get(a, "setup_refused"))),
        ("infeasible without a reason", count(get(a, "infeasible_without_reason"))),
    ]
    out = [
        f"Task `{num(get(d, 'task'))}`, seed {ident(get(d, 'seed'))}; "
        f"{count(get(d, 'closed_per_site'))} closed-loop and {count(get(d, 'open_per_site'))} "
        f"open-loop episodes per site; {count(get(d, 'rigs'))} rigs shared in turn "
        "(0: each site its own).",
        "",
        *table(("figure", "value"), rows),
    ]
    head = ("", "sites", "feasible", "closed-loop success there", "damaged")
    for key, label in (("by_style", "face"), ("by_water", "water"), ("by_rig", "rig")):
        rows = _site_rows(get(d, key))
        if rows:
            out += ["", f"By {label}:", "", *table((label, *head[1:]), rows)]
    reasons = get(d, "infeasible_reasons")
    if isinstance(reasons, list) and reasons:
        out += ["", "Reasons given for infeasible sites (the first 20, sorted):", ""]
        out += [f"- {_cell(str(r))}" for r in reasons]
    return out


def render_table3(d: dict) -> list[str]:
    """``scripts/table3_identification.py --json``: Table 3 and its extensions."""
    rows = [
        (
            "as the dissertation: 25 errors, linearised noise-free positions, one linear solve; "
            "largest parameter error",
            num(get(d, "dissertation_table3.max_param_err"), ".2e"),
            f"about {num(get(d, 'dissertation_table3.dissertation_reported'), 'g')}",
        ),
        (
            "the exact error chain, Levenberg-Marquardt; largest parameter error",
            num(get(d, "exact_chain_lm.max_param_err"), ".2e"),
            "",
        ),
        (
            "the same; largest held-out position error",
            num(get(d, "exact_chain_lm.max_heldout_pos_err_m"), ".2e", "m"),
            "",
        ),
        (
            f"all 42 errors, {num(get(d, 'real_arm.noise_mm'), 'g', 'mm')} tracker noise, poses "
            "chosen for observability; held-out RMS before, median",
            num(get(d, "real_arm.heldout_rms_before_mm_median"), ".3f", "mm"),
            "",
        ),
        (
            "the same after identification, median; largest",
            f"{num(get(d, 'real_arm.heldout_rms_after_mm_median'), '.4f')}; "
            f"{num(get(d, 'real_arm.heldout_rms_after_mm_max'), '.4f')} mm",
            "",
        ),
    ]
    return [
        f"{count(get(d, 'runs'))} runs of {count(get(d, 'poses'))} poses each.",
        "",
        *table(("experiment", "ours", "dissertation"), rows),
    ]


def render_table4(d: dict) -> list[str]:
    """``scripts/triangulation_tables.py --table 4``: error against distance."""
    rows = []
    for r in get(d, "rows") if isinstance(get(d, "rows"), list) else []:
        rows.append(
            (
                num(get(r, "distance_m"), ".2f"),
                num(get(r, "dissertation_rms_mm"), ".2f"),
                num(get(r, "dissertation_max_mm"), ".2f"),
                num(get(r, "midpoint_rms_mm"), ".2f"),
                num(get(r, "midpoint_max_mm"), ".2f"),
                num(get(r, "dlt_rms_mm"), ".2f"),
                num(get(r, "optimal_rms_mm"), ".2f"),
                num(get(r, "theory_depth_rms_mm"), ".2f"),
                f"{count(get(r, 'n_valid'))} of {count(get(r, 'n_points'))}",
            )
        )
    setup = get(d, "setup")
    res = get(setup, "resolution")
    res = f"{res[0]}x{res[1]}" if isinstance(res, list) and len(res) == 2 else num(res)
    return [
        f"{res}, baseline {num(get(setup, 'baseline_m'), 'g', 'm')}, points rounded to whole "
        "pixels; RMS 3-D error in mm (theory: z² δd / (f b), δd = √(1/6) px).",
        "",
        *table(
            (
                "distance (m)",
                "dissertation RMS",
                "dissertation max",
                "midpoint RMS",
                "midpoint max",
                "DLT RMS",
                "optimal RMS",
                "theory",
                "points",
            ),
            rows,
        ),
    ]


def render_table5(d: dict) -> list[str]:
    """``scripts/triangulation_tables.py --table 5``: error against resolution."""
    rows = []
    for r in get(d, "rows") if isinstance(get(d, "rows"), list) else []:
        res = get(r, "resolution")
        res = f"{res[0]}x{res[1]}" if isinstance(res, list) and len(res) == 2 else num(res)
        rows.append(
            (
                res,
                num(get(r, "distance_m"), ".1f"),
                num(get(r, "dissertation_rms_mm"), ".1f"),
                num(get(r, "midpoint_rms_mm"), ".1f"),
                num(get(r, "dlt_rms_mm"), ".1f"),
                num(get(r, "optimal_rms_mm"), ".1f"),
                num(get(r, "theory_depth_rms_mm"), ".1f"),
                f"{count(get(r, 'n_valid'))} of {count(get(r, 'n_points'))}",
            )
        )
    setup = get(d, "setup")
    return [
        f"Baseline {num(get(setup, 'baseline_m'), 'g', 'm')}, intrinsics scaled "
        f"`{num(get(setup, 'k_scaling'))}`; RMS 3-D error in mm.",
        "",
        *table(
            (
                "resolution",
                "distance (m)",
                "dissertation",
                "midpoint",
                "DLT",
                "optimal",
                "theory",
                "points",
            ),
            rows,
        ),
    ]


def render_table6(d: dict) -> list[str]:
    """``scripts/table6_base_calibration.py``: the base error at four arm poses."""
    rows = []
    for k, r in enumerate(get(d, "rows") if isinstance(get(d, "rows"), list) else [], start=1):
        ours = get(r, "ours_err_mm")
        ours_txt = (
            f"{num(ours, '.2f')} mm ({count(get(r, 'ours_inliers'))} inliers)"
            if ours is not None
            else f"not localised ({num(get(r, 'ours_status'))})"
        )
        rows.append(
            (
                f"pose {k}",
                num(get(r, "dissertation_err_mm"), ".1f", "mm"),
                f"{num(get(r, 'midpoint_kabsch_err_mm'), '.2f')} mm "
                f"({count(get(r, 'midpoint_kabsch_inliers'))} inliers)",
                ours_txt,
            )
        )
    cal = get(d, "calibration")
    cal = Path(cal).name if isinstance(cal, str) and "/" in cal else cal
    return [
        f"`{num(get(d, 'env'))}` without drift or water, the target "
        f"{num(get(d, 'target_distance_m'), 'g', 'm')} ahead of the cameras; calibration: "
        f"{num(cal)}. Base position error:",
        "",
        *table(
            (
                "arm pose (its Table 6 angles)",
                "dissertation",
                "midpoint and Kabsch, ours",
                "the localiser",
            ),
            rows,
        ),
    ]


RENDERERS: dict[str, Callable[[dict], list[str]]] = {
    "bench_ik": render_ik,
    "bench_sim": render_sim,
    "bench_env": render_env,
    "bench_episode": render_episode,
    "calibrate_cameras": render_cameras,
    "table3": render_table3,
    "table4": render_table4,
    "table5": render_table5,
    "table6": render_table6,
}
_BY_GROUP = {
    "localise": render_localise,
    "arm": render_arm,
    "campaigns": render_campaign,
    "sites": render_sites,
}
for _job in JOBS:
    if _job.name not in RENDERERS:
        RENDERERS[_job.name] = _BY_GROUP[_job.group]


def _seed_and_samples(name: str, d: dict) -> str:
    seed = get(d, "seed")
    n = next(
        (
            get(d, k)
            for k in ("episodes", "n", "count", "runs", "poses", "physics_steps", "steps_per_round")
            if get(d, k) is not MISSING
        ),
        MISSING,
    )
    if name == "bench_env":
        n = f"{count(get(d, 'steps_per_round'))} steps x {count(get(d, 'rounds'))} rounds"
    elif name in ("table4", "table5"):
        key = "setup.points_per_distance" if name == "table4" else "setup.points_per_case"
        n = f"{count(get(d, key))} points per case"
    elif name == "table6":
        rows = get(d, "rows")
        n = f"{len(rows)} arm poses" if isinstance(rows, list) else num(rows)
    else:
        n = count(n)
    return f"Seed {ident(seed)}; samples: {n}."


def _stamp_line(entry: dict) -> str:
    s = entry.get("stamp") or {}
    commit = s.get("commit")
    dirty = s.get("dirty")
    code = (
        "commit unknown"
        if not commit
        else (
            f"commit `{commit[:12]}`"
            + (" (tree dirty)" if dirty else "" if dirty is False else " (dirty unknown)")
        )
    )
    when = entry.get("started_utc", "date unknown")
    return f"{code}, {when}, profile {entry.get('profile', 'unknown')}"


def _common(values: list[Any]) -> tuple[bool, Any]:
    distinct = []
    for v in values:
        if v not in distinct:
            distinct.append(v)
    return len(distinct) == 1, distinct


def _cpu_text(cpu: Any) -> str:
    if not isinstance(cpu, dict):
        return "unknown"
    simd = cpu.get("simd")
    simd_txt = (
        "unknown" if simd is None else (", ".join(simd) or "none of sse4_2, avx, avx2, avx512f")
    )
    return (
        f"{cpu.get('model') or 'unknown model'}; {cpu.get('logical_cpus') or '?'} logical CPUs, "
        f"{cpu.get('physical_cores') or '?'} physical cores; SIMD: {simd_txt}"
    )


def versions_union(outputs: dict[str, dict]) -> dict[str, list[str]]:
    """Every package version named in the outputs' ``versions``: name -> distinct versions."""
    found: dict[str, list[str]] = {}
    for data in outputs.values():
        v = data.get("versions")
        if isinstance(v, dict):
            for pkg, ver in v.items():
                found.setdefault(pkg, [])
                if ver not in found[pkg]:
                    found[pkg].append(str(ver))
    return dict(sorted(found.items()))


def anchor(heading: str) -> str:
    """The anchor GitHub gives a heading."""
    text = re.sub(r"[^\w\- ]", "", heading.strip().lower())
    return text.replace(" ", "-")


def page_status(manifest: dict, outputs: dict[str, dict]) -> dict[str, list[str]]:
    """The jobs with output, failed, and never run."""
    jobs = manifest.get("jobs", {})
    ok = [j.name for j in JOBS if j.name in outputs]
    failed = [j.name for j in JOBS if j.name not in outputs and j.name in jobs]
    missing = [j.name for j in JOBS if j.name not in outputs and j.name not in jobs]
    return {"ok": ok, "failed": failed, "missing": missing}


def render_page(manifest: dict, outputs: dict[str, dict], out_display: str = "runs/results") -> str:
    """The results page: a pure function of the manifest and the JSON outputs.

    Args:
        manifest: ``{"jobs": {name: entry}}``; an entry has ``status`` (``ok`` or ``failed``),
            ``reason``, ``command``, ``profile``, ``started_utc`` and ``stamp`` (``commit``,
            ``dirty``, ``python``, ``os``, ``cpu``); any of them may be absent.
        outputs: The parsed JSON of each job that succeeded, by job name.
        out_display: How the results directory is named on the page.

    Returns:
        The markdown of ``docs/results.md``.
    """
    jobs = manifest.get("jobs", {})
    status = page_status(manifest, outputs)
    entries = [jobs[n] for n in status["ok"] + status["failed"] if n in jobs]
    stamps = [e.get("stamp") or {} for e in entries]
    lines = [
        "# Measured results",
        "",
        "<!-- Generated by scripts/make_results.py; do not edit by hand. -->",
        "",
        "Every figure on this page comes from the JSON output of the command named in its "
        "section, stored in the results directory (`" + out_display + "`). Regenerate the "
        "page with `python scripts/make_results.py --profile full`, or re-render it from "
        f"stored JSON with `python scripts/make_results.py --render-only {out_display}`. "
        "The figures hold for the machine and the code stamped below: OpenCV picks its "
        "code paths from the CPU, so an episode can differ between machines "
        "([decisions/opencv_cpu_dispatch.md](decisions/opencv_cpu_dispatch.md)).",
        "",
    ]

    def one_or_mixed(values: list[Any], fmt: Callable[[Any], str]) -> str:
        same, distinct = _common(values)
        if not values:
            return "unknown"
        if same:
            return fmt(distinct[0])
        return "mixed: " + "; ".join(fmt(v) for v in distinct) + " (see each section)"

    def code(s: dict) -> str:
        c = s.get("commit")
        if not c:
            return "unknown (not recorded, or not a git checkout)"
        d = s.get("dirty")
        return f"`{c}`" + (", tree dirty" if d else ", tree clean" if d is False else "")

    profiles = [e.get("profile") for e in entries]
    starts = sorted(e["started_utc"] for e in entries if e.get("started_utc"))
    ends = sorted(e["ended_utc"] for e in entries if e.get("ended_utc"))
    versions = versions_union(outputs)
    rows = [
        ("profile", one_or_mixed(profiles, lambda p: str(p or "unknown"))),
        (
            "commit",
            one_or_mixed(
                [{"commit": s.get("commit"), "dirty": s.get("dirty")} for s in stamps], code
            ),
        ),
        (
            "date (UTC)",
            f"{starts[0]} to {ends[-1] if ends else 'unknown'}" if starts else "unknown",
        ),
        ("CPU", one_or_mixed([s.get("cpu") for s in stamps], _cpu_text)),
        (
            "operating system",
            one_or_mixed([s.get("os") for s in stamps], lambda v: str(v or "unknown")),
        ),
        ("Python", one_or_mixed([s.get("python") for s in stamps], lambda v: str(v or "unknown"))),
        (
            "packages",
            "; ".join(
                f"{p} {' / '.join(v)}" + (" (mixed)" if len(v) > 1 else "")
                for p, v in versions.items()
                if p != "python"
            )
            or "none recorded",
        ),
        (
            "jobs",
            f"{len(status['ok'])} of {len(JOBS)} with results; {len(status['failed'])} failed"
            f"; {len(status['missing'])} not run",
        ),
    ]
    lines += table(("stamp", ""), rows)
    if status["failed"] or status["missing"]:
        lines += [
            "",
            "**Incomplete:** "
            + ", ".join(
                [f"`{n}` failed" for n in status["failed"]]
                + [f"`{n}` not run" for n in status["missing"]]
            )
            + ". Their sections say so; no figure stands in for them.",
        ]
    lines += ["", "## Contents", ""]
    for key, heading, _ in GROUPS:
        lines.append(f"- [{heading}](#{anchor(heading)})")
        members = [j for j in JOBS if j.group == key]
        if len(members) > 1:
            lines += [f"  - [{j.title}](#{anchor(j.title)})" for j in members]
    for key, heading, intro in GROUPS:
        lines += ["", f"## {heading}", "", intro]
        members = [j for j in JOBS if j.group == key]
        for job in members:
            if len(members) > 1:
                lines += ["", f"### {job.title}"]
            lines += [""] + _job_section(job, jobs.get(job.name), outputs.get(job.name))
    return "\n".join(lines).rstrip() + "\n"


def _job_section(job: Job, entry: dict | None, data: dict | None) -> list[str]:
    if entry is None:
        return [f"**Not run.** `python scripts/make_results.py --only {job.name}` runs it."]
    cmd = entry.get("command")
    head = [f"Command: `{cmd}`" if cmd else "Command: not recorded (no manifest entry)."]
    if data is None:
        return head + [
            "",
            f"**Failed:** {_cell(entry.get('reason') or 'no reason recorded')}. "
            "No figures from this job.",
        ]
    head += ["", _seed_and_samples(job.name, data) + " Produced at " + _stamp_line(entry) + "."]
    try:
        body = RENDERERS[job.name](data)
    except Exception as exc:  # a renderer that cannot read an output says so, never guesses
        body = [f"**Unreadable output:** {type(exc).__name__}: {_cell(str(exc))}."]
    return head + [""] + body


# --- the command ----------------------------------------------------------------------------------


def _out_display(out: Path) -> str:
    try:
        return out.resolve().relative_to(REPO).as_posix()
    except ValueError:
        return "OUT"


def _write_manifest(out: Path, manifest: dict) -> None:
    _write_json(out / MANIFEST, manifest)


def _self_check() -> int:
    """Render from nothing, from failures and from empty outputs: no exception, no NaN, every
    failure and gap named on the page."""
    empty = render_page({"jobs": {}}, {})
    assert all(f"`{j.name}` not run" in empty for j in JOBS), "a missing job is not named"
    failed = {
        "jobs": {j.name: {"status": "failed", "reason": "boom", "command": "x"} for j in JOBS}
    }
    page = render_page(failed, {})
    assert page.count("**Failed:** boom") == len(JOBS)
    hollow = render_page(
        {"jobs": {j.name: {"status": "ok"} for j in JOBS}}, {j.name: {} for j in JOBS}
    )
    assert not re.search(r"\bnan\b", hollow, flags=re.I) and "Traceback" not in hollow
    assert "missing" in hollow
    print("self-check passed", file=sys.stderr)
    return 0


def main(argv: list[str] | None = None) -> int:
    """Run the jobs of a profile (or re-render stored ones) and write the results page.

    Args:
        argv: Command-line arguments without the program name; None reads ``sys.argv``.

    Returns:
        0 when every job on the page has its output, 1 otherwise, 2 for a bad command line.
    """
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--profile",
        choices=PROFILES,
        default="full",
        help="full: the reference figures; quick: a few samples each",
    )
    parser.add_argument(
        "--out",
        type=Path,
        default=DEFAULT_OUT,
        help="results directory for the JSON (default runs/results)",
    )
    parser.add_argument(
        "--render-only",
        type=Path,
        metavar="DIR",
        help="render the page from the JSON in DIR; run nothing",
    )
    parser.add_argument(
        "--only",
        metavar="NAME,...",
        help="run only these jobs (the page shows the others as stored)",
    )
    parser.add_argument(
        "--resume",
        action="store_true",
        help="continue campaigns and site trials left in the results directory",
    )
    parser.add_argument(
        "--page",
        type=Path,
        default=DEFAULT_PAGE,
        help="where to write the page (default docs/results.md)",
    )
    parser.add_argument("--list", action="store_true", help="print the jobs and their commands")
    parser.add_argument("--self-check", action="store_true", help="check the renderer, then exit")
    args = parser.parse_args(argv)
    if args.self_check:
        return _self_check()
    if args.list:
        for job in JOBS:
            print(f"{job.name:<26} {display_command(job, args.profile, _out_display(args.out))}")
        return 0
    out = args.render_only if args.render_only is not None else args.out
    if args.render_only is not None and (args.only or args.resume):
        parser.error("--render-only runs nothing: it takes no --only or --resume")
    if args.render_only is not None and not out.is_dir():
        print(f"make_results: {out}: no such results directory", file=sys.stderr)
        return 1
    try:
        manifest = load_manifest(out) if out.is_dir() else {"format": MANIFEST_FORMAT, "jobs": {}}
    except (OSError, ValueError) as exc:
        print(f"make_results: {out}: {exc}", file=sys.stderr)
        return 1
    failed_now: list[str] = []
    if args.render_only is None:
        names = [j.name for j in JOBS]
        if args.only:
            names = [n.strip() for n in args.only.split(",") if n.strip()]
            unknown = [n for n in names if n not in JOB_BY_NAME]
            if unknown:
                parser.error(f"--only: unknown jobs {', '.join(unknown)}; see --list")
        out.mkdir(parents=True, exist_ok=True)
        out_arg = _out_display(out)
        out_arg = out_arg if out_arg != "OUT" else str(out.resolve())
        for k, name in enumerate(names, start=1):
            job = JOB_BY_NAME[name]
            print(
                f"[{k}/{len(names)}] {name}: {display_command(job, args.profile, out_arg)}",
                file=sys.stderr,
                flush=True,
            )
            entry, _ = run_job(job, args.profile, out, out_arg, args.resume)
            manifest.setdefault("jobs", {})[name] = entry
            _write_manifest(out, manifest)
            state = "ok" if entry["status"] == "ok" else f"FAILED: {entry['reason']}"
            print(f"    {state} ({entry['duration_s']} s)", file=sys.stderr, flush=True)
            if entry["status"] != "ok":
                failed_now.append(name)
    manifest, outputs = load_outputs(out, manifest)
    page = render_page(manifest, outputs, _out_display(out))
    args.page.parent.mkdir(parents=True, exist_ok=True)
    args.page.write_text(page)
    status = page_status(manifest, outputs)
    shown = args.page.resolve()
    shown = shown.relative_to(REPO).as_posix() if shown.is_relative_to(REPO) else args.page.name
    print(
        f"make_results: wrote {shown}: {len(status['ok'])} of {len(JOBS)} jobs with results, "
        f"{len(status['failed'])} failed, {len(status['missing'])} not run",
        file=sys.stderr,
    )
    if failed_now:
        print(f"make_results: failed in this run: {', '.join(failed_now)}", file=sys.stderr)
    return 0 if not status["failed"] and not status["missing"] else 1


if __name__ == "__main__":
    sys.exit(main())
