"""Hostile input: every file the ``ta40`` command reads, broken in the ways files break.

Each case must end with a non-zero exit status and exactly one line on stderr naming the file
(or argument), the field and the reason; no traceback, nothing on stdout, and no file created or
changed. No simulation may be built: inputs are validated before any expensive work (a
``BulletClient`` fails the test if one is started). The one hostile program that takes the
simulator to find, a pose only the envelope sweep finds infeasible, is in
``tests/sim/test_validate_cli.py``.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
import yaml
from campaign_helpers import record_line

from ta40_task.apps.cli import main
from ta40_task.arm_model import MODEL_FORMAT
from ta40_task.assets import envs_dir
from ta40_task.tasks.schema import PROGRAMS_DIR
from ta40_task.vision.camera import PinholeCamera
from ta40_task.vision.rig import StereoCalibration

BINARY = b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR\x00\xff\xfe\x80\x81garbage\x00"


def _task(edit: Callable[[dict], object] | None = None, name: str = "hot_stab") -> str:
    raw = yaml.safe_load((PROGRAMS_DIR / f"{name}.yaml").read_text())
    if edit is not None:
        edit(raw)
    return yaml.safe_dump(raw, sort_keys=False)


def _env(edit: Callable[[dict], object] | None = None) -> str:
    raw = yaml.safe_load((envs_dir() / "subsea_panel.yaml").read_text())
    if edit is not None:
        edit(raw)
    return yaml.safe_dump(raw, sort_keys=False)


def _calibration(edit: Callable[[dict], object] | None = None) -> str:
    cam = PinholeCamera(500.0, 500.0, 320.0, 240.0)
    T_lr = np.eye(4)
    T_lr[0, 3] = 0.05
    data = StereoCalibration(cam, cam, np.zeros(5), np.zeros(5), T_lr, np.eye(4)).to_dict()
    data["reprojection_rms_px"] = 0.1
    if edit is not None:
        edit(data)
    return json.dumps(data)  # allow_nan: a hostile file may hold NaN, which Python reads


def _arm_model(edit: Callable[[dict], object] | None = None) -> str:
    data = {"format": MODEL_FORMAT, "robot": "TA-40", "eps": np.zeros((7, 6)).tolist()}
    if edit is not None:
        edit(data)
    return json.dumps(data)


def _set(path: str, value: object) -> Callable[[dict], None]:
    """An edit that sets a dotted path (list indices as numbers) to ``value``."""

    def edit(raw: dict) -> None:
        *keys, last = [int(k) if k.isdigit() else k for k in path.split(".")]
        node = raw
        for key in keys:
            node = node[key]
        node[last] = value

    return edit


def _record(*drop: str, **fields: object) -> str:
    """A valid episode record as ``episodes.jsonl`` holds it (schema version and all), but for
    ``fields`` (raw JSON values) and the ``drop``ped fields: one field under test at a time."""
    obj = record_line(**fields)
    for name in drop:
        del obj[name]
    return json.dumps(obj)  # allow_nan: a hostile file may hold NaN, which Python reads


@dataclasses.dataclass(frozen=True)
class Case:
    """One hostile input.

    Attributes:
        id: Test id.
        files: Files to write under the test directory: name -> text or bytes (a name ending
            in ``/`` is made a directory).
        argv: The command line; ``{d}`` is replaced by the test directory.
        expect: Substrings the stderr line must hold: the file or argument, the field, the
            reason (``{d}`` as in ``argv``).
    """

    id: str
    files: dict[str, str | bytes]
    argv: tuple[str, ...]
    expect: tuple[str, ...]


def _validate(task: str | bytes, *expect: str) -> dict:
    return {"files": {"task.yaml": task},
            "argv": ("validate", "{d}/task.yaml", "--env", "subsea_panel", "--samples", "0"),
            "expect": ("{d}/task.yaml", *expect)}  # fmt: skip


def _run_env(env: str | bytes, *expect: str) -> dict:
    return {"files": {"env.yaml": env},
            "argv": ("run", "--env", "{d}/env.yaml", "--task", "hot_stab", "--json"),
            "expect": ("{d}/env.yaml", *expect)}  # fmt: skip


def _localise(calib: str | bytes, *expect: str) -> dict:
    return {"files": {"calib.json": calib},
            "argv": ("localise", "--env", "subsea_panel", "--episodes", "1",
                     "--calibration", "{d}/calib.json", "--json"),
            "expect": ("{d}/calib.json", *expect)}  # fmt: skip


def _model(model: str | bytes, *expect: str) -> dict:
    return {"files": {"model.json": model},
            "argv": ("run", "--env", "subsea_panel", "--task", "hot_stab",
                     "--robot-model", "{d}/model.json"),
            "expect": ("{d}/model.json", *expect)}  # fmt: skip


def _campaign(files: dict[str, str | bytes], *expect: str, out: str = "camp") -> dict:
    return {"files": files,
            "argv": ("campaign", "--env", "subsea_panel", "--task", "hot_stab", "--episodes",
                     "1", "--workers", "1", "--out", f"{{d}}/{out}", "--resume", "--json"),
            "expect": expect}  # fmt: skip


def _path_csv() -> str:
    return (PROGRAMS_DIR / "paths" / "v101_curved_guide.csv").read_text()


def _path_task(csv_text: str | bytes, *expect: str) -> dict:
    task = _task(name="valve_curved_guide").replace("paths/v101_curved_guide.csv", "path.csv")
    return {"files": {"task.yaml": task, "path.csv": csv_text},
            "argv": ("validate", "{d}/task.yaml", "--env", "subsea_panel", "--samples", "0"),
            "expect": ("{d}/path.csv", *expect)}  # fmt: skip


HOT_STAB = (PROGRAMS_DIR / "hot_stab.yaml").read_text()
ENV = (envs_dir() / "subsea_panel.yaml").read_text()

# fmt: off
CASES = [
    # --- task files ------------------------------------------------------------------------
    Case("task-truncated", **_validate(HOT_STAB[: HOT_STAB.index("seated:") + 30],
                                       "not valid YAML")),
    Case("task-binary", **_validate(BINARY, "not a text file")),
    Case("task-empty-file", **_validate("", "expected a mapping")),
    Case("task-a-list", **_validate("[1, 2, 3]\n", "expected a mapping")),
    Case("task-wrong-type", **_validate(_task(_set("segments.1.speed_m_s", "fast")),
                                        "segments.1.speed_m_s", "number")),
    Case("task-nan", **_validate(_task(_set("poses.mouth.xyz_m", [float("nan"), 0.0, 0.0])),
                                 "poses.mouth.xyz_m", "finite")),
    Case("task-inf", **_validate(_task(_set("segments.1.speed_m_s", float("inf"))),
                                 "segments.1.speed_m_s", "finite")),
    Case("task-huge", **_validate(_task(_set("poses.standoff.xyz_m", [0.0, 0.0, 1e300])),
                                  "poses.standoff.xyz_m", "within")),
    Case("task-empty-segments", **_validate(_task(_set("segments", [])), "segments",
                                            "at least 1")),
    Case("task-unknown-frame", **_validate(_task(_set("poses.mouth.frame", "NOPE-9")),
                                           "poses.mouth.frame", "'NOPE-9'")),
    Case("task-unknown-interface", **_validate(_task(_set("success.interface", "NOPE-9")),
                                               "success.interface", "'NOPE-9'")),
    Case("run-task-unknown-frame",
         files={"task.yaml": _task(_set("poses.seated.frame", "NOPE-9"))},
         argv=("run", "--env", "subsea_panel", "--task", "{d}/task.yaml", "--json"),
         expect=("{d}/task.yaml", "poses.seated.frame", "'NOPE-9'")),
    Case("run-task-binary", files={"task.yaml": BINARY},
         argv=("run", "--env", "subsea_panel", "--task", "{d}/task.yaml"),
         expect=("{d}/task.yaml", "not a text file")),
    # (A program the envelope sweep alone finds infeasible: tests/sim/test_validate_cli.py.)
    # --- tool-path files (CSV) and multi-step programs ------------------------------------
    Case("path-binary", **_path_task(BINARY, "UTF-8")),
    Case("path-truncated", **_path_task(_path_csv()[:-12], "row 42", "expected 7 values")),
    Case("path-nan", **_path_task(_path_csv().replace("0.19600", "nan", 1), "row 3",
                                  "NaN or infinity")),
    Case("path-wrong-header", **_path_task("x,y,z\n0,0,0\n", "row 1", "header")),
    Case("path-empty", **_path_task("", "empty tool path file")),
    Case("path-missing", files={"task.yaml": _task(name="valve_curved_guide").replace(
             "paths/v101_curved_guide.csv", "none.csv")},
         argv=("validate", "{d}/task.yaml", "--env", "subsea_panel", "--samples", "0"),
         expect=("{d}/none.csv", "not found")),
    Case("path-unknown-frame",
         files={"task.yaml": _task(_set("segments.1.frame", "NOPE-9"),
                                   name="valve_curved_guide").replace(
                                       "paths/v101_curved_guide.csv", "path.csv"),
                "path.csv": _path_csv()},
         argv=("run", "--env", "subsea_panel", "--task", "{d}/task.yaml", "--json"),
         expect=("{d}/task.yaml", "segments.1.frame", "'NOPE-9'")),
    Case("task-base-unknown", **_validate("base: nowhere\nname: mine\n", "base",
                                         "no program 'nowhere'")),
    Case("task-base-circular", files={"task.yaml": "base: task\n"},
         argv=("validate", "{d}/task.yaml", "--env", "subsea_panel", "--samples", "0"),
         expect=("{d}/task.yaml", "base", "circular")),
    Case("steps-unknown-interface",
         files={"task.yaml": _task(_set("steps.1.success.interface", "NOPE-9"),
                                   name="valves_v12_v13")},
         argv=("validate", "{d}/task.yaml", "--env", "subsea_panel_manifold", "--samples", "0"),
         expect=("{d}/task.yaml", "steps.1.success.interface", "'NOPE-9'")),
    Case("steps-on-a-panel-without-them",
         files={}, argv=("run", "--env", "subsea_panel", "--task", "valves_v12_v13"),
         expect=("valves_v12_v13", "'V-12'", "not a frame of this panel")),
    # --- environment files -----------------------------------------------------------------
    # Cut mid-way through the first interface: still YAML, no longer an interface.
    Case("env-truncated", **_run_env(ENV[: ENV.index("interfaces:") + 20],
                                     "site.panel.interfaces.0", "valid dictionary")),
    Case("env-binary", **_run_env(BINARY, "not a text file")),
    Case("env-wrong-type", **_run_env(_env(_set("cameras.baseline_m", "wide")),
                                      "cameras.baseline_m", "number")),
    Case("env-nan", **_run_env(_env(_set("drift.sigma_mm", float("nan"))), "drift.sigma_mm",
                               "finite")),
    Case("env-inf", **_run_env(_env(_set("cameras.left.fx", float("inf"))), "cameras.left.fx",
                               "finite")),
    Case("env-huge", **_run_env(_env(_set("site.panel.T_world_panel.xyz_m", [1e300, 0.0, 0.0])),
                                "site.panel.T_world_panel.xyz_m", "within")),
    Case("env-empty-interfaces", **_run_env(_env(_set("site.panel.interfaces", [])),
                                            "site.panel.interfaces", "at least 1")),
    Case("env-unknown-interface-kind",
         **_run_env(_env(_set("site.panel.interfaces.0.kind", "NOPE-9")),
                    "site.panel.interfaces.0.kind", "'hot_stab'")),
    Case("validate-env-binary", files={"env.yaml": BINARY},
         argv=("validate", "hot_stab", "--env", "{d}/env.yaml"),
         expect=("{d}/env.yaml", "not a text file")),
    Case("render-env-binary", files={"env.yaml": BINARY},
         argv=("render", "--env", "{d}/env.yaml", "--out", "{d}/render"),
         expect=("{d}/env.yaml", "not a text file")),
    Case("site-env-binary", files={"env.yaml": BINARY},
         argv=("site", "{d}/env.yaml", "--out", "{d}/report"),
         expect=("{d}/env.yaml", "not a text file")),
    Case("site-env-bad-style",
         files={"env.yaml": _env(_set("site.panel.texture.style", "glossy"))},
         argv=("site", "{d}/env.yaml", "--out", "{d}/report"),
         expect=("{d}/env.yaml", "site.panel.texture.style", "'plain'")),
    Case("validate-trajectory-bad-suffix", files={},
         argv=("validate", "hot_stab", "--env", "subsea_panel", "--trajectory", "{d}/plan.txt"),
         expect=("--trajectory", "{d}/plan.txt", ".csv or .json")),
    Case("sites-count-zero", files={},
         argv=("sites", "--count", "0", "--out", "{d}/trial"),
         expect=("--count", "positive")),
    Case("calibrate-env-nan", files={"env.yaml": _env(_set("drift.tau_s", float("nan")))},
         argv=("calibrate", "--env", "{d}/env.yaml", "--out", "{d}/model.json"),
         expect=("{d}/env.yaml", "drift.tau_s", "finite")),
    # --- camera calibration files ----------------------------------------------------------
    Case("calib-truncated", **_localise(_calibration()[:120], "cannot read a JSON calibration")),
    Case("calib-binary", **_localise(BINARY, "not a JSON calibration")),
    Case("calib-wrong-type", **_localise(_calibration(_set("left.fx", "wide")), "left.fx",
                                         "focal length")),
    Case("calib-nan", **_localise(_calibration(_set("T_left_right.0.3", float("nan"))),
                                  "T_left_right", "finite")),
    Case("calib-huge", **_localise(_calibration(_set("right.fx", 1e300)), "right.fx",
                                   "at most")),
    Case("calib-empty-list", **_localise(_calibration(_set("dist_left", [])), "dist_left",
                                         "distortion")),
    Case("calib-missing-field", **_localise(_calibration(lambda d: d.pop("T_flange_left")),
                                            "T_flange_left", "missing")),
    # --- arm model files -------------------------------------------------------------------
    Case("model-truncated", **_model(_arm_model()[:50], "not a JSON arm model")),
    Case("model-binary", **_model(BINARY, "not a JSON arm model")),
    Case("model-wrong-type", **_model(_arm_model(_set("eps", "zero")), "eps", "array")),
    Case("model-nan", **_model(_arm_model(_set("eps.2.1", float("nan"))), "eps", "finite")),
    Case("model-huge", **_model(_arm_model(_set("eps.6.0", 1e300)), "eps", "within")),
    Case("model-empty-list", **_model(_arm_model(_set("eps", [])), "eps", "7 x 6")),
    Case("model-wrong-format", **_model(_arm_model(_set("format", "v0")), "format",
                                        "expected")),
    Case("campaign-model-binary", files={"model.json": BINARY},
         argv=("campaign", "--env", "subsea_panel", "--task", "hot_stab", "--out", "{d}/camp",
               "--robot-model", "{d}/model.json"),
         expect=("{d}/model.json", "not a JSON arm model")),
    # --- campaign directories --------------------------------------------------------------
    Case("campaign-out-is-a-file", **_campaign({"camp": "not a directory\n"}, "--out",
                                               "{d}/camp", "not a directory")),
    Case("campaign-binary-records",
         **_campaign({"camp/episodes.jsonl": BINARY}, "{d}/camp/episodes.jsonl",
                     "not a text file")),
    Case("campaign-corrupt-line",
         **_campaign({"camp/episodes.jsonl": "{garbage\n" + _record() + "\n"},
                     "{d}/camp/episodes.jsonl", "line 1", "not a JSON record")),
    Case("campaign-record-not-an-object",
         **_campaign({"camp/episodes.jsonl": "[1, 2]\n"}, "{d}/camp/episodes.jsonl",
                     "line 1", "expected a JSON object")),
    Case("campaign-record-nan-seed",
         **_campaign({"camp/episodes.jsonl": _record(seed=float("nan")) + "\n"},
                     "{d}/camp/episodes.jsonl", "line 1", "seed: expected an integer, got nan")),
    Case("campaign-record-missing-field",
         **_campaign({"camp/episodes.jsonl": _record() + "\n" + _record("reason", seed=1) + "\n"},
                     "{d}/camp/episodes.jsonl", "line 2", "reason: missing field")),
    Case("campaign-record-unknown-field",
         **_campaign({"camp/episodes.jsonl": _record(docking_offset=[0.0] * 6) + "\n"},
                     "{d}/camp/episodes.jsonl", "line 1", "docking_offset: not a field")),
    Case("campaign-record-bad-fix-kind",
         **_campaign({"camp/episodes.jsonl": _record(fixes=[{"t_s": 0.7, "tracked": False,
                      "kind": "psychic", "base_err_mm": 2.0, "iface_err_mm": 1.5}]) + "\n"},
                     "{d}/camp/episodes.jsonl", "line 1", "fixes.0.kind", "'psychic'")),
    # A record from before versioned records (no schema_version), or from another version.
    Case("campaign-record-old-format",
         **_campaign({"camp/episodes.jsonl": _record("schema_version") + "\n"},
                     "{d}/camp/episodes.jsonl", "line 1", "schema_version: expected 1, got none")),
    Case("campaign-record-other-version",
         **_campaign({"camp/episodes.jsonl": _record() + "\n" + _record(schema_version=2) + "\n"},
                     "{d}/camp/episodes.jsonl", "line 2", "schema_version: expected 1, got 2")),
    # summary.json is only written (at the end, atomically), so a corrupt one is no reason to
    # refuse a campaign; here the records are corrupt too, and the summary must stay as it is.
    Case("campaign-truncated-summary-and-records",
         **_campaign({"camp/summary.json": '{"episodes": 3, "succ',
                      "camp/episodes.jsonl": _record() + "\n{torn\n" + _record(seed=1) + "\n"},
                     "{d}/camp/episodes.jsonl", "line 2")),
    Case("campaign-summary-is-a-directory",
         **_campaign({"camp/summary.json/": ""}, "--out", "summary.json", "not a file")),
    Case("campaign-records-are-a-directory",
         **_campaign({"camp/episodes.jsonl/": ""}, "--out", "episodes.jsonl", "not a file")),
]
# fmt: on


def _write(root: Path, files: dict[str, str | bytes]) -> None:
    for name, content in files.items():
        path = root / name
        if name.endswith("/"):
            path.mkdir(parents=True)
            continue
        path.parent.mkdir(parents=True, exist_ok=True)
        if isinstance(content, bytes):
            path.write_bytes(content)
        else:
            path.write_text(content)


def _snapshot(root: Path) -> dict[str, bytes | None]:
    return {str(p.relative_to(root)): p.read_bytes() if p.is_file() else None
            for p in sorted(root.rglob("*"))}  # fmt: skip


@pytest.fixture
def no_simulation(monkeypatch):
    """Fail if a physics server is started: validation must come first."""
    from ta40_task.sim.bullet import BulletClient

    def refuse(self, gui: bool = False) -> None:
        raise AssertionError("a simulation was built before the inputs were validated")

    monkeypatch.setattr(BulletClient, "__init__", refuse)


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_hostile_input_fails_in_one_line(case: Case, tmp_path, capsys, no_simulation):
    _write(tmp_path, case.files)
    before = _snapshot(tmp_path)
    argv = [a.replace("{d}", str(tmp_path)) for a in case.argv]
    code = main(argv)
    out, err = capsys.readouterr()
    assert code != 0
    lines = err.splitlines()
    assert len(lines) == 1, f"expected one line on stderr, got {err!r}"
    assert "Traceback" not in err
    for text in case.expect:
        assert text.replace("{d}", str(tmp_path)) in lines[0], lines[0]
    assert out == ""
    assert _snapshot(tmp_path) == before, "a failed command created or changed files"


def test_gui_without_a_display_is_one_line(tmp_path, capsys, monkeypatch, no_simulation):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setattr("sys.platform", "linux")
    code = main(["run", "--env", "subsea_panel", "--task", "valve_turn", "--gui", "--json"])
    out, err = capsys.readouterr()
    assert code != 0 and out == ""
    assert len(err.splitlines()) == 1
    assert err.startswith("ta40: --gui:") and "DISPLAY" in err
