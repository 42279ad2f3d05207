"""The calibrated stereo rig: what the localiser knows about its cameras.

A ``StereoCalibration`` comes from the calibration procedure (ChArUco views on deck or in the
tank, then hand-eye calibration from arm motions) and is saved to a JSON file. The localiser uses
that file, never the simulator's true camera parameters.

Frames: ``left`` and ``right`` are the cameras (OpenCV axes: x right, y down, z forward);
``flange`` is DH frame 6 of the arm.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
from pathlib import Path

import numpy as np

from ta40_task.errors import TA40Error
from ta40_task.fileio import write_atomic
from ta40_task.vision.camera import CameraModelError, PinholeCamera


class CalibrationFileError(TA40Error, ValueError):
    """A calibration file is missing, unreadable or invalid; the message names file and field."""


def _rigid(name: str, T: object) -> np.ndarray:
    arr = np.asarray(T, dtype=float)
    if arr.shape != (4, 4) or not np.all(np.isfinite(arr)):
        raise CalibrationFileError(f"{name}: expected a finite (4, 4) matrix")
    R = arr[:3, :3]
    if np.abs(R.T @ R - np.eye(3)).max() > 1e-6 or np.linalg.det(R) < 0:
        raise CalibrationFileError(f"{name}: expected a rigid transform (orthonormal R, det +1)")
    if np.abs(arr[3] - (0, 0, 0, 1)).max() > 0:
        raise CalibrationFileError(f"{name}: expected bottom row 0 0 0 1")
    out = arr.copy()
    out.setflags(write=False)
    return out


def _dist(name: str, d: object) -> np.ndarray:
    arr = np.asarray(d, dtype=float).reshape(-1)
    if arr.size not in (4, 5, 8) or not np.all(np.isfinite(arr)):
        raise CalibrationFileError(f"{name}: expected 4, 5 or 8 finite distortion coefficients")
    arr.setflags(write=False)
    return arr


@dataclasses.dataclass(frozen=True)
class StereoCalibration:
    """Intrinsics, distortion, stereo extrinsics and hand-eye transform of the wrist rig.

    Attributes:
        left: Left camera intrinsics.
        right: Right camera intrinsics.
        dist_left: OpenCV distortion coefficients of the left camera, (k1, k2, p1, p2[, k3...]).
        dist_right: Those of the right camera.
        T_left_right: Pose of the right camera in the left camera frame, (4, 4), metres.
        T_flange_left: Pose of the left camera in the flange frame, (4, 4), metres.
        reprojection_rms_px: RMS reprojection error of the stereo calibration, pixels.
        source: How it was obtained (for the record).
    """

    left: PinholeCamera
    right: PinholeCamera
    dist_left: np.ndarray
    dist_right: np.ndarray
    T_left_right: np.ndarray
    T_flange_left: np.ndarray
    reprojection_rms_px: float = math.nan
    source: str = ""

    def __post_init__(self) -> None:
        object.__setattr__(self, "dist_left", _dist("dist_left", self.dist_left))
        object.__setattr__(self, "dist_right", _dist("dist_right", self.dist_right))
        object.__setattr__(self, "T_left_right", _rigid("T_left_right", self.T_left_right))
        object.__setattr__(self, "T_flange_left", _rigid("T_flange_left", self.T_flange_left))

    @property
    def baseline_m(self) -> float:
        """Distance between the optical centres, metres."""
        return float(np.linalg.norm(self.T_left_right[:3, 3]))

    @property
    def T_right_left(self) -> np.ndarray:
        """Pose of the left camera in the right camera frame, (4, 4)."""
        return np.linalg.inv(self.T_left_right)

    @property
    def T_flange_right(self) -> np.ndarray:
        """Pose of the right camera in the flange frame, (4, 4)."""
        return self.T_flange_left @ self.T_left_right

    @property
    def fundamental(self) -> np.ndarray:
        """Fundamental matrix F with ``x_right^T F x_left = 0`` for pixel homogeneous points,
        normalised to unit Frobenius norm, shape (3, 3)."""
        T_rl = self.T_right_left
        R, t = T_rl[:3, :3], T_rl[:3, 3]
        tx = np.array([[0, -t[2], t[1]], [t[2], 0, -t[0]], [-t[1], t[0], 0]])
        F = np.linalg.inv(self.right.K).T @ tx @ R @ np.linalg.inv(self.left.K)
        return F / np.linalg.norm(F)

    def to_dict(self) -> dict:
        """A JSON-ready mapping (metres, pixels)."""

        def cam(c: PinholeCamera) -> dict:
            return dataclasses.asdict(c)

        return {
            "format": "ta40_task.stereo_calibration/1",
            "left": cam(self.left),
            "right": cam(self.right),
            "dist_left": self.dist_left.tolist(),
            "dist_right": self.dist_right.tolist(),
            "T_left_right": self.T_left_right.tolist(),
            "T_flange_left": self.T_flange_left.tolist(),
            "reprojection_rms_px": self.reprojection_rms_px,
            "source": self.source,
        }

    @classmethod
    def from_dict(cls, data: dict, where: str = "calibration") -> StereoCalibration:
        """Build from ``to_dict`` output.

        Raises:
            CalibrationFileError: Naming ``where`` and the field at fault.
        """
        if not isinstance(data, dict):
            raise CalibrationFileError(f"{where}: expected a JSON object")
        if data.get("format") != "ta40_task.stereo_calibration/1":
            raise CalibrationFileError(
                f"{where}: format: expected 'ta40_task.stereo_calibration/1'"
            )
        try:
            cams = {}
            for side in ("left", "right"):
                fields = data[side]
                if not isinstance(fields, dict):
                    raise CalibrationFileError(f"{where}: {side}: expected an object")
                try:
                    cams[side] = PinholeCamera(**fields)
                except CameraModelError as exc:
                    raise CalibrationFileError(f"{side}.{exc}") from None
                except TypeError:  # an unknown or missing field of the camera
                    raise CalibrationFileError(
                        f"{side}: expected fields fx, fy, cx, cy[, width_px, height_px, skew]"
                    ) from None
            return cls(
                left=cams["left"], right=cams["right"], dist_left=data["dist_left"],
                dist_right=data["dist_right"], T_left_right=data["T_left_right"],
                T_flange_left=data["T_flange_left"],
                reprojection_rms_px=float(data.get("reprojection_rms_px", math.nan)),
                source=str(data.get("source", "")),
            )  # fmt: skip
        except KeyError as exc:
            raise CalibrationFileError(f"{where}: {exc.args[0]}: missing field") from None
        except (CalibrationFileError, CameraModelError) as exc:
            raise CalibrationFileError(f"{where}: {exc}") from None
        except (TypeError, ValueError) as exc:
            raise CalibrationFileError(f"{where}: {exc}") from None

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write the calibration as JSON, atomically (a temporary file, then a rename)."""
        text = json.dumps(self.to_dict(), indent=2)
        return write_atomic(path, lambda p: p.write_text(text))

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> StereoCalibration:
        """Read a calibration file.

        Raises:
            CalibrationFileError: If the file is missing, not JSON, or a field is invalid.
        """
        path = Path(path)
        try:
            data = json.loads(path.read_text(encoding="utf-8"))
        except FileNotFoundError:
            raise CalibrationFileError(f"{path}: calibration file not found") from None
        except OSError as exc:
            raise CalibrationFileError(f"{path}: cannot read ({exc.strerror})") from None
        except UnicodeDecodeError as exc:
            raise CalibrationFileError(
                f"{path}: not a JSON calibration (not UTF-8 at byte {exc.start})"
            ) from None
        except json.JSONDecodeError as exc:
            raise CalibrationFileError(f"{path}: cannot read a JSON calibration ({exc})") from None
        return cls.from_dict(data, str(path))
