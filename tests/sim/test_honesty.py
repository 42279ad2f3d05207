"""The honest boundary at run time: the executor holds a robot interface and nothing behind it,
and while it runs the world's ground truth is sealed, so that a controller that reads the truth
fails; only the holder of the seal's key reads it."""

from __future__ import annotations

import numpy as np
import pytest

from ta40_task.control.executor import Executor
from ta40_task.env import EnvRobot, SubseaPanelEnv
from ta40_task.kinematics import TA40
from ta40_task.robot_interface import RobotInterface, confined
from ta40_task.sim.truth import GroundTruthSealedError

INTERFACE = {"time_s", "control_period_s", "read_joints", "command_joints", "read_tool",
             "capture_stereo", "capture_left", "advance"}  # fmt: skip


class _Arm:
    """A robot interface with something behind it that a controller must not reach."""

    def __init__(self) -> None:
        self.secret_world = object()
        self.q = np.zeros(6)

    time_s = 0.0
    control_period_s = 1 / 60

    def read_joints(self):
        return self.q.copy()

    def command_joints(self, q, qd=None):
        self.q = np.asarray(q, float)

    def read_tool(self):
        return None

    def capture_stereo(self):
        return None

    def capture_left(self):
        return None

    def advance(self, dt_s):
        pass


def test_the_executor_holds_only_the_robot_interface():
    arm = _Arm()
    ex = Executor(arm, TA40, None, None, None, np.eye(4), 0.5)
    robot = ex.robot
    assert isinstance(robot, RobotInterface)
    assert {n for n in dir(robot) if not n.startswith("_")} == INTERFACE
    assert not hasattr(robot, "secret_world") and not hasattr(robot, "__dict__")
    with pytest.raises(AttributeError):
        robot.anything = 1  # nothing can be hung on it either
    assert ex.fix_source.robot is robot
    # Everything passes through.
    robot.command_joints(np.full(6, 0.1))
    np.testing.assert_array_equal(robot.read_joints(), np.full(6, 0.1))
    assert robot.control_period_s == arm.control_period_s
    assert confined(robot).read_joints().shape == (6,)


@pytest.fixture(scope="module")
def env():
    e = SubseaPanelEnv("subsea_panel_docked", action_mode="joint_delta", localise_on_reset=False)
    yield e
    e.close()


def test_the_truth_is_sealed_while_a_controller_runs_and_open_to_the_key_alone(env):
    obs, _ = env.reset(seed=3)
    w = env.world
    robot = EnvRobot(env, obs)
    before = w.true_T_world_base()
    with env.sealed() as key:
        for read in (w.true_T_world_base, w.true_T_world_tool, w.true_q, w.true_fault_log,
                     w.touching_site, lambda: w.max_contact_force_n,
                     lambda: w.true_docking_offset, lambda: w.client, lambda: w.arm,
                     lambda: w.hot_stab_outcome("HS-1"), lambda: w.external_view("HS-1"),
                     lambda: w.T_world_interface("HS-1"), w.true_base_trajectory):  # fmt: skip
            with pytest.raises(GroundTruthSealedError, match="sealed while the controller runs"):
                read()
        # The robot's face works, and the environment still scores each step as the simulator.
        q = robot.read_joints()
        robot.command_joints(q + 0.01)
        robot.advance(0.1)
        assert robot.read_tool().wrench.shape == (6,)
        assert robot.capture_left().image.ndim == 3
        assert key.reads["env.step"] >= 1
        with key.open("oracle"):
            np.testing.assert_array_equal(w.true_T_world_base()[:3, :3], before[:3, :3])
        assert key.reads["oracle"] == 1
        with pytest.raises(GroundTruthSealedError):
            w.true_T_world_base()
    assert w.true_T_world_base().shape == (4, 4)  # lifted with the block


class _Leaky:
    """A robot wrapper that reads the simulator's truth as the controller drives it: the kind
    of path to the truth that the seal must catch."""

    def __init__(self, robot, world) -> None:
        self._robot, self._world = robot, world

    def __getattr__(self, name):
        return getattr(self._robot, name)

    def advance(self, dt_s):
        self._world.true_T_world_base()  # the truth, read in the loop
        self._robot.advance(dt_s)


def test_a_controller_that_reads_the_truth_fails(env):
    obs, _ = env.reset(seed=4)
    leaky = _Leaky(EnvRobot(env, obs), env.world)
    ex = Executor(leaky, TA40, None, None, None, np.eye(4), 0.5)
    with env.sealed(), pytest.raises(GroundTruthSealedError, match="true_T_world_base"):
        ex.robot.advance(0.1)
    ex.robot.advance(0.1)  # unsealed, the same read passes: it is the seal that fired
