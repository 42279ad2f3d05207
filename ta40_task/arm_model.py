"""Identified arm models on disk (``ta40 calibrate`` writes them; ``--robot-model`` reads them)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ta40_task.errors import TA40Error
from ta40_task.fileio import write_atomic
from ta40_task.kinematics.calibration import Identification

MODEL_FORMAT = "ta40_task arm model v1"
MAX_FRAME_ERROR = 0.1
"""Largest generalized error a model may hold, metres or radians: a calibrated arm's errors are a
few mm and mrad, so anything near this is a broken file, not an arm."""


class ArmModelError(TA40Error, ValueError):
    """An arm model file is missing or invalid; the message names the file and the field."""


def save_arm_model(path: Path, result: Identification, report: dict) -> Path:
    """Write an identified model as JSON, atomically: the errors of DH frames 0..6 (metres,
    radians), the independent errors with their standard deviations, and the report."""
    data = {
        "format": MODEL_FORMAT,
        "robot": result.model.robot.name,
        "eps": result.model.eps.tolist(),
        "errors": result.errors,
        "std": result.std,
        "report": report,
    }
    return write_atomic(path, lambda p: p.write_text(json.dumps(data, indent=2)))


def load_arm_model(path: str | Path) -> np.ndarray:
    """The generalized errors of a saved model, (7, 6), metres and radians.

    Raises:
        ArmModelError: Naming the file and what is wrong with it.
    """
    path = Path(path)
    if not path.is_file():
        raise ArmModelError(f"{path}: arm model file not found")
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise ArmModelError(f"{path}: cannot read ({exc.strerror})") from None
    except (json.JSONDecodeError, UnicodeDecodeError):
        raise ArmModelError(f"{path}: not a JSON arm model") from None
    if not isinstance(data, dict) or data.get("format") != MODEL_FORMAT:
        raise ArmModelError(f"{path}: format: expected {MODEL_FORMAT!r}")
    try:
        eps = np.asarray(data["eps"], dtype=float)
    except (KeyError, TypeError, ValueError):
        raise ArmModelError(f"{path}: eps: expected a 7 x 6 array of numbers") from None
    if eps.shape != (7, 6) or not np.all(np.isfinite(eps)):
        raise ArmModelError(f"{path}: eps: expected a finite 7 x 6 array, got shape {eps.shape}")
    if np.abs(eps).max() > MAX_FRAME_ERROR:
        raise ArmModelError(f"{path}: eps: expected errors within +-{MAX_FRAME_ERROR:g} m or rad, "
                            f"got {np.abs(eps).max():g}")  # fmt: skip
    return eps
