"""The Gymnasium environment: spaces, determinism, vector envs, no truth leaks (its registration
and argument checks in ``tests/unit/test_env_registry.py``)."""

from __future__ import annotations

import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from ta40_task.env import ActionMode, SubseaPanelEnv


@pytest.fixture
def env():
    e = SubseaPanelEnv("subsea_panel", control_hz=10.0)
    yield e
    e.close()


def test_gym_make_needs_no_other_import():
    code = (
        "import gymnasium as gym\n"
        "e = gym.make('ta40_task.env:ta40_task/SubseaPanelDocked-v0', localise_on_reset=False)\n"
        "obs, info = e.reset(seed=1)\n"
        "print(sorted(obs), e.spec.max_episode_steps)\n"
        "e.close()\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    assert "['q', 'qd', 'tool_pose'] 600" in proc.stdout


def test_passes_gymnasium_env_checker(env):
    check_env(env, skip_render_check=True)


def test_observations_hold_no_truth_and_info_names_it(env):
    obs, info = env.reset(seed=3)
    assert set(obs) == {"q", "qd", "tool_pose"}
    assert info["localised"]
    truth = {k for k in info if k.startswith("true_")}
    assert {"true_T_panel_base", "true_base_err_m", "true_goal_pos_err_m"} <= truth
    # The tool pose is in the estimated panel frame: within the localisation error of the truth.
    assert info["true_base_err_m"] < 0.005
    obs2, reward, terminated, truncated, _ = env.step(np.zeros(6, dtype=np.float32))
    assert not terminated and not truncated and reward < 0.0
    assert obs2["q"] is not obs["q"]  # fresh arrays every step


@pytest.mark.parametrize("mode", [m.value for m in ActionMode])
def test_each_action_mode_moves_the_arm_within_its_limits(mode):
    e = SubseaPanelEnv("subsea_panel_docked", action_mode=mode, localise_on_reset=False)
    try:
        obs, _ = e.reset(seed=0)
        q0 = obs["q"]
        for _ in range(10):
            obs, *_ = e.step(np.full(6, 5.0, dtype=np.float32))  # clipped to 1
        moved = np.abs(obs["q"] - q0)
        assert moved.max() > 0.01
        # Never faster than the speed limits allow.
        vmax = np.asarray(e.model.qd_max_rad_s)
        assert np.all(moved <= vmax * 10 * e.control_period_s + 0.02)
        assert np.all(obs["q"] >= e.model.q_min - 0.01) and np.all(obs["q"] <= e.model.q_max + 0.01)
    finally:
        e.close()


def test_same_seed_same_episode_and_close_twice():
    a = SubseaPanelEnv("subsea_panel", localise_on_reset=False)
    b = SubseaPanelEnv("subsea_panel", localise_on_reset=False)
    try:
        rng = np.random.default_rng(5)
        actions = rng.uniform(-1, 1, (8, 6)).astype(np.float32)
        oa, _ = a.reset(seed=11)
        ob, _ = b.reset(seed=11)
        for act in actions:
            oa, ra, *_ = a.step(act)
            ob, rb, *_ = b.step(act)
        for k in oa:
            np.testing.assert_array_equal(oa[k], ob[k])
        assert ra == rb
    finally:
        a.close()
        b.close()
    a.close()  # twice is safe


def test_stereo_observations_and_rgb_render():
    e = SubseaPanelEnv("subsea_panel_docked", obs_mode="stereo", render_mode="rgb_array",
                       localise_on_reset=False)  # fmt: skip
    try:
        obs, _ = e.reset(seed=2)
        assert obs["left"].shape == (480, 640, 3) and obs["left"].dtype == np.uint8
        assert e.observation_space.contains(obs)
        frame = e.render()
        assert frame.shape == (480, 640, 3) and frame.std() > 5.0
    finally:
        e.close()


def _make():
    return SubseaPanelEnv("subsea_panel_docked", localise_on_reset=False)


@pytest.mark.parametrize("kind", ["sync", "async"])
def test_vector_envs(kind):
    fns = [_make, _make]
    if kind == "sync":
        venv = gym.vector.SyncVectorEnv(fns)
    else:
        venv = gym.vector.AsyncVectorEnv(fns, context="spawn")
    try:
        obs, _ = venv.reset(seed=[1, 2])
        assert obs["q"].shape == (2, 6)
        obs, reward, term, _, _ = venv.step(np.zeros((2, 6), dtype=np.float32))
        assert reward.shape == (2,) and not term.any()
        assert not np.array_equal(obs["tool_pose"][0], obs["tool_pose"][1])  # different dockings
    finally:
        venv.close()
