"""The pytest plugin a repository of task programs uses: its ``ta40`` fixture validates a program
on a site and runs seeded episodes, with paths relative to the test file."""

from __future__ import annotations

import shutil

import pytest

from ta40_task.tasks.schema import PROGRAMS_DIR

pytest_plugins = ["pytester"]

PROGRAM = PROGRAMS_DIR / "hot_stab.yaml"


@pytest.mark.slow
def test_a_program_repository_asserts_feasibility_and_success(pytester):
    (pytester.path / "programs").mkdir()
    shutil.copy(PROGRAM, pytester.path / "programs" / "insert_hs1.yaml")
    (pytester.path / "sites").mkdir()
    (pytester.path / "sites" / "near.yaml").write_text(
        "base: subsea_panel\nid: Near-v0\ndescription: a nearer panel\n"
        "site: {panel: {T_world_panel: {xyz_m: [1.85, -0.12, 1.1], rpy_deg: [90.0, 0.0, -90.0]}}}\n"
    )
    pytester.makepyfile(test_programs='''
        def test_feasible(ta40):
            report = ta40.validate("programs/insert_hs1.yaml", "sites/near.yaml")
            assert report["feasible"], report["failures"][:1]

        def test_succeeds(ta40):  # on a shipped site: its calibration is the other tests' too
            (episode,) = ta40.episodes("subsea_panel", "programs/insert_hs1.yaml", n=1)
            assert episode.outcome_class == "success" and episode.seed == 7
    ''')
    # In a subprocess, as a user's CI runs it: nothing of this suite's process leaks in (but the
    # session's cache, through XDG_CACHE_HOME).
    result = pytester.runpytest_subprocess("-p", "no:xdist", "--ta40-seed", "7")
    assert result.ret == 0, result.stdout.str()[-4000:]
    result.assert_outcomes(passed=2)
