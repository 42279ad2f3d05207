"""Whole episodes under the seal: only the oracle mode reads the truth besides the simulator's
own scoring, and a loop that reaches the world fails instead of scoring a cheat."""

from __future__ import annotations

import pytest

from ta40_task.apps.run import EpisodeRunner
from ta40_task.control.executor import Mode
from ta40_task.robot_interface import RobotPassThrough
from ta40_task.sim.truth import GroundTruthSealedError

SIMULATOR = {"env.step"}
"""The environment's scoring of every step: the simulator's own read of its truth."""


@pytest.fixture(scope="module")
def runner():
    r = EpisodeRunner("subsea_panel_docked", "hot_stab")
    yield r
    r.plan_checker.close()


@pytest.mark.parametrize("mode", [Mode.CLOSED, Mode.OPEN, Mode.ORACLE])
def test_only_the_oracle_mode_reads_the_truth(runner, mode):
    record = runner.run(11, mode)
    readers = set(runner.truth_reads)
    assert readers >= SIMULATOR
    if mode is Mode.ORACLE:
        assert readers == SIMULATOR | {"oracle"} and runner.truth_reads["oracle"] >= 1
    else:
        assert readers == SIMULATOR, f"{mode.value} mode read the truth: {readers - SIMULATOR}"
    assert record.mode is mode and record.sim_time_s > 0


class _Peek(RobotPassThrough):
    """Hands the controller the true base on the first step: a loop that reached the world."""

    def __init__(self, robot, world) -> None:
        super().__init__(robot)
        self._world = world

    def read_joints(self):
        self._world.true_T_world_base()
        return super().read_joints()


def test_an_episode_whose_loop_reads_the_truth_fails(runner, monkeypatch):
    import ta40_task.env as env_mod

    worlds = []
    real_reset = env_mod.SubseaPanelEnv.reset

    def reset(self, **kw):  # the test itself reaches the world, as a cheat would
        out = real_reset(self, **kw)
        worlds.append(self.world)
        return out

    monkeypatch.setattr(env_mod.SubseaPanelEnv, "reset", reset)
    with pytest.raises(GroundTruthSealedError, match="true_T_world_base"):
        runner.run(12, Mode.OPEN, wrap=lambda robot: _Peek(robot, worlds[-1]))
