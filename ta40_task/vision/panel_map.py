"""The panel map: SIFT features of the panel's CAD (face texture and geometry) with 3-D positions.

Built offline from the CAD, never from renders of the episode being localised: the face texture
is resampled at the scales the cameras will see it at, SIFT runs on each, and every keypoint gets
its position on the face, ``(x, y, 0)`` in the panel frame. Keypoints near interfaces that stand
out of the face are dropped, since the interfaces hide or distort what is behind them.

Panel frame: origin at the face centre, x to the right and y up seen from the front, z out of
the face. Texture convention: row 0 is the top edge (+y), column 0 the left edge (-x).
"""

from __future__ import annotations

import dataclasses
import hashlib
from pathlib import Path

import cv2
import numpy as np

from ta40_task.fileio import write_atomic
from ta40_task.vision.features import FeatureParams, check_image, detect

MAP_VERSION = 2
"""Bump when the map building changes, so cached maps are rebuilt."""


@dataclasses.dataclass(frozen=True)
class PanelMapSpec:
    """How to build a panel map.

    Attributes:
        size_m: Face width and height, metres.
        scales_px_per_mm: Texture resampling scales (about f / distance for the working range).
        exclusions: Discs ``(x_m, y_m, radius_m)`` on the face where no features are kept.
        features: SIFT settings (``max_features`` applies per scale, 0 = all).
    """

    size_m: tuple[float, float]
    scales_px_per_mm: tuple[float, ...] = (0.45, 0.62, 0.85, 1.2, 1.7)
    exclusions: tuple[tuple[float, float, float], ...] = ()
    features: FeatureParams = dataclasses.field(
        default_factory=lambda: FeatureParams(max_features=0)
    )


@dataclasses.dataclass(frozen=True)
class PanelMap:
    """Map features.

    Attributes:
        points_panel: 3-D positions on the face, (M, 3), metres, panel frame.
        descriptors: Their descriptors, (M, 128) float32.
        scale_px_per_mm: The texture scale each feature was found at, (M,).
        key: Hash of the texture and spec it was built from.
    """

    points_panel: np.ndarray
    descriptors: np.ndarray
    scale_px_per_mm: np.ndarray
    key: str

    def __len__(self) -> int:
        return int(self.points_panel.shape[0])


def _key(texture: np.ndarray, spec: PanelMapSpec) -> str:
    h = hashlib.sha256()
    h.update(np.ascontiguousarray(texture).tobytes())
    h.update(repr((texture.shape, spec, MAP_VERSION)).encode())
    return h.hexdigest()[:24]


def build_panel_map(texture: np.ndarray, spec: PanelMapSpec) -> PanelMap:
    """Build the map from the face texture.

    Args:
        texture: Face image, (H, W, 3) uint8 RGB (see the module's texture convention).
        spec: Build settings.

    Returns:
        The map.
    """
    tex = check_image(texture, "texture")
    H, W = tex.shape[:2]
    w_m, h_m = spec.size_m
    points, descs, scales = [], [], []
    for s in spec.scales_px_per_mm:
        width = max(16, round(w_m * 1000 * s))
        height = max(16, round(h_m * 1000 * s))
        img = cv2.resize(tex, (width, height), interpolation=cv2.INTER_AREA)
        feats = detect(img, spec.features)
        if not len(feats):
            continue
        # Pixel centres map to the face: x = (u + 0.5) / width * w - w / 2, y likewise, flipped.
        x = (feats.uv_px[:, 0] + 0.5) / width * w_m - w_m / 2
        y = h_m / 2 - (feats.uv_px[:, 1] + 0.5) / height * h_m
        keep = np.ones(len(feats), dtype=bool)
        for cx, cy, r in spec.exclusions:
            keep &= np.hypot(x - cx, y - cy) > r
        points.append(np.column_stack([x, y, np.zeros_like(x)])[keep])
        descs.append(feats.descriptors[keep])
        scales.append(np.full(int(keep.sum()), s))
    del H, W
    return PanelMap(
        points_panel=np.concatenate(points) if points else np.zeros((0, 3)),
        descriptors=np.concatenate(descs) if descs else np.zeros((0, 128), np.float32),
        scale_px_per_mm=np.concatenate(scales) if scales else np.zeros(0),
        key=_key(tex, spec),
    )


def load_or_build_panel_map(texture: np.ndarray, spec: PanelMapSpec, cache_dir: Path) -> PanelMap:
    """The map from the on-disk cache, built (and cached atomically) if the panel changed.

    Args:
        texture: Face image, (H, W, 3) uint8 RGB.
        spec: Build settings.
        cache_dir: Cache folder.

    Returns:
        The map.
    """
    key = _key(check_image(texture, "texture"), spec)
    path = Path(cache_dir) / f"panel_map_{key}.npz"
    if path.is_file():
        with np.load(path) as z:
            return PanelMap(z["points"], z["descriptors"], z["scales"], key)
    m = build_panel_map(texture, spec)
    write_atomic(path, lambda p: np.savez(
        p, points=m.points_panel, descriptors=m.descriptors, scales=m.scale_px_per_mm
    ))  # fmt: skip
    return m
