"""Installed package versions, for the JSON reports of commands and benchmarks."""

from __future__ import annotations

import platform
from importlib.metadata import PackageNotFoundError, version


def package_versions(*names: str) -> dict[str, str]:
    """Installed versions of the named distributions, plus Python's."""
    out = {"python": platform.python_version()}
    for name in names:
        try:
            out[name] = version(name)
        except PackageNotFoundError:
            out[name] = "not installed"
    return out
