"""The seeded site generator: sites are reproducible, valid, in their ranges, and share
calibrations where they should; the trial's summary counts what it should (the site report in
``tests/sim/test_site_report.py``)."""

from __future__ import annotations

import numpy as np
import pytest

from ta40_task.apps.sites import (
    EDGE_M,
    INTERFACE_SPACING_M,
    SiteTrial,
    SiteTrialError,
    generate_site,
    summarise,
    write_site,
)
from ta40_task.config import TaskName, load_env

BASE = load_env("subsea_panel")


@pytest.mark.parametrize("task", list(TaskName))
def test_sites_are_seeded_valid_and_in_their_ranges(tmp_path, task):
    styles, waters = set(), set()
    for i in range(40):
        site = generate_site(np.random.default_rng([3, i]), task, i, BASE)
        again = generate_site(np.random.default_rng([3, i]), task, i, BASE)
        assert site == again
        cfg = load_env(write_site(site, tmp_path))  # a valid environment file
        p = cfg.site.panel
        x, y, z = p.T_world_panel.xyz_m
        assert 1.75 <= x <= 2.0 and abs(y) <= 0.2 and 1.05 <= z <= 1.35
        assert 0.04 <= cfg.cameras.baseline_m <= 0.12
        assert 540 <= cfg.cameras.left.fx <= 720
        names = [f.name for f in p.interfaces]
        assert 1 <= len(names) <= 6 and len(set(names)) == len(names)
        assert ("HS-1" if task is TaskName.HOT_STAB else "V-101") in names
        c = np.array([f.center_m for f in p.interfaces])
        w, h = p.size_m
        assert np.all(np.abs(c[:, 0]) <= w / 2 - EDGE_M + 1e-9)
        assert np.all(np.abs(c[:, 1]) <= h / 2 - EDGE_M + 1e-9)
        d = np.linalg.norm(c[:, None] - c[None], axis=-1)[np.triu_indices(len(c), 1)]
        assert np.all(d >= INTERFACE_SPACING_M - 1e-3)  # centres are rounded to 0.1 mm
        styles.add(p.texture.style.value)
        waters.add(cfg.water.type.value)
        assert site["site_params"]["style"] == p.texture.style.value
    assert styles == {"rich", "plain", "fouled"}
    assert waters == {"clear_oceanic", "coastal_1c", "turbid_5c"}


def _rec(style, feasible, closed, open_="failed", baseline=50.0, setup="ok", p=None,
         verdict=None):
    verdict = verdict or ("feasible" if feasible else "infeasible")
    eps = [] if setup != "ok" else [{"mode": "closed", "outcome": c} for c in
                                    ([closed] if isinstance(closed, str) else closed)]
    eps += [] if setup != "ok" else [{"mode": "open", "outcome": open_}]
    return {"site": f"s{np.random.default_rng().integers(1e9)}", "style": style,
            "water": "clear_oceanic", "baseline_mm": baseline, "feasible": feasible,
            "verdict": verdict, "predicted_success": (1.0 if feasible else 0.2) if p is None
            else p, "closed_planned": 1 if isinstance(closed, str) else len(closed),
            "validate_reasons": [] if feasible else ["waypoint seated: unreachable"],
            "setup": setup, "episodes": eps}  # fmt: skip


def test_the_summary_judges_the_verdict_on_feasible_sites_only():
    recs = [_rec("rich", True, "success"), _rec("rich", True, "aborted"),
            _rec("plain", False, "damaged", open_="damaged", baseline=100.0),
            _rec("plain", True, "success", open_="success", setup="ok")]  # fmt: skip
    s = summarise(recs)
    a = s["all"]
    assert a["sites"] == 4 and a["feasible"] == 3 and a["feasible_fraction"] == 0.75
    assert a["closed_success_on_feasible"] == pytest.approx(2 / 3)
    assert a["closed_success_all"] == 0.5 and a["open_success_all"] == 0.25
    assert a["damaged_closed"] == 1 and a["damaged_open"] == 1
    assert a["infeasible_without_reason"] == 0
    assert s["by_style"]["plain"]["feasible"] == 1
    assert set(s["by_rig"]) == {"baseline < 70 mm", "baseline >= 95 mm"}
    assert s["infeasible_reasons"] == ["waypoint seated: unreachable"]


def test_the_summary_judges_each_verdict_and_the_prediction():
    recs = [
        _rec("rich", True, ["success"] * 5, p=0.98),
        _rec("rich", True, ["success"] * 4 + ["aborted"], p=0.96),
        _rec("rich", True, ["success"] * 5, p=0.95, setup="calibration refused: x"),
        _rec("plain", True, ["success", "success", "aborted", "success", "aborted"], p=0.6,
             verdict="feasible if docked within BOX"),
        _rec("plain", False, ["aborted"] * 5, p=0.1),
    ]  # fmt: skip
    s = summarise(recs)
    feas = s["by_verdict"]["feasible"]
    # The refused setup's five planned episodes count as failures of its verdict.
    assert feas["sites"] == 3 and feas["setup_failed"] == 1
    assert feas["episodes"] == 15 and feas["successes"] == 9
    assert s["by_verdict"]["infeasible"]["success_rate"] == 0.0
    bins = s["prediction"]["bins"]
    assert bins["p >= 0.9"]["episodes"] == 15 and bins["0.5 <= p < 0.9"]["successes"] == 3
    assert bins["p < 0.5"]["mean_predicted"] == pytest.approx(0.1)
    assert bins["p < 0.5"]["prediction_inside_wilson95"] is True
    assert bins["p >= 0.9"]["prediction_inside_wilson95"] is False  # 9 of 15 against 0.96
    ys = [1] * 5 + [1] * 4 + [0] + [0] * 5 + [1, 1, 0, 1, 0] + [0] * 5
    ps = [0.98] * 5 + [0.96] * 5 + [0.95] * 5 + [0.6] * 5 + [0.1] * 5
    brier = sum((p - y) ** 2 for p, y in zip(ps, ys, strict=True)) / len(ys)
    assert s["prediction"]["brier"] == pytest.approx(brier)


@pytest.mark.parametrize("field, value", [("count", 0), ("closed", 0), ("open", -1), ("rigs", -2),
                                          ("workers", True)])  # fmt: skip
def test_bad_trials_name_the_argument(field, value):
    kwargs = {"count": 2, "seed": 0, "task": TaskName.HOT_STAB} | {field: value}
    with pytest.raises(SiteTrialError, match=f"--{field}"):
        SiteTrial(**kwargs)


def test_sites_sharing_a_rig_and_a_water_share_one_calibration(tmp_path):
    from ta40_task.apps.sites import draw_rig
    from ta40_task.sim.calibration_site import calibration_cache_key, calibration_session_config

    fleet = [draw_rig(np.random.default_rng([5, 1, r]), BASE) for r in range(2)]
    keys: dict[tuple, set] = {}
    for i in range(12):
        g = np.random.default_rng([5, i])
        own = generate_site(np.random.default_rng([5, i]), TaskName.HOT_STAB, i, BASE)
        site = generate_site(g, TaskName.HOT_STAB, i, BASE, fleet[i % 2])
        # The fleet replaces the rig only: the rest of the site is drawn the same.
        assert site["site"] == own["site"] and site["water"] == own["water"]
        cfg = load_env(write_site(site, tmp_path / f"{i}"))
        session = calibration_session_config(cfg)
        # The session runs at the base's site, with the site's rig and water.
        assert session.site == BASE.site and session.water == cfg.water
        assert session.cameras.baseline_m == fleet[i % 2]["baseline_m"]
        keys.setdefault((i % 2, cfg.water.type), set()).add(calibration_cache_key(session, 0))
    assert all(len(k) == 1 for k in keys.values())
    assert len(set().union(*keys.values())) == len(keys)  # another rig or water: another file
    # A site with the reference rig and water, calibrated at the reference site, shares its file.
    ref = BASE.with_overrides({"cameras": {"calibrated_at": "subsea_panel"},
                               "site": {"panel": {"size_m": [1.4, 0.9]}}})  # fmt: skip
    assert calibration_cache_key(calibration_session_config(ref), 0) == calibration_cache_key(
        calibration_session_config(BASE), 0)


def test_a_calibration_site_that_does_not_exist_is_named(tmp_path):
    from ta40_task.config import EnvConfigError

    path = tmp_path / "site.yaml"
    path.write_text("base: subsea_panel\nid: Mine-v0\ncameras:\n  calibrated_at: nowhere\n")
    with pytest.raises(EnvConfigError, match=r"site.yaml: cameras.calibrated_at: .*'nowhere'"):
        load_env(path)

    path = tmp_path / "site.yaml"
    path.write_text("base: subsea_panel\nid: Mine-v0\ncameras:\n  calibrated_at: nowhere\n")
    with pytest.raises(EnvConfigError, match=r"site.yaml: cameras.calibrated_at: .*'nowhere'"):
        load_env(path)


def test_the_loops_record_on_sites_counts_the_feasible_sites_by_style():
    from ta40_task.apps.sites import loop_on_sites

    recs = [_rec("rich", True, ["success", "success"]), _rec("plain", True, ["success", "aborted"]),
            _rec("plain", False, ["aborted", "aborted"]),  # not feasible: not the loop's
            _rec("fouled", True, ["success", "success"], setup="the survey failed"),  # not run
            _rec("rich", False, ["damaged"], verdict="feasible if docked within BOX")]  # fmt: skip
    trial = {"seed": 7, "count": 5, "rigs": 2, "closed_per_site": 2, "task": "hot_stab",
             "open_per_site": 1}  # fmt: skip
    got = loop_on_sites(recs, trial)
    assert got["trial"] == {"seed": 7, "count": 5, "rigs": 2, "closed_per_site": 2,
                            "task": "hot_stab"}  # fmt: skip
    assert (got["sites"], got["episodes"], got["successes"], got["damaged"]) == (3, 6, 3, 0)
    by = got["by_style"]
    assert set(by) == {"rich", "plain", "fouled"}
    assert (by["rich"]["episodes"], by["rich"]["successes"]) == (2, 2)
    assert (by["plain"]["episodes"], by["plain"]["successes"]) == (2, 1)
    # A feasible site whose setup refused: its planned episodes are failures.
    assert (by["fouled"]["episodes"], by["fouled"]["successes"]) == (2, 0)
    lo, hi = by["plain"]["wilson95"]
    assert lo < 0.5 < hi
