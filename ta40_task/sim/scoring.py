"""Task outcomes, scored from the simulator's ground truth (never from the executor's belief).

A hot stab is judged on being seated (depth, lateral error, damage); a valve on the turn its
paddle reached. Damage is any contact force over the site's threshold during the episode.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from ta40_task.panel.interfaces import HotStabSpec
from ta40_task.tasks.schema import StepSpan, TaskProgram


@dataclasses.dataclass(frozen=True)
class HotStabOutcome:
    """Ground-truth state of a hot-stab insertion.

    Attributes:
        interface: Receptacle name.
        depth_m: Insertion depth of the stab nose past the receptacle mouth.
        depth_fraction: ``depth_m`` over the full insertion depth.
        lateral_error_m: Distance of the nose from the bore axis.
        misalignment_rad: Angle between the stab axis and the bore axis.
        max_force_n: Largest tool-to-site contact force seen in the episode.
        seated: In the bore (the nose no further off its axis than the bore leaves room for),
            at least 95 % of the full depth, and no damage.
        damaged: A contact force exceeded the damage threshold.
    """

    interface: str
    depth_m: float
    depth_fraction: float
    lateral_error_m: float
    misalignment_rad: float
    max_force_n: float
    seated: bool
    damaged: bool

    @property
    def success(self) -> bool:
        """The stab is seated without damage."""
        return self.seated


@dataclasses.dataclass(frozen=True)
class ValveOutcome:
    """Ground-truth state of a valve turn.

    Attributes:
        interface: Bucket name.
        angle_rad: Paddle angle reached (positive counter-clockwise seen from the ROV).
        commanded_rad: Commanded turn.
        max_force_n: Largest tool-to-site contact force seen in the episode.
        damaged: A contact force exceeded the damage threshold.
    """

    interface: str
    angle_rad: float
    commanded_rad: float
    max_force_n: float
    damaged: bool

    @property
    def success(self) -> bool:
        """At least 85 % of the commanded turn was reached, in its direction, without damage."""
        if self.commanded_rad == 0.0:
            return False
        return (self.angle_rad / self.commanded_rad) >= 0.85 and not self.damaged


def score_hot_stab(
    name: str, spec: HotStabSpec, T_iface_tool: np.ndarray, max_force_n: float,
    damage_force_n: float,
) -> HotStabOutcome:  # fmt: skip
    """A hot-stab insertion's outcome.

    Args:
        name: The receptacle.
        spec: Its geometry.
        T_iface_tool: The true tool (TCP) pose in the receptacle's frame, (4, 4), metres.
        max_force_n: Largest contact force of the episode so far, N.
        damage_force_n: The site's damage threshold, N.
    """
    depth = float(-T_iface_tool[2, 3])
    lateral = float(math.hypot(T_iface_tool[0, 3], T_iface_tool[1, 3]))
    cos_mis = float(np.clip(-T_iface_tool[2, 2], -1.0, 1.0))
    damaged = max_force_n > damage_force_n
    frac = depth / spec.insertion_depth_m
    # Past the mouth plane but beside the receptacle is not in it.
    in_bore = lateral <= spec.bore_radius_m - spec.nose_radius_m
    return HotStabOutcome(
        interface=name, depth_m=depth, depth_fraction=frac, lateral_error_m=lateral,
        misalignment_rad=math.acos(cos_mis), max_force_n=max_force_n,
        seated=frac >= 0.95 and in_bore and not damaged, damaged=damaged,
    )  # fmt: skip


def score_valve(
    name: str, angle_rad: float, commanded_rad: float, max_force_n: float, damage_force_n: float
) -> ValveOutcome:
    """A valve turn's outcome: the paddle's true angle ``angle_rad`` (rad) against the
    ``commanded_rad``, and damage (``max_force_n`` over ``damage_force_n``, N)."""
    return ValveOutcome(
        interface=name, angle_rad=angle_rad, commanded_rad=float(commanded_rad),
        max_force_n=max_force_n, damaged=max_force_n > damage_force_n,
    )  # fmt: skip


def step_outcome(world, program: TaskProgram, span: StepSpan, T_world_tool=None):
    """A step's outcome from the world's ground truth (for scoring, never for control): a
    valve judged on the turn of every step at it, a hot stab (only ever the last step) on being
    seated. ``HotStabOutcome`` or ``ValveOutcome``. ``T_world_tool``: the true tool pose now,
    (4, 4), m, if the caller has read it (else the world is asked)."""
    if span.success.kind == "hot_stab":
        return world.hot_stab_outcome(span.interface, T_world_tool)
    return world.valve_outcome(span.interface, program.turn_rad_at(span.interface))
