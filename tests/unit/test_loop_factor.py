"""``validate.loop_factor``: the loop's part of a predicted success is the chance of its next
success from the record of the sites most like the one judged, never a certainty."""

from __future__ import annotations

import pytest

from ta40_task.apps.validate import MIN_STYLE_EPISODES, loop_factor
from ta40_task.config import load_env

REFERENCE = {"env": "subsea_panel", "episodes": 200, "successes": 200}
SITES = {
    "trial": {"seed": 3125},
    "episodes": 300, "successes": 294,
    "by_style": {
        "plain": {"episodes": MIN_STYLE_EPISODES, "successes": MIN_STYLE_EPISODES - 4},
        "rich": {"episodes": MIN_STYLE_EPISODES - 1, "successes": MIN_STYLE_EPISODES - 1},
    },
}  # fmt: skip
PLAIN = load_env("subsea_panel_plain")
RICH = load_env("subsea_panel_turbid")  # a rich face, not the reference site


def _chance(k: int, n: int) -> float:
    return (k + 1) / (n + 2)


@pytest.mark.parametrize(("k", "n"), [(200, 200), (198, 200), (0, 10), (1, 1)])
def test_the_chance_is_the_rule_of_succession_inside_the_rates_interval(k, n):
    got = loop_factor({"env": "subsea_panel", "successes": k, "episodes": n}, PLAIN)
    assert got["share"] == pytest.approx(_chance(k, n))
    assert got["rate"] == pytest.approx(k / n) and (got["passed"], got["of"]) == (k, n)
    lo, hi = got["wilson95"]
    assert lo <= got["share"] <= hi


def test_a_record_without_a_failure_promises_no_certainty():
    got = loop_factor(REFERENCE, load_env("subsea_panel"))
    assert got["rate"] == 1.0 and got["share"] == pytest.approx(0.995, abs=1e-3)
    assert got["source"] == "the reference site (subsea_panel)"


def test_no_record_gives_no_factor():
    got = loop_factor({"env": "subsea_panel", "successes": 0, "episodes": 0}, PLAIN)
    assert got["share"] is None and got["rate"] is None


def test_the_reference_site_keeps_its_own_record():
    got = loop_factor({**REFERENCE, "sites": SITES}, load_env("subsea_panel"))
    assert got["of"] == 200 and got["source"] == "the reference site (subsea_panel)"


def test_another_site_takes_the_generated_sites_with_its_face():
    assert PLAIN.site.panel.texture.style.value == "plain"
    got = loop_factor({**REFERENCE, "sites": SITES}, PLAIN)
    assert got["share"] == pytest.approx(_chance(MIN_STYLE_EPISODES - 4, MIN_STYLE_EPISODES))
    assert got["source"] == "generated sites with a plain face (site trial seed 3125)"


def test_a_face_with_too_few_episodes_takes_all_generated_sites():
    assert RICH.site.panel.texture.style.value == "rich" and RICH.id != "SubseaPanel-v0"
    got = loop_factor({**REFERENCE, "sites": SITES}, RICH)
    assert got["share"] == pytest.approx(_chance(294, 300))
    assert got["source"] == "generated sites (site trial seed 3125)"


def test_without_a_site_trial_every_site_takes_the_reference_record():
    got = loop_factor(REFERENCE, PLAIN)
    assert got["of"] == 200 and got["source"] == "the reference site (subsea_panel)"
