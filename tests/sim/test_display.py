"""A GUI without a display is a clear exception, not a process killed by PyBullet."""

from __future__ import annotations

import pytest

from ta40_task.env import SubseaPanelEnv
from ta40_task.errors import DisplayUnavailableError, TA40Error
from ta40_task.sim.bullet import BulletClient


@pytest.fixture
def no_display(monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setattr("sys.platform", "linux")


def test_bullet_gui_client_without_a_display_raises(no_display):
    with pytest.raises(DisplayUnavailableError, match="DISPLAY") as info:
        BulletClient(gui=True)
    assert isinstance(info.value, TA40Error)
    assert "xvfb-run" in str(info.value)  # says what to do


def test_human_env_without_a_display_raises_at_construction(no_display):
    with pytest.raises(DisplayUnavailableError, match="render_mode"):
        SubseaPanelEnv("subsea_panel", render_mode="human")


def test_reset_raises_if_the_display_went_and_close_still_works(monkeypatch, no_display):
    monkeypatch.setenv("DISPLAY", ":99")  # a display that is never opened
    env = SubseaPanelEnv("subsea_panel", render_mode="human", localise_on_reset=False)
    monkeypatch.delenv("DISPLAY")
    with pytest.raises(DisplayUnavailableError):
        env.reset(seed=0)
    env.close()
    env.close()


def test_headless_client_needs_no_display(no_display):
    with BulletClient() as client:
        assert not client.closed
