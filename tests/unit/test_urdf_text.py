"""The generated TA-40 URDF as text: the checked-in file is the generator's output, and the frame
conversions it is written with are exact."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from ta40_task.assets import envs_dir, urdf_path
from ta40_task.kinematics.robot import TA40
from ta40_task.sim.bullet import matrix_to_quat_xyzw, quat_xyzw_to_matrix
from ta40_task.sim.urdf import make_ta40_urdf, matrix_to_rpy, rpy_to_matrix

REPO = Path(__file__).resolve().parents[2]


def test_checked_in_urdf_is_generated_output():
    text = make_ta40_urdf(TA40)
    assert urdf_path().read_bytes() == text.encode("utf-8")
    assert make_ta40_urdf(TA40) == text  # deterministic
    assert "scripts/make_urdf.py" in text.splitlines()[1]
    assert "Do not edit by hand" in text


def test_make_urdf_check_passes():
    script = REPO / "scripts" / "make_urdf.py"
    done = subprocess.run(
        [sys.executable, str(script), "--check"], capture_output=True, text=True, check=False
    )
    assert done.returncode == 0, done.stderr


def test_assets_paths():
    assert urdf_path().is_file()
    assert urdf_path().parent.name == "urdf"
    assert envs_dir().name == "envs" and envs_dir().parent == urdf_path().parent.parent


@pytest.mark.parametrize(
    "rpy",
    [
        (0.0, 0.0, 0.0),
        (0.3, -0.4, 2.9),
        (math.pi, 0.0, 0.0),
        (0.7, math.pi / 2, 0.0),
        (0.7, -math.pi / 2, 0.0),
        (0.2, math.pi / 2 - 1e-9, -1.1),
        (-2.0, -math.pi / 2 + 1e-13, 0.5),
    ],
)
def test_rpy_round_trip(rpy):
    R = rpy_to_matrix(rpy)
    assert np.abs(rpy_to_matrix(matrix_to_rpy(R)) - R).max() < 1e-15 * 8


def test_quaternion_round_trip():
    rng = np.random.default_rng(3)
    quats = rng.normal(size=(200, 4))
    quats /= np.linalg.norm(quats, axis=1, keepdims=True)
    R = quat_xyzw_to_matrix(quats)
    assert np.abs(np.einsum("nji,njk->nik", R, R) - np.eye(3)).max() < 1e-14
    for q, r in zip(quats, R, strict=True):
        back = matrix_to_quat_xyzw(r)
        assert np.abs(back - np.copysign(1.0, q[3]) * q).max() < 1e-14


@pytest.mark.parametrize(
    "axis_angle",
    [(0, 0.0), (0, math.pi), (1, math.pi), (2, math.pi), (0, math.pi - 1e-9), (2, 3.0)],
)
def test_matrix_to_quaternion_in_each_branch(axis_angle):
    # Each of Shepperd's four branches: identity (trace largest), then pi about x, y and z.
    axis, angle = axis_angle
    q = np.zeros(4)
    q[axis], q[3] = math.sin(angle / 2), math.cos(angle / 2)
    back = matrix_to_quat_xyzw(quat_xyzw_to_matrix(q))
    assert back[3] >= 0
    assert np.abs(back - np.copysign(1.0, q[3]) * q).max() < 1e-12
