"""Environment files: every packaged one loads; bad ones fail with the file and the field (the
command's one line in ``tests/sim/test_config_cli.py``)."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from ta40_task.config import EnvConfigError, available_envs, load_env
from ta40_task.errors import TA40Error

REQUIRED = {"subsea_panel", "subsea_panel_docked", "subsea_panel_turbid"}


def test_packaged_environments_load_with_unique_ids():
    names = available_envs()
    assert set(names) >= REQUIRED
    ids = [load_env(n).id for n in names]
    assert len(set(ids)) == len(ids)
    assert load_env("subsea_panel_docked").drift.profile.value == "docked"
    assert load_env("subsea_panel_turbid").water.type.value == "turbid_5c"
    assert load_env("subsea_panel").drift.profile.value == "station_keeping"
    # The same file by name, by id, and by registered id.
    assert (
        load_env("SubseaPanel-v0")
        == load_env("ta40_task/SubseaPanel-v0")
        == load_env("subsea_panel")
    )


def test_config_hash_changes_with_content():
    a = load_env("subsea_panel")
    assert a.config_hash() == load_env("subsea_panel").config_hash()
    assert a.config_hash() != load_env("subsea_panel_docked").config_hash()


def _write(tmp_path: Path, mutate) -> Path:
    raw = yaml.safe_load((Path(load_env("subsea_panel").source)).read_text())
    mutate(raw)
    path = tmp_path / "site.yaml"
    path.write_text(yaml.safe_dump(raw))
    return path


@pytest.mark.parametrize(
    "mutate, match",
    [
        (lambda r: r["site"]["panel"].pop("T_world_panel"),
         "site.panel.T_world_panel: missing field"),
        (lambda r: r["site"].update(colour="red"), "site.colour: unknown field"),
        (lambda r: r["rov"]["T_world_dock"].update(xyz_mm=[0, 0, 1000]),
         "rov.T_world_dock.xyz_mm: unknown field"),
        (lambda r: r["site"]["panel"].update(size_m=[1.2, 0.8, 0.1]), "site.panel.size_m"),
        (lambda r: r["cameras"]["left"].update(fx="622 px"), "cameras.left.fx"),
        (lambda r: r["drift"].update(profile="wobbly"), "drift.profile"),
        (lambda r: r["site"]["panel"]["texture"].update(file="nope.png"),
         "site.panel.texture.file: nope.png does not exist"),
        (lambda r: r["site"]["panel"]["texture"].update(px_per_mm=1.0),
         "site.panel.texture.px_per_mm"),
        (lambda r: r["site"]["panel"]["interfaces"][0].update(center_m=[0.59, 0]),
         "site.panel"),
    ],
)  # fmt: skip
def test_bad_files_name_the_file_and_the_field(tmp_path, mutate, match):
    path = _write(tmp_path, mutate)
    with pytest.raises(EnvConfigError, match=match) as info:
        load_env(path)
    assert str(path) in str(info.value)
    assert "\n" not in str(info.value)
    assert isinstance(info.value, TA40Error)


def test_unknown_env_and_bad_yaml(tmp_path):
    with pytest.raises(EnvConfigError, match="--env no_such_env: no such environment"):
        load_env("no_such_env")
    bad = tmp_path / "bad.yaml"
    bad.write_text("site: [1, 2\n")
    with pytest.raises(EnvConfigError, match="not valid YAML"):
        load_env(bad)
    with pytest.raises(EnvConfigError, match="environment file not found"):
        load_env(tmp_path / "missing.yaml")


def test_overrides_are_validated():
    cfg = load_env("subsea_panel").with_overrides({"drift": {"sigma_mm": 5.0}})
    assert cfg.drift.sigma_mm == 5.0
    with pytest.raises(EnvConfigError, match=r"drift\.sigma_mm"):
        load_env("subsea_panel").with_overrides({"drift": {"sigma_mm": -1.0}})
