"""What the campaign and record tests share: a small campaign's spec, a made-up episode record,
and records without their timings."""

from __future__ import annotations

import json
from typing import Any

from ta40_task.apps.campaign import Backend, CampaignSpec
from ta40_task.apps.records import EpisodeRecord, FixScore, OutcomeClass, StepScore
from ta40_task.control.executor import Mode
from ta40_task.control.fixes import FixKind
from ta40_task.fileio import dumps_strict

TIMINGS = {"wall_time_s", "real_time_factor", "setup_s", "fix_processing_ms", "fix_refresh_ms",
           "wall_breakdown_s"}
"""Record fields that are wall-clock measurements: the only ones a re-run may change."""


def without_timings(record: EpisodeRecord | dict) -> dict:
    """An episode record (typed, or a JSON dict as ``ta40`` prints it) as a JSON dict without its
    wall-clock fields."""
    obj = record.to_json() if isinstance(record, EpisodeRecord) else record
    return {k: v for k, v in obj.items() if k not in TIMINGS}


def spec(tmp_path, **kw) -> CampaignSpec:
    """Two open-loop hot stabs on the docked site, one local worker, in ``tmp_path/c``;
    ``kw`` overrides any field."""
    base = dict(env="subsea_panel_docked", task="hot_stab", episodes=2, seed=0, mode=Mode.OPEN,
                workers=1, backend=Backend.LOCAL, out=tmp_path / "c")  # fmt: skip
    return CampaignSpec(**{**base, **kw})


def make_record(**fields: Any) -> EpisodeRecord:
    """A made-up, valid episode record: a closed-loop hot stab on the reference site that
    succeeded after a survey fix and a tracked one; ``fields`` replace any field."""
    base: dict[str, Any] = dict(
        env="SubseaPanel-v0", task="hot_stab", seed=0, mode=Mode.CLOSED, success=True,
        reason="none", detail="", outcome_class=OutcomeClass.SUCCESS, true_clear_of_panel=True,
        retries=0, retry_time_s=0.0, decisions=(),
        seat_checks=({"interface": "HS-1", "fits": True, "fixes": 3},), base_err_mm=1.0,
        final_err_mm=0.4, outcome={"interface": "HS-1", "seated": True, "damaged": False},
        steps=(StepScore("insert", "HS-1", True, True, {"interface": "HS-1"}),),
        true_docking_offset=(0.01, -0.02, 0.03, 0.001, 0.002, -0.003), drift_rms_mm=9.5,
        true_drift_speed_max_mm_s=12.0,
        fixes=(FixScore(0.7, FixKind.SURVEY, 2.0, 1.5), FixScore(6.9, FixKind.TRACKED, 1.0, 0.6)),
        sim_time_s=20.0, relocalisations=2, localisation_failures=0, tracked_fixes=1,
        true_faults=(), setup_s=3.0, fix_processing_ms=(300.0, 40.0), fix_refresh_ms=(0.0, 0.0),
        wall_time_s=10.0, real_time_factor=2.0, wall_breakdown_s={"physics": 2.0},
        config_hash="0123456789abcdef", sweep_value=None,
    )  # fmt: skip
    return EpisodeRecord(**{**base, **fields})


def record_line(**fields: Any) -> dict:
    """``make_record()`` as a line of ``episodes.jsonl`` holds it (parsed back from strict JSON),
    with ``fields`` set to raw JSON values: a test breaks one field and keeps the rest valid."""
    return {**json.loads(dumps_strict(make_record().to_json())), **fields}
