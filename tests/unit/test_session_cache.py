"""The test session's own cache (``tests/conftest.py``): the package caches under it and never
under the user's ``~/.cache``, in this worker and in the subprocesses a test starts."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from ta40_task.sim.world import default_cache_dir


def test_the_package_caches_in_the_sessions_own_directory():
    home = Path(os.environ["XDG_CACHE_HOME"])
    assert default_cache_dir() == home / "ta40_task"
    assert not default_cache_dir().is_relative_to(Path.home() / ".cache")
    assert home.is_dir()  # made before any test ran, for both workers to share


def test_a_subprocess_inherits_the_sessions_cache():
    # The package reads the variable when it needs the path (default_cache_dir), as above.
    code = "import os; print(os.environ['XDG_CACHE_HOME'])"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert Path(out.stdout.strip()) / "ta40_task" == default_cache_dir()
