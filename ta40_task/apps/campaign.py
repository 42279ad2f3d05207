"""``ta40 campaign``: many seeded episodes, on local worker processes or on Ray, with honest
statistics.

Episode ``i`` of a campaign uses seed ``seed + i`` (for every value of a sweep), so campaigns in
different modes compare the same dockings and drifts. Each finished episode is appended to
``episodes.jsonl`` at once (flushed and synced), so an interrupted campaign loses at most the
episodes in flight; ``--resume`` runs only the seeds not yet recorded. ``summary.json`` and the
plots are written at the end, atomically.
"""

from __future__ import annotations

import dataclasses
import enum
import hashlib
import json
import math
import os
import sys
import time
from collections import Counter
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np

from ta40_task.apps.records import EpisodeRecord, FixScore, OutcomeClass, RecordError
from ta40_task.arm_model import load_arm_model
from ta40_task.config import EnvConfig, load_env
from ta40_task.control.execution import ExecutorConfig
from ta40_task.control.executor import Mode
from ta40_task.control.fixes import FixKind
from ta40_task.errors import TA40Error
from ta40_task.fileio import dumps_strict, write_atomic
from ta40_task.panel.cad import PanelCAD
from ta40_task.tasks.plan import check_frames
from ta40_task.tasks.schema import load_task

EPISODES_FILE = "episodes.jsonl"
SUMMARY_FILE = "summary.json"


class CampaignError(TA40Error, ValueError):
    """A campaign cannot run as asked; the message names the argument or file."""


class Backend(str, enum.Enum):
    """Where the episodes run."""

    LOCAL = "local"
    """Worker processes on this machine (spawned, one physics client each)."""
    RAY = "ray"
    """Ray tasks, on a local Ray instance or a cluster."""


@dataclasses.dataclass(frozen=True)
class Sweep:
    """One environment parameter swept over values, e.g. ``drift.sigma_mm=0,5,10,20``.

    Attributes:
        path: Dotted path of the field in the environment file.
        values: The values, in order.
    """

    path: str
    values: tuple[float, ...]

    @classmethod
    def parse(cls, text: str) -> Sweep:
        """Parse ``field.path=v1,v2,...``.

        Raises:
            CampaignError: Naming ``--sweep`` and what was expected.
        """
        path, sep, rest = text.partition("=")
        try:
            values = tuple(float(v) for v in rest.split(","))
        except ValueError:
            values = ()
        if not sep or not path or not values:
            raise CampaignError(f"--sweep {text!r}: expected field.path=v1,v2,... with numbers")
        return cls(path.strip(), values)

    def override(self, value: float) -> dict:
        """The nested override that sets the field to ``value``."""
        out: dict = {}
        node = out
        keys = self.path.split(".")
        for key in keys[:-1]:
            node = node.setdefault(key, {})
        node[keys[-1]] = value
        return out


@dataclasses.dataclass(frozen=True)
class CampaignSpec:
    """What a campaign runs.

    Attributes:
        env: Environment id, name or YAML path.
        task: Task name or YAML path.
        episodes: Episodes (per sweep value).
        seed: Seed of the first episode.
        mode: Executor mode.
        workers: Parallel workers.
        backend: Where they run.
        out: Output directory.
        address: Ray cluster address (Ray only); None starts a local instance.
        resume: Continue the campaign recorded in ``out``.
        sweep: A swept environment parameter, or None.
        robot_model: A calibrated arm model for the controller, or None (nominal).
    """

    env: str
    task: str
    episodes: int
    seed: int
    mode: Mode
    workers: int
    backend: Backend
    out: Path
    address: str | None = None
    resume: bool = False
    sweep: Sweep | None = None
    robot_model: Path | None = None

    def __post_init__(self) -> None:
        if self.episodes < 1:
            raise CampaignError(f"--episodes: expected at least 1, got {self.episodes}")
        if self.workers < 1:
            raise CampaignError(f"--workers: expected at least 1, got {self.workers}")
        if self.seed < 0:
            raise CampaignError(f"--seed: expected a non-negative integer, got {self.seed}")
        if self.address is not None and self.backend is not Backend.RAY:
            raise CampaignError("--address: only for --backend ray")


@dataclasses.dataclass(frozen=True)
class Job:
    """One episode to run: picklable, so that it can travel to a worker."""

    env: str
    task: str
    seed: int
    mode: str
    overrides: str
    """JSON of the environment overrides (the sweep value), ``"{}"`` for none."""
    sweep_value: float | None
    config_hash: str
    robot_model: str | None = None


def config_hash(cfg: EnvConfig, task_source: str, robot_model: Path | None = None) -> str:
    """A short hash of what defines an episode besides its seed and mode: the environment's
    configuration (with any overrides), the task file and the controller's arm model."""
    h = hashlib.sha256(cfg.config_hash().encode())
    h.update(Path(task_source).read_bytes())
    if robot_model is not None:
        h.update(load_arm_model(robot_model).tobytes())
    return h.hexdigest()[:16]


def plan_jobs(spec: CampaignSpec) -> list[Job]:
    """Every episode of the campaign, in order.

    Raises:
        ConfigError, TaskFileError, CampaignError: For bad files or a bad sweep field.
    """
    cfg = load_env(spec.env)
    program = load_task(spec.task)
    check_frames(program, PanelCAD.from_config(cfg))
    values: tuple[float | None, ...] = (None,) if spec.sweep is None else spec.sweep.values
    jobs = []
    for value in values:
        overrides = {} if value is None else spec.sweep.override(value)
        try:
            cfg_v = cfg.with_overrides(overrides) if overrides else cfg
        except TA40Error as exc:
            raise CampaignError(f"--sweep {spec.sweep.path}: {exc}") from None
        digest = config_hash(cfg_v, program.source, spec.robot_model)
        model = None if spec.robot_model is None else str(spec.robot_model)
        for i in range(spec.episodes):
            over = json.dumps(overrides, sort_keys=True)
            jobs.append(Job(spec.env, spec.task, spec.seed + i, spec.mode.value, over, value,
                            digest, model))  # fmt: skip
    return jobs


_RUNNERS: dict = {}


def run_job(job: Job) -> EpisodeRecord:
    """Run one episode (in whichever process this is) and return its record."""
    from ta40_task.apps.run import EpisodeRunner

    key = (job.env, job.task, job.overrides, job.robot_model)
    if key not in _RUNNERS:
        overrides = json.loads(job.overrides)
        cfg = load_env(job.env)
        model = None if job.robot_model is None else Path(job.robot_model)
        _RUNNERS[key] = EpisodeRunner(cfg.with_overrides(overrides) if overrides else cfg,
                                      job.task, robot_model=model)  # fmt: skip
    record = _RUNNERS[key].run(job.seed, Mode(job.mode))
    return dataclasses.replace(record, config_hash=job.config_hash, sweep_value=job.sweep_value)


def run_job_on_one_core(job: Job) -> EpisodeRecord:
    """``run_job`` in a worker that has one core to itself: OpenCV's thread pool (and the
    stereo feature detection's second thread) would only contend with the other workers."""
    import cv2

    cv2.setNumThreads(1)
    return run_job(job)


def exit_with_parent(poll_s: float = 0.5) -> None:
    """Make this worker process exit once the process that started it is gone.

    A pool's worker whose parent was killed (``kill PID``, not Ctrl-C, which reaches the whole
    process group) would otherwise finish the episodes already queued to it and then wait on
    its queue for ever. Meant as a pool's ``initializer``: a daemon thread polls the parent's
    process id and ends the process when it changes (the orphan is re-parented).

    Args:
        poll_s: Seconds between polls.
    """
    import threading

    parent = os.getppid()

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(poll_s)
        os._exit(1)

    threading.Thread(target=watch, name="exit-with-parent", daemon=True).start()


def _key(seed: int, sweep_value: float | None) -> tuple[int, float | None]:
    return (int(seed), None if sweep_value is None else float(sweep_value))


def read_records(path: Path) -> list[EpisodeRecord]:
    """The episode records of a JSONL file; a torn last line (from a killed run) is dropped.

    Raises:
        CampaignError: If the file cannot be read, or a line other than a torn last one is not
            a record of this version (``EpisodeRecord.from_json``), naming the file, the line and
            the field: a campaign is never resumed from records it cannot trust.
    """
    if not path.exists():
        return []
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise CampaignError(f"{path}: cannot read ({exc.strerror})") from None
    except UnicodeDecodeError as exc:
        raise CampaignError(f"{path}: not a text file (not UTF-8 at byte {exc.start})") from None
    lines = text.splitlines()
    records = []
    for i, line in enumerate(lines, start=1):
        try:
            obj = json.loads(line)
        except json.JSONDecodeError:
            if i == len(lines) and not text.endswith("\n"):
                break  # torn by a kill while it was written: that episode runs again
            raise CampaignError(f"{path}: line {i}: not a JSON record") from None
        try:
            records.append(EpisodeRecord.from_json(obj))
        except RecordError as exc:
            raise CampaignError(f"{path}: line {i}: {exc}") from None
    return records


def check_out_dir(out: Path) -> None:
    """Check, before any episode runs, that the campaign's files can be written in ``out``.

    Raises:
        CampaignError: If ``out`` or one of the campaign's files in it is of the wrong kind.
    """
    if out.exists() and not out.is_dir():
        raise CampaignError(f"--out {out}: not a directory")
    for name in (EPISODES_FILE, SUMMARY_FILE):
        if (out / name).exists() and not (out / name).is_file():
            raise CampaignError(f"--out {out}: {name}: not a file")


class _Appender:
    """Appends records durably: one line each, flushed and synced before the next."""

    def __init__(self, path: Path) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        # Drop a torn last line so that the next record starts on a line of its own.
        if path.is_file():
            text = path.read_text()
            if text and not text.endswith("\n"):
                write_atomic(path, lambda p: p.write_text(text[: text.rfind("\n") + 1]))
        self._f = path.open("a")

    def add(self, record: EpisodeRecord) -> None:
        self._f.write(dumps_strict(record.to_json()) + "\n")
        self._f.flush()
        os.fsync(self._f.fileno())

    def close(self) -> None:
        self._f.close()


def _run_local(jobs: list[Job], workers: int) -> Iterator[EpisodeRecord]:
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed

    if workers == 1:
        for job in jobs:
            yield run_job(job)
        return
    ctx = multiprocessing.get_context("spawn")
    pool = ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=exit_with_parent)
    try:
        futures = [pool.submit(run_job_on_one_core, job) for job in jobs]
        for fut in as_completed(futures):
            yield fut.result()
    finally:
        # An episode that raised ends the campaign now, not after every other queued episode.
        pool.shutdown(wait=True, cancel_futures=True)


def _run_ray(jobs: list[Job], workers: int, address: str | None) -> Iterator[EpisodeRecord]:
    try:
        import ray
    except ImportError:
        raise CampaignError(
            "--backend ray: Ray is not installed (pip install 'ta40_task[ray]')"
        ) from None
    started = not ray.is_initialized()
    if started:
        if address is None:
            ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False)
        else:
            ray.init(address=address, log_to_driver=False)
    try:
        remote = ray.remote(num_cpus=1)(run_job_on_one_core)
        pending = [remote.remote(job) for job in jobs]
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            yield ray.get(done[0])
    finally:
        if started:
            ray.shutdown()


def _progress(done: int, total: int, t0: float, stream) -> None:
    elapsed = time.perf_counter() - t0
    eta = elapsed / done * (total - done) if done else math.nan
    width = 30
    fill = int(width * done / total)
    eta_txt = "--:--" if math.isnan(eta) else f"{int(eta // 60):02d}:{int(eta % 60):02d}"
    stream.write(f"\r[{'#' * fill}{'.' * (width - fill)}] {done}/{total}  ETA {eta_txt}")
    if done == total:
        stream.write("\n")
    stream.flush()


def run_campaign(
    spec: CampaignSpec,
    *,
    progress: bool | None = None,
    on_record: Callable[[EpisodeRecord], None] | None = None,
) -> dict:
    """Run (or resume) a campaign and write its records, summary and plots into ``spec.out``.

    Args:
        spec: The campaign.
        progress: Show a progress bar on stderr; None shows it when stderr is a terminal.
        on_record: Called with each new record (after it is on disk).

    Returns:
        The summary (as written to ``summary.json``).

    Raises:
        CampaignError: If ``out`` already holds a different campaign, or one to resume is
            missing; nothing is overwritten.
    """
    out = Path(spec.out)
    path = out / EPISODES_FILE
    check_out_dir(out)
    jobs = plan_jobs(spec)
    existing = read_records(path)
    if existing and not spec.resume:
        raise CampaignError(f"--out {out}: already holds {len(existing)} episodes; pass "
                            "--resume to continue them, or choose another directory")  # fmt: skip
    hashes = {j.config_hash for j in jobs}
    stale = [r for r in existing if r.config_hash not in hashes or r.mode is not spec.mode]
    if stale:
        raise CampaignError(
            f"--out {out}: holds episodes of another configuration or mode (config_hash "
            f"{stale[0].config_hash}, mode {stale[0].mode.value}); not resuming"
        )
    done = {_key(r.seed, r.sweep_value) for r in existing}
    todo = [j for j in jobs if _key(j.seed, j.sweep_value) not in done]
    show = sys.stderr.isatty() if progress is None else progress
    t0 = time.perf_counter()
    appender = _Appender(path)
    try:
        runner = (_run_local(todo, spec.workers) if spec.backend is Backend.LOCAL
                  else _run_ray(todo, spec.workers, spec.address))  # fmt: skip
        for k, record in enumerate(runner, start=1):
            appender.add(record)
            if on_record is not None:
                on_record(record)
            if show:
                _progress(k, len(todo), t0, sys.stderr)
    finally:
        appender.close()
    elapsed = time.perf_counter() - t0
    records = [r for r in read_records(path) if r.mode is spec.mode]
    summary = summarise(records, spec, elapsed, len(todo))
    write_atomic(out / SUMMARY_FILE, lambda p: p.write_text(dumps_strict(summary, indent=2)))
    write_plots(records, out, spec.sweep)
    return summary


def wilson95(successes: int, n: int) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion, 95 %: ``(lo, hi)`` with
    ``0 <= lo <= successes / n <= hi <= 1`` (exactly, rounding aside: 1.0 when every trial
    succeeded, 0.0 when none did)."""
    if n == 0:
        return (0.0, 1.0)
    z = 1.959963984540054
    p = successes / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    lo = 0.0 if successes == 0 else min(p, max(0.0, centre - half))
    hi = 1.0 if successes == n else max(p, min(1.0, centre + half))
    return (lo, hi)


def summary_stats(values: list[float]) -> dict:
    """``n``, median, 95th percentile and maximum of the finite values (None for none)."""
    a = np.asarray([v for v in values if v is not None and math.isfinite(v)], dtype=float)
    if a.size == 0:
        return {"n": 0, "median": None, "p95": None, "max": None}
    return {"n": int(a.size), "median": float(np.median(a)), "p95": float(np.percentile(a, 95)),
            "max": float(a.max())}  # fmt: skip


def tail_stats(values: list[float]) -> dict:
    """``summary_stats`` and the 99th percentile (``p99``) of the same finite values: the
    tail a latency budget is set against."""
    a = [v for v in values if v is not None and math.isfinite(v)]
    return {**summary_stats(a), "p99": float(np.percentile(a, 99)) if a else None}


def _block(records: list[EpisodeRecord]) -> dict:
    n = len(records)
    wins = sum(r.success for r in records)
    lo, hi = wilson95(wins, n)
    first_fix = [r.fixes[0].base_err_mm for r in records if r.fixes]
    iface = [f.iface_err_mm for r in records for f in r.fixes]
    return {
        "episodes": n,
        "successes": wins,
        "success_rate": wins / n if n else None,
        "wilson95": [lo, hi],
        "failures_by_cause": dict(Counter(r.reason for r in records if not r.success)),
        "outcome_classes": dict(Counter(r.outcome_class.value for r in records)),
        "aborted_by_cause": dict(
            Counter(r.reason for r in records if r.outcome_class is OutcomeClass.ABORTED)
        ),
        "steps": _steps_block(records),
        "retries": sum(r.retries for r in records),
        "retry_time_s": summary_stats([r.retry_time_s for r in records if r.retries]),
        # Seats the cameras were checked on, and those that put the tool off its stop (the
        # camera mount no longer fitting its calibration).
        "seat_checks": sum(len(r.seat_checks) for r in records),
        "seats_doubted": sum(not c["fits"] for r in records for c in r.seat_checks),
        "base_err_mm": {
            "survey_fix": summary_stats(first_fix),
            "final_estimate": summary_stats([r.base_err_mm for r in records]),
        },
        "iface_err_mm_all_fixes": summary_stats(iface),
        # Against the budgets of the executor settings every campaign episode runs with.
        "fix_processing_ms": {
            kind.value: _fix_block(records, kind, budget)
            for kind, budget in ExecutorConfig().fixes.budgets_s.items()
        },
    }


def _steps_block(records: list[EpisodeRecord]) -> list[dict]:
    """Per step of the program, in order: episodes that carried it out and that succeeded at
    it."""
    out: list[dict] = []
    for r in records:
        for k, step in enumerate(r.steps):
            if k == len(out):
                out.append({"name": step.name, "interface": step.interface,
                            "completed": 0, "successes": 0})  # fmt: skip
            out[k]["completed"] += step.completed
            out[k]["successes"] += step.success
    return out


def fixes_of_kind(
    records: list[EpisodeRecord], kind: FixKind
) -> list[tuple[EpisodeRecord, FixScore, float]]:
    """``(record, fix, processing ms)`` of every accepted fix of one kind in some episode
    records."""
    return [
        (r, f, ms)
        for r in records
        for f, ms in zip(r.fixes, r.fix_processing_ms, strict=True)
        if f.kind is kind
    ]


def _fix_block(records: list[EpisodeRecord], kind: FixKind, budget_s: float) -> dict:
    """A kind of fix's processing times (ms: ``n``, median, p95, p99, max), its budget and
    how many fixes overran it."""
    ms = [m for _, _, m in fixes_of_kind(records, kind)]
    budget_ms = 1e3 * budget_s
    return {**tail_stats(ms), "budget_ms": budget_ms,
            "over_budget": sum(m > budget_ms for m in ms)}  # fmt: skip


def seed_ranges(seeds: list[int]) -> list[list[int]]:
    """The distinct seeds as ``[first, last]`` runs of consecutive values, in order: a
    campaign resumed with another ``--seed`` holds more than one."""
    runs: list[list[int]] = []
    for s in sorted(set(seeds)):
        if runs and s == runs[-1][1] + 1:
            runs[-1][1] = s
        else:
            runs.append([s, s])
    return runs


def summarise(
    records: list[EpisodeRecord], spec: CampaignSpec, elapsed_s: float, ran: int
) -> dict:
    """The campaign summary: success with its Wilson interval, failures by cause, errors,
    throughput. ``episodes_per_min`` and ``real_time_factor`` are over the episodes this run
    carried out (``ran``), the factor as simulated time over elapsed wall time."""
    from ta40_task.versions import package_versions

    new = records[-ran:] if ran else []
    sim = sum(r.sim_time_s for r in new)
    summary = {
        "command": "campaign",
        "env": spec.env,
        "task": spec.task,
        "mode": spec.mode.value,
        "seed": spec.seed,
        "seed_ranges": seed_ranges([r.seed for r in records]),
        "backend": spec.backend.value,
        "workers": spec.workers,
        **_block(records),
        "episodes_run_now": ran,
        "elapsed_s": elapsed_s,
        "episodes_per_min": 60.0 * ran / elapsed_s if ran and elapsed_s > 0 else None,
        "real_time_factor": sim / elapsed_s if ran and elapsed_s > 0 else None,
        "episode_real_time_factor": summary_stats([r.real_time_factor for r in new]),
        "versions": package_versions(
            "ta40_task", "numpy", "pybullet", "opencv-python-headless", "ruckig", "gymnasium"
        ),
    }
    if spec.sweep is not None:
        summary["sweep"] = {
            "path": spec.sweep.path,
            "values": list(spec.sweep.values),
            "by_value": [
                {"value": v, **_block([r for r in records if r.sweep_value == v])}
                for v in spec.sweep.values
            ],
        }
    return summary


def write_plots(records: list[EpisodeRecord], out: Path, sweep: Sweep | None) -> list[Path]:
    """PNG plots: success against docking offset and against drift, the localisation error
    histogram, and success against a swept parameter."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if not records:
        return []
    ok = np.array([r.success for r in records])
    offset_mm = np.array([1e3 * np.linalg.norm(r.true_docking_offset[:3]) for r in records])
    drift_mm = np.array([r.drift_rms_mm for r in records])
    written = []

    def save(fig, name: str) -> None:
        path = out / name
        write_atomic(path, lambda p: fig.savefig(p, dpi=100))
        plt.close(fig)
        written.append(path)

    classes = ("damaged", "failed", "aborted", "success")
    cls = np.array([classes.index(r.outcome_class.value) for r in records])
    onset = np.array([min((f["start_s"] for f in r.true_faults), default=np.nan)
                      for r in records])  # fmt: skip
    speed = np.array([r.true_drift_speed_max_mm_s for r in records], float)
    panels = [
        (offset_mm, "docking offset (mm)", "success_vs_offset.png"),
        (drift_mm, "base drift during the episode, RMS (mm)", "success_vs_drift.png"),
    ]
    if np.isfinite(speed).any():
        panels.append(
            (speed, "fastest drift of the base, over 0.5 s (mm/s)", "outcome_vs_drift_speed.png")
        )
    if np.isfinite(onset).any():
        panels.append((onset, "first injected fault's onset (s)", "outcome_vs_fault_onset.png"))
    for x, label, name in panels:  # fmt: skip
        fig, ax = plt.subplots(figsize=(6, 3.5))
        for k, (c, colour) in enumerate(zip(classes, ("C3", "C1", "C0", "C2"), strict=True)):
            sel = cls == k
            ax.scatter(x[sel], np.full(sel.sum(), k), marker="o" if k == 3 else "x", alpha=0.6,
                       color=colour, label=f"{c} {sel.sum()}")  # fmt: skip
        ax.set_xlabel(label)
        ax.set_yticks(range(len(classes)), classes)
        ax.set_ylim(-0.5, len(classes) - 0.5)
        ax.set_title(f"{ok.sum()}/{len(ok)} succeeded, {(cls == 0).sum()} damaged")
        ax.legend(loc="center right", fontsize=8)
        fig.tight_layout()
        save(fig, name)
    errs = [r.fixes[0].base_err_mm for r in records if r.fixes]
    fig, ax = plt.subplots(figsize=(6, 3.5))
    if errs:
        ax.hist(errs, bins=30)
    ax.set_xlabel("base position error of the survey fix (mm)")
    ax.set_ylabel("episodes")
    fig.tight_layout()
    save(fig, "localisation_error.png")
    if sweep is not None:
        rates, los, his = [], [], []
        for v in sweep.values:
            sel = [r for r in records if r.sweep_value == v]
            k = sum(r.success for r in sel)
            lo, hi = wilson95(k, len(sel))
            rates.append(k / len(sel) if sel else math.nan)
            los.append(lo)
            his.append(hi)
        fig, ax = plt.subplots(figsize=(6, 3.5))
        rates_a = np.array(rates)
        ax.errorbar(sweep.values, rates_a, yerr=[rates_a - los, np.array(his) - rates_a],
                    marker="o", capsize=3)  # fmt: skip
        ax.set_xlabel(sweep.path)
        ax.set_ylabel("success rate (Wilson 95 %)")
        ax.set_ylim(-0.05, 1.05)
        fig.tight_layout()
        save(fig, "success_vs_sweep.png")
    return written
