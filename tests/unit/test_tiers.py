"""Every test carries its folder's tier marker (``tests/conftest.py``); a test outside the three
tier folders, or marked with another tier than its folder's, stops the session."""

from __future__ import annotations

import types
from pathlib import Path

import conftest
import pytest


class _Item:
    """What the hook reads of a collected test: its path, id and markers."""

    def __init__(self, path: Path, *marks: str) -> None:
        self.path, self.nodeid, self.marks = path, f"{path.name}::test_x", list(marks)

    def iter_markers(self):
        return [types.SimpleNamespace(name=m) for m in self.marks]

    def add_marker(self, name: str) -> None:
        self.marks.append(name)


def test_this_test_carries_its_folders_tier(request):
    assert request.node.get_closest_marker("unit") is not None
    assert request.node.get_closest_marker("sim") is None
    assert request.node.get_closest_marker("episode") is None


def test_each_folder_gives_its_tier_and_a_test_outside_them_is_refused():
    items = [_Item(conftest.TESTS_DIR / folder / "test_x.py") for folder in conftest.TIERS]
    outside = _Item(Path("/elsewhere/test_x.py"))  # not this suite's: left alone
    conftest.pytest_collection_modifyitems(None, [*items, outside])
    assert [i.marks for i in items] == [["unit"], ["sim"], ["episode"]] and outside.marks == []
    with pytest.raises(pytest.UsageError, match="outside tests/unit, tests/sim and tests/episodes"):
        conftest.pytest_collection_modifyitems(None, [_Item(conftest.TESTS_DIR / "test_x.py")])
    wrong = _Item(conftest.TESTS_DIR / "unit" / "test_x.py", "episode")
    with pytest.raises(pytest.UsageError, match="marked episode but in tests/unit"):
        conftest.pytest_collection_modifyitems(None, [wrong])
