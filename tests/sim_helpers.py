"""What the simulated tests share: the docked site and a localiser for it."""

from __future__ import annotations

import contextlib
from collections.abc import Iterator

import numpy as np


@contextlib.contextmanager
def docked_localiser(seed: int = 11) -> Iterator[tuple]:
    """The docked site (no drift) and a localiser for it: the map built from the panel CAD, and
    the rig's design values standing in for a calibration (these tests check the pipeline, not
    the calibration). Yields ``(world, localiser)``; the world is closed after, also when the
    test fails."""
    from ta40_task.config import load_env
    from ta40_task.panel.texture import make_panel_texture
    from ta40_task.sim.world import SubseaWorld
    from ta40_task.vision.localise import Localiser
    from ta40_task.vision.panel_map import PanelMapSpec, build_panel_map
    from ta40_task.vision.rig import StereoCalibration

    cfg = load_env("subsea_panel_docked")
    with SubseaWorld(cfg, seed=seed) as w:
        tex = make_panel_texture(w.texture_spec)
        spec = PanelMapSpec(size_m=cfg.site.panel.size_m, exclusions=w.cad.map_exclusions())
        calib = StereoCalibration(
            w.rig.left, w.rig.right, np.zeros(5), np.zeros(5), w.rig.T_left_right,
            w.rig.T_flange_left,
        )  # fmt: skip
        yield w, Localiser(calib, build_panel_map(tex, spec), w.robot)


@contextlib.contextmanager
def episode_runner(env, task, **kwargs) -> Iterator:
    """An ``EpisodeRunner`` for ``env`` and ``task``; its plan checker's PyBullet client is
    closed after, also when the test fails (each episode's own world closes itself)."""
    from ta40_task.apps.run import EpisodeRunner

    runner = EpisodeRunner(env, task, **kwargs)
    with runner.plan_checker:
        yield runner
