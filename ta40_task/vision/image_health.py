"""Cheap health checks on camera frames: is the image black, is it frozen, how bright, how much
contrast.

These are what a controller can know of a camera fault from the images alone: a lamp or power
failure gives black frames; a stuck camera repeats a frame exactly, while a live one's read noise
changes every frame even when nothing moves; a lamp failure or a plume in front of the lens
lowers the level or the contrast against what the same view gave before.

All tests run on a grey thumbnail (area-averaged by ``ImageHealthConfig.downsample``), so a
640 x 480 frame costs well under a millisecond. Pure NumPy and OpenCV: the same code runs on real
frames.
"""

from __future__ import annotations

import dataclasses
import math

import cv2
import numpy as np

from ta40_task.errors import TA40Error


class ImageHealthError(TA40Error, ValueError):
    """An image or threshold given to the health checks is invalid; the message names it."""


@dataclasses.dataclass(frozen=True)
class ImageHealthConfig:
    """Thresholds of ``image_health``, 8-bit grey levels (DN) on the thumbnail.

    Attributes:
        downsample: Thumbnail factor: the grey image is area-averaged over blocks of this many
            pixels a side, >= 1.
        black_level: A frame is black when its mean level is below this ...
        black_contrast: ... and its contrast (std of the thumbnail) is below this. A dark scene
            still has structure; a dead camera or a dark lamp-less void has none.
        frozen_change: A frame is frozen when its mean absolute change from the previous frame's
            thumbnail is at or below this. A live camera's read noise alone (2 DN per pixel)
            changes an 8 x 8 thumbnail by about 0.3 DN; a repeated frame changes it by 0.
        low_contrast: Contrast below which the frame is flagged ``low_contrast`` (a plume or a
            silt cloud filling the view, very turbid water, or a lamp failure far from the
            target).
    """

    downsample: int = 8
    black_level: float = 8.0
    black_contrast: float = 3.0
    frozen_change: float = 0.05
    low_contrast: float = 8.0

    def __post_init__(self) -> None:
        if isinstance(self.downsample, bool) or not isinstance(self.downsample, int):
            raise ImageHealthError(f"downsample: expected an integer, got {self.downsample!r}")
        if self.downsample < 1:
            raise ImageHealthError(f"downsample: expected >= 1, got {self.downsample}")
        for name in ("black_level", "black_contrast", "frozen_change", "low_contrast"):
            v = getattr(self, name)
            if not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
                raise ImageHealthError(f"{name}: expected a finite number >= 0, got {v!r}")


@dataclasses.dataclass(frozen=True)
class ImageHealth:
    """What the health checks found in one frame.

    Attributes:
        mean_level: Mean grey level, DN (0..255).
        contrast: Standard deviation of the grey thumbnail, DN.
        change: Mean absolute difference from the previous frame's thumbnail, DN; NaN without a
            previous frame.
        black: The frame is black (no signal).
        frozen: The frame repeats the previous one (never for a black frame, nor without a
            previous frame).
        low_contrast: The contrast is below ``ImageHealthConfig.low_contrast``.
    """

    mean_level: float
    contrast: float
    change: float
    black: bool
    frozen: bool
    low_contrast: bool

    @property
    def usable(self) -> bool:
        """Neither black nor frozen (worth feature matching)."""
        return not (self.black or self.frozen)


def grey_thumbnail(image: np.ndarray, downsample: int = 8) -> np.ndarray:
    """The image in grey, area-averaged over ``downsample`` x ``downsample`` blocks.

    Args:
        image: RGB (H, W, 3) or grey (H, W) image, uint8 (or any real dtype in DN).
        downsample: Block size, pixels, >= 1.

    Returns:
        Thumbnail, shape (ceil(H / downsample), ceil(W / downsample)), float32, DN.

    Raises:
        ImageHealthError: If the image is not (H, W) or (H, W, 3), or is empty.
    """
    arr = np.asarray(image)
    if arr.ndim not in (2, 3) or (arr.ndim == 3 and arr.shape[2] != 3) or arr.size == 0:
        raise ImageHealthError(f"image: expected shape (H, W) or (H, W, 3), got {arr.shape}")
    grey = arr.astype(np.float32)
    if grey.ndim == 3:
        grey = cv2.cvtColor(grey, cv2.COLOR_RGB2GRAY)
    if downsample == 1:
        return grey
    h, w = grey.shape
    size = (max(1, math.ceil(w / downsample)), max(1, math.ceil(h / downsample)))
    return cv2.resize(grey, size, interpolation=cv2.INTER_AREA)


def image_health(
    image: np.ndarray,
    previous: np.ndarray | None = None,
    config: ImageHealthConfig | None = None,
) -> ImageHealth:
    """Check one camera frame.

    Frozen detection is only meaningful while the view should change: with the arm and the
    vehicle still, a noiseless camera also repeats its frame. Compare ``mean_level`` and
    ``contrast`` against earlier frames of the same view to notice a lamp failure or an
    occlusion; a single frame cannot tell a dim scene from a dimmed one.

    Args:
        image: The frame, RGB (H, W, 3) or grey (H, W), DN.
        previous: The camera's previous frame, same shape, or None.
        config: Thresholds (default ``ImageHealthConfig()``).

    Returns:
        The frame's health.

    Raises:
        ImageHealthError: If an image is mis-shaped or the two differ in shape.
    """
    cfg = config or ImageHealthConfig()
    thumb = grey_thumbnail(image, cfg.downsample)
    mean = float(thumb.mean())
    contrast = float(thumb.std())
    black = mean < cfg.black_level and contrast < cfg.black_contrast
    change = math.nan
    frozen = False
    if previous is not None:
        if np.shape(previous) != np.shape(image):
            raise ImageHealthError(
                f"previous: expected the shape of image {np.shape(image)}, got {np.shape(previous)}"
            )
        prev = grey_thumbnail(previous, cfg.downsample)
        change = float(np.abs(thumb - prev).mean())
        frozen = not black and change <= cfg.frozen_change
    return ImageHealth(
        mean_level=mean,
        contrast=contrast,
        change=change,
        black=black,
        frozen=frozen,
        low_contrast=contrast < cfg.low_contrast,
    )
