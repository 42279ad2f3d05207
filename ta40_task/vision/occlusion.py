"""Something in front of the interface: what changed between two fixes beyond the camera's motion.

A silt plume or a fish drifting across the view hides the interface the tool is working on,
and the tool then goes in on fixes of a scene it cannot see whole. What the camera sees of an
interface's mouth (a receptacle or a bucket standing out of the face) changes between two fixes
only by the camera's motion, which the two estimates give: the mouth plane's homography from
one image to the next. Whatever else changed there moved in between.

The two frames are compared in grey over the interface's disc (its mouth plane, its outer
radius), the earlier warped onto the later by that homography, after a gain that keeps a global
change of light (a lamp failing, the lamps' fall-off as the camera nears) from counting. A pixel
has changed when it lies more than ``ViewChangeConfig.threshold_dn`` outside the range of the
warped earlier frame within ``tolerance_px`` of it: what lies off the mouth plane (a valve
bucket's paddle, 120 mm down) moves by parallax that the plane's homography does not take out.
The share of the disc's pixels that changed is the change. Measured on the reference site, fixes
0.6 s apart, on the way to the interface: with no fault at most 1 % at a hot stab and 10 % at a
valve (on an approach's first pairs, when the camera moves most); with a plume over the
interface 20 to 58 % at a hot stab and 15 to 47 % at a valve. Once the tool goes in, the tool
itself changes the view (11 % at a valve): the check is for the way in.

Lens distortion is left out: the rig's is small, and the cells it would shift are a pixel or
two, far below the threshold's blur.
"""

from __future__ import annotations

import dataclasses

import cv2
import numpy as np

from ta40_task.errors import TA40Error

__all__ = [
    "ViewChangeConfig",
    "ViewChangeError",
    "interface_change",
    "mouth_homography",
]


class ViewChangeError(TA40Error, ValueError):
    """Inputs of a view-change check are mis-shaped."""


@dataclasses.dataclass(frozen=True)
class ViewChangeConfig:
    """How a change in front of an interface is measured and judged.

    Attributes:
        threshold_dn: A pixel changed if it lies more than this outside the earlier frame's
            range around it (0-255 grey levels).
        tolerance_px: Half-width of that neighbourhood, pixels (parallax off the mouth plane,
            misregistration from the estimates).
        blur_px: Gaussian blur (sigma) before comparing, pixels: sub-pixel misregistration of
            fine texture must not count.
        occluded_share: A changed share of the disc above this is an occlusion.
        min_pixels: Fewer pixels of the disc in both views than this tell nothing.
        max_gap_s: Frames farther apart than this are not compared (the view may have changed
            for good reasons).
        gain_percentile: The global gain between the frames is the ratio of this percentile
            of the disc's grey levels (a bright part an occluder leaves).
    """

    threshold_dn: float = 40.0
    tolerance_px: int = 8
    blur_px: float = 1.5
    occluded_share: float = 0.15
    min_pixels: int = 2000
    max_gap_s: float = 1.5
    gain_percentile: float = 90.0

    def __post_init__(self) -> None:
        for name in ("threshold_dn", "blur_px", "max_gap_s"):
            if not getattr(self, name) > 0:
                raise ViewChangeError(f"{name} must be > 0, got {getattr(self, name)!r}")
        if not 0 < self.occluded_share < 1:
            raise ViewChangeError(f"occluded_share must be in (0, 1), got {self.occluded_share!r}")
        if isinstance(self.tolerance_px, bool) or not (
            isinstance(self.tolerance_px, int) and 0 <= self.tolerance_px <= 50
        ):
            raise ViewChangeError(f"tolerance_px must be an integer in [0, 50], got "
                                  f"{self.tolerance_px!r}")  # fmt: skip
        if not 0 < self.gain_percentile <= 100:
            raise ViewChangeError(
                f"gain_percentile must be in (0, 100], got {self.gain_percentile!r}"
            )


def mouth_homography(K: np.ndarray, T_cam_iface: np.ndarray) -> np.ndarray:
    """The homography from an interface's mouth plane to the image.

    Args:
        K: Camera intrinsics, (3, 3), pixels.
        T_cam_iface: The interface frame (mouth centre, z out of the panel) in the camera,
            (4, 4), metres.

    Returns:
        ``H``, (3, 3): pixel ``~ H @ (x, y, 1)`` for a point ``(x, y, 0)`` m of the mouth plane.
    """
    T = np.asarray(T_cam_iface, dtype=float)
    return np.asarray(K, dtype=float) @ np.column_stack([T[:3, 0], T[:3, 1], T[:3, 3]])


def _grey(image: np.ndarray, blur_px: float) -> np.ndarray:
    img = np.asarray(image)
    if img.ndim == 3:
        img = cv2.cvtColor(img, cv2.COLOR_RGB2GRAY)
    if img.ndim != 2:
        raise ViewChangeError(f"expected an (H, W) or (H, W, 3) image, got {img.shape}")
    return cv2.GaussianBlur(img.astype(np.float32), (0, 0), blur_px)


def interface_change(
    previous: np.ndarray,
    current: np.ndarray,
    K: np.ndarray,
    T_cam_iface_previous: np.ndarray,
    T_cam_iface_current: np.ndarray,
    radius_m: float,
    config: ViewChangeConfig | None = None,
) -> float | None:
    """The share of an interface's disc that changed between two frames beyond the camera's
    motion (see the module).

    Args:
        previous: The earlier frame, (H, W, 3) RGB or (H, W) grey, uint8.
        current: The later frame, same shape.
        K: The camera's intrinsics, (3, 3), pixels.
        T_cam_iface_previous: The interface in the camera at the earlier frame, (4, 4), metres
            (from the estimate then).
        T_cam_iface_current: The same at the later frame.
        radius_m: The disc's radius on the mouth plane, metres.
        config: Thresholds (default ``ViewChangeConfig()``).

    Returns:
        The changed share in [0, 1], or None if too little of the disc is in both views.

    Raises:
        ViewChangeError: If the frames differ in shape or are not images.
    """
    cfg = config or ViewChangeConfig()
    if np.shape(previous) != np.shape(current):
        raise ViewChangeError(
            f"frames differ in shape: {np.shape(previous)} and {np.shape(current)}"
        )
    a, b = _grey(previous, cfg.blur_px), _grey(current, cfg.blur_px)
    h, w = b.shape
    T_cur = np.asarray(T_cam_iface_current, dtype=float)
    if T_cur[2, 3] <= 0 or np.asarray(T_cam_iface_previous)[2, 3] <= 0:
        return None  # behind the camera
    H_ab = mouth_homography(K, T_cur) @ np.linalg.inv(mouth_homography(K, T_cam_iface_previous))
    warped = cv2.warpPerspective(a, H_ab, (w, h), flags=cv2.INTER_LINEAR)
    seen = cv2.warpPerspective(np.ones_like(a), H_ab, (w, h), flags=cv2.INTER_NEAREST) > 0
    disc = np.zeros((h, w), np.uint8)
    uv = mouth_homography(K, T_cur) @ np.array([0.0, 0.0, 1.0])
    r_px = radius_m * float(np.asarray(K)[0, 0]) / T_cur[2, 3]
    if not np.all(np.isfinite(uv)) or abs(uv[2]) < 1e-9:
        return None
    centre = (round(float(uv[0] / uv[2])), round(float(uv[1] / uv[2])))
    if abs(centre[0]) > 10 * w or abs(centre[1]) > 10 * h:
        return None
    cv2.circle(disc, centre, round(float(min(r_px, 10 * max(w, h)))), 1, -1)
    mask = seen & (disc > 0)
    if int(mask.sum()) < cfg.min_pixels:
        return None
    pa = float(np.percentile(warped[mask], cfg.gain_percentile))
    pb = float(np.percentile(b[mask], cfg.gain_percentile))
    gain = pb / pa if pa > 1.0 else 1.0
    warped *= gain
    if cfg.tolerance_px > 0:
        k = np.ones((2 * cfg.tolerance_px + 1,) * 2, np.uint8)
        hi, lo = cv2.dilate(warped, k), cv2.erode(warped, k)
    else:
        hi = lo = warped
    changed = (b[mask] > hi[mask] + cfg.threshold_dn) | (b[mask] < lo[mask] - cfg.threshold_dn)
    return float(changed.mean())
