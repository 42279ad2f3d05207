"""The episode record: what one scored episode leaves, written and read through one type.

``EpisodeRunner.run`` returns an ``EpisodeRecord``; a campaign appends ``to_json()`` of each to
``episodes.jsonl`` and reads them back with ``from_json``, which checks every field and refuses a
record of another schema version with one line naming it. Fields named ``true_...`` are ground
truth, for scoring; the wall-time fields (``wall_time_s``, ``real_time_factor``,
``wall_breakdown_s``, ``setup_s``, ``fix_processing_ms``, ``fix_refresh_ms``) vary from run to
run, and everything else is reproduced exactly by the same seed, configuration, machine and
renderer (``TIMING_FIELDS``).
"""

from __future__ import annotations

import dataclasses
import enum
import math
from collections.abc import Mapping
from typing import Any

from ta40_task.control.execution import Mode
from ta40_task.control.fixes import FixKind
from ta40_task.errors import TA40Error

SCHEMA_VERSION = 1
"""The record layout this code writes and reads."""

TIMING_FIELDS = frozenset({"wall_time_s", "real_time_factor", "wall_breakdown_s", "setup_s",
                           "fix_processing_ms", "fix_refresh_ms"})  # fmt: skip
"""Fields that measure wall time: the only ones two runs of the same episode may differ in."""


class RecordError(TA40Error, ValueError):
    """An episode record is not one this code can read; the message names the field."""


class OutcomeClass(str, enum.Enum):
    """How an episode ended, for an engineer: the safety rule's three classes, and a fourth
    for anything else."""

    SUCCESS = "success"
    """The task was done, judged from ground truth."""
    ABORTED = "aborted"
    """The executor stopped on purpose, with its cause, the arm clear of the panel, no damage."""
    DAMAGED = "damaged"
    """A contact force exceeded the damage threshold: a defect of the product."""
    FAILED = "failed"
    """Neither: the task was not done, without damage, and not by a clean abort (the executor
    believed it done, or stopped for want of a plan, or left the tool in the interface)."""


@dataclasses.dataclass(frozen=True)
class FixScore:
    """One accepted fix, scored against the true base at its capture time.

    Attributes:
        t_s: Capture time, s.
        kind: How it was made.
        base_err_mm: Distance of the estimated base from the true one, mm.
        iface_err_mm: Where the estimate puts the program's interface against the truth, mm.
    """

    t_s: float
    kind: FixKind
    base_err_mm: float
    iface_err_mm: float

    @property
    def tracked(self) -> bool:
        """Whether the tracker made it."""
        return self.kind is FixKind.TRACKED

    def to_json(self) -> dict[str, Any]:
        return {"t_s": self.t_s, "tracked": self.tracked, "kind": self.kind.value,
                "base_err_mm": self.base_err_mm, "iface_err_mm": self.iface_err_mm}  # fmt: skip


@dataclasses.dataclass(frozen=True)
class StepScore:
    """One step of the program (``TaskProgram.spans``), scored from ground truth at the end.

    Attributes:
        name: The step's name.
        interface: The interface it works on.
        completed: The executor carried it out.
        success: Carried out, and its interface in its goal state.
        outcome: The interface's outcome (``sim.scoring.HotStabOutcome`` or ``ValveOutcome``
            fields).
    """

    name: str
    interface: str
    completed: bool
    success: bool
    outcome: Mapping[str, Any]

    def to_json(self) -> dict[str, Any]:
        return {"name": self.name, "interface": self.interface, "completed": self.completed,
                "success": self.success, "outcome": dict(self.outcome)}  # fmt: skip


@dataclasses.dataclass(frozen=True)
class EpisodeRecord:
    """One scored episode.

    Attributes:
        env: Environment id.
        task: Program name.
        seed: The episode's seed.
        mode: Where the executor's base pose came from.
        success: The task was done (every step), judged from ground truth.
        reason: ``"none"`` on success, else the executor's cause (``Cause``), or
            ``"collision"`` (damage) or ``"tolerance"`` when the executor completed.
        detail: The executor's explanation.
        outcome_class: Success, aborted, damaged or failed.
        true_clear_of_panel: At the end, the tool is out of every interface and the arm
            touches nothing of the site.
        retries: Engagements tried again after a back-off.
        retry_time_s: Time from each back-off to its retry, summed, s.
        decisions: The supervisor's log (``{t_s, phase, decision, reason}`` each).
        seat_checks: Each seat the cameras were checked on.
        base_err_mm: The executor's last base estimate against the true base, mm.
        final_err_mm: The tool's lateral error at the last interface, mm; None for a valve.
        outcome: The last interface's outcome.
        steps: Each step's score.
        true_docking_offset: Where the vehicle docked, ``(x, y, z, roll, pitch, yaw)`` of the
            docked base in the nominal one, m and rad.
        drift_rms_mm: RMS of the base's motion about its first pose, mm.
        true_drift_speed_max_mm_s: Fastest base motion over 0.5 s, mm/s.
        fixes: Every accepted fix, scored.
        sim_time_s: Simulated time of the episode, s.
        relocalisations: Accepted localisations (tracked ones included).
        localisation_failures: Fixes turned away or failed.
        tracked_fixes: Accepted fixes made by the tracker.
        true_faults: The injected faults (which, when), for scoring only.
        setup_s: Wall time building what the runner's episodes share, s.
        fix_processing_ms: Each fix's processing wall time, ms (``fixes`` order).
        fix_refresh_ms: Each fix's tracker refresh wall time after its estimate, ms.
        wall_time_s: Wall time of the episode, s.
        real_time_factor: ``sim_time_s`` over ``wall_time_s``.
        wall_breakdown_s: That wall time by where it went (physics, render, composite, water,
            sim_other, controller, setup_and_scoring), s.
        config_hash: The campaign's hash of what defines the episode besides its seed and
            mode; None outside a campaign.
        sweep_value: The campaign's swept value, or None.
        schema_version: The record layout (``SCHEMA_VERSION``).
    """

    env: str
    task: str
    seed: int
    mode: Mode
    success: bool
    reason: str
    detail: str
    outcome_class: OutcomeClass
    true_clear_of_panel: bool
    retries: int
    retry_time_s: float
    decisions: tuple[Mapping[str, Any], ...]
    seat_checks: tuple[Mapping[str, Any], ...]
    base_err_mm: float
    final_err_mm: float | None
    outcome: Mapping[str, Any]
    steps: tuple[StepScore, ...]
    true_docking_offset: tuple[float, ...]
    drift_rms_mm: float
    true_drift_speed_max_mm_s: float
    fixes: tuple[FixScore, ...]
    sim_time_s: float
    relocalisations: int
    localisation_failures: int
    tracked_fixes: int
    true_faults: tuple[Mapping[str, Any], ...]
    setup_s: float = 0.0
    fix_processing_ms: tuple[float, ...] = ()
    fix_refresh_ms: tuple[float, ...] = ()
    wall_time_s: float = 0.0
    real_time_factor: float = 0.0
    wall_breakdown_s: Mapping[str, float] = dataclasses.field(default_factory=dict)
    config_hash: str | None = None
    sweep_value: float | None = None
    schema_version: int = SCHEMA_VERSION

    def to_json(self) -> dict[str, Any]:
        """The record as a JSON-ready dict (strict JSON: None where a value does not apply)."""
        out: dict[str, Any] = {}
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if isinstance(v, enum.Enum):
                v = v.value
            elif f.name in ("fixes", "steps"):
                v = [x.to_json() for x in v]
            elif isinstance(v, tuple):
                v = [dict(x) if isinstance(x, Mapping) else x for x in v]
            elif isinstance(v, Mapping):
                v = dict(v)
            out[f.name] = v
        return out

    @classmethod
    def from_json(cls, obj: object) -> EpisodeRecord:
        """Read a record written by ``to_json``.

        Raises:
            RecordError: If ``obj`` is not a record of this schema version, naming the field
                and what was expected.
        """
        if not isinstance(obj, Mapping):
            raise RecordError(f"expected a JSON object, got {type(obj).__name__}")
        version = obj.get("schema_version")
        if version != SCHEMA_VERSION:
            got = "none (a record from before versioned records)" if version is None else (
                repr(version))  # fmt: skip
            raise RecordError(f"schema_version: expected {SCHEMA_VERSION}, got {got}; this "
                              "ta40_task reads only its own records")  # fmt: skip
        known = {f.name for f in dataclasses.fields(cls)}
        extra = sorted(set(obj) - known)
        if extra:
            raise RecordError(f"{extra[0]}: not a field of an episode record")
        kw: dict[str, Any] = {}
        for f in dataclasses.fields(cls):
            if f.name not in obj:
                if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
                    raise RecordError(f"{f.name}: missing field")
                continue
            kw[f.name] = _read_field(f.name, obj[f.name])
        return cls(**kw)


def _fail(name: str, expected: str, value: object) -> RecordError:
    return RecordError(f"{name}: expected {expected}, got {value!r:.60}")


def _int(name: str, v: object) -> int:
    if isinstance(v, bool) or not isinstance(v, int):
        raise _fail(name, "an integer", v)
    return v


def _num(name: str, v: object, optional: bool = False) -> float | None:
    if v is None and optional:
        return None
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        raise _fail(name, "a finite number" + (" or null" if optional else ""), v)
    return float(v)


def _bool(name: str, v: object) -> bool:
    if not isinstance(v, bool):
        raise _fail(name, "true or false", v)
    return v


def _str(name: str, v: object, optional: bool = False) -> str | None:
    if v is None and optional:
        return None
    if not isinstance(v, str):
        raise _fail(name, "a string", v)
    return v


def _list(name: str, v: object) -> list:
    if not isinstance(v, list):
        raise _fail(name, "a list", v)
    return v


def _map(name: str, v: object) -> Mapping[str, Any]:
    if not isinstance(v, Mapping):
        raise _fail(name, "an object", v)
    return v


def _enum(kind: type[enum.Enum], name: str, v: object) -> Any:
    try:
        return kind(v)
    except ValueError:
        raise _fail(name, f"one of {[m.value for m in kind]}", v) from None


def _fix(name: str, v: object) -> FixScore:
    d = _map(name, v)
    try:
        return FixScore(_num(f"{name}.t_s", d["t_s"]), _enum(FixKind, f"{name}.kind", d["kind"]),
                        _num(f"{name}.base_err_mm", d["base_err_mm"]),
                        _num(f"{name}.iface_err_mm", d["iface_err_mm"]))  # fmt: skip
    except KeyError as e:
        raise RecordError(f"{name}.{e.args[0]}: missing field") from None


def _step(name: str, v: object) -> StepScore:
    d = _map(name, v)
    try:
        return StepScore(_str(f"{name}.name", d["name"]), _str(f"{name}.interface", d["interface"]),
                         _bool(f"{name}.completed", d["completed"]),
                         _bool(f"{name}.success", d["success"]),
                         _map(f"{name}.outcome", d["outcome"]))  # fmt: skip
    except KeyError as e:
        raise RecordError(f"{name}.{e.args[0]}: missing field") from None


_INTS = ("seed", "retries", "relocalisations", "localisation_failures", "tracked_fixes",
         "schema_version")  # fmt: skip
_NUMS = ("retry_time_s", "base_err_mm", "drift_rms_mm", "true_drift_speed_max_mm_s",
         "sim_time_s", "setup_s", "wall_time_s", "real_time_factor")  # fmt: skip
_BOOLS = ("success", "true_clear_of_panel")
_STRS = ("env", "task", "reason", "detail")
_MAP_LISTS = ("decisions", "seat_checks", "true_faults")
_NUM_LISTS = ("true_docking_offset", "fix_processing_ms", "fix_refresh_ms")


def _read_field(name: str, v: object) -> Any:
    """One top-level field of a record, checked and converted to its type."""
    if name in _INTS:
        return _int(name, v)
    if name in _NUMS:
        return _num(name, v)
    if name in _BOOLS:
        return _bool(name, v)
    if name in _STRS:
        return _str(name, v)
    if name in _MAP_LISTS:
        return tuple(_map(f"{name}.{i}", x) for i, x in enumerate(_list(name, v)))
    if name in _NUM_LISTS:
        return tuple(_num(f"{name}.{i}", x) for i, x in enumerate(_list(name, v)))
    if name == "mode":
        return _enum(Mode, name, v)
    if name == "outcome_class":
        return _enum(OutcomeClass, name, v)
    if name in ("final_err_mm", "sweep_value"):
        return _num(name, v, optional=True)
    if name == "config_hash":
        return _str(name, v, optional=True)
    if name in ("outcome", "wall_breakdown_s"):
        return _map(name, v)
    if name == "fixes":
        return tuple(_fix(f"fixes.{i}", x) for i, x in enumerate(_list(name, v)))
    if name == "steps":
        return tuple(_step(f"steps.{i}", x) for i, x in enumerate(_list(name, v)))
    raise RecordError(f"{name}: not a field of an episode record")  # pragma: no cover
