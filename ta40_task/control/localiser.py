"""The controller's localiser, built from what a real system has: the calibrated rig, the panel
CAD (whose texture gives the map) and the kinematic model the controller knows."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ta40_task.kinematics import RobotDescription
from ta40_task.panel.cad import PanelCAD
from ta40_task.tasks.survey_plan import SurveyRig
from ta40_task.vision.localise import Localiser, LocaliserConfig
from ta40_task.vision.panel_map import PanelMapSpec, load_or_build_panel_map
from ta40_task.vision.rig import StereoCalibration


def build_localiser(
    cad: PanelCAD,
    calib: StereoCalibration,
    robot: RobotDescription,
    cache_dir: Path,
    config: LocaliserConfig | None = None,
) -> Localiser:
    """A localiser for a panel, its map built from the CAD's face (cached on disk).

    Args:
        cad: The panel CAD.
        calib: The calibrated rig.
        robot: The kinematic model the controller knows.
        cache_dir: Where face textures and panel maps are cached.
        config: Localiser settings; None is the default.
    """
    spec = PanelMapSpec(size_m=cad.size_m, exclusions=cad.map_exclusions())
    texture = cad.texture(Path(cache_dir) / "textures")
    panel_map = load_or_build_panel_map(texture, spec, Path(cache_dir) / "panel_maps")
    return Localiser(calib, panel_map, robot, config)


def design_calibration(rig: SurveyRig) -> StereoCalibration:
    """The rig as designed, with no calibration session: its datasheet intrinsics, no
    distortion, its design baseline and mount (``SurveyRig.design``)."""
    return StereoCalibration(rig.left, rig.right, np.zeros(5), np.zeros(5), rig.T_left_right,
                             rig.T_flange_left, source="design values")  # fmt: skip
