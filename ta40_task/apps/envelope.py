"""``ta40 envelope``: up to what sea state a task holds, searched adaptively.

For each axis (any field of the environment file, e.g. ``drift.gust_amplitude_mm``), the levels
of a grid ``lo, lo + step, ..., hi`` are searched by bisection for the highest level at which
the task keeps its success (at least ``min_success``) with no damaged episode. Each level probed
is a campaign of its own (``ta40 campaign --sweep FIELD=LEVEL``: the same seeds at every level,
durable, resumable, on local workers or Ray), grown ``batch`` episodes at a time under a
sequential stopping rule on the Wilson interval of its success:

- a level fails at its first damaged episode, or once the interval's upper bound falls below
  ``min_success``;
- it passes once the lower bound reaches ``min_success - tolerance``;
- otherwise it grows, up to ``max_episodes``, where it passes if its success rate reaches
  ``min_success`` (and nothing was damaged).

The design limit is the highest level that passed below the lowest that failed; the operational
limit is ``alpha`` times it, the form of DNV-ST-N001 (``OP_WF = alpha * OP_LIM``; alpha 0.89 to
0.95 for operations under 72 h planned on forecasts 12 to 24 h old; 0.89 by default, the
cautious end). ``envelope.json`` holds every level probed, and ``envelope_<axis>.png`` its chart:
success with Wilson bands against the level, damaged episodes marked.
"""

from __future__ import annotations

import dataclasses
import enum
import math
from pathlib import Path

from ta40_task.apps.campaign import (
    Backend,
    CampaignError,
    CampaignSpec,
    Sweep,
    read_records,
    run_campaign,
    wilson95,
)
from ta40_task.apps.records import OutcomeClass
from ta40_task.config import load_env
from ta40_task.control.execution import Mode
from ta40_task.errors import TA40Error
from ta40_task.fileio import dumps_strict, write_atomic
from ta40_task.versions import package_versions

ENVELOPE_FILE = "envelope.json"
DEFAULT_ALPHA = 0.89
"""DNV-ST-N001's alpha at its cautious end (operations under 72 h, forecasts 12 to 24 h old)."""


class EnvelopeError(TA40Error, ValueError):
    """A search cannot run as asked; the message names the argument."""


@dataclasses.dataclass(frozen=True)
class Axis:
    """A sea-state axis: a field of the environment file and the grid of its levels.

    Attributes:
        path: Dotted path of the field, e.g. ``drift.gust_amplitude_mm``.
        lo: Lowest level.
        hi: Highest level.
        step: Grid step.
    """

    path: str
    lo: float
    hi: float
    step: float

    @classmethod
    def parse(cls, text: str) -> Axis:
        """Parse ``field.path=LO:HI:STEP``.

        Raises:
            EnvelopeError: Naming ``--axis`` and what was expected.
        """
        path, sep, rest = text.partition("=")
        try:
            lo, hi, step = (float(v) for v in rest.split(":"))
        except ValueError:
            lo = hi = step = math.nan
        ok = sep and path and all(math.isfinite(v) for v in (lo, hi, step))
        if not ok or step <= 0 or hi <= lo:
            raise EnvelopeError(f"--axis {text!r}: expected field.path=LO:HI:STEP with numbers, "
                                "LO < HI and STEP > 0")  # fmt: skip
        return cls(path.strip(), lo, hi, step)

    @property
    def levels(self) -> tuple[float, ...]:
        """The grid, ``lo`` to ``hi`` (the last level at most ``hi``)."""
        n = math.floor((self.hi - self.lo) / self.step + 1e-9)
        return tuple(round(self.lo + k * self.step, 10) for k in range(n + 1))

    @property
    def name(self) -> str:
        """A file-name form of the path."""
        return self.path.replace(".", "_")


class LevelDecision(str, enum.Enum):
    """What the sequential rule says of a level."""

    PASS = "pass"
    FAIL = "fail"
    MORE = "more"
    """Not yet decided: more episodes."""


@dataclasses.dataclass(frozen=True)
class StoppingRule:
    """The sequential rule a level is judged by.

    Attributes:
        min_success: The success a level must keep.
        tolerance: A level passes early once its Wilson lower bound reaches
            ``min_success - tolerance``.
        batch: Episodes added at a time.
        max_episodes: Most episodes at one level.
    """

    min_success: float = 0.9
    tolerance: float = 0.1
    batch: int = 10
    max_episodes: int = 50

    def __post_init__(self) -> None:
        if not 0.0 < self.min_success <= 1.0:
            raise EnvelopeError(f"--min-success: expected 0 < x <= 1, got {self.min_success}")
        if not 0.0 <= self.tolerance < self.min_success:
            raise EnvelopeError(f"--tolerance: expected 0 <= x < min-success, got "
                                f"{self.tolerance}")  # fmt: skip
        if self.batch < 1 or self.max_episodes < self.batch:
            raise EnvelopeError("--batch and --max-episodes: expected 1 <= batch <= max-episodes")

    def decide(self, successes: int, n: int, damaged: int) -> LevelDecision:
        """The decision after ``n`` episodes with ``successes`` and ``damaged`` of them."""
        if damaged:
            return LevelDecision.FAIL
        lo, hi = wilson95(successes, n)
        if hi < self.min_success:
            return LevelDecision.FAIL
        if lo >= self.min_success - self.tolerance:
            return LevelDecision.PASS
        if n >= self.max_episodes:
            return LevelDecision.PASS if successes / n >= self.min_success else LevelDecision.FAIL
        return LevelDecision.MORE


@dataclasses.dataclass(frozen=True)
class EnvelopeSpec:
    """What ``ta40 envelope`` searches.

    Attributes:
        env: Environment id, name or YAML path.
        task: Task name or YAML path.
        axes: The axes, searched one at a time (the others at the file's values).
        rule: The stopping rule.
        seed: Seed of every level's first episode.
        workers: Parallel workers.
        backend: Where the episodes run.
        out: Output directory.
        alpha: The operational limit's factor.
        address: Ray cluster address, or None.
        resume: Continue a search recorded in ``out``.
    """

    env: str
    task: str
    axes: tuple[Axis, ...]
    rule: StoppingRule
    seed: int
    workers: int
    backend: Backend
    out: Path
    alpha: float = DEFAULT_ALPHA
    address: str | None = None
    resume: bool = False

    def __post_init__(self) -> None:
        if not self.axes:
            raise EnvelopeError("--axis: expected at least one")
        if not 0.0 < self.alpha <= 1.0:
            raise EnvelopeError(f"--alpha: expected 0 < alpha <= 1, got {self.alpha}")


def _level_dir(spec: EnvelopeSpec, axis: Axis, level: float) -> Path:
    return spec.out / axis.name / f"{level:g}"


def probe_level(spec: EnvelopeSpec, axis: Axis, level: float) -> dict:
    """Run (or resume) one level until the stopping rule decides it.

    Returns:
        ``{"value", "episodes", "successes", "damaged", "aborted", "wilson95", "decision"}``.
    """
    out = _level_dir(spec, axis, level)
    n = 0
    while True:
        records = [r for r in read_records(out / "episodes.jsonl")
                   if r.mode is Mode.CLOSED]  # fmt: skip
        n = len(records)
        k = sum(r.success for r in records)
        damaged = sum(r.outcome_class is OutcomeClass.DAMAGED for r in records)
        decision = spec.rule.decide(k, n, damaged) if n else LevelDecision.MORE
        if decision is not LevelDecision.MORE:
            break
        want = min(n + spec.rule.batch, spec.rule.max_episodes)
        run_campaign(CampaignSpec(
            env=spec.env, task=spec.task, episodes=want, seed=spec.seed, mode=Mode.CLOSED,
            workers=spec.workers, backend=spec.backend, out=out, address=spec.address,
            resume=True, sweep=Sweep(axis.path, (level,)),
        ), progress=False)  # fmt: skip
    lo, hi = wilson95(k, n)
    return {
        "value": level, "episodes": n, "successes": k, "damaged": damaged,
        "aborted": sum(r.outcome_class is OutcomeClass.ABORTED for r in records),
        "success_rate": k / n, "wilson95": [lo, hi], "decision": decision.value,
        "causes": _causes(records),
    }  # fmt: skip


def _causes(records) -> dict[str, int]:
    out: dict[str, int] = {}
    for r in records:
        if not r.success:
            out[r.reason] = out.get(r.reason, 0) + 1
    return out


def search_axis(spec: EnvelopeSpec, axis: Axis) -> dict:
    """Bisect an axis's grid for its design limit (``probe_level`` at each level probed).

    The lowest level is probed first (a task that fails there has no limit on the grid), then
    the highest (one that passes there holds over the whole grid), then the levels between
    by bisection.
    """
    levels = axis.levels
    probed: dict[int, dict] = {}

    def probe(i: int) -> bool:
        if i not in probed:
            probed[i] = probe_level(spec, axis, levels[i])
        return probed[i]["decision"] == LevelDecision.PASS.value

    lo, hi = 0, len(levels) - 1
    if not probe(lo):
        limit_i = None
    elif probe(hi):
        limit_i = hi
    else:
        while hi - lo > 1:
            mid = (lo + hi) // 2
            if probe(mid):
                lo = mid
            else:
                hi = mid
        limit_i = lo
    design = None if limit_i is None else levels[limit_i]
    rows = [probed[i] for i in sorted(probed)]
    return {
        "axis": axis.path, "lo": axis.lo, "hi": axis.hi, "step": axis.step,
        "grid": list(levels),
        "design_limit": design,
        "beyond_grid": limit_i == len(levels) - 1,
        "below_grid": limit_i is None,
        "operational_limit": None if design is None else spec.alpha * design,
        "first_failing": None if limit_i is None or limit_i == len(levels) - 1
        else levels[limit_i + 1],
        "levels": rows,
        "episodes": sum(r["episodes"] for r in rows),
        "damaged": sum(r["damaged"] for r in rows),
    }  # fmt: skip


def grid_limit(levels: dict[float, tuple[int, int, int]], min_success: float) -> float | None:
    """The design limit a brute-force grid gives, by the rule the search ends with.

    Each level holds a fixed campaign (``(successes, episodes, damaged)``): it passes if
    nothing was damaged and its success rate reaches ``min_success``. The limit is the highest
    level that passed below the lowest that failed; None if the lowest level failed.

    Raises:
        EnvelopeError: For an empty grid, or a level without episodes.
    """
    if not levels:
        raise EnvelopeError("grid: expected at least one level")
    limit = None
    for value in sorted(levels):
        k, n, damaged = levels[value]
        if n <= 0:
            raise EnvelopeError(f"grid level {value:g}: expected episodes, got {n}")
        if damaged or k / n < min_success:
            break
        limit = value
    return limit


def run_envelope(spec: EnvelopeSpec) -> dict:
    """Search every axis and write ``envelope.json`` and the charts into ``spec.out``.

    Raises:
        EnvelopeError: For a bad axis field (naming it), or an existing search without
            ``resume``.
        CampaignError, EnvConfigError, TaskFileError: From the campaigns it runs.
    """
    from ta40_task.tasks.schema import load_task

    cfg = load_env(spec.env)
    program = load_task(spec.task)
    for axis in spec.axes:  # a bad field is refused before any episode runs
        for level in (axis.lo, axis.hi):
            try:
                cfg.with_overrides(Sweep(axis.path, (level,)).override(level))
            except TA40Error as exc:
                raise EnvelopeError(f"--axis {axis.path}: {exc}") from None
    path = spec.out / ENVELOPE_FILE
    if spec.out.exists() and not spec.out.is_dir():
        raise EnvelopeError(f"--out {spec.out}: not a directory")
    if spec.out.is_dir() and any(spec.out.iterdir()) and not spec.resume:
        raise EnvelopeError(f"--out {spec.out}: already holds a search; pass --resume to "
                            "continue it, or choose another directory")  # fmt: skip
    axes = []
    for axis in spec.axes:
        try:
            axes.append(search_axis(spec, axis))
        except CampaignError as exc:
            raise EnvelopeError(f"--axis {axis.path}: {exc}") from None
    report = {
        "command": "envelope",
        "env": cfg.id,
        "task": spec.task,
        "task_name": program.name,
        "seed": spec.seed,
        "rule": dataclasses.asdict(spec.rule),
        "alpha": spec.alpha,
        "alpha_source": "DNV-ST-N001: OP_WF = alpha x OP_LIM; alpha 0.89 to 0.95 for "
                        "operations under 72 h planned on forecasts 12 to 24 h old",
        "axes": axes,
        "episodes": sum(a["episodes"] for a in axes),
        "damaged": sum(a["damaged"] for a in axes),
        "versions": package_versions("ta40_task", "numpy", "pybullet", "opencv-python-headless"),
    }
    spec.out.mkdir(parents=True, exist_ok=True)
    write_atomic(path, lambda p: p.write_text(dumps_strict(report, indent=2)))
    for a in axes:
        chart = spec.out / f"envelope_{a['axis'].replace('.', '_')}.png"
        draw_axis(a, spec.rule.min_success, chart)
    return report


def draw_axis(axis: dict, min_success: float, path: Path) -> Path:
    """Success against an axis's level, with Wilson bands, the damaged episodes marked, the
    required success and the design and operational limits."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = axis["levels"]
    x = [r["value"] for r in rows]
    y = [r["success_rate"] for r in rows]
    lo = [r["success_rate"] - r["wilson95"][0] for r in rows]
    hi = [r["wilson95"][1] - r["success_rate"] for r in rows]
    fig, ax = plt.subplots(figsize=(6.5, 3.8))
    ax.errorbar(x, y, yerr=[lo, hi], fmt="o", capsize=3, color="C0",
                label="success (Wilson 95 %)")  # fmt: skip
    for r in rows:
        ax.annotate(f"{r['successes']}/{r['episodes']}", (r["value"], r["success_rate"]),
                    textcoords="offset points", xytext=(4, -12), fontsize=7)  # fmt: skip
        if r["damaged"]:
            ax.scatter([r["value"]], [0.02], marker="x", color="C3", s=60, zorder=5)
            ax.annotate(f"{r['damaged']} damaged", (r["value"], 0.02), fontsize=7,
                        textcoords="offset points", xytext=(4, 4), color="C3")  # fmt: skip
    ax.axhline(min_success, ls=":", color="k", lw=1, label=f"required {min_success:.0%}")
    if axis["design_limit"] is not None:
        ax.axvline(axis["design_limit"], color="C2", lw=1.5, label="design limit")
        ax.axvline(axis["operational_limit"], color="C2", ls="--", lw=1, label="operational limit")
    ax.set_xlabel(axis["axis"])
    ax.set_ylabel("closed-loop success")
    ax.set_ylim(-0.05, 1.05)
    ax.legend(loc="lower left", fontsize=7)
    fig.tight_layout()
    write_atomic(path, lambda p: fig.savefig(p, dpi=100))
    plt.close(fig)
    return path
