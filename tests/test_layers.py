"""The import rules that keep the layers apart and the closed loop honest."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parents[1] / "ta40_task"
STDLIB = set(sys.stdlib_module_names)

# Top-level third-party modules each layer may import (besides the standard library).
ALLOWED_THIRD_PARTY = {
    "kinematics": {"numpy", "scipy"},
    "vision": {"numpy", "scipy", "cv2"},
    "panel": {"numpy", "cv2"},
    "motion": {"numpy", "scipy", "ruckig"},
}
# ta40_task subpackages each layer may import.
ALLOWED_INTERNAL = {
    "kinematics": {"ta40_task.kinematics", "ta40_task.errors"},
    "vision": {"ta40_task.vision", "ta40_task.errors", "ta40_task.kinematics", "ta40_task.fileio"},
    "panel": {"ta40_task.panel", "ta40_task.errors", "ta40_task.config", "ta40_task.fileio"},
    "motion": {"ta40_task.motion", "ta40_task.kinematics", "ta40_task.errors"},
}


def imports_of(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(), filename=str(path))
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names.add(node.module)
        elif isinstance(node, ast.ImportFrom) and node.level > 0:
            raise AssertionError(f"{path}: use absolute imports (ta40_task....)")
    return names


def package_files() -> list[Path]:
    files = sorted(PKG.rglob("*.py"))
    assert files, "no package sources found"
    return files


@pytest.mark.parametrize("layer", sorted(ALLOWED_THIRD_PARTY))
def test_layer_imports_only_what_it_may(layer):
    folder = PKG / layer
    if not folder.exists():
        pytest.skip(f"ta40_task/{layer} is not built yet")
    for path in folder.rglob("*.py"):
        for name in imports_of(path):
            top = name.split(".")[0]
            if top in STDLIB or top == "__future__":
                continue
            if top == "ta40_task":
                assert any(
                    name == allowed or name.startswith(allowed + ".")
                    for allowed in ALLOWED_INTERNAL[layer]
                ), f"{path.relative_to(PKG)} imports {name}"
                continue
            assert top in ALLOWED_THIRD_PARTY[layer], f"{path.relative_to(PKG)} imports {name}"


def test_only_sim_imports_pybullet():
    for path in package_files():
        rel = path.relative_to(PKG)
        uses = any(n.split(".")[0] == "pybullet" for n in imports_of(path))
        if uses:
            assert rel.parts[0] == "sim", f"{rel} imports pybullet; only ta40_task/sim may"


def test_executor_does_not_import_the_simulator():
    for name in ("executor.py",):
        path = PKG / name
        if path.exists():
            bad = [n for n in imports_of(path) if n.startswith("ta40_task.sim") or n == "pybullet"]
            assert not bad, f"{name} imports {bad}: the loop must not read simulator state"


def test_importing_kinematics_loads_no_simulator_vision_or_gym():
    code = (
        "import sys, ta40_task.kinematics, ta40_task.sim.urdf, ta40_task.assets;"
        "bad = [m for m in ('pybullet', 'cv2', 'gymnasium') if m in sys.modules];"
        "print(','.join(bad))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == ""


def test_rule_checker_catches_a_violation(tmp_path):
    bad = tmp_path / "bad.py"
    bad.write_text("import pybullet\nfrom cv2 import imread\n")
    assert imports_of(bad) == {"pybullet", "cv2"}
