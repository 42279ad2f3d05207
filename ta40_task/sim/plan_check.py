"""Collision checks of planned motions against the site's CAD (``PlanChecker`` for PyBullet).

A world of its own, built from the environment file's CAD: the panel and its interfaces, the
vehicle's body, the sea floor and the nominal arm with its tool. Nothing drifts in it and
nothing is simulated: the arm and the vehicle are posed where the caller's base estimate puts
them, and PyBullet's closest points measure penetration.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ta40_task.config import EnvConfig
from ta40_task.control.plan_check import Collision
from ta40_task.panel.interfaces import ToolKind

COLLISION_EVERY_S = 0.2
"""Checked samples are this far apart along a motion sampled at ``CONTROL_DT_S``."""
CONTROL_DT_S = 1 / 60
PENETRATION_TOL_M = 1e-4
MOUNTED_LINKS = frozenset({"base_link", "link_1_rotor", "link_1"})
"""The mount and the turret sit in the vehicle by design; every other link must keep clear."""


class CadPlanChecker:
    """Checks joint motions against the panel CAD, the vehicle and the sea floor.

    Args:
        cfg: The environment (its CAD, vehicle and sea floor; its drift and true arm unused).
        tool: The tool on the flange.
        cache_dir: Where textures are cached; None is the default.

    The checker owns a PyBullet client: ``close()`` it (it is a context manager).
    """

    def __init__(self, cfg: EnvConfig, tool: ToolKind, cache_dir: Path | None = None) -> None:
        from ta40_task.sim.world import SubseaWorld

        static = cfg.with_overrides(
            {"drift": {"profile": "none"}, "arm": {"true_errors_seed": None}}
        )
        self._world = SubseaWorld(static, 0, tool=tool, cache_dir=cache_dir)
        w = self._world
        c = w.client
        self._site = [*w.site_bodies, w.rov_body, w.floor_body]
        self._names = {w.rov_body: "the vehicle", w.floor_body: "the sea floor",
                       w.panel_body: "the panel"}  # fmt: skip
        self._free_links = [i for name, i in c.link_indices_by_name(w.arm.body).items()
                            if name not in MOUNTED_LINKS]  # fmt: skip
        self._T_world_panel = cfg.site.panel.T_world_panel.T
        self._T_base_body = cfg.rov.T_base_body.T

    def first_collision(
        self, q: np.ndarray, T_panel_base: np.ndarray, *, in_interface: bool = False
    ) -> Collision | None:
        """See ``ta40_task.control.plan_check.PlanChecker``."""
        w = self._world
        c = w.client
        q = np.asarray(q, dtype=float).reshape(-1, 6)
        T_world_base = self._T_world_panel @ np.asarray(T_panel_base, dtype=float)
        c.set_base_pose(w.arm.body, T_world_base)
        c.set_base_pose(w.rov_body, T_world_base @ self._T_base_body)
        step = max(1, round(COLLISION_EVERY_S / CONTROL_DT_S))
        idx = list(range(0, len(q), step))
        if idx and idx[-1] != len(q) - 1:
            idx.append(len(q) - 1)
        for k in idx:
            w.arm.set_q(q[k])
            for body in self._site:
                if in_interface and body not in self._names:
                    continue  # the tool turns in its bucket and pushes the paddle round
                links = self._free_links if body == w.rov_body else [None]
                depth = max(c.penetration_m(w.arm.body, body, li) for li in links)
                if depth > PENETRATION_TOL_M:
                    return Collision(k, self._names.get(body, "an interface"), float(depth))
        return None

    def close(self) -> None:
        """Release the client; safe to call more than once."""
        self._world.close()

    def __enter__(self) -> CadPlanChecker:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
