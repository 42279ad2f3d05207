"""`ta40 site`'s report on a generated site and on the user's own programs: reach, views, feature
density and their drawings."""

from __future__ import annotations

import numpy as np
import pytest

from ta40_task.apps.sites import generate_site, write_site
from ta40_task.config import TaskName, load_env

BASE = load_env("subsea_panel")


def test_the_site_report_warns_of_what_is_out_of_reach_and_draws_it(tmp_path):
    import json

    from ta40_task.apps.site_report import site_report

    site = generate_site(np.random.default_rng([2026, 20]), TaskName.HOT_STAB, 20, BASE)
    report = site_report(str(write_site(site, tmp_path / "sites")), tmp_path / "report")
    assert json.loads((tmp_path / "report" / "site.json").read_text()) == json.loads(
        json.dumps(report))
    for name in ("reach_map.png", "feature_density.png"):
        assert (tmp_path / "report" / name).stat().st_size > 10_000
    assert report["survey_views"]["feasible"] > 0
    assert report["calibration_views"]["views_planned"] >= 15
    reach = report["interfaces"]
    assert set(reach) == {f["name"] for f in site["site"]["panel"]["interfaces"]}
    partly = [n for n, r in reach.items() if r["reachable_fraction"] < 1.0]
    assert partly  # this site has interfaces the arm misses from part of the envelope
    for n in partly:
        assert any(w.startswith(f"{n}: the ") and "out of reach" in w
                   for w in report["warnings"])  # fmt: skip
    grid = np.array(report["feature_density"]["per_cell"])
    assert grid.shape == (round(site["site"]["panel"]["size_m"][1] / 0.1),
                          round(site["site"]["panel"]["size_m"][0] / 0.1))  # fmt: skip


def test_the_site_report_gives_the_reach_of_the_users_own_programs(tmp_path):
    from ta40_task.apps.site_report import site_report
    from ta40_task.errors import TA40Error

    report = site_report("subsea_panel_manifold", tmp_path / "r", tasks=("valves_v12_v13",))
    per = report["programs"]["valves_v12_v13"]
    assert set(per) == {"V-12", "V-13"}  # the interfaces it works on, not HS-1
    assert all(0.0 <= r["reachable_fraction"] <= 1.0 for r in per.values())
    assert (tmp_path / "r" / "reach_valves_v12_v13.png").stat().st_size > 10_000
    assert report["files"]["reach_valves_v12_v13"].endswith("reach_valves_v12_v13.png")
    # A program for another panel is refused before any work, naming its frame.
    with pytest.raises(TA40Error, match="V-101"):
        site_report("subsea_panel_manifold", tmp_path / "s", tasks=("valve_turn",))
    assert not (tmp_path / "s").exists()
