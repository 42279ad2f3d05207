"""Locations of the package's data files (URDF models, environment files), via importlib.resources.

Pure Python: nothing here imports the simulator.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

PACKAGE = "ta40_task"


def _package_dir(package: str) -> Path:
    root = resources.files(package)
    if not isinstance(root, Path):  # e.g. imported from a zip file: no real path to hand out
        raise FileNotFoundError(f"{package} is not installed as a directory ({root!r})")
    return root


def urdf_path(name: str = "ta40.urdf") -> Path:
    """Path of a URDF file: ``urdf/`` at the top of a source tree, ``ta40_task/urdf`` once
    installed from a wheel.

    The file need not exist yet (``scripts/make_urdf.py`` writes it here).

    Args:
        name: File name inside that folder.

    Returns:
        Absolute path.
    """
    return _package_dir(f"{PACKAGE}.urdf") / name


def envs_dir() -> Path:
    """Directory of the environment description files: ``envs/`` at the top of a source tree,
    ``ta40_task/envs`` once installed from a wheel.

    Returns:
        Absolute path.
    """
    return _package_dir(f"{PACKAGE}.envs")
