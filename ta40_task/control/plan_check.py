"""What the executor may ask of a collision checker: is a planned motion clear of the site?

The checker knows what a real system knows: the panel's CAD, the vehicle's own model, the sea
floor from the site survey, and the arm's model. It poses them at the executor's current base
estimate, never at the simulator's truth. ``ta40_task.sim.plan_check.CadPlanChecker`` is the
PyBullet implementation; ``ta40 validate`` uses the same one.
"""

from __future__ import annotations

import dataclasses
from typing import Protocol, runtime_checkable

import numpy as np


@dataclasses.dataclass(frozen=True)
class Collision:
    """Where a planned motion first hits the site.

    Attributes:
        sample: Index of the first colliding joint sample.
        what: What is hit, in words (``"the panel"``, ``"an interface"``, ...).
        depth_m: How deep, metres.
    """

    sample: int
    what: str
    depth_m: float

    def __str__(self) -> str:
        return f"sample {self.sample}: the arm hits {self.what} ({1e3 * self.depth_m:.1f} mm deep)"


@runtime_checkable
class PlanChecker(Protocol):
    """Checks planned joint motions against the site's CAD."""

    def first_collision(
        self, q: np.ndarray, T_panel_base: np.ndarray, *, in_interface: bool = False
    ) -> Collision | None:
        """The first collision along a planned motion, or None if it is clear.

        Args:
            q: Joint samples, shape (n, 6), radians, in time order.
            T_panel_base: Where the base is taken to be, (4, 4), panel frame.
            in_interface: The tool works in an interface (it turns a valve, or leaves the
                interface it is in): the tool may touch the interfaces (it sits in a
                bucket and pushes its paddle round), not the panel, vehicle or sea floor.

        Returns:
            The first collision, or None.
        """
        ...
