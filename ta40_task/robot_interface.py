"""The small interface through which the executor drives an arm: what a real system offers.

A controller may read the joint encoders, command the joints, capture a stereo pair and let time
pass. Nothing else: no simulator state. The simulator implements it (``ta40_task.sim.robot``), and
a real arm and cameras could implement it later without touching the loop.
"""

from __future__ import annotations

import dataclasses
from typing import Protocol, runtime_checkable

import numpy as np


@dataclasses.dataclass(frozen=True)
class StereoPair:
    """Images from the wrist cameras.

    Attributes:
        left: Left image, shape (H, W, 3), uint8 RGB.
        right: Right image, shape (H, W, 3), uint8 RGB.
        time_s: Capture time, seconds since the episode started.
    """

    left: np.ndarray
    right: np.ndarray
    time_s: float


@runtime_checkable
class RobotInterface(Protocol):
    """An arm with joint encoders and a wrist stereo pair."""

    @property
    def time_s(self) -> float:
        """Seconds since the episode started."""
        ...

    @property
    def control_period_s(self) -> float:
        """Smallest time step the robot advances by."""
        ...

    def read_joints(self) -> np.ndarray:
        """Encoder readings, shape (6,), radians."""
        ...

    def command_joints(self, q: np.ndarray, qd: np.ndarray | None = None) -> None:
        """Servo goal: positions (6,) rad and optional velocities at the goal (6,) rad/s."""
        ...

    def capture_stereo(self) -> StereoPair:
        """Take a stereo pair now."""
        ...

    def advance(self, dt_s: float) -> None:
        """Let ``dt_s`` seconds pass (rounded to whole control periods)."""
        ...
