"""The dive plan's page: one self-contained HTML document rendered from the plan's JSON alone,
the JSON inline as its twin, no resource fetched from anywhere."""

from __future__ import annotations

import html.parser
import json
import re

from ta40_task.apps.plan import render_plan


def _plan() -> dict:
    report = {
        "task": "hot_stab", "verdict": "feasible if docked within BOX",
        "verdict_reasons": ["the executor cannot carry out 9 of 115 dockings tried"],
        "warnings": ["4 of 115 dockings tried keep less than the 5 deg margin"],
        "predicted_success": {"p": 0.86, "interval": [0.71, 0.94], "factors": {
            "loop": {"passed": 200, "of": 200, "share": 201 / 202, "rate": 1.0,
                     "source": "the reference site (subsea_panel)"}}},
        "docking_box": {"scale": 0.72, "half_widths_mm_deg": [108.0, 108.0, 108.0, 1.44, 1.44,
                                                               3.6]},
        "envelope_reach": {"passed": 43, "of": 50}, "envelope_pass": {"passed": 41, "of": 50},
        "survey_preview": {"localised": 5, "surveys": 5, "water": "coastal_1c",
                           "calibration": "the calibrated rig"},
    }  # fmt: skip
    return {
        "format": 1, "command": "plan", "env": "Site0007-v0", "description": "a generated site",
        "tasks": ["hot_stab"],
        "site": {"survey_views": {"feasible": 31, "searched": 48},
                 "calibration_views": {"views_planned": 30, "asked": 30},
                 "interfaces": {"HS-1": {"program": "hot_stab", "reachable_fraction": 0.86}},
                 "warnings": ["HS-1 is out of reach from 14 % of the envelope"]},
        "calibration": {"accepted": True, "report": {
            "repairs": ["stereo pair re-solved by bundle adjustment"],
            "gate": {"passed": True, "figures": {
                "stereo_rms_px": {"value": 0.0689, "limit": 1.0, "ok": True}}}}},
        "programs": [{
            "task": "hot_stab", "report": report, "chart": "validate_hot_stab.png",
            "envelope": {"alpha": 0.89, "episodes": 90, "damaged": 0},
            "limits": [{"axis": "drift.gust_amplitude_mm", "design_limit": 60.0,
                        "operational_limit": 53.4, "first_failing": 80.0, "beyond_grid": False,
                        "below_grid": False, "episodes": 90, "damaged": 0, "site_value": 40.0,
                        "alpha": 0.89, "within_operational": True, "chart": "envelope.png"}]}],
        "warnings": ["site: HS-1 is out of reach from 14 % of the envelope",
                     "hot_stab: dock within 72 % of the envelope"],
        "versions": {"ta40_task": "0.1.0"},
    }  # fmt: skip


class _Collect(html.parser.HTMLParser):
    def __init__(self) -> None:
        super().__init__()
        self.tags: list[str] = []
        self.attrs: list[tuple[str, str | None]] = []
        self.twin = ""
        self._in_twin = self._in_style = False
        self.text: list[str] = []

    def handle_starttag(self, tag, attrs):
        self.tags.append(tag)
        self.attrs += attrs
        self._in_twin = tag == "script" and ("id", "plan-data") in attrs
        self._in_style = tag == "style"

    def handle_endtag(self, tag):
        self._in_twin = self._in_style = False

    def handle_data(self, data):
        if self._in_twin:
            self.twin += data
        elif not self._in_style:
            self.text.append(data)


def test_the_page_is_the_plan_and_needs_nothing_else():
    plan = _plan()
    images = {"validate_hot_stab.png": "data:image/png;base64,iVBORw0KGgo=",
              "envelope.png": "data:image/png;base64,iVBORw0KGgo="}  # fmt: skip
    page = render_plan(plan, images)
    p = _Collect()
    p.feed(page)
    assert page.startswith("<!DOCTYPE html>") and p.tags.count("html") == 1
    assert json.loads(p.twin) == plan  # the JSON twin, whole
    srcs = [v for k, v in p.attrs if k in ("src", "href")]
    assert srcs and all(v.startswith("data:") for v in srcs)  # nothing fetched
    text = " ".join(p.text)
    for needle in ("feasible if docked within BOX", "86 %", "71 %", "94 %", "108, 108, 108 mm",
                   "72% of the envelope", "43 of 50", "53.4", "alpha 0.89", "0.0689",
                   "re-solved by bundle adjustment", "out of reach from 14 %",
                   "200 of 200 on the reference site (subsea_panel): 0.995"):  # fmt: skip
        assert needle in text, needle
    # Every number on the page is one the plan holds (formatted), or a percentage of one.
    held = json.dumps(plan)
    for number in re.findall(r"\d+\.\d+", text):
        assert number in held or f"{float(number):g}" in held, number


def test_a_missing_chart_is_said_not_invented():
    plan = _plan()
    page = render_plan(plan, {})
    assert "no chart" in page and "data:image" not in page
