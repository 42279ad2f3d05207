"""The small interface through which the executor drives an arm: what a real system offers.

A controller may read the joint encoders, command the joints, capture a stereo pair and let time
pass. Nothing else: no simulator state. The simulator implements it through its Gymnasium
environment (``ta40_task.env.EnvRobot``, which drives ``SubseaPanelEnv`` with ``joint_delta``
actions), and a real arm and cameras could implement it later without touching the loop.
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


@dataclasses.dataclass(frozen=True)
class LeftImage:
    """An image from the left wrist camera alone (a tracking frame).

    Attributes:
        image: Shape (H, W, 3), uint8 RGB.
        time_s: Capture time, seconds since the episode started.
    """

    image: np.ndarray
    time_s: float


@dataclasses.dataclass(frozen=True)
class ToolReading:
    """The tool's sensors: the float's stroke and the wrist force/torque sensor.

    Both are in the tool frame (z along the tool, out of the flange), at the TCP, which is the
    float's compliance centre. The stroke is the tool's deflection from the float's centre: a
    nose pushed back into the float reads negative z. The wrench is the load the site puts on
    the tool (a push on the nose back towards the arm is negative z), filtered, with the
    sensor's noise and bias.

    Attributes:
        stroke_m: Float deflection x, y, z, shape (3,), metres.
        wrench: Force x, y, z (N) then moment x, y, z (N m), shape (6,).
        time_s: Reading time, seconds since the episode started.
    """

    stroke_m: np.ndarray
    wrench: np.ndarray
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

    def read_tool(self) -> ToolReading:
        """The tool's float stroke and wrist force/torque, now."""
        ...

    def capture_stereo(self) -> StereoPair:
        """Take a stereo pair now."""
        ...

    def capture_left(self) -> LeftImage:
        """Take an image with the left camera only, now."""
        ...

    def advance(self, dt_s: float) -> None:
        """Let ``dt_s`` seconds pass (rounded to whole control periods)."""
        ...


def confined(robot: RobotInterface) -> RobotInterface:
    """``robot`` behind a proxy that offers ``RobotInterface``'s methods and nothing else.

    No attribute of the proxy leads to the object behind it (a simulator's environment, its
    world): it has no instance attributes, and its class holds only the interface's methods. The
    executor confines every robot it is given, so that what it can reach at run time is what the
    import rules allow it: encoders, servo goals, images, the tool's sensors and time.

    Args:
        robot: The interface to drive.

    Returns:
        The proxy.
    """

    class ConfinedRobot:
        """A ``RobotInterface`` and nothing more."""

        __slots__ = ()

        @property
        def time_s(self) -> float:
            return robot.time_s

        @property
        def control_period_s(self) -> float:
            return robot.control_period_s

        def read_joints(self) -> np.ndarray:
            return robot.read_joints()

        def command_joints(self, q: np.ndarray, qd: np.ndarray | None = None) -> None:
            robot.command_joints(q, qd)

        def read_tool(self) -> ToolReading:
            return robot.read_tool()

        def capture_stereo(self) -> StereoPair:
            return robot.capture_stereo()

        def capture_left(self) -> LeftImage:
            return robot.capture_left()

        def advance(self, dt_s: float) -> None:
            robot.advance(dt_s)

    return ConfinedRobot()


class RobotPassThrough:
    """A ``RobotInterface`` that passes everything to another: subclass it to watch or record
    what a controller does without changing it.

    Args:
        robot: The interface to drive.
    """

    def __init__(self, robot: RobotInterface) -> None:
        self._robot = robot

    @property
    def time_s(self) -> float:
        return self._robot.time_s

    @property
    def control_period_s(self) -> float:
        return self._robot.control_period_s

    def read_joints(self) -> np.ndarray:
        return self._robot.read_joints()

    def command_joints(self, q: np.ndarray, qd: np.ndarray | None = None) -> None:
        self._robot.command_joints(q, qd)

    def read_tool(self) -> ToolReading:
        return self._robot.read_tool()

    def capture_stereo(self) -> StereoPair:
        return self._robot.capture_stereo()

    def capture_left(self) -> LeftImage:
        return self._robot.capture_left()

    def advance(self, dt_s: float) -> None:
        self._robot.advance(dt_s)


class CommandRecorder(RobotPassThrough):
    """Records every joint command, so that what was sent to the arm can be checked afterwards.

    Args:
        robot: The interface to drive.
    """

    def __init__(self, robot: RobotInterface) -> None:
        super().__init__(robot)
        self._t: list[float] = []
        self._q: list[np.ndarray] = []

    def command_joints(self, q: np.ndarray, qd: np.ndarray | None = None) -> None:
        self._t.append(self._robot.time_s)
        self._q.append(np.array(q, dtype=float))
        self._robot.command_joints(q, qd)

    def commanded(self, period_s: float) -> tuple[np.ndarray, np.ndarray]:
        """The commanded positions as the arm saw them, sampled every ``period_s``: each
        sample holds the last command given by then.

        Returns:
            ``(t_s, q)``: times (n,), seconds, and positions (n, 6), radians.
        """
        if not self._t:
            return np.zeros(0), np.zeros((0, 6))
        t_cmd = np.asarray(self._t)
        t = np.arange(t_cmd[0], t_cmd[-1] + 0.5 * period_s, period_s)
        idx = np.searchsorted(t_cmd, t + 1e-9, side="right") - 1
        return t, np.stack(self._q)[idx]
