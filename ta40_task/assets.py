"""Locations of the package's data files (URDF models, environment files), via importlib.resources.

Pure Python: nothing here imports the simulator.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

PACKAGE = "ta40_task"


def _package_dir() -> Path:
    root = resources.files(PACKAGE)
    if not isinstance(root, Path):  # e.g. imported from a zip file: no real path to hand out
        raise FileNotFoundError(f"{PACKAGE} is not installed as a directory ({root!r})")
    return root


def urdf_path(name: str = "ta40.urdf") -> Path:
    """Path of a URDF file shipped in ``ta40_task/urdf``.

    The file need not exist yet (``scripts/make_urdf.py`` writes it here).

    Args:
        name: File name inside ``ta40_task/urdf``.

    Returns:
        Absolute path.
    """
    return _package_dir() / "urdf" / name


def envs_dir() -> Path:
    """Directory of the environment description files, ``ta40_task/envs``.

    Returns:
        Absolute path.
    """
    return _package_dir() / "envs"
