"""A bad environment file given to the command: one line naming the file and the field, and
nothing rendered."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import yaml

from ta40_task.config import load_env


def _write(tmp_path: Path, mutate) -> Path:
    raw = yaml.safe_load((Path(load_env("subsea_panel").source)).read_text())
    mutate(raw)
    path = tmp_path / "site.yaml"
    path.write_text(yaml.safe_dump(raw))
    return path


def test_cli_reports_a_bad_site_file_in_one_line(tmp_path):
    path = _write(tmp_path, lambda r: r["site"].update(colour="red"))
    proc = subprocess.run(
        [sys.executable, "-m", "ta40_task.apps.cli", "render", "--env", str(path), "--out",
         str(tmp_path / "out")],
        capture_output=True, text=True,
    )  # fmt: skip
    assert proc.returncode == 1
    lines = [ln for ln in proc.stderr.strip().splitlines() if not ln.startswith("pybullet build")]
    assert len(lines) == 1 and "site.colour: unknown field" in lines[0] and str(path) in lines[0]
    assert "Traceback" not in proc.stderr
    assert not (tmp_path / "out").exists() or not any((tmp_path / "out").iterdir())
