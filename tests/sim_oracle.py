"""An oracle driver for scoring tests: it reads the TRUE base pose from the simulator.

Only tests use it, to check the task scoring and the interfaces' physics. The executor never
does this: it sees encoders, images and the panel CAD.
"""

from __future__ import annotations

import math

import numpy as np

from ta40_task.kinematics import ik
from ta40_task.kinematics.se3 import rot_z, translate
from ta40_task.sim.world import SubseaWorld

CONTROL_HZ = 60.0
# Tool aligned with an interface: tool z into the receptacle, tool x along the interface x.
R_IFACE_TOOL = np.diag([1.0, -1.0, -1.0, 1.0])


def T_iface_tool(x: float = 0.0, y: float = 0.0, z: float = 0.0, turn_rad: float = 0.0):
    """A tool pose in an interface frame: aligned, at (x, y, z), turned about the tool axis."""
    return translate(x, y, z) @ R_IFACE_TOOL @ rot_z(-turn_rad)


def _solve(world: SubseaWorld, iface: str, T_it: np.ndarray, q_ref: np.ndarray) -> np.ndarray:
    T_world_tool = world.T_world_interface(iface) @ T_it
    T_base_flange = (
        np.linalg.inv(world.true_T_world_base()) @ T_world_tool @ np.linalg.inv(world.robot.tool)
    )
    sol = ik(T_base_flange, q_ref, world.robot)
    assert sol.ok, f"oracle IK failed: {sol.reason}"
    return sol.q


def move_to(world: SubseaWorld, iface: str, T_it: np.ndarray, timeout_s: float = 20.0) -> None:
    """Joint move to a tool pose, re-solved each control period on the drifting base."""
    sub = max(1, round(1.0 / (CONTROL_HZ * world.dt_s)))
    q = world.true_q()
    for _ in range(int(timeout_s * CONTROL_HZ)):
        q = _solve(world, iface, T_it, q)
        world.command_joints(q)
        world.step(sub)
        if np.abs(world.true_q() - q).max() < math.radians(0.05):
            return
    raise AssertionError("oracle joint move did not converge")


def line(world: SubseaWorld, iface: str, path, duration_s: float, settle_s: float = 1.0) -> None:
    """Follow ``path(s)`` (s from 0 to 1, a tool pose in the interface frame) in ``duration_s``,
    then hold the end for ``settle_s``."""
    sub = max(1, round(1.0 / (CONTROL_HZ * world.dt_s)))
    n = int(duration_s * CONTROL_HZ)
    q = world.true_q()
    for k in range(n + int(settle_s * CONTROL_HZ)):
        s = min(1.0, (k + 1) / n)
        q_next = _solve(world, iface, path(s), q)
        world.command_joints(q_next, (q_next - q) * CONTROL_HZ if s < 1.0 else None)
        q = q_next
        world.step(sub)
