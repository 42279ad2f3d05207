"""Shared test settings: hypothesis profiles (deterministic on CI) and seeded generators."""

from __future__ import annotations

import contextlib
import os
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, settings

# Test helpers (tests/sim_oracle.py) import by module name, also in spawned worker processes.
sys.path.insert(0, str(Path(__file__).resolve().parent))

settings.register_profile(
    "ci",
    derandomize=True,
    deadline=None,
    max_examples=200,
    print_blob=True,
    suppress_health_check=[HealthCheck.too_slow],
)
settings.register_profile("dev", deadline=None, max_examples=200)
settings.load_profile("ci" if os.environ.get("CI") else os.environ.get("HYPOTHESIS_PROFILE", "dev"))


@pytest.fixture
def rng() -> np.random.Generator:
    """A fresh, fixed-seed generator per test."""
    return np.random.default_rng(20061)


@contextlib.contextmanager
def docked_localiser(seed: int = 11):
    """The docked site (no drift) and a localiser for it: the map built from the panel CAD, and
    the rig's design values standing in for a calibration (these tests check the pipeline, not
    the calibration). Yields ``(world, localiser)``; the world is closed after."""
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
