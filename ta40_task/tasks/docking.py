"""The docking envelope: how far from its nominal dock the vehicle may settle.

A docking offset is a pose offset ``(x, y, z, roll, pitch, yaw)``, metres and radians, of the
docked base frame in the nominal one (``ta40_task.kinematics.se3.offset_to_transform``). The
simulator draws a site's docking from the envelope (``ta40_task.sim.drift``); ``ta40 validate``
and ``ta40 site`` plan a program over its corners and samples.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from numbers import Real

import numpy as np

from ta40_task.errors import TA40Error


class DockingEnvelopeError(TA40Error, ValueError):
    """A docking envelope's half-width, or an argument of its methods, is invalid."""


def check_real(
    name: str, value: object, *, positive: bool = False,
    error: type[Exception] = DockingEnvelopeError,
) -> float:  # fmt: skip
    """A finite real number, non-negative (or positive), as float; else ``error`` naming it."""
    if isinstance(value, bool) or not isinstance(value, Real):
        raise error(f"{name}: expected a real number, got {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise error(f"{name}: expected a finite number, got {v}")
    if positive and v <= 0.0:
        raise error(f"{name}: expected a value > 0, got {v}")
    if v < 0.0:
        raise error(f"{name}: expected a value >= 0, got {v}")
    return v


def check_reals(
    name: str, value: object, n: int, *, positive: bool = False,
    error: type[Exception] = DockingEnvelopeError,
) -> tuple[float, ...]:  # fmt: skip
    """A scalar (repeated n times) or a length-n sequence of numbers, as an n-tuple of floats
    (``check_real`` each)."""
    if isinstance(value, Real) and not isinstance(value, bool):
        return (check_real(name, value, positive=positive, error=error),) * n
    try:
        items = tuple(value)  # type: ignore[arg-type]
    except TypeError as exc:
        raise error(
            f"{name}: expected a number or a sequence of {n} numbers, got {value!r}"
        ) from exc
    if len(items) != n:
        raise error(
            f"{name}: expected a number or a sequence of {n} numbers, got {len(items)} values"
        )
    return tuple(check_real(f"{name}[{i}]", v, positive=positive, error=error)
                 for i, v in enumerate(items))  # fmt: skip


def check_generator(
    rng: object, error: type[Exception] = DockingEnvelopeError
) -> np.random.Generator:
    """``rng`` if it is a ``numpy.random.Generator``; else ``error``."""
    if not isinstance(rng, np.random.Generator):
        raise error(f"rng: expected a numpy.random.Generator, got {type(rng).__name__}")
    return rng



@dataclasses.dataclass(frozen=True)
class DockingEnvelope:
    """Box of docking offsets: how far from nominal the vehicle may settle when it docks.

    Each field is a half-width; an offset is inside when ``|offset_i| <= half_width_i`` on every
    axis. A scalar ``pos_mm`` is repeated on x, y and z; it is stored as a 3-tuple.

    Attributes:
        pos_mm: Half-widths of x, y, z in the nominal docked base frame, millimetres, >= 0.
        roll_deg: Half-width of roll, degrees, in [0, 180].
        pitch_deg: Half-width of pitch, degrees, in [0, 90).
        yaw_deg: Half-width of yaw, degrees, in [0, 180].
    """

    pos_mm: tuple[float, ...] | float = (150.0, 150.0, 150.0)
    roll_deg: float = 2.0
    pitch_deg: float = 2.0
    yaw_deg: float = 5.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "pos_mm", check_reals("pos_mm", self.pos_mm, 3))
        for field, upper, closed in (
            ("roll_deg", 180.0, True),
            ("pitch_deg", 90.0, False),  # pitch beyond 90 deg would not round-trip as an offset
            ("yaw_deg", 180.0, True),
        ):
            v = check_real(field, getattr(self, field))
            if v > upper or (not closed and v == upper):
                bound = f"<= {upper}" if closed else f"< {upper}"
                raise DockingEnvelopeError(f"{field}: expected a value {bound}, got {v}")
            object.__setattr__(self, field, v)

    @classmethod
    def from_config(cls, envelope) -> DockingEnvelope:
        """From an environment file's ``drift.envelope`` section."""
        return cls(pos_mm=envelope.pos_mm, roll_deg=envelope.roll_deg,
                   pitch_deg=envelope.pitch_deg, yaw_deg=envelope.yaw_deg)  # fmt: skip

    @property
    def half_widths(self) -> np.ndarray:
        """Half-widths of ``(x, y, z, roll, pitch, yaw)``, shape (6,), metres and radians."""
        pos = np.asarray(self.pos_mm) * 1e-3
        rot = np.radians([self.roll_deg, self.pitch_deg, self.yaw_deg])
        return np.concatenate([pos, rot])

    def sample(self, rng: np.random.Generator) -> np.ndarray:
        """A docking offset drawn uniformly from the box (independently on each axis).

        Args:
            rng: Source of randomness; six uniforms are drawn from it.

        Returns:
            Offset of ``dock`` in ``dock_nominal``, shape (6,), metres and radians.
        """
        h = self.half_widths
        return check_generator(rng).uniform(-h, h)

    def corners(self) -> np.ndarray:
        """Every corner of the box, for validation sweeps.

        Returns:
            Offsets, shape (64, 6), metres and radians: all ``2**6`` sign combinations of the
            half-widths, in ``itertools.product((-1, 1), repeat=6)`` order. Rows are distinct when
            every half-width is non-zero.
        """
        signs = np.array(list(itertools.product((-1.0, 1.0), repeat=6)))
        return signs * self.half_widths
