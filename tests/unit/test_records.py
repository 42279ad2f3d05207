"""The episode record: one type writes and reads it, and a record of another version is refused
with one line that names the field."""

from __future__ import annotations

import dataclasses
import json
import re

import pytest
from campaign_helpers import make_record

from ta40_task.apps.campaign import CampaignError, read_records
from ta40_task.apps.records import (
    SCHEMA_VERSION,
    TIMING_FIELDS,
    EpisodeRecord,
    FixScore,
    OutcomeClass,
    RecordError,
)
from ta40_task.control.fixes import FixKind
from ta40_task.fileio import dumps_strict


def _record(**over) -> EpisodeRecord:
    """A made-up record of an aborted episode with two fixes, one tracked."""
    return make_record(**{
        "seed": 7, "success": False, "reason": "back_off", "detail": "segment 4: load 950 N",
        "outcome_class": OutcomeClass.ABORTED, "retries": 1, "retry_time_s": 6.5,
        "decisions": ({"t_s": 1.0, "phase": "engage", "decision": "back_off", "reason": "load"},),
        "final_err_mm": None, "fixes": (FixScore(2.5, FixKind.SURVEY, 0.7, 0.9),
                                        FixScore(9.0, FixKind.TRACKED, 0.5, 0.6)),
        **over,
    })  # fmt: skip


def _line(record: EpisodeRecord, **over) -> dict:
    obj = json.loads(dumps_strict(record.to_json()))
    obj.update(over)
    return obj


def test_a_record_reads_back_as_itself_through_strict_json():
    rec = _record()
    back = EpisodeRecord.from_json(json.loads(dumps_strict(rec.to_json())))
    assert back == rec
    assert back.to_json()["schema_version"] == SCHEMA_VERSION
    assert back.fixes[1].tracked and not back.fixes[0].tracked
    assert back.to_json()["fixes"][1] == {"t_s": 9.0, "tracked": True, "kind": "tracked",
                                          "base_err_mm": 0.5, "iface_err_mm": 0.6}  # fmt: skip


def test_the_timing_fields_are_fields_of_the_record():
    names = {f.name for f in dataclasses.fields(EpisodeRecord)}
    assert names >= TIMING_FIELDS


@pytest.mark.parametrize("version", [None, 0, 2, "1"])
def test_another_schema_version_is_refused_with_one_line(version):
    obj = _line(_record())
    if version is None:
        del obj["schema_version"]
    else:
        obj["schema_version"] = version
    with pytest.raises(RecordError, match=r"^schema_version: expected 1") as info:
        EpisodeRecord.from_json(obj)
    assert "\n" not in str(info.value)


@pytest.mark.parametrize(
    ("over", "field"),
    [
        ({"seed": "7"}, "seed"),
        ({"seed": True}, "seed"),
        ({"success": 1}, "success"),
        ({"mode": "autopilot"}, "mode"),
        ({"outcome_class": "fine"}, "outcome_class"),
        ({"base_err_mm": None}, "base_err_mm"),
        ({"final_err_mm": "big"}, "final_err_mm"),
        ({"fixes": [{"t_s": 1.0, "kind": "psychic", "base_err_mm": 1, "iface_err_mm": 1}]},
         "fixes.0.kind"),
        ({"fixes": [{"t_s": 1.0, "kind": "stereo", "base_err_mm": 1}]}, "fixes.0.iface_err_mm"),
        ({"steps": [{"name": "x"}]}, "steps.0.interface"),
        ({"true_docking_offset": [0.0, "a"]}, "true_docking_offset.1"),
        ({"decisions": [3]}, "decisions.0"),
        ({"bogus": 1}, "bogus"),
    ],
)  # fmt: skip
def test_a_bad_field_is_named(over, field):
    with pytest.raises(RecordError, match=f"^{re.escape(field)}: ") as info:
        EpisodeRecord.from_json(_line(_record(), **over))
    assert "\n" not in str(info.value)


def test_a_missing_field_is_named():
    obj = _line(_record())
    del obj["outcome_class"]
    with pytest.raises(RecordError, match=r"^outcome_class: missing field"):
        EpisodeRecord.from_json(obj)
    with pytest.raises(RecordError, match="expected a JSON object"):
        EpisodeRecord.from_json([1, 2])


def test_a_campaign_file_is_read_through_the_record_and_refused_at_the_bad_line(tmp_path):
    path = tmp_path / "episodes.jsonl"
    good = dumps_strict(_record().to_json())
    old = dict(json.loads(good))
    del old["schema_version"]
    path.write_text(good + "\n" + json.dumps(old) + "\n")
    with pytest.raises(CampaignError, match=r"episodes\.jsonl: line 2: schema_version: expected 1"):
        read_records(path)
    path.write_text(good + "\n" + good[:40])  # a torn last line: dropped, not refused
    assert read_records(path) == [_record()]
