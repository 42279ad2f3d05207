"""The Gymnasium environment without a world: one registered id per environment file, and bad
arguments named before anything is built."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from ta40_task.config import available_envs
from ta40_task.env import SubseaPanelEnv, env_ids


def test_one_registered_id_per_environment_file():
    ids = env_ids()
    assert "ta40_task/SubseaPanel-v0" in ids and len(ids) == len(available_envs())
    for env_id in ids:
        assert env_id in gym.registry


def test_bad_arguments_name_themselves():
    with pytest.raises(ValueError, match="obs_mode"):
        SubseaPanelEnv(obs_mode="video")
    with pytest.raises(ValueError, match="action_mode"):
        SubseaPanelEnv(action_mode="torque")
    with pytest.raises(ValueError, match="control_hz"):
        SubseaPanelEnv(control_hz=0)
    with pytest.raises(ValueError, match="render_mode"):
        SubseaPanelEnv(render_mode="ascii")
    with pytest.raises(gym.error.ResetNeeded):
        SubseaPanelEnv().step(np.zeros(6))
