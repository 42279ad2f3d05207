"""Rendering the wrist cameras with PyBullet so that images obey OpenCV's pinhole model exactly.

The OpenGL projection is built from K (principal point, aspect and the y flip included), so a
world point ``X`` appears at ``K [R|t] X`` in the rendered image, with OpenCV's pixel convention
(the centre of the top-left pixel is (0, 0)). Depth is returned linearised: metres along the
optical axis.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from pathlib import Path

import numpy as np

from ta40_task.vision.camera import PinholeCamera

# OpenCV camera axes (x right, y down, z forward) to OpenGL's (x right, y up, z backward).
_CV_TO_GL = np.diag([1.0, -1.0, -1.0, 1.0])


def gl_projection_from_K(camera: PinholeCamera, near_m: float, far_m: float) -> np.ndarray:
    """OpenGL projection matrix that reproduces a pinhole camera.

    Args:
        camera: Intrinsics and image size.
        near_m: Near clipping distance, metres.
        far_m: Far clipping distance, metres.

    Returns:
        The 4x4 projection matrix (row-major; OpenGL wants its transpose flattened).
    """
    W, H = camera.width_px, camera.height_px
    n, f = near_m, far_m
    # TinyRenderer samples pixel (i, j) at window coordinates (i, H - 1 - j): so NDC x maps to
    # 2 u / W - 1 and NDC y to 1 - 2 (v + 1) / H for OpenCV pixel coordinates (u, v). The image
    # test in tests/sim/test_cameras.py measures this.
    return np.array(
        [
            [2 * camera.fx / W, -2 * camera.skew / W, 1 - 2 * camera.cx / W, 0.0],
            [0.0, 2 * camera.fy / H, 2 * (camera.cy + 1.0) / H - 1, 0.0],
            [0.0, 0.0, -(f + n) / (f - n), -2 * f * n / (f - n)],
            [0.0, 0.0, -1.0, 0.0],
        ]
    )


def gl_view_from_pose(T_world_cam: np.ndarray) -> np.ndarray:
    """OpenGL view matrix (world to GL eye coordinates) for a camera pose in OpenCV axes.

    Args:
        T_world_cam: Pose of the camera in the world, OpenCV axes, shape (4, 4), metres.

    Returns:
        The 4x4 view matrix (row-major).
    """
    return _CV_TO_GL @ np.linalg.inv(T_world_cam)


def linearise_depth(depth_buffer: np.ndarray, near_m: float, far_m: float) -> np.ndarray:
    """Metres along the optical axis from an OpenGL depth buffer in [0, 1].

    Args:
        depth_buffer: Non-linear depth, shape (H, W).
        near_m: Near clipping distance used when rendering.
        far_m: Far clipping distance used when rendering.

    Returns:
        Depth, shape (H, W), float32, metres; ``far_m`` where nothing was hit.
    """
    z_ndc = 2.0 * depth_buffer.astype(np.float64) - 1.0
    depth = 2.0 * far_m * near_m / (far_m + near_m - z_ndc * (far_m - near_m))
    return depth.astype(np.float32)


@dataclasses.dataclass(frozen=True)
class CameraImage:
    """One rendered view.

    Attributes:
        rgb: Colour image, shape (H, W, 3), uint8.
        depth_m: Depth along the optical axis, shape (H, W), float32, metres.
        segmentation: PyBullet body id per pixel (-1 for none), shape (H, W), int32, or None when
            not requested.
    """

    rgb: np.ndarray
    depth_m: np.ndarray
    segmentation: np.ndarray | None


class TexturedPlane:
    """A textured rectangle drawn by exact perspective warping, composited over a render.

    TinyRenderer pays about 0.25 us for every pixel it shades, so a panel face filling the view
    costs ~70 ms an image. Warping the face texture with its homography costs ~2 ms, filters it
    (a mip level matched to the on-screen scale, then bilinear), and the plane's depth is exact.
    The face is composited wherever it is nearer than what the renderer drew.

    Args:
        texture: Face image, shape (H, W, 3), uint8 RGB; row 0 is the face's +y edge and column 0
            its -x edge, seen from the front (+z).
        size_m: Face width (along x) and height (along y), metres.
        T_world_face: Pose of the face centre, z out of the face, (4, 4), metres.
        shade: Brightness factor of the face (the renderer's ambient plus diffuse light).
        body_id: Segmentation id written on the face's pixels.
    """

    def __init__(
        self,
        texture: np.ndarray,
        size_m: tuple[float, float],
        T_world_face: np.ndarray,
        shade: float,
        body_id: int,
    ) -> None:
        self._set(size_m, T_world_face, body_id, _mip_levels(texture, float(shade)))

    @classmethod
    def from_png(
        cls,
        path: Path,
        size_m: tuple[float, float],
        T_world_face: np.ndarray,
        shade: float,
        body_id: int,
    ) -> TexturedPlane:
        """The plane of an image file (a PNG, say): decoded and filtered once per process and
        file version, so that every episode's world shares the same read-only levels.

        Raises:
            FileNotFoundError: If the file is missing or not an image.
        """
        st = Path(path).stat()
        plane = cls.__new__(cls)
        plane._set(
            size_m, T_world_face, body_id,
            _png_levels(str(path), st.st_mtime_ns, st.st_size, float(shade)),
        )  # fmt: skip
        return plane

    def _set(self, size_m, T_world_face, body_id, levels: tuple[np.ndarray, ...]) -> None:
        self.size_m = (float(size_m[0]), float(size_m[1]))
        self.T_world_face = np.asarray(T_world_face, dtype=float)
        self.body_id = int(body_id)
        self._levels = levels

    def composite(
        self,
        cam: PinholeCamera,
        T_world_cam: np.ndarray,
        rgb: np.ndarray,
        depth_m: np.ndarray,
        segmentation: np.ndarray | None,
    ) -> None:
        """Draw the face into a render, in place, where it is nearer than the render.

        Args:
            cam: Intrinsics of the render.
            T_world_cam: Camera pose, OpenCV axes, (4, 4), metres.
            rgb: The render, (H, W, 3) uint8, modified.
            depth_m: Its depth along the optical axis, (H, W) float32, modified.
            segmentation: Its body ids, (H, W) int32, modified; or None.
        """
        import cv2

        T_cam_face = np.linalg.inv(T_world_cam) @ self.T_world_face
        R, t = T_cam_face[:3, :3], T_cam_face[:3, 3]
        n = R[:, 2]
        if n @ t >= 0:  # seen from behind, or edge on
            return
        w, h = self.size_m
        # Mip level: the smallest texture still at least as dense as the screen at the face.
        screen_px_per_m = cam.fx * abs(n @ t) / (t @ t) ** 0.5 / max(t[2], 1e-6)
        level = 0
        while (
            level + 1 < len(self._levels)
            and self._levels[level + 1].shape[1] / w >= screen_px_per_m
        ):
            level += 1
        tex = self._levels[level]
        th, tw = tex.shape[:2]
        # Texture pixel (c, r) -> face (x, y, 1) -> image, as one homography.
        A = np.array([[w / tw, 0.0, -w / 2 + 0.5 * w / tw], [0.0, -h / th, h / 2 - 0.5 * h / th],
                      [0.0, 0.0, 1.0]])  # fmt: skip
        H = cam.K @ np.column_stack([R[:, 0], R[:, 1], t]) @ A
        window = _image_window(cam, R, t, w, h)
        if window is None:
            return
        x0, x1, y0, y1 = window
        H = np.array([[1.0, 0.0, -x0], [0.0, 1.0, -y0], [0.0, 0.0, 1.0]]) @ H
        # Replicated borders: pixels within half a texel of an edge keep the edge texel colour.
        warped = cv2.warpPerspective(
            tex, H, (x1 - x0, y1 - y0), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE
        )
        # Per-pixel ray hits on the face plane: depth and whether inside the rectangle. Python
        # float coefficients keep the per-pixel arithmetic in float32.
        ray_x, ray_y = _rays(cam.width_px, cam.height_px, cam.fx, cam.fy, cam.cx, cam.cy, cam.skew)
        ray_x, ray_y = ray_x[y0:y1, x0:x1], ray_y[y0:y1, x0:x1]
        rgb, depth_m = rgb[y0:y1, x0:x1], depth_m[y0:y1, x0:x1]
        (r00, r01, _), (r10, r11, _), (r20, r21, _) = R.tolist()
        n0, n1, n2 = n.tolist()
        t0, t1, t2 = t.tolist()
        denom = n0 * ray_x + n1 * ray_y + n2
        with np.errstate(divide="ignore", invalid="ignore"):  # rays parallel to the face
            z = np.divide(float(n @ t), denom)
            px, py, pz = z * ray_x - t0, z * ray_y - t1, z - t2
            fx_ = r00 * px + r10 * py + r20 * pz
            fy_ = r01 * px + r11 * py + r21 * pz
            visible = (z > 0) & (np.abs(fx_) <= w / 2) & (np.abs(fy_) <= h / 2) & (z < depth_m)
        np.copyto(rgb, warped, where=visible[..., None])
        np.copyto(depth_m, z, where=visible)
        if segmentation is not None:
            segmentation[y0:y1, x0:x1][visible] = self.body_id


def _image_window(
    cam: PinholeCamera, R: np.ndarray, t: np.ndarray, w: float, h: float
) -> tuple[int, int, int, int] | None:
    """The pixel box that holds a face's image: its corners clipped to the half-space in front
    of the camera, projected, and bounded (a pixel of margin each side).

    Args:
        cam: Intrinsics.
        R: Rotation of the face in the camera frame, (3, 3).
        t: Face centre in the camera frame, (3,), metres.
        w: Face width (along its x), metres.
        h: Face height (along its y), metres.

    Returns:
        ``(x0, x1, y0, y1)``, half-open pixel ranges within the image, or None if the face is
        out of view.
    """
    corners = [
        R @ (sx * w / 2, sy * h / 2, 0.0) + t for sx, sy in ((-1, -1), (1, -1), (1, 1), (-1, 1))
    ]
    z_min = 1e-3  # metres: nothing nearer is drawn (the renderer's near plane is farther)
    clipped = []
    for a, b in zip(corners, corners[1:] + corners[:1], strict=True):
        if a[2] >= z_min:
            clipped.append(a)
        if (a[2] >= z_min) != (b[2] >= z_min):
            clipped.append(a + (z_min - a[2]) / (b[2] - a[2]) * (b - a))
    if not clipped:
        return None
    p = np.array(clipped)
    u = cam.fx * p[:, 0] / p[:, 2] + cam.skew * p[:, 1] / p[:, 2] + cam.cx
    v = cam.fy * p[:, 1] / p[:, 2] + cam.cy
    x0, x1 = max(0, math.floor(u.min()) - 1), min(cam.width_px, math.ceil(u.max()) + 2)
    y0, y1 = max(0, math.floor(v.min()) - 1), min(cam.height_px, math.ceil(v.max()) + 2)
    if x0 >= x1 or y0 >= y1:
        return None
    return x0, x1, y0, y1


def _mip_levels(texture: np.ndarray, shade: float) -> tuple[np.ndarray, ...]:
    """The shaded texture and its halvings down to 128 px, each (h, w, 3) uint8, read-only."""
    import cv2

    levels = [np.ascontiguousarray(texture)]
    while min(levels[-1].shape[:2]) > 128:
        h, w = levels[-1].shape[:2]
        # Area averaging keeps each level's pixel centres where the homography puts them
        # (pyrDown would shift them by half a source pixel per level).
        levels.append(cv2.resize(levels[-1], (w // 2, h // 2), interpolation=cv2.INTER_AREA))
    out = tuple(np.clip(lv.astype(np.float32) * shade, 0, 255).astype(np.uint8) for lv in levels)
    for lv in out:
        lv.setflags(write=False)
    return out


@functools.lru_cache(maxsize=4)
def _png_levels(path: str, mtime_ns: int, size: int, shade: float) -> tuple[np.ndarray, ...]:
    """``_mip_levels`` of an image file; the modification time and size key the cache."""
    import cv2

    del mtime_ns, size  # cache keys only
    bgr = cv2.imread(path, cv2.IMREAD_COLOR)
    if bgr is None:
        raise FileNotFoundError(f"{path}: not a readable image")
    return _mip_levels(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB), shade)


@functools.lru_cache(maxsize=8)
def _rays(
    width: int, height: int, fx: float, fy: float, cx: float, cy: float, skew: float
) -> tuple[np.ndarray, np.ndarray]:
    """Normalised ray coordinates (x/z, y/z) of every pixel, each (H, W) float32, read-only."""
    u, v = np.meshgrid(np.arange(width, dtype=np.float32), np.arange(height, dtype=np.float32))
    ray_y = (v - cy) / fy
    ray_x = (u - cx - skew * ray_y) / fx
    ray_x.setflags(write=False)
    ray_y.setflags(write=False)
    return ray_x, ray_y
