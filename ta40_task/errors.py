"""Exceptions raised by ta40_task. Each names the argument, field or file at fault."""

from __future__ import annotations


class TA40Error(Exception):
    """Base class of every error ta40_task raises on purpose."""


class RobotDescriptionError(TA40Error, ValueError):
    """A robot description field is missing, mis-shaped or inconsistent."""


class KinematicsInputError(TA40Error, ValueError):
    """An array passed to a kinematics function has the wrong shape, is not finite, or is not a
    rigid transform."""


class UnsupportedRobotError(TA40Error, ValueError):
    """The robot's DH structure is not one the analytic solver handles (it needs a spherical
    wrist with the TA-40's joint layout)."""


class DisplayUnavailableError(TA40Error, RuntimeError):
    """A GUI was asked for (``render_mode="human"``, ``ta40 run --gui``) but there is no display
    to open it on; PyBullet would otherwise abort the whole process."""
