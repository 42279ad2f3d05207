"""The run-time seal on a world's ground truth: while a controller runs, the truth is closed.

The import rules keep the controller's code from importing the simulator; the seal checks the
same rule while an episode runs. A world owns one ``TruthSeal``. Whoever runs a controller on the
world engages it (``SubseaWorld.sealed``) and receives the only ``TruthKey``; from then until it
is released, every ground-truth accessor of the world raises ``GroundTruthSealedError``, except
inside ``TruthKey.open``, where the key's holder reads for its own ends: the simulator's scoring
of each step, the oracle of ``Mode.ORACLE``, a film for people. The world's own sensor models read
their truth through private paths that are not sealed: that is how a simulator makes readings.

Each ``open`` is counted by reader (``TruthKey.reads``), so a test can show which readers opened
the truth during an episode.
"""

from __future__ import annotations

import contextlib
from collections import Counter
from collections.abc import Iterator

from ta40_task.errors import TA40Error


class GroundTruthSealedError(TA40Error, RuntimeError):
    """The simulator's ground truth was read while a controller ran: the controller, or something
    it called, reached past the robot interface."""


class TruthKey:
    """Opens a sealed world's truth to its holder, one ``with`` block at a time.

    Attributes:
        reads: How many times each reader opened the truth.
    """

    def __init__(self, seal: TruthSeal) -> None:
        self._seal = seal
        self.reads: Counter[str] = Counter()

    @contextlib.contextmanager
    def open(self, reader: str) -> Iterator[None]:
        """Let the holder read the truth inside the block.

        Args:
            reader: Who reads (``"oracle"``, ``"env.step"``, ``"film"``), for ``reads``.
        """
        self.reads[reader] += 1
        self._seal._open += 1
        try:
            yield
        finally:
            self._seal._open -= 1


class TruthSeal:
    """A world's seal: closed while engaged, except inside its key's ``open``."""

    def __init__(self) -> None:
        self._engaged = 0
        self._open = 0

    @property
    def closed(self) -> bool:
        """Whether a truth accessor called now raises."""
        return self._engaged > 0 and self._open == 0

    def check(self, what: str) -> None:
        """Raise if the truth is closed now.

        Args:
            what: The accessor called, for the message.

        Raises:
            GroundTruthSealedError: If the seal is engaged and not open.
        """
        if self._engaged > 0 and self._open == 0:
            raise GroundTruthSealedError(
                f"SubseaWorld.{what}: the ground truth is sealed while the controller runs "
                "(a controller sees only the robot interface)"
            )

    @contextlib.contextmanager
    def engaged(self) -> Iterator[TruthKey]:
        """Close the truth for the block; its key is the only way to read it meanwhile."""
        self._engaged += 1
        try:
            yield TruthKey(self)
        finally:
            self._engaged -= 1
