"""The wheel ships the package data, and a non-editable install finds it from another directory
(built and installed in subprocesses: seconds, so not in the unit tier)."""

from __future__ import annotations

import os
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]


def data_files() -> list[str]:
    """Package data in the source tree, as paths relative to the repository."""
    files = [REPO / "ta40_task" / "py.typed"]
    for folder, pattern in (("tasks/programs", "*.yaml"), ("tasks/programs/paths", "*.csv")):
        files += sorted((REPO / "ta40_task" / folder).glob(pattern))
    names = [f.relative_to(REPO).as_posix() for f in files]
    # The top-level envs/ and urdf/ ship inside the package.
    for folder, pattern in (("urdf", "*.urdf"), ("envs", "*.yaml")):
        names += [f"ta40_task/{folder}/{f.name}" for f in sorted((REPO / folder).glob(pattern))]
    return names


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("wheel")
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", str(REPO), "--no-deps", "--no-build-isolation",
         "-q", "-w", str(out)],
        check=True, capture_output=True, text=True,
    )  # fmt: skip
    (whl,) = out.glob("ta40_task-*.whl")
    return whl


def test_wheel_ships_package_data(wheel):
    names = set(zipfile.ZipFile(wheel).namelist())
    for rel in data_files():
        assert rel in names, f"{rel} missing from the wheel"
    assert "ta40_task/urdf/ta40.urdf" in names
    assert not any(n.startswith("tests/") or n.startswith("scripts/") for n in names)


def test_non_editable_install_finds_data_from_another_directory(wheel, tmp_path):
    site = tmp_path / "site"
    subprocess.run(
        [sys.executable, "-m", "pip", "install", "--no-deps", "-q", "--target", str(site),
         str(wheel)],
        check=True, capture_output=True, text=True,
    )  # fmt: skip
    code = (
        "import ta40_task, ta40_task.assets as a;"
        "print(ta40_task.__file__); print(a.urdf_path()); print(a.urdf_path().is_file());"
        "print(a.envs_dir())"
    )
    env = {**os.environ, "PYTHONPATH": str(site)}
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=elsewhere, env=env, capture_output=True, text=True,
        check=True,
    ).stdout.splitlines()  # fmt: skip
    assert out[0].startswith(str(site)), "imported the source tree, not the installed package"
    assert out[1].startswith(str(site)) and out[2] == "True"
    assert out[3].startswith(str(site))
