"""The import rules that keep the layers apart and the closed loop honest: one rule per package.

A layer may import the third-party modules and the ``ta40_task`` modules its rule names, at module
level or inside a function. The closed loop (``control/``) must not load the simulator, the
commands, the environment-file schema or the fault schedule, not even through what it imports;
nothing below ``apps/`` imports ``apps/``; and there are no import circles.
"""

from __future__ import annotations

import ast
import functools
import subprocess
import sys
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parents[2] / "ta40_task"
STDLIB = set(sys.stdlib_module_names)
ANY = None
"""A rule that allows any third-party module."""

EVERYTHING = frozenset({
    "kinematics", "vision", "panel", "motion", "tasks", "control", "sim", "env", "apps",
    "errors", "fileio", "assets", "versions", "schema_base", "config", "faults",
    "robot_interface", "arm_model",
})  # fmt: skip
"""The package's parts: its subpackages and its top-level modules."""

RULES: dict[str, tuple[frozenset[str] | None, frozenset[str]]] = {
    # part: (third-party top-level modules it may import, ta40_task parts it may import)
    "errors": (frozenset(), frozenset()),
    "versions": (frozenset(), frozenset()),
    "assets": (frozenset(), frozenset()),
    "fileio": (frozenset({"yaml"}), frozenset({"errors"})),
    "schema_base": (frozenset({"numpy", "pydantic"}), frozenset()),
    "faults": (frozenset({"numpy", "pydantic"}), frozenset({"schema_base", "errors"})),
    "config": (frozenset({"numpy", "pydantic", "yaml"}),
               frozenset({"assets", "errors", "faults", "fileio", "schema_base"})),
    "robot_interface": (frozenset({"numpy"}), frozenset()),
    "kinematics": (frozenset({"numpy", "scipy"}), frozenset({"kinematics", "errors"})),
    "arm_model": (frozenset({"numpy"}), frozenset({"errors", "fileio", "kinematics"})),
    "vision": (frozenset({"numpy", "scipy", "cv2"}),
               frozenset({"vision", "kinematics", "errors", "fileio"})),
    "panel": (frozenset({"numpy", "cv2"}), frozenset({"panel", "kinematics", "errors", "fileio"})),
    "motion": (frozenset({"numpy", "scipy", "ruckig"}),
               frozenset({"motion", "kinematics", "errors"})),
    "tasks": (frozenset({"numpy", "scipy", "pydantic", "yaml"}),
              frozenset({"tasks", "kinematics", "vision", "motion", "panel", "errors", "fileio",
                         "schema_base"})),
    "control": (frozenset({"numpy", "scipy"}),
                frozenset({"control", "kinematics", "vision", "motion", "panel", "tasks",
                           "robot_interface", "errors"})),
    "sim": (ANY, EVERYTHING - {"apps", "env"}),
    "env": (ANY, EVERYTHING - {"apps"}),
    "apps": (ANY, EVERYTHING),
}  # fmt: skip

CONTROL_NEVER_LOADS = ("ta40_task.sim", "ta40_task.apps", "ta40_task.env", "ta40_task.config",
                       "ta40_task.faults")  # fmt: skip
"""What the closed loop must not load, directly or in turn: the simulator, the commands, the
Gymnasium environment, the environment-file schema and the fault schedule."""


def part_of(path: Path, pkg: Path) -> str:
    """The package part a source file belongs to (its subpackage, or its module's name)."""
    rel = path.relative_to(pkg)
    return rel.parts[0] if len(rel.parts) > 1 else rel.stem


def _parse(path: Path) -> ast.AST:
    """A file's syntax tree, parsed once per version of the file (the checks read every file
    many times)."""
    st = path.stat()
    return _parse_text(str(path), st.st_mtime_ns, st.st_size)


@functools.cache
def _parse_text(path: str, mtime_ns: int, size: int) -> ast.AST:
    del mtime_ns, size  # the cache key: a file written again is parsed again
    return ast.parse(Path(path).read_text(), filename=path)


def _type_checking_nodes(tree: ast.AST) -> set[int]:
    """Nodes under ``if TYPE_CHECKING:``, which only type checkers see."""
    skip: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            skip.update(id(n) for n in ast.walk(node))
    return skip


def imports_of(path: Path) -> set[str]:
    """Every module a file imports at run time, at module level or inside functions."""
    st = path.stat()
    return set(_imports_of(str(path), st.st_mtime_ns, st.st_size))


@functools.cache
def _imports_of(path_s: str, mtime_ns: int, size: int) -> frozenset[str]:
    path = Path(path_s)
    tree = _parse(path)
    skip = _type_checking_nodes(tree)
    names: set[str] = set()
    for node in ast.walk(tree):
        if id(node) in skip:
            continue
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names.add(node.module)
            if node.module == "ta40_task":  # from ta40_task import x: x is the part
                names.update(f"ta40_task.{a.name}" for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level > 0:
            raise AssertionError(f"{path}: use absolute imports (ta40_task....)")
    return frozenset(names)


def package_files(pkg: Path = PKG) -> list[Path]:
    files = sorted(pkg.rglob("*.py"))
    assert files, "no package sources found"
    return files


def violations(pkg: Path, part: str) -> list[str]:
    """Imports of one package part that its rule does not allow."""
    third_party, internal = RULES[part]
    bad = []
    for path in package_files(pkg):
        if (path.name == "__init__.py" and path.parent == pkg) or part_of(path, pkg) != part:
            continue
        for name in sorted(imports_of(path)):
            top = name.split(".")[0]
            if top in STDLIB or top == "__future__":
                continue
            if top == "ta40_task":
                target = name.split(".")[1] if "." in name else ""
                if target not in internal:
                    bad.append(f"{path.relative_to(pkg)} imports {name}")
            elif third_party is not ANY and top not in third_party:
                bad.append(f"{path.relative_to(pkg)} imports {name}")
    return bad


def test_every_part_has_a_rule():
    parts = {part_of(p, PKG) for p in package_files() if p != PKG / "__init__.py"}
    assert parts - {"__init__"} <= set(RULES), f"no import rule for {parts - set(RULES)}"


@pytest.mark.parametrize("part", sorted(RULES))
def test_each_part_imports_only_what_its_rule_allows(part):
    bad = violations(PKG, part)
    assert not bad, "\n".join(bad)


def test_only_sim_imports_pybullet():
    for path in package_files():
        uses = any(n.split(".")[0] == "pybullet" for n in imports_of(path))
        if uses:
            assert part_of(path, PKG) == "sim", f"{path.relative_to(PKG)} imports pybullet"


def test_nothing_below_apps_imports_apps():
    for path in package_files():
        if part_of(path, PKG) == "apps":
            continue
        up = [
            n for n in imports_of(path) if n == "ta40_task.apps" or n.startswith("ta40_task.apps.")
        ]
        assert not up, f"{path.relative_to(PKG)} imports {up}: nothing below apps/ imports it"


def module_file(name: str, pkg: Path = PKG) -> Path | None:
    """The source file of a ta40_task module (None if ``name`` is not one, e.g. a class)."""
    parts = name.split(".")[1:]
    if not parts:
        return pkg / "__init__.py"
    for path in (pkg.joinpath(*parts[:-1], parts[-1] + ".py"), pkg.joinpath(*parts, "__init__.py")):
        if path.is_file():
            return path
    return None


def internal_imports(path: Path, pkg: Path = PKG) -> set[str]:
    """The ta40_task modules a file loads at run time: the modules it names, a name it imports
    from a module if that is a module itself, and every parent package (whose ``__init__`` runs
    first)."""
    names: set[str] = set()
    tree = _parse(path)
    skip = _type_checking_nodes(tree)
    for node in ast.walk(tree):
        if id(node) in skip:
            continue
        if isinstance(node, ast.Import):
            names.update(a.name for a in node.names if a.name.split(".")[0] == "ta40_task")
        elif isinstance(node, ast.ImportFrom) and node.module:
            if node.module.split(".")[0] != "ta40_task":
                continue
            names.add(node.module)
            for alias in node.names:
                if module_file(f"{node.module}.{alias.name}", pkg) is not None:
                    names.add(f"{node.module}.{alias.name}")
    parents = {".".join(n.split(".")[:k]) for n in names for k in range(1, n.count(".") + 1)}
    return {n for n in names | parents if module_file(n, pkg) is not None}


def import_closure(root: str, pkg: Path = PKG) -> dict[str, list[str]]:
    """Every ta40_task module ``root`` loads, directly or in turn, with the chain of imports
    that leads to it (``root`` first)."""
    chains = {root: [root]}
    todo = [root]
    while todo:
        name = todo.pop()
        for dep in sorted(internal_imports(module_file(name, pkg), pkg)):
            if dep not in chains:
                chains[dep] = [*chains[name], dep]
                todo.append(dep)
    return chains


def forbidden_loads(root: str, pkg: Path = PKG) -> list[str]:
    """Import chains from ``root`` to a module the closed loop must not load, or to one that
    imports pybullet or gymnasium."""
    leaks = []
    for name, chain in sorted(import_closure(root, pkg).items()):
        tops = {n.split(".")[0] for n in imports_of(module_file(name, pkg))}
        banned = any(name == m or name.startswith(m + ".") for m in CONTROL_NEVER_LOADS)
        if banned or tops & {"pybullet", "gymnasium"}:
            leaks.append(" -> ".join(chain))
    return leaks


def _modules(part: str) -> list[str]:
    return sorted(
        "ta40_task." + ".".join(p.relative_to(PKG).with_suffix("").parts).removesuffix(".__init__")
        for p in (PKG / part).rglob("*.py")
    )


@pytest.mark.parametrize(
    "root", [*_modules("control"), *_modules("tasks"), "ta40_task.robot_interface"]
)
def test_the_loop_never_loads_the_simulator_the_commands_or_the_env_file(root):
    assert module_file(root) is not None, root
    leaks = forbidden_loads(root)
    assert not leaks, "the loop must not reach the simulator or its schedule:\n" + "\n".join(leaks)


def test_no_import_circles():
    graph: dict[str, set[str]] = {}
    for path in package_files():
        parts = path.relative_to(PKG.parent).with_suffix("").parts
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        graph[name] = {n for n in imports_of(path) if n.startswith("ta40_task")}
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(m: str) -> None:
        state[m] = 1
        stack.append(m)
        for d in sorted(graph.get(m, ())):
            if d not in graph:
                continue
            if state.get(d) == 1:
                cycle = stack[stack.index(d) :] + [d]
                raise AssertionError("import circle: " + " -> ".join(cycle))
            if d not in state:
                visit(d)
        stack.pop()
        state[m] = 2

    for m in sorted(graph):
        if m not in state:
            visit(m)


# --- the checker itself ----------------------------------------------------------------------


@pytest.fixture
def fake_package(tmp_path):
    pkg = tmp_path / "ta40_task"
    for sub in ("control", "sim", "panel"):
        (pkg / sub).mkdir(parents=True)
        (pkg / sub / "__init__.py").write_text("")
    (pkg / "__init__.py").write_text("")
    return pkg


def test_the_closure_follows_imports_inside_functions_and_through_other_layers(fake_package):
    pkg = fake_package
    (pkg / "control" / "loop.py").write_text("def f():\n    from ta40_task.panel import cad\n")
    (pkg / "panel" / "cad.py").write_text("import ta40_task.config\n")
    (pkg / "config.py").write_text("import math\n")
    assert forbidden_loads("ta40_task.control.loop", pkg) == [
        "ta40_task.control.loop -> ta40_task.panel.cad -> ta40_task.config"
    ]
    (pkg / "panel" / "cad.py").write_text(
        "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    import ta40_task.config\n"
    )
    assert forbidden_loads("ta40_task.control.loop", pkg) == []


def test_a_rule_catches_a_loop_module_that_imports_the_fault_schedule(fake_package):
    pkg = fake_package
    (pkg / "control" / "cheat.py").write_text("from ta40_task.faults import FaultsConfig\n")
    assert violations(pkg, "control") == ["control/cheat.py imports ta40_task.faults"]
    (pkg / "sim" / "x.py").write_text("from ta40_task.apps import cli\n")
    assert violations(pkg, "sim") == ["sim/x.py imports ta40_task.apps"]


def test_importing_kinematics_loads_no_simulator_vision_or_gym():
    code = (
        "import sys, ta40_task.kinematics, ta40_task.sim.urdf, ta40_task.assets;"
        "bad = [m for m in ('pybullet', 'cv2', 'gymnasium') if m in sys.modules];"
        "print(','.join(bad))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == ""


def test_importing_the_loop_loads_no_simulator_or_env_schema():
    code = (
        "import sys, ta40_task.control.executor;"
        "bad = [m for m in sys.modules if m == 'pybullet' or m.startswith(("
        "'ta40_task.sim', 'ta40_task.apps', 'ta40_task.config', 'ta40_task.faults', "
        "'ta40_task.env', 'gymnasium'))];"
        "print(','.join(sorted(bad)))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == ""
