"""The ``faults:`` section of an environment file: faults the simulator injects into an episode.

Only the simulator (``ta40_task.sim``) reads this section. A controller is never told that a
fault is on: it has to notice it from what it senses (images, encoders, tracking). The schedule
the simulator drew goes into the episode record (``true_faults``), for scoring only.

The section is a mapping keyed by fault kind, at most one fault of each kind::

    faults:
      camera_blackout: {start_s: 12.0, duration_s: 3.0, cameras: both}
      servo_degradation: {start_s: [5.0, 20.0], duration_s: 10.0, joint: 2, gain_factor: 0.2}

Every fault has ``start_s`` (seconds of simulation time from the start of the episode) and
``duration_s`` (seconds; ``null`` or omitted: until the end of the episode). Each is a number or
a ``[lo, hi]`` range, drawn uniformly per episode from the episode's seed. A dotted path reaches
any field, so campaigns can sweep it: ``--sweep faults.camera_blackout.start_s=5,10,15``.

This module is pure (pydantic and NumPy): the schema, and the seeded draw of a window.
"""

from __future__ import annotations

import enum
import math
from typing import Annotated

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

Seconds = float | tuple[float, float]
"""A time: a number, or a ``[lo, hi]`` range drawn uniformly per episode."""


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class FaultKind(str, enum.Enum):
    """The faults the simulator can inject, in the order their random streams are spawned."""

    CAMERA_BLACKOUT = "camera_blackout"
    FROZEN_FRAME = "frozen_frame"
    OCCLUSION = "occlusion"
    LAMP_FAILURE = "lamp_failure"
    GUSTS = "gusts"
    SERVO_DEGRADATION = "servo_degradation"
    ENCODER_GLITCH = "encoder_glitch"
    MOUNT_SHIFT = "mount_shift"


class Cameras(str, enum.Enum):
    """Which wrist cameras a fault affects."""

    LEFT = "left"
    RIGHT = "right"
    BOTH = "both"

    def affects(self, camera: str) -> bool:
        """Whether the camera named ``"left"`` or ``"right"`` is affected."""
        return self is Cameras.BOTH or self.value == camera


class GlitchMode(str, enum.Enum):
    """How a glitching joint encoder misreads."""

    JUMP = "jump"
    """The reading is offset by ``jump_rad`` for the window."""
    STICK = "stick"
    """The reading holds the last value read before the window."""


class LampSide(str, enum.Enum):
    """Which side's lamps fail, seen from the cameras looking forward."""

    PORT = "port"
    """The lamps left of the camera (camera-frame x < 0)."""
    STARBOARD = "starboard"
    """The lamps right of the camera (camera-frame x > 0)."""


def _check_seconds(name: str, v: Seconds | None, *, allow_none: bool) -> Seconds | None:
    if v is None:
        if not allow_none:
            raise ValueError("expected a number of seconds or a [lo, hi] range")
        return v
    values = v if isinstance(v, tuple) else (v,)
    if not all(math.isfinite(x) and x >= 0.0 for x in values):
        raise ValueError("expected finite seconds >= 0")
    if isinstance(v, tuple) and v[0] > v[1]:
        raise ValueError(f"expected a range [lo, hi] with lo <= hi, got [{v[0]}, {v[1]}]")
    if name == "duration_s" and max(values) == 0.0:
        raise ValueError("expected a duration > 0")
    return v


def draw_seconds(value: Seconds, rng: np.random.Generator) -> float:
    """One draw of a time: the number itself, or uniform in ``[lo, hi]``.

    One uniform is drawn from ``rng`` in both cases, so that fixing a range to a number leaves
    the following draws of the same generator unchanged.

    Args:
        value: A number of seconds or a ``(lo, hi)`` range.
        rng: Source of randomness.

    Returns:
        Seconds.
    """
    u = float(rng.uniform(0.0, 1.0))
    if isinstance(value, tuple):
        lo, hi = value
        return lo + (hi - lo) * u
    return float(value)


class FaultWindow(_Model):
    """When a fault is on: from ``start_s`` for ``duration_s`` (``None``: to the episode's end)."""

    start_s: Seconds
    duration_s: Seconds | None = None

    @field_validator("start_s")
    @classmethod
    def _start(cls, v: Seconds) -> Seconds:
        return _check_seconds("start_s", v, allow_none=False)

    @field_validator("duration_s")
    @classmethod
    def _duration(cls, v: Seconds | None) -> Seconds | None:
        return _check_seconds("duration_s", v, allow_none=True)

    def draw_window(self, rng: np.random.Generator) -> tuple[float, float]:
        """The episode's window, drawn from ``rng`` (two uniforms, always).

        Returns:
            ``(start_s, end_s)``, seconds; ``end_s`` is ``inf`` for a fault that stays on.
        """
        start = draw_seconds(self.start_s, rng)
        if self.duration_s is None:
            rng.uniform(0.0, 1.0)  # keep the stream's position independent of the choice
            return start, math.inf
        return start, start + draw_seconds(self.duration_s, rng)


class CameraBlackoutFault(FaultWindow):
    """Black frames from one or both cameras (a lamp-and-camera power failure)."""

    cameras: Cameras = Cameras.BOTH


class FrozenFrameFault(FaultWindow):
    """A camera keeps sending the last frame it took before the window, whatever the arm does."""

    cameras: Cameras = Cameras.LEFT


class OcclusionFault(FaultWindow):
    """A silt plume or a fish drifts across the view during the window.

    A soft-edged, partly opaque blob of seeded colour (brownish to grey), shape and path crosses
    the image from one edge to the opposite one over the window. It is at ``range_m`` in front of
    the rig, so the right image sees it shifted by the stereo disparity.
    """

    cameras: Cameras = Cameras.BOTH
    coverage: float = Field(default=0.3, gt=0.0, le=0.9)
    """Fraction of the image area the blob covers when wholly in view."""
    opacity: float = Field(default=0.85, gt=0.0, le=1.0)
    """Largest opacity, at the blob's core."""
    range_m: float = Field(default=0.5, gt=0.05, le=10.0)
    """Distance of the blob from the cameras (sets its disparity)."""

    @model_validator(mode="after")
    def _passes(self) -> OcclusionFault:
        if self.duration_s is None:
            raise ValueError("duration_s: expected the time the blob takes to cross the view")
        return self


class LampFailureFault(FaultWindow):
    """The lamps on one side fail (both cameras see the same lamps fail)."""

    side: LampSide = LampSide.PORT
    power_factor: float = Field(default=0.0, ge=0.0, lt=1.0)
    """Power left in the failed lamps, as a fraction of their nominal power."""


class GustsFault(FaultWindow):
    """Current gusts beyond the station-keeping model, on top of the site's drift.

    Gust starts are Poisson arrivals in the window; each is a raised-cosine displacement pulse
    (as ``ta40_task.sim.drift``'s SURGE gusts) along a seeded horizontal direction, with a yaw
    pulse of the same shape. A pulse that starts in the window runs to its end.
    """

    rate_per_min: float = Field(default=6.0, gt=0.0, le=600.0)
    amplitude_mm: float = Field(default=40.0, gt=0.0, le=1000.0)
    gust_duration_s: float = Field(default=4.0, gt=0.0, le=120.0)
    yaw_deg: float = Field(default=0.5, ge=0.0, le=10.0)
    """Largest peak yaw of one gust (drawn uniformly in [-yaw_deg, yaw_deg])."""


Joint = Annotated[int, Field(ge=1, le=6)]


class ServoDegradationFault(FaultWindow):
    """A joint's hydraulic gain drops: its servo's speed and acceleration limits are scaled by
    ``gain_factor``, so it lags its command."""

    joint: Joint = 2
    gain_factor: float = Field(default=0.2, gt=0.0, lt=1.0)


class EncoderGlitchFault(FaultWindow):
    """A joint encoder jumps by ``jump_rad`` or sticks at its last reading for the window."""

    joint: Joint = 1
    mode: GlitchMode = GlitchMode.JUMP
    jump_rad: float = Field(default=0.05, ge=-1.0, le=1.0)

    @model_validator(mode="after")
    def _jump_nonzero(self) -> EncoderGlitchFault:
        if self.mode is GlitchMode.JUMP and self.jump_rad == 0.0:
            raise ValueError("jump_rad: expected a non-zero jump for mode jump")
        return self


class MountShiftFault(FaultWindow):
    """The camera mount is knocked at ``start_s`` and stays where it went (a step).

    The stereo rig moves as one body: its pose on the flange is turned by ``rotation_deg`` about
    a seeded axis and shifted by ``shift_mm`` along a seeded direction (both uniform on the
    sphere, in the left camera's frame). The rig's own stereo calibration still holds; the
    camera-to-flange calibration does not.
    """

    shift_mm: float = Field(default=3.0, ge=0.0, le=100.0)
    rotation_deg: float = Field(default=0.3, ge=0.0, le=10.0)

    @field_validator("duration_s")
    @classmethod
    def _permanent(cls, v: Seconds | None) -> None:
        if v is not None:
            raise ValueError("a knocked mount stays knocked: expected no duration (null)")
        return None


class FaultsConfig(_Model):
    """The faults of an environment, at most one per kind; none by default."""

    camera_blackout: CameraBlackoutFault | None = None
    frozen_frame: FrozenFrameFault | None = None
    occlusion: OcclusionFault | None = None
    lamp_failure: LampFailureFault | None = None
    gusts: GustsFault | None = None
    servo_degradation: ServoDegradationFault | None = None
    encoder_glitch: EncoderGlitchFault | None = None
    mount_shift: MountShiftFault | None = None

    def configured(self) -> list[tuple[FaultKind, FaultWindow]]:
        """The configured faults, in ``FaultKind`` order."""
        out = []
        for kind in FaultKind:
            fault = getattr(self, kind.value)
            if fault is not None:
                out.append((kind, fault))
        return out

    @property
    def any_configured(self) -> bool:
        """Whether any fault is configured."""
        return bool(self.configured())
