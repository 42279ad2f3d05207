"""The panel tracker's settings and its choice of points to follow."""

from __future__ import annotations

import numpy as np
import pytest

from ta40_task.vision.localise import TrackPoints
from ta40_task.vision.track import TrackerConfig, TrackerConfigError, _spread


def test_tracker_config_is_validated():
    for bad in (dict(window_px=20), dict(window_px=3), dict(pyramid_levels=-1),
                dict(max_fb_error_px=0.0), dict(min_points=5),
                dict(min_points=100, max_points=50)):  # fmt: skip
        with pytest.raises(TrackerConfigError, match="TrackerConfig"):
            TrackerConfig(**bad)


def test_spread_keeps_one_point_per_cell_first(rng):
    uv = np.vstack([rng.uniform(0, 40, (500, 2)), rng.uniform(0, 640, (100, 2)) * [1, 0.75]])
    pts = TrackPoints(uv.astype(np.float32), np.arange(len(uv)))
    kept = _spread(pts, 64, (640, 480))
    assert len(kept) == 64 and len(set(kept.map_index.tolist())) == 64
    # The dense clump in one corner does not crowd out the rest of the image.
    in_clump = np.all(kept.uv_px < 40, axis=1).sum()
    assert in_clump < 10
