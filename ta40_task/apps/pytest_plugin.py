"""A pytest plugin for repositories of task programs: assert in CI that a program validates on a
site and that seeded closed-loop episodes succeed without damage.

Installed with ``ta40_task`` (the ``pytest11`` entry point ``ta40``); a user's tests then ask
for the ``ta40`` fixture::

    def test_close_v12_is_feasible(ta40):
        report = ta40.validate("programs/close_v12.yaml", "sites/manifold_a.yaml")
        assert report["feasible"], report["failures"][:1]

    def test_close_v12_succeeds_under_drift(ta40):
        episodes = ta40.episodes("sites/manifold_a.yaml", "programs/close_v12.yaml", n=5)
        assert [e.outcome_class for e in episodes] == ["success"] * 5

Paths are relative to the test file's directory. ``--ta40-seed`` sets the first seed.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest

from ta40_task.apps.records import EpisodeRecord


def pytest_addoption(parser: pytest.Parser) -> None:
    group = parser.getgroup("ta40", "ta40_task programs")
    group.addoption("--ta40-seed", type=int, default=1000,
                    help="first seed of ta40.episodes (default 1000)")  # fmt: skip


class Ta40:
    """What a program's tests ask of the tool; episode runners are built once per site and
    program for the whole session.

    Args:
        root: Where relative paths start (the requesting test file's directory).
        seed: First seed of ``episodes``.
        runners: The session's runners, by (site, program).
    """

    def __init__(self, root: Path, seed: int, runners: dict) -> None:
        self.root = root
        self.seed = seed
        self._runners = runners

    def _path(self, name: str | Path) -> str:
        p = Path(name)
        return str(p if p.is_absolute() or not (self.root / p).exists() else self.root / p)

    def validate(
        self, task: str | Path, env: str | Path, samples: int | None = None, seed: int = 0
    ) -> dict:
        """``ta40 validate``'s report for ``task`` on ``env`` (a file or a shipped name), with
        the command's defaults: the same answer as ``ta40 validate TASK --env ENV``
        (``samples`` None is the command's default; ``seed`` is the command's ``--seed``)."""
        from ta40_task.apps.validate import DEFAULT_SAMPLES, validate_program

        n = DEFAULT_SAMPLES if samples is None else samples
        return validate_program(self._path(task), self._path(env), n, seed)

    def episodes(self, env: str | Path, task: str | Path, n: int = 3,
                 mode: str = "closed") -> list[EpisodeRecord]:  # fmt: skip
        """``n`` seeded episodes' records (``ta40_task.apps.records.EpisodeRecord``, as
        ``ta40 run --json`` prints them), seeds from ``--ta40-seed``."""
        from ta40_task.apps.run import EpisodeRunner
        from ta40_task.control.executor import Mode

        key = (self._path(env), self._path(task))
        if key not in self._runners:
            self._runners[key] = EpisodeRunner(*key)
        runner = self._runners[key]
        return [runner.run(self.seed + k, Mode(mode)) for k in range(n)]


@pytest.fixture(scope="session")
def _ta40_runners() -> Iterator[dict]:
    runners: dict = {}
    yield runners
    for runner in runners.values():  # their collision checkers hold physics clients
        runner.close()


@pytest.fixture
def ta40(request: pytest.FixtureRequest, _ta40_runners: dict) -> Ta40:
    """The tool, for tests of task programs (see the module)."""
    return Ta40(Path(request.path).parent, request.config.getoption("--ta40-seed"),
                _ta40_runners)  # fmt: skip
