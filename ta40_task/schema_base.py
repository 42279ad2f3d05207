"""What the file schemas share (environment files, task files): a strict frozen model, a pose
in metres and degrees, and the deep merge of a file over its ``base``."""

from __future__ import annotations

import math
from typing import Annotated

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, field_validator

Vec2 = Annotated[tuple[float, float], Field()]
Vec3 = Annotated[tuple[float, float, float], Field()]


class StrictModel(BaseModel):
    """A frozen pydantic model that forbids unknown fields and non-finite numbers."""

    # NaN and infinity pass every bound pydantic checks (or fail it with a confusing message).
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


MAX_POSITION_M = 1000.0
"""Largest coordinate of a pose, metres: the site is a few metres across, so anything larger is a
typo or a unit mistake (and would break the physics)."""


class Pose(StrictModel):
    """A rigid pose: translation in metres and roll-pitch-yaw in degrees."""

    xyz_m: Vec3 = (0.0, 0.0, 0.0)
    rpy_deg: Vec3 = (0.0, 0.0, 0.0)

    @field_validator("xyz_m")
    @classmethod
    def _position(cls, v: tuple[float, ...]) -> tuple[float, ...]:
        if not all(math.isfinite(x) and abs(x) <= MAX_POSITION_M for x in v):
            raise ValueError(f"expected finite metres within +-{MAX_POSITION_M:g}, got {list(v)}")
        return v

    @field_validator("rpy_deg")
    @classmethod
    def _angles(cls, v: tuple[float, ...]) -> tuple[float, ...]:
        if not all(math.isfinite(x) and abs(x) <= 360.0 for x in v):
            raise ValueError(f"expected finite degrees within +-360, got {list(v)}")
        return v

    @property
    def T(self) -> np.ndarray:
        """The pose as a homogeneous transform, shape (4, 4), metres."""
        r, p, y = (math.radians(a) for a in self.rpy_deg)
        cr, sr, cp, sp, cy, sy = (math.cos(r), math.sin(r), math.cos(p), math.sin(p),
                                  math.cos(y), math.sin(y))  # fmt: skip
        T = np.eye(4)
        T[:3, :3] = [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
        T[:3, 3] = self.xyz_m
        return T


def deep_merge(base: dict, override: dict) -> dict:
    """``base`` with ``override`` merged in: mappings merged key by key, anything else replaced
    (neither argument is changed)."""
    out = dict(base)
    for key, value in override.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = deep_merge(out[key], value)
        else:
            out[key] = value
    return out
