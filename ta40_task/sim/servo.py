"""The arm's joint servos as the simulator drives them: a goal (position, or velocity) turned
into the PD motors' reference at every physics step."""

from __future__ import annotations

import enum
import math

import numpy as np

from ta40_task.kinematics import RobotDescription


class ServoMode(enum.Enum):
    """How the joint servo goal is given."""

    POSITION = "position"
    """Move to a goal position (with an optional velocity at the goal)."""
    VELOCITY = "velocity"
    """Track a joint velocity."""


class IdealServo:
    """The ideal joint servo: a rate limiter within the robot's speed and acceleration limits
    feeding PyBullet's PD motors, whose torque limits give the tracking lag (no deadband,
    backlash or flow limit).

    Its state is kept as Python floats: ``advance`` runs every physics step, where NumPy's
    per-call cost dominated. The array attributes are views for everyone else.
    """

    def __init__(self, robot: RobotDescription, dt_s: float, q0: np.ndarray) -> None:
        self.vmax = robot.qd_max_rad_s
        self.amax = robot.qdd_max_rad_s2
        self.q_min, self.q_max = robot.q_min, robot.q_max
        self._q_min, self._q_max = np.asarray(robot.q_min, float).tolist(), np.asarray(
            robot.q_max, float).tolist()  # fmt: skip
        self.dt = dt_s
        self._q_ref: list[float] = np.asarray(q0, dtype=float).tolist()
        self._qd_ref = [0.0] * 6
        self._q_goal = list(self._q_ref)
        self._qd_goal = [0.0] * 6
        self.mode = ServoMode.POSITION

    vmax = property(lambda self: np.array(self._vmax), doc="Speed limits, (6,), rad/s.")
    amax = property(lambda self: np.array(self._amax), doc="Accel limits, (6,), rad/s^2.")
    q_ref = property(lambda self: np.array(self._q_ref), doc="Reference position, (6,), rad.")
    qd_ref = property(lambda self: np.array(self._qd_ref), doc="Reference speed, (6,), rad/s.")
    q_goal = property(lambda self: np.array(self._q_goal), doc="Goal position, (6,), rad.")
    qd_goal = property(lambda self: np.array(self._qd_goal), doc="Goal speed, (6,), rad/s.")

    @vmax.setter
    def vmax(self, v) -> None:
        self._vmax = np.asarray(v, dtype=float).tolist()

    @amax.setter
    def amax(self, a) -> None:
        self._amax = np.asarray(a, dtype=float).tolist()

    @property
    def reference(self) -> tuple[list[float], list[float]]:
        """The PD motors' targets now: position (rad) and speed (rad/s) of each joint."""
        return self._q_ref, self._qd_ref

    def set_goal(self, q: np.ndarray, qd: np.ndarray | None) -> None:
        self.mode = ServoMode.POSITION
        self._q_goal = np.clip(np.asarray(q, dtype=float), self.q_min, self.q_max).tolist()
        self._qd_goal = [0.0] * 6 if qd is None else np.asarray(qd, dtype=float).tolist()

    def set_velocity(self, qd: np.ndarray) -> None:
        self.mode = ServoMode.VELOCITY
        self._qd_goal = np.asarray(qd, dtype=float).tolist()

    def advance(self) -> None:
        # The same operations in the same order as their NumPy forms, so the same bits. A
        # conditional expression is max's or min's own rule (the first argument unless the
        # second is larger, or smaller), without the call.
        vmax, amax = self._vmax, self._amax
        q_min, q_max = self._q_min, self._q_max
        q_ref, qd_ref, qd_goal = self._q_ref, self._qd_ref, self._qd_goal
        dt = self.dt
        sqrt = math.sqrt
        v_des = []
        if self.mode is ServoMode.VELOCITY:
            for i in range(6):
                hi, a2 = vmax[i], 2 * amax[i]
                v = qd_goal[i]
                v = -hi if -hi > v else v
                v = hi if hi < v else v
                # Brake so as to stop at a joint limit rather than hit it.
                room = q_max[i] - q_ref[i]
                room_hi = sqrt(a2 * (0.0 if room < 0.0 else room))
                room = q_ref[i] - q_min[i]
                room_lo = -sqrt(a2 * (0.0 if room < 0.0 else room))
                v = room_lo if room_lo > v else v
                v_des.append(room_hi if room_hi < v else v)
        else:
            q_goal = self._q_goal
            for i in range(6):
                hi = vmax[i]
                e = q_goal[i] - q_ref[i]
                # Fastest approach that can still stop at the goal, then the speed and accel
                # limits.
                m, m2 = abs(e) / dt, sqrt(2 * amax[i] * abs(e))
                m = m2 if m2 < m else m
                approach = m if e > 0 else (-m if e < 0 else 0.0 * m)
                v = qd_goal[i] + approach
                v = -hi if -hi > v else v
                v_des.append(hi if hi < v else v)
        qd_new, q_new = [], []
        for i in range(6):
            lim = amax[i] * dt
            dv = v_des[i] - qd_ref[i]
            dv = -lim if -lim > dv else dv
            dv = lim if lim < dv else dv
            qd = qd_ref[i] + dv
            qd_new.append(qd)
            q = q_ref[i] + qd * dt
            q = q_min[i] if q_min[i] > q else q
            q_new.append(q_max[i] if q_max[i] < q else q)
        self._qd_ref = qd_new
        self._q_ref = q_new
