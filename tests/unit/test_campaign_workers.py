"""A campaign's worker processes end with the campaign: killing its process (not its process
group) leaves no worker running episodes for nobody."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time

import pytest

# The campaign's own pool set-up: spawned workers, ``exit_with_parent`` as their initializer,
# each given a task far longer than the test; each worker writes its process id first.
PARENT = textwrap.dedent(
    """
    import multiprocessing, os, sys, time
    from concurrent.futures import ProcessPoolExecutor
    from ta40_task.apps.campaign import exit_with_parent

    def task(path):
        with open(path, "a") as f:
            f.write(f"{os.getpid()}\\n")
        time.sleep(120.0)

    if __name__ == "__main__":
        ctx = multiprocessing.get_context("spawn")
        initializer = exit_with_parent if sys.argv[2] == "watched" else None
        pool = ProcessPoolExecutor(max_workers=2, mp_context=ctx, initializer=initializer)
        futures = [pool.submit(task, sys.argv[1]) for _ in range(4)]
        time.sleep(120.0)
    """
)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return True


def _orphans_after_killing_the_parent(tmp_path, mode: str, wait_s: float) -> list[int]:
    pids_file = tmp_path / f"pids_{mode}"
    script = tmp_path / "parent.py"
    script.write_text(PARENT)
    proc = subprocess.Popen([sys.executable, str(script), str(pids_file), mode])
    try:
        deadline = time.monotonic() + 60.0
        while not pids_file.is_file() or len(pids_file.read_text().split()) < 2:
            assert proc.poll() is None and time.monotonic() < deadline, "the workers never started"
            time.sleep(0.1)
        workers = [int(p) for p in pids_file.read_text().split()]
    finally:
        proc.kill()  # SIGKILL to the parent alone: no clean-up runs in it
        proc.wait()
    deadline = time.monotonic() + wait_s
    while any(map(_alive, workers)) and time.monotonic() < deadline:
        time.sleep(0.1)
    left = [p for p in workers if _alive(p)]
    for p in left:
        os.kill(p, signal.SIGKILL)
    return left


@pytest.mark.skipif(sys.platform == "win32", reason="a re-parented orphan is a POSIX notion")
def test_workers_exit_when_their_campaign_is_killed(tmp_path):
    assert _orphans_after_killing_the_parent(tmp_path, "watched", wait_s=10.0) == []


@pytest.mark.skipif(sys.platform == "win32", reason="a re-parented orphan is a POSIX notion")
def test_without_the_watch_the_workers_would_outlive_it(tmp_path):
    """The case the watch is for: the same pool without it keeps its workers."""
    assert len(_orphans_after_killing_the_parent(tmp_path, "plain", wait_s=2.0)) == 2
