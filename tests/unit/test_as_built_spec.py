"""The panel as built without drawing it: a bad wear specification names its field."""

from __future__ import annotations

import pytest

from ta40_task.panel.as_built import AsBuiltError, AsBuiltSpec


def test_bad_specs_raise_naming_the_field():
    with pytest.raises(AsBuiltError, match="level"):
        AsBuiltSpec(1.5, 0)
    with pytest.raises(AsBuiltError, match="level"):
        AsBuiltSpec(float("nan"), 0)
    with pytest.raises(AsBuiltError, match="seed"):
        AsBuiltSpec(0.5, -1)
    with pytest.raises(AsBuiltError, match="seed"):
        AsBuiltSpec(0.5, True)
