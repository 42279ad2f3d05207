"""The task file: an offline program of tool poses in the panel frame, with its segments.

Poses are given in the frame of a panel interface (its mouth centre, z out of the panel) or of
the panel itself, as ``{frame: HS-1, xyz_m: [...], rpy_deg: [...]}``: that is how an engineer
reads them off the panel drawings. Tolerances are not in the file: they are the interfaces'
(``ta40_task.panel.interfaces``) and are never widened by a task.
"""

from __future__ import annotations

import enum
import math
from pathlib import Path
from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from ta40_task.config import Pose
from ta40_task.errors import TA40Error
from ta40_task.fileio import read_yaml_mapping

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


Segment = Annotated[JointMove | Line | Turn, Field(discriminator="type")]


class SuccessCriterion(_Model):
    """How the outcome is judged (from simulator ground truth by the scorer)."""

    kind: Literal["hot_stab", "valve"]
    interface: str
    angle_deg: float | None = None


class TaskProgram(_Model):
    """One task file."""

    name: str = Field(pattern=r"^[a-z][a-z0-9_]*$")
    description: str = ""
    tool: ToolName
    poses: dict[str, PoseRef] = Field(min_length=1)
    segments: tuple[Segment, ...] = Field(min_length=1)
    success: SuccessCriterion
    retries: int = Field(default=2, ge=0, le=10)
    """Times the supervisor may try an engagement again after backing off, from the last
    checkpoint before it (the stand-off)."""
    source: str = Field(default="", exclude=True)

    @model_validator(mode="after")
    def _names_resolve(self) -> TaskProgram:
        for i, seg in enumerate(self.segments):
            target = getattr(seg, "to", None)
            if target is not None and target not in self.poses:
                known = sorted(self.poses)
                raise ValueError(
                    f"segments.{i}.to: unknown pose {target!r}; expected one of {known}"
                )
        if self.success.kind == "valve" and self.success.angle_deg is None:
            raise ValueError("success.angle_deg: a valve task needs the commanded angle")
        return self

    @property
    def turn_rad(self) -> float:
        """Total commanded turn of the program, radians."""
        return math.radians(sum(s.angle_deg for s in self.segments if isinstance(s, Turn)))


def available_tasks() -> list[str]:
    """Names of the shipped task programs."""
    return sorted(p.stem for p in PROGRAMS_DIR.glob("*.yaml"))


def _describe(err: dict) -> str:
    loc = ".".join(
        str(p) for p in err["loc"] if not str(p).startswith(("JointMove", "Line", "Turn"))
    )
    loc = loc.replace(".joint_move", "").replace(".line", "").replace(".turn", "")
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
    raw = read_yaml_mapping(path, TaskFileError)
    try:
        return TaskProgram.model_validate({**raw, "source": str(path)})
    except ValidationError as exc:
        raise TaskFileError(f"{path}: {_describe(exc.errors()[0])}") from None
