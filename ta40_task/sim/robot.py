"""``SimRobot``: the simulated arm seen through the robot interface, and nothing more."""

from __future__ import annotations

import numpy as np

from ta40_task.robot_interface import LeftImage, StereoPair
from ta40_task.sim.world import SubseaWorld


class SimRobot:
    """The ``RobotInterface`` of a ``SubseaWorld``: encoders, servo goals, images, time.

    Args:
        world: The world to drive; it stays owned by the caller.
    """

    def __init__(self, world: SubseaWorld) -> None:
        self._world = world

    @property
    def time_s(self) -> float:
        return self._world.time_s

    @property
    def control_period_s(self) -> float:
        return self._world.dt_s

    def read_joints(self) -> np.ndarray:
        return self._world.read_joints()

    def command_joints(self, q: np.ndarray, qd: np.ndarray | None = None) -> None:
        self._world.command_joints(q, qd)

    def capture_stereo(self) -> StereoPair:
        frame = self._world.capture_stereo(water=True)
        return StereoPair(frame.left.rgb, frame.right.rgb, frame.time_s)

    def capture_left(self) -> LeftImage:
        return LeftImage(self._world.capture_left(water=True).rgb, self._world.time_s)

    def advance(self, dt_s: float) -> None:
        self._world.step(max(1, round(dt_s / self._world.dt_s)))
