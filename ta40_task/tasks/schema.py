"""The task file: an offline program of tool poses in the panel frame, with its segments.

Poses are given in the frame of a panel interface (its mouth centre, z out of the panel) or of
the panel itself, as ``{frame: HS-1, xyz_m: [...], rpy_deg: [...]}``: that is how an engineer
reads them off the panel drawings. Tolerances are not in the file: they are the interfaces'
(``ta40_task.panel.interfaces``) and are never widened by a task.
"""

from __future__ import annotations

import csv
import dataclasses
import enum
import io
import math
from pathlib import Path
from typing import Annotated, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from ta40_task.errors import TA40Error
from ta40_task.fileio import read_yaml_mapping
from ta40_task.schema_base import Pose, deep_merge

PROGRAMS_DIR = Path(__file__).resolve().parent / "programs"


class TaskFileError(TA40Error, ValueError):
    """A task file is missing or invalid; the message names the file, the field and why."""


class _Model(BaseModel):
    # NaN and infinity pass every bound pydantic checks (or fail it with a confusing message).
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class ToolName(str, enum.Enum):
    """The tool a program needs."""

    HOT_STAB = "hot_stab"
    TORQUE_TOOL = "torque_tool"


class PoseRef(Pose):
    """A tool pose in an interface's frame (or the panel's, with ``frame: panel``)."""

    frame: str = Field(min_length=1)


class JointMove(_Model):
    """A free-space, jerk-limited joint move to a pose (nearest IK branch)."""

    type: Literal["joint_move"]
    to: str
    speed_scale: float = Field(default=0.5, gt=0.0, le=1.0)
    checkpoint: bool = False
    """Re-localise on arrival, before what follows (e.g. a fine approach)."""


class Line(_Model):
    """A straight-line tool motion (approach, insertion, retraction) at a given speed."""

    type: Literal["line"]
    to: str
    speed_m_s: float = Field(gt=0.0, le=0.5)
    accel_m_s2: float = Field(default=0.05, gt=0.0, le=2.0)
    jerk_m_s3: float = Field(default=0.2, gt=0.0, le=20.0)
    checkpoint: bool = False
    """Re-localise on arrival, at rest."""
    press_m: float = Field(default=0.0, ge=0.0, le=0.05)
    """Go on this far past the pose, along the line, against a stop (a seat, a bore bottom):
    the tool's float takes it up. The contact there is expected; the pose itself must be clear."""
    relocalise_at_m: tuple[Annotated[float, Field(gt=0.0)], ...] = ()
    """Distances along the line, from its start, at which to re-localise on the fly (closed
    loop); the rest of the line is corrected smoothly. Distances past its end are not reached."""
    track_period_s: float = Field(default=0.0, ge=0.0, le=10.0)
    """After the last of ``relocalise_at_m``, re-localise every this often until the segment
    ends (0: never): the tool is engaged and the base still drifts."""


class Turn(_Model):
    """A tool action: turn about the tool axis (e.g. a valve), positive counter-clockwise seen
    from the ROV."""

    type: Literal["turn"]
    angle_deg: float = Field(ge=-360.0, le=360.0)
    speed_deg_s: float = Field(default=8.0, gt=0.0, le=60.0)
    track_period_s: float = Field(default=0.0, ge=0.0, le=10.0)
    """Re-localise every this often during the turn (0: never), as for a line."""


PATH_COLUMNS = ("x_m", "y_m", "z_m", "roll_deg", "pitch_deg", "yaw_deg")
"""A tool-path file's columns, in this order, with an optional ``t_s`` after them."""
MAX_PATH_POINTS = 20_000
MAX_PATH_COORD_M = 5.0


class ToolPath(_Model):
    """A dense tool path from CAD or offline-programming software, replayed as one segment.

    Each dive the path is mapped into the base frame with the current estimate, solved by IK
    and re-timed within the arm's limits (``ta40_task.motion.cartesian.plan_path``); it is
    checked like any other segment. The tool first moves in a straight line from where it is
    to the path's first pose.

    ``file`` is a CSV file, relative to the task file, with a header row and one row per pose:
    ``x_m, y_m, z_m, roll_deg, pitch_deg, yaw_deg`` in ``frame``, optionally ``t_s`` (seconds,
    strictly increasing): the exported timing, stretched if a limit requires it. ``points``
    holds the rows once read (or written inline in the task file).
    """

    type: Literal["path"]
    frame: str = Field(min_length=1)
    file: str | None = None
    points: tuple[tuple[float, ...], ...] = Field(default=(), max_length=MAX_PATH_POINTS)
    speed_m_s: float = Field(default=0.05, gt=0.0, le=0.5)
    accel_m_s2: float = Field(default=0.5, gt=0.0, le=2.0)
    jerk_m_s3: float = Field(default=5.0, gt=0.0, le=20.0)
    angular_speed_deg_s: float = Field(default=11.5, gt=0.0, le=60.0)
    checkpoint: bool = False
    """Re-localise on arrival, at rest."""
    track_period_s: float = Field(default=0.0, ge=0.0, le=10.0)
    """Re-localise every this often along the path (0: never)."""

    @model_validator(mode="after")
    def _rows(self) -> ToolPath:
        if len(self.points) < 2:
            raise ValueError("points: a tool path needs at least 2 poses")
        widths = {len(r) for r in self.points}
        if not widths <= {6, 7} or len(widths) != 1:
            raise ValueError(f"points: every row needs the same {len(PATH_COLUMNS)} columns "
                             f"{list(PATH_COLUMNS)}, optionally t_s; got widths {sorted(widths)}")
        for k, row in enumerate(self.points):
            if any(abs(v) > MAX_PATH_COORD_M for v in row[:3]):
                raise ValueError(f"points.{k}: a coordinate beyond {MAX_PATH_COORD_M} m")
            if any(abs(v) > 360.0 for v in row[3:6]):
                raise ValueError(f"points.{k}: an angle beyond 360 deg")
        if self.timed:
            t = [r[6] for r in self.points]
            bad = next((k for k in range(1, len(t)) if not t[k] > t[k - 1]), None)
            if bad is not None:
                raise ValueError(f"points.{bad}: t_s must increase strictly")
        return self

    @property
    def timed(self) -> bool:
        """The rows carry times."""
        return len(self.points[0]) == 7

    def T_frame_tool(self) -> np.ndarray:
        """The path's tool poses in ``frame``, (m, 4, 4), metres."""
        return np.stack([
            Pose(xyz_m=tuple(r[:3]), rpy_deg=tuple(r[3:6])).T for r in self.points
        ])  # fmt: skip

    def times_s(self) -> np.ndarray | None:
        """The rows' times, (m,), seconds, or None for an untimed path."""
        return np.array([r[6] for r in self.points]) if self.timed else None


Segment = Annotated[JointMove | Line | Turn | ToolPath, Field(discriminator="type")]


class SuccessCriterion(_Model):
    """How the outcome is judged (from simulator ground truth by the scorer)."""

    kind: Literal["hot_stab", "valve"]
    interface: str
    angle_deg: float | None = None


class Step(_Model):
    """One step of a multi-step program: the segments that work on one interface, and how the
    step is judged. The supervisor's retries apply to each step on its own."""

    name: str = Field(min_length=1, max_length=60)
    segments: tuple[Segment, ...] = Field(min_length=1)
    success: SuccessCriterion


@dataclasses.dataclass(frozen=True)
class StepSpan:
    """Where a step's segments sit in :attr:`TaskProgram.segments`.

    Attributes:
        name: The step's name (the program's, for a one-step file).
        first: Index of its first segment.
        stop: One past its last.
        success: How it is judged.
    """

    name: str
    first: int
    stop: int
    success: SuccessCriterion

    @property
    def interface(self) -> str:
        """The interface the step works on."""
        return self.success.interface


class TaskProgram(_Model):
    """One task file: either ``segments`` and ``success`` (one step), or ``steps``.

    Either way, ``segments`` holds every segment in order and ``spans`` where each step's are;
    ``success`` is the last step's criterion.
    """

    name: str = Field(pattern=r"^[a-z][a-z0-9_]*$")
    description: str = ""
    tool: ToolName
    poses: dict[str, PoseRef] = Field(min_length=1)
    segments: tuple[Segment, ...] = ()
    success: SuccessCriterion | None = None
    steps: tuple[Step, ...] = ()
    retries: int = Field(default=2, ge=0, le=10)
    """Times the supervisor may try an engagement again after backing off, from the last
    checkpoint before it (the stand-off); in a multi-step program, for each step."""
    source: str = Field(default="", exclude=True)

    @model_validator(mode="after")
    def _names_resolve(self) -> TaskProgram:
        if self.steps:
            if self.segments or self.success is not None:
                raise ValueError("steps: a program gives either steps, or segments and success")
            for k, step in enumerate(self.steps):
                if step.success.kind == "hot_stab" and k != len(self.steps) - 1:
                    raise ValueError(f"steps.{k}.success: a hot stab is judged seated at the end, "
                                     "so only the last step may be a hot stab")  # fmt: skip
            segments = tuple(seg for step in self.steps for seg in step.segments)
            object.__setattr__(self, "segments", segments)
            object.__setattr__(self, "success", self.steps[-1].success)
            where = [f"steps.{k}.segments.{j}" for k, st in enumerate(self.steps)
                     for j in range(len(st.segments))]  # fmt: skip
        else:
            if not self.segments:
                if "segments" in self.model_fields_set:
                    raise ValueError("segments: expected at least 1 segment (or give steps)")
                raise ValueError("segments: missing field (or give steps)")
            if self.success is None:
                raise ValueError("success: missing field (or give steps)")
            where = [f"segments.{i}" for i in range(len(self.segments))]
        for i, seg in enumerate(self.segments):
            target = getattr(seg, "to", None)
            if target is not None and target not in self.poses:
                known = sorted(self.poses)
                raise ValueError(f"{where[i]}.to: unknown pose {target!r}; expected one of {known}")
        for k, span in enumerate(self.spans):
            if span.success.kind == "valve" and span.success.angle_deg is None:
                at = f"steps.{k}.success" if self.steps else "success"
                raise ValueError(f"{at}.angle_deg: a valve task needs the commanded angle")
        return self

    @property
    def spans(self) -> tuple[StepSpan, ...]:
        """The steps, in order, with their segments' place in ``segments``."""
        if not self.steps:
            assert self.success is not None  # the validator saw to it
            return (StepSpan(self.name, 0, len(self.segments), self.success),)
        out, first = [], 0
        for step in self.steps:
            out.append(StepSpan(step.name, first, first + len(step.segments), step.success))
            first += len(step.segments)
        return tuple(out)

    def step_of(self, segment: int) -> int:
        """Index of the step that segment ``segment`` belongs to."""
        for k, span in enumerate(self.spans):
            if span.first <= segment < span.stop:
                return k
        raise IndexError(f"segment {segment} is not in the program")

    @property
    def turn_rad(self) -> float:
        """Total commanded turn of the program, radians."""
        return math.radians(sum(s.angle_deg for s in self.segments if isinstance(s, Turn)))

    def turn_rad_at(self, interface: str) -> float:
        """Total commanded turn of the steps that work on ``interface``, radians."""
        return math.radians(sum(
            seg.angle_deg for span in self.spans if span.interface == interface
            for seg in self.segments[span.first : span.stop] if isinstance(seg, Turn)
        ))  # fmt: skip

    @property
    def interfaces(self) -> tuple[str, ...]:
        """The interfaces the program works on, in the order it first reaches them."""
        return tuple(dict.fromkeys(span.interface for span in self.spans))


def available_tasks() -> list[str]:
    """Names of the shipped task programs."""
    return sorted(p.stem for p in PROGRAMS_DIR.glob("*.yaml"))


def _describe(err: dict) -> str:
    loc = ".".join(
        str(p) for p in err["loc"]
        if not str(p).startswith(("JointMove", "Line", "Turn", "ToolPath"))
    )
    for kind in (".joint_move", ".line", ".turn", ".path"):
        loc = loc.replace(kind, "")
    if err["type"] == "extra_forbidden":
        return f"{loc}: unknown field"
    if err["type"] == "missing":
        return f"{loc}: missing field"
    return f"{loc or '(top level)'}: {err['msg'].removeprefix('Value error, ')}"


def load_task(task: str | Path) -> TaskProgram:
    """Load and validate a task file: a YAML path or the name of a shipped program.

    Raises:
        TaskFileError: Naming the file, the field path and the reason.
    """
    path = Path(task)
    if path.suffix not in (".yaml", ".yml"):
        path = PROGRAMS_DIR / f"{task}.yaml"
        if not path.is_file():
            raise TaskFileError(f"task {task!r}: no such program; expected a YAML path or one of "
                                f"{available_tasks()}")  # fmt: skip
    if not path.is_file():
        raise TaskFileError(f"{path}: task file not found")
    raw = _read_task_raw(path)
    try:
        return TaskProgram.model_validate({**raw, "source": str(path)})
    except ValidationError as exc:
        raise TaskFileError(f"{path}: {_describe(exc.errors()[0])}") from None


def _read_task_raw(path: Path, seen: tuple[Path, ...] = ()) -> dict:
    """A task file's mapping, its tool paths read, merged over its ``base`` if it names one
    (a shipped program, or a sibling file's stem): mappings are merged, anything else is
    replaced."""
    if path.resolve() in seen:
        raise TaskFileError(f"{path}: base: circular reference")
    raw = read_yaml_mapping(path, TaskFileError)
    _read_path_files(raw, path)
    base = raw.pop("base", None)
    if base is None:
        return raw
    if not isinstance(base, str) or not base:
        raise TaskFileError(f"{path}: base: expected the name of a program, got {base!r}")
    sibling = path.parent / f"{base}.yaml"
    base_path = sibling if sibling.is_file() else PROGRAMS_DIR / f"{base}.yaml"
    if not base_path.is_file():
        raise TaskFileError(f"{path}: base: no program {base!r} beside it or among "
                            f"{available_tasks()}")  # fmt: skip
    return deep_merge(_read_task_raw(base_path, (*seen, path.resolve())), raw)


def _read_path_files(raw: dict, task_path: Path) -> None:
    """Put each tool path's CSV rows into its segment (``points``), in place."""
    if isinstance(raw.get("steps"), list):
        lists = [(f"steps.{k}.segments", st.get("segments")) for k, st in enumerate(raw["steps"])
                 if isinstance(st, dict)]  # fmt: skip
    else:
        lists = [("segments", raw.get("segments"))]
    for where, segs in lists:
        if not isinstance(segs, list):
            continue
        for i, seg in enumerate(segs):
            if not (isinstance(seg, dict) and seg.get("type") == "path" and "file" in seg):
                continue
            if not isinstance(seg["file"], str):
                raise TaskFileError(f"{task_path}: {where}.{i}.file: expected a CSV path")
            if "points" in seg:
                raise TaskFileError(f"{task_path}: {where}.{i}: give file or points, not both")
            seg["points"] = read_path_csv((task_path.parent / seg["file"]).resolve())


def read_path_csv(path: Path) -> list[list[float]]:
    """The rows of a tool-path CSV file (see :class:`ToolPath`).

    Raises:
        TaskFileError: Naming the file, the row and what is wrong.
    """
    try:
        text = Path(path).read_text(encoding="utf-8")
    except FileNotFoundError:
        raise TaskFileError(f"{path}: tool path file not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise TaskFileError(f"{path}: cannot read the tool path as UTF-8 text ({exc})") from None
    rows = list(csv.reader(io.StringIO(text)))
    rows = [r for r in rows if r and any(c.strip() for c in r)]
    if not rows:
        raise TaskFileError(f"{path}: empty tool path file")
    header = [c.strip() for c in rows[0]]
    if header not in (list(PATH_COLUMNS), [*PATH_COLUMNS, "t_s"]):
        raise TaskFileError(f"{path}: row 1: expected the header {','.join(PATH_COLUMNS)}"
                            f"[,t_s], got {','.join(header)}")  # fmt: skip
    out = []
    for n, row in enumerate(rows[1:], start=2):
        if len(row) != len(header):
            raise TaskFileError(f"{path}: row {n}: expected {len(header)} values, got {len(row)}")
        try:
            vals = [float(c) for c in row]
        except ValueError:
            raise TaskFileError(f"{path}: row {n}: expected numbers, got {row}") from None
        if not all(math.isfinite(v) for v in vals):
            raise TaskFileError(f"{path}: row {n}: NaN or infinity")
        out.append(vals)
        if len(out) > MAX_PATH_POINTS:
            raise TaskFileError(f"{path}: more than {MAX_PATH_POINTS} poses")
    return out
