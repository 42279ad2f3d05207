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
    for name in ("executor.py", "execution.py", "survey_views.py", "entry.py", "segment.py"):
        path = PKG / name
        assert path.exists(), f"{name}: the loop's module is gone; update this list"
        bad = [n for n in imports_of(path) if n.startswith("ta40_task.sim") or n == "pybullet"]
        assert not bad, f"{name} imports {bad}: the loop must not read simulator state"


def module_file(name: str) -> Path | None:
    """The source file of a ta40_task module (None if ``name`` is not one, e.g. a class)."""
    parts = name.split(".")[1:]
    if not parts:  # the package itself
        return PKG / "__init__.py"
    for path in (PKG.joinpath(*parts[:-1], parts[-1] + ".py"), PKG.joinpath(*parts, "__init__.py")):
        if path.is_file():
            return path
    return None


def internal_imports(path: Path) -> set[str]:
    """The ta40_task modules a file imports, anywhere in it (inside functions too): for
    ``from ta40_task.x import y`` that is ``ta40_task.x`` and, if ``y`` is a module, it too; and
    every parent package, whose ``__init__`` runs first."""
    tree = ast.parse(path.read_text(), filename=str(path))
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(a.name for a in node.names if a.name.split(".")[0] == "ta40_task")
        elif isinstance(node, ast.ImportFrom) and node.module:
            if node.module.split(".")[0] != "ta40_task":
                continue
            names.add(node.module)
            for alias in node.names:
                if module_file(f"{node.module}.{alias.name}") is not None:
                    names.add(f"{node.module}.{alias.name}")
    parents = {".".join(n.split(".")[:k]) for n in names for k in range(1, n.count(".") + 1)}
    return {n for n in names | parents if module_file(n) is not None}


def import_closure(root: str) -> dict[str, list[str]]:
    """Every ta40_task module ``root`` loads, directly or in turn, with the import chain that
    leads to it (``root`` first)."""
    chains = {root: [root]}
    todo = [root]
    while todo:
        name = todo.pop()
        for dep in sorted(internal_imports(module_file(name))):
            if dep not in chains:
                chains[dep] = [*chains[name], dep]
                todo.append(dep)
    return chains


def simulator_leaks(root: str) -> list[str]:
    """Import chains from ``root`` to ``ta40_task.sim`` or to a module that imports pybullet."""
    leaks = []
    for name, chain in sorted(import_closure(root).items()):
        uses_pybullet = any(n.split(".")[0] == "pybullet" for n in imports_of(module_file(name)))
        if name == "ta40_task.sim" or name.startswith("ta40_task.sim.") or uses_pybullet:
            leaks.append(" -> ".join(chain))
    return leaks


def tasks_modules() -> list[str]:
    return sorted(
        "ta40_task." + ".".join(p.relative_to(PKG).with_suffix("").parts).removesuffix(".__init__")
        for p in (PKG / "tasks").rglob("*.py")
    )


@pytest.mark.parametrize("root", ["ta40_task.control.executor", *tasks_modules()])
def test_controller_side_never_loads_the_simulator(root):
    # Transitively: a helper that the executor or a task module imports must not bring in
    # simulator state either (supervisor.py, once the executor imports it, is covered too).
    assert module_file(root) is not None, root
    leaks = simulator_leaks(root)
    assert not leaks, "the loop must not read simulator state:\n" + "\n".join(leaks)


def test_closure_follows_imports_inside_functions_and_from_imports(tmp_path, monkeypatch):
    pkg = tmp_path / "ta40_task"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "sub" / "__init__.py").write_text("")
    (pkg / "a.py").write_text("def f():\n    from ta40_task.sub import b\n")
    (pkg / "sub" / "b.py").write_text("import ta40_task.c\n")
    (pkg / "c.py").write_text("import pybullet\n")
    monkeypatch.setattr(sys.modules[__name__], "PKG", pkg)
    assert simulator_leaks("ta40_task.a") == ["ta40_task.a -> ta40_task.sub.b -> ta40_task.c"]
    (pkg / "c.py").write_text("import math\n")
    assert simulator_leaks("ta40_task.a") == []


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


def _runtime_imports(path: Path) -> set[str]:
    """The ta40_task modules a file imports, at module level or in functions, leaving out the
    imports only type checkers see (``if TYPE_CHECKING:``)."""
    tree = ast.parse(path.read_text(), filename=str(path))
    skip: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            skip.update(id(n) for n in ast.walk(node))
    return {
        node.module
        for node in ast.walk(tree)
        if isinstance(node, ast.ImportFrom) and id(node) not in skip
        and node.module and node.module.startswith("ta40_task")
    }  # fmt: skip


def test_no_import_circles():
    graph: dict[str, set[str]] = {}
    for path in package_files():
        parts = path.relative_to(PKG.parent).with_suffix("").parts
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        graph[name] = _runtime_imports(path)
    # Depth-first search for a path back to where it started.
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(m: str) -> None:
        state[m] = 1
        stack.append(m)
        for d in sorted(graph.get(m, ())):
            if d not in graph:
                continue
            if state.get(d) == 1:
                cycle = stack[stack.index(d):] + [d]
                raise AssertionError("import circle: " + " -> ".join(cycle))
            if d not in state:
                visit(d)
        stack.pop()
        state[m] = 2

    for m in sorted(graph):
        if m not in state:
            visit(m)
