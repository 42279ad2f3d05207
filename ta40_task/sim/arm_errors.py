"""The simulated arm's own kinematic errors: what a real TA-40 differs from its drawing by.

Its own module so that the world (which builds the arm with them) and the calibration sessions
(which draw them for the arm being calibrated) do not import each other.
"""

from __future__ import annotations

import numpy as np

from ta40_task.kinematics.gec import N_FRAMES


def true_error_set(
    rng: np.random.Generator,
    translation_mm: tuple[float, float] = (1.0, 3.0),
    rotation_mrad: tuple[float, float] = (1.0, 3.0),
) -> np.ndarray:
    """Generalized errors of a large hydraulic arm: each translation 1-3 mm and each rotation
    1-3 mrad in size, random sign, for frames 0..6.

    Returns:
        ``eps``, (7, 6), metres and radians.
    """
    size = np.hstack([rng.uniform(*translation_mm, (N_FRAMES, 3)) * 1e-3,
                      rng.uniform(*rotation_mrad, (N_FRAMES, 3)) * 1e-3])  # fmt: skip
    return size * rng.choice([-1.0, 1.0], size.shape)
