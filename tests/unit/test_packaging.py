"""The project installs as the README says and CI runs the README's test command; every package is
listed for the wheel (the wheel itself is built in ``tests/sim/test_wheel.py``)."""

from __future__ import annotations

import re
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]


def quick_start_commands() -> list[str]:
    text = (REPO / "README.md").read_text()
    m = re.search(r"^## Quick start\n(.*?)(?=^## )", text, flags=re.S | re.M)
    assert m, "README.md has no '## Quick start' section"
    blocks = re.findall(r"```(?:\w+)?\n(.*?)```", m.group(1), flags=re.S)
    return [line.strip() for b in blocks for line in b.splitlines() if line.strip()]


def test_readme_quick_start_has_exactly_two_commands():
    cmds = quick_start_commands()
    assert len(cmds) == 2, cmds
    assert cmds[0].startswith("pip install") and "ta40 " in cmds[0]
    assert cmds[1].startswith("pip install") and "[test]" in cmds[1] and "pytest" in cmds[1]


def test_ci_runs_the_readme_test_command_verbatim():
    ci = (REPO / ".ci" / "run").read_text().splitlines()
    assert quick_start_commands()[1] in [line.strip() for line in ci]


def test_every_package_is_listed_for_the_wheel():
    import tomllib

    listed = set(tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["setuptools"][
        "packages"])  # fmt: skip
    inits = REPO.glob("ta40_task/**/__init__.py")
    found = {".".join(p.parent.relative_to(REPO).parts) for p in inits}
    assert found | {"ta40_task.envs", "ta40_task.urdf"} == listed
    assert (REPO / "envs" / "__init__.py").is_file() and (REPO / "urdf" / "__init__.py").is_file()
