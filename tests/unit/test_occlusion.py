"""The occlusion check: what changed in front of an interface beyond the camera's motion."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from ta40_task.vision.occlusion import (
    ViewChangeConfig,
    ViewChangeError,
    interface_change,
    mouth_homography,
)

K = np.array([[600.0, 0.0, 319.5], [0.0, 600.0, 239.5], [0.0, 0.0, 1.0]])
RADIUS_M = 0.1
TEX_PX_PER_M = 2000.0  # the mouth-plane texture: 0.4 m square at 0.5 mm a pixel


@pytest.fixture(scope="module")
def texture() -> np.ndarray:
    rng = np.random.default_rng(3)
    tex = cv2.resize(rng.uniform(40, 220, (25, 25)).astype(np.float32), (800, 800),
                     interpolation=cv2.INTER_CUBIC)  # fmt: skip
    return np.clip(tex, 0, 255).astype(np.uint8)


def _T(x_m: float, z_m: float, yaw_deg: float = 0.0) -> np.ndarray:
    """The interface in the camera: ``z_m`` ahead, ``x_m`` aside, turned about the axis."""
    c, s = np.cos(np.radians(yaw_deg)), np.sin(np.radians(yaw_deg))
    T = np.eye(4)
    T[:3, :3] = [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]
    T[:3, 3] = [x_m, 0.0, z_m]
    return T


def _view(texture: np.ndarray, T_cam_iface: np.ndarray) -> np.ndarray:
    # Texture pixel (u, v) is the mouth-plane point ((u - 400) / k, (v - 400) / k).
    A = np.array([[1 / TEX_PX_PER_M, 0, -400 / TEX_PX_PER_M],
                  [0, 1 / TEX_PX_PER_M, -400 / TEX_PX_PER_M], [0, 0, 1.0]])  # fmt: skip
    H = mouth_homography(K, T_cam_iface) @ A
    return cv2.warpPerspective(texture, H, (640, 480), flags=cv2.INTER_LINEAR)


def test_the_cameras_motion_alone_changes_nothing(texture):
    for T0, T1 in ((_T(0.0, 0.6), _T(0.01, 0.55)), (_T(0.02, 0.4), _T(0.0, 0.38, 4.0)),
                   (_T(0.0, 0.3), _T(-0.005, 0.29, -2.0))):  # fmt: skip
        share = interface_change(_view(texture, T0), _view(texture, T1), K, T0, T1, RADIUS_M)
        assert share is not None and share < 0.03, share


def test_a_blob_in_front_of_the_interface_is_a_change_of_its_share(texture):
    T0, T1 = _T(0.0, 0.5), _T(0.01, 0.47)
    before, after = _view(texture, T0), _view(texture, T1)
    blob = after.copy()
    cv2.circle(blob, (330, 250), 70, 20, -1)  # a dark disc over part of the interface
    share = interface_change(before, blob, K, T0, T1, RADIUS_M)
    # The disc of the interface is 600 * 0.1 / 0.47 = 128 px in radius: 70 px is 30 % of it
    # (a little less: where the texture under it is as dark, it does not count).
    assert 0.2 < share < 0.31
    assert share > ViewChangeConfig().occluded_share


def test_a_global_change_of_light_is_not_an_occlusion(texture):
    T0, T1 = _T(0.0, 0.5), _T(0.0, 0.48)
    dimmer = (0.55 * _view(texture, T1)).astype(np.uint8)  # half the lamps gone
    assert interface_change(_view(texture, T0), dimmer, K, T0, T1, RADIUS_M) < 0.03


def test_an_interface_out_of_view_or_behind_tells_nothing(texture):
    T0 = _T(0.0, 0.5)
    img = _view(texture, T0)
    assert interface_change(img, img, K, T0, _T(2.0, 0.5), RADIUS_M) is None  # far aside
    assert interface_change(img, img, K, T0, _T(0.0, -0.5), RADIUS_M) is None  # behind
    with pytest.raises(ViewChangeError, match="differ in shape"):
        interface_change(img, img[:100], K, T0, T0, RADIUS_M)
    with pytest.raises(ViewChangeError, match="occluded_share"):
        ViewChangeConfig(occluded_share=1.5)


def test_what_lies_off_the_mouth_plane_may_move_by_parallax(texture):
    """A bucket's paddle sits behind the mouth plane: seen from another place it shifts against
    the plane's homography. Within the tolerance that is no change; beyond it, it is."""
    blocks = np.kron(np.random.default_rng(5).choice([40, 220], (50, 50)), np.ones((16, 16)))
    sharp = blocks.astype(np.uint8)  # hard edges: a shift shows
    T0, T1 = _T(0.0, 0.5), _T(0.01, 0.49)
    before, after = _view(sharp, T0), _view(sharp, T1)
    shifted = np.roll(after, 5, axis=1)  # everything 5 px off where the plane puts it
    assert interface_change(before, shifted, K, T0, T1, RADIUS_M) < 0.03
    strict = ViewChangeConfig(tolerance_px=0)
    assert interface_change(before, shifted, K, T0, T1, RADIUS_M, strict) > 0.2
