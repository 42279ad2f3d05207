"""What the campaign tests share: a small campaign's spec, and records without their timings."""

from __future__ import annotations

from ta40_task.apps.campaign import Backend, CampaignSpec
from ta40_task.control.executor import Mode

TIMINGS = {"wall_time_s", "real_time_factor", "setup_s", "fix_processing_ms", "fix_refresh_ms",
           "wall_breakdown_s"}
"""Record fields that are wall-clock measurements: the only ones a re-run may change."""


def without_timings(record: dict) -> dict:
    """An episode record without its wall-clock fields."""
    return {k: v for k, v in record.items() if k not in TIMINGS}


def spec(tmp_path, **kw) -> CampaignSpec:
    """Two open-loop hot stabs on the docked site, one local worker, in ``tmp_path/c``;
    ``kw`` overrides any field."""
    base = dict(env="subsea_panel_docked", task="hot_stab", episodes=2, seed=0, mode=Mode.OPEN,
                workers=1, backend=Backend.LOCAL, out=tmp_path / "c")  # fmt: skip
    return CampaignSpec(**{**base, **kw})
