"""Pinhole camera and stereo-rig models (OpenCV conventions).

Camera frame: x right, y down, z forward (the optical axis). Pixel (u, v): u to the right, v down,
with the centre of the top-left pixel at (0, 0), as in OpenCV.
"""

from __future__ import annotations

import dataclasses
import math
import numbers

import numpy as np

from ta40_task.errors import TA40Error


class CameraModelError(TA40Error, ValueError):
    """A camera parameter is missing, mis-shaped or not physical."""


@dataclasses.dataclass(frozen=True)
class PinholeCamera:
    """An ideal pinhole camera.

    Attributes:
        fx: Focal length along u, pixels.
        fy: Focal length along v, pixels.
        cx: Principal point u, pixels.
        cy: Principal point v, pixels.
        width_px: Image width.
        height_px: Image height.
        skew: ``K[0, 1]``, pixels.
    """

    fx: float
    fy: float
    cx: float
    cy: float
    width_px: int = 640
    height_px: int = 480
    skew: float = 0.0

    def __post_init__(self) -> None:
        for name in ("fx", "fy"):
            value = getattr(self, name)
            # 1e6 px is a 1000 mm lens on a 1 um pixel: anything beyond is a broken file.
            if not (isinstance(value, numbers.Real) and 0 < value <= 1e6):
                raise CameraModelError(
                    f"{name}: expected a positive focal length in pixels (at most 1e6), "
                    f"got {value!r}"
                )
        for name in ("width_px", "height_px"):
            value = getattr(self, name)
            if not (isinstance(value, numbers.Real) and value == int(value) and 0 < value <= 16384):
                raise CameraModelError(f"{name}: expected a positive integer (at most 16384), "
                                       f"got {value!r}")  # fmt: skip
        if not (isinstance(self.skew, numbers.Real) and math.isfinite(self.skew)):
            raise CameraModelError(f"skew: expected a finite number, got {self.skew!r}")
        if not (0 <= self.cx <= self.width_px and 0 <= self.cy <= self.height_px):
            raise CameraModelError("cx/cy: expected the principal point inside the image")

    @property
    def K(self) -> np.ndarray:
        """Intrinsic matrix, shape (3, 3), pixels."""
        return np.array([[self.fx, self.skew, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @classmethod
    def from_K(cls, K: np.ndarray, width_px: int = 640, height_px: int = 480) -> PinholeCamera:
        """Build from an intrinsic matrix of shape (3, 3)."""
        K = np.asarray(K, dtype=float)
        if K.shape != (3, 3) or not np.allclose(K[2], (0, 0, 1)) or K[1, 0] != 0:
            raise CameraModelError(
                "K: expected an upper-triangular (3, 3) matrix with K[2] = 0 0 1"
            )
        return cls(K[0, 0], K[1, 1], K[0, 2], K[1, 2], width_px, height_px, K[0, 1])

    def project(self, p_cam: np.ndarray) -> np.ndarray:
        """Project points given in the camera frame.

        Args:
            p_cam: Points, shape (..., 3), metres, camera frame (z > 0 in front).

        Returns:
            Pixel coordinates ``(u, v)``, shape (..., 2).
        """
        p = np.asarray(p_cam, dtype=float)
        x = p[..., 0] / p[..., 2]
        y = p[..., 1] / p[..., 2]
        return np.stack([self.fx * x + self.skew * y + self.cx, self.fy * y + self.cy], axis=-1)


# The dissertation's Appendix B calibration, used as the simulation's true intrinsics.
APPENDIX_B_LEFT = PinholeCamera(fx=622.72, fy=622.73, cx=319.65, cy=240.02)
APPENDIX_B_RIGHT = PinholeCamera(fx=622.00, fy=621.91, cx=319.85, cy=239.64)
