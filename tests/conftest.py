"""Shared test settings: the session's own cache, the tiers' markers, hypothesis profiles
(deterministic on CI) and seeded generators.

The tests live in three tiers, one folder each; a test's folder gives it its marker
(``pytest_collection_modifyitems`` below), so that no test can be left without one:

- ``tests/unit/`` (``unit``): pure logic; no PyBullet client, no rendering, no subprocess of the
  command that builds a world. ``pytest -m unit`` runs in seconds.
- ``tests/sim/`` (``sim``): builds a world, renders, calibrates, or runs ``ta40`` on small inputs.
- ``tests/episodes/`` (``episode``): runs closed-loop episodes or campaigns.

``slow`` marks the slowest single tests (``pytest -m "not slow"`` leaves them out). Helpers the
tiers share (``sim_oracle``, ``sim_helpers``, ``campaign_helpers``) sit beside this file and
import by name (``pythonpath = ["tests"]`` in ``pyproject.toml``).
"""

from __future__ import annotations

import os
import shutil
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, settings

TESTS_DIR = Path(__file__).resolve().parent

# The session's own cache: never the user's ~/.cache/ta40_task, so that a result cannot depend on
# what that holds, and a test run cannot change what the user's own runs find there. The
# package caches under $XDG_CACHE_HOME/ta40_task (sim.world.default_cache_dir); setting it here,
# when pytest loads this file and before any test runs, gives it to this process, to the xdist
# workers started after it (they inherit the environment) and to every subprocess and spawned
# worker a test starts. It lives under the repository's .pytest_cache/ (gitignored), so it
# persists from one session to the next (a warm run is warm) and both workers share it. For a
# cold run, ``pytest --cache-clear`` empties the package's part, and ``rm -rf .pytest_cache/ta40``
# all of it (the bytecode below too, as in a fresh clone). TA40_TEST_CACHE puts it elsewhere.
TEST_CACHE = Path(
    os.environ.get("TA40_TEST_CACHE") or TESTS_DIR.parent / ".pytest_cache" / "ta40"
).resolve()
CACHE_HOME = TEST_CACHE / "xdg"
os.environ["XDG_CACHE_HOME"] = str(CACHE_HOME)

# Bytecode: where PYTHONDONTWRITEBYTECODE is set, every process of the session (both workers,
# every `ta40` subprocess) would compile the package again, and pytest would rewrite the asserts
# of all its modules again (it is a pytest plugin's distribution), seconds per process. Its
# bytecode goes to the session's cache instead, still not into the source tree.
if os.environ.get("PYTHONDONTWRITEBYTECODE") and not os.environ.get("PYTHONPYCACHEPREFIX"):
    del os.environ["PYTHONDONTWRITEBYTECODE"]
    os.environ["PYTHONPYCACHEPREFIX"] = str(TEST_CACHE / "pycache")
    sys.dont_write_bytecode = False
    sys.pycache_prefix = os.environ["PYTHONPYCACHEPREFIX"]

TIERS = {"unit": "unit", "sim": "sim", "episodes": "episode"}
"""Test folder -> the marker every test in it carries."""

settings.register_profile(
    "ci",
    derandomize=True,
    deadline=None,
    max_examples=200,
    print_blob=True,
    suppress_health_check=[HealthCheck.too_slow],
)
settings.register_profile("dev", deadline=None, max_examples=200)
settings.load_profile("ci" if os.environ.get("CI") else os.environ.get("HYPOTHESIS_PROFILE", "dev"))


def pytest_configure(config: pytest.Config) -> None:
    # Only the controller clears (xdist workers get --cache-clear too, and would race).
    if config.getoption("cacheclear", False) and not hasattr(config, "workerinput"):
        shutil.rmtree(CACHE_HOME, ignore_errors=True)
    CACHE_HOME.mkdir(parents=True, exist_ok=True)


def pytest_report_header(config: pytest.Config) -> str:
    return f"ta40_task cache: {CACHE_HOME / 'ta40_task'}"


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Mark every test with its folder's tier; a test outside the tiers, or marked with another
    tier than its folder's, is a usage error."""
    errors = []
    for item in items:
        try:
            folder = Path(item.path).resolve().relative_to(TESTS_DIR).parts[0]
        except ValueError:
            continue  # not one of this suite's tests
        tier = TIERS.get(folder)
        if tier is None:
            errors.append(f"{item.nodeid}: outside tests/unit, tests/sim and tests/episodes")
            continue
        other = {m.name for m in item.iter_markers() if m.name in TIERS.values()} - {tier}
        if other:
            errors.append(f"{item.nodeid}: marked {sorted(other)[0]} but in tests/{folder}")
        item.add_marker(tier)
    if errors:
        raise pytest.UsageError("tests without their tier:\n" + "\n".join(errors))


@pytest.fixture
def rng() -> np.random.Generator:
    """A fresh, fixed-seed generator per test."""
    return np.random.default_rng(20061)
