"""Wrist camera rendering obeys OpenCV's pinhole model; the panel texture maps without mirroring."""

from __future__ import annotations

import os

import cv2
import numpy as np
import pytest

from ta40_task.config import load_env
from ta40_task.kinematics.se3 import translate
from ta40_task.panel.interfaces import Box, Cyl, HotStabSpec, ValveClass4Spec
from ta40_task.panel.texture import make_panel_texture
from ta40_task.sim.bullet import BulletClient
from ta40_task.sim.cameras import gl_projection_from_K, gl_view_from_pose
from ta40_task.sim.world import SubseaWorld
from ta40_task.vision.camera import APPENDIX_B_LEFT, APPENDIX_B_RIGHT

ENV = load_env("subsea_panel")
FLIP = np.diag([1.0, -1.0, -1.0, 1.0])  # camera looking at the panel face: z into it


@pytest.fixture(scope="module")
def world():
    w = SubseaWorld(ENV, seed=0)
    try:
        yield w
    finally:
        w.close()


def test_rig_uses_the_appendix_b_intrinsics(world):
    np.testing.assert_allclose(world.rig.left.K, APPENDIX_B_LEFT.K)
    np.testing.assert_allclose(world.rig.right.K, APPENDIX_B_RIGHT.K)
    np.testing.assert_allclose(world.rig.T_left_right[:3, 3], (0.05, 0.0, 0.0))
    frame = world.capture_stereo(water=False)
    assert frame.left.rgb.shape == (480, 640, 3) and frame.left.rgb.dtype == np.uint8
    assert frame.left.depth_m.shape == (480, 640) and frame.left.depth_m.dtype == np.float32


@pytest.mark.parametrize("side", ["left", "right"])
def test_markers_project_with_K_to_half_a_pixel(world, side):
    rng = np.random.default_rng(4)
    T_world_left, T_world_right = world.true_T_world_cameras()
    T_world_cam = T_world_left if side == "left" else T_world_right
    cam = world.rig.left if side == "left" else world.rig.right
    markers = {}
    # Discs facing the camera on a jittered grid above the tool: many-sided, so that the
    # renderer's whole-pixel vertex snapping averages out of their centroids.
    for k in range(32):
        z = rng.uniform(0.35, 0.6)
        u = 80 + (k % 8) * 68 + rng.uniform(-15, 15)
        v = 70 + (k // 8) * 65 + rng.uniform(-15, 15)
        p_cam = z * np.linalg.inv(cam.K) @ np.array([u, v, 1.0])
        T_world_marker = T_world_cam @ translate(*p_cam)
        (body,) = world.client.create_static_body(
            [Cyl(np.eye(4), 0.006, 0.001, (1.0, 1.0, 1.0, 1.0))], T_world_marker
        )
        markers[body] = p_cam
    try:
        img = world.render_view(cam, T_world_cam, water=False, seg=True)
        errors = []
        for body, p_cam in markers.items():
            vv, uu = np.nonzero(img.segmentation == body)
            assert uu.size > 20
            errors.append(
                np.hypot(uu.mean() - cam.project(p_cam)[0], vv.mean() - cam.project(p_cam)[1])
            )
            assert np.abs(img.depth_m[vv, uu] - p_cam[2]).max() < 3e-3
        assert max(errors) <= 0.5, errors
    finally:
        for body in markers:
            world.client.remove_body(body)


@pytest.mark.parametrize("z", [0.3, 0.5, 0.7])  # in front of the panel
def test_depth_is_metres_along_the_optical_axis(world, z):
    T_world_left, _ = world.true_T_world_cameras()
    plate = Box(np.eye(4), (0.05, 0.05, 0.001), (1.0, 1.0, 1.0, 1.0))
    # Tilted plate: depth must vary with the pixel as the plane's z, not as the range.
    tilt = np.eye(4)
    tilt[:3, :3] = [[np.cos(0.4), 0, np.sin(0.4)], [0, 1, 0], [-np.sin(0.4), 0, np.cos(0.4)]]
    T_cam_plate = translate(0.0, -0.1, z + 0.001) @ tilt
    (body,) = world.client.create_static_body([plate], T_world_left @ T_cam_plate)
    try:
        img = world.render_view(world.rig.left, T_world_left, water=False, seg=True)
        mask = (img.segmentation == body).astype(np.uint8)
        vv, uu = np.nonzero(cv2.erode(mask, np.ones((5, 5), np.uint8)))  # not the plate's sides
        rays = np.linalg.inv(world.rig.left.K) @ np.stack([uu, vv, np.ones_like(uu)])
        n = T_cam_plate[:3, 2]
        p0 = T_cam_plate[:3, 3] - 0.001 * n  # the face towards the camera
        expected = (n @ p0) / (n @ rays)
        assert uu.size > 200
        assert np.abs(img.depth_m[vv, uu] - expected).max() < 2e-4 * max(1.0, z)
    finally:
        world.client.remove_body(body)


def test_panel_texture_is_mapped_without_stretch_or_mirror(world):
    """Render the panel square on, warp the texture by the homography of its corners, compare."""
    cam = world.rig.left
    T_world_cam = world.T_world_panel @ translate(0.0, 0.0, 1.3) @ FLIP
    img = world.render_view(cam, T_world_cam, water=False, seg=True)
    w, h = ENV.site.panel.size_m
    corners_panel = np.array([[-w / 2, h / 2, 0, 1], [w / 2, h / 2, 0, 1], [w / 2, -h / 2, 0, 1],
                              [-w / 2, -h / 2, 0, 1.0]])  # fmt: skip
    p_cam = (np.linalg.inv(T_world_cam) @ world.T_world_panel @ corners_panel.T).T[:, :3]
    uv = cam.project(p_cam).astype(np.float32)
    tex = make_panel_texture(world.texture_spec)
    H_px, W_px = tex.shape[:2]
    src = np.array([[0, 0], [W_px, 0], [W_px, H_px], [0, H_px]], np.float32) - 0.5
    gray = cv2.cvtColor(img.rgb, cv2.COLOR_RGB2GRAY).astype(np.float32)
    face = img.segmentation == world.panel_body
    face &= cv2.erode(face.astype(np.uint8), np.ones((5, 5), np.uint8)).astype(bool)

    def corr(texture: np.ndarray) -> float:
        warped = cv2.warpPerspective(
            cv2.cvtColor(texture, cv2.COLOR_RGB2GRAY), cv2.getPerspectiveTransform(src, uv),
            (cam.width_px, cam.height_px), flags=cv2.INTER_AREA,
        ).astype(np.float32)  # fmt: skip
        a, b = gray[face] - gray[face].mean(), warped[face] - warped[face].mean()
        return float(a @ b / np.sqrt((a @ a) * (b @ b)))

    assert face.sum() > 50_000
    assert corr(tex) > 0.8
    assert corr(tex[:, ::-1]) < 0.3  # mirrored left-right
    assert corr(tex[::-1]) < 0.3  # mirrored top-bottom


def test_sift_finds_500_features_at_1m_in_the_sites_water(world):
    T_world_cam = world.T_world_panel @ translate(0.0, 0.05, 1.0) @ FLIP
    img = world.render_view(world.rig.left, T_world_cam, water=True)
    keypoints = cv2.SIFT_create().detect(cv2.cvtColor(img.rgb, cv2.COLOR_RGB2GRAY), None)
    assert len(keypoints) >= 500


def test_segmentation_and_depth_of_a_stereo_frame(world):
    frame = world.capture_stereo(water=False, segmentation=True)
    ids = set(np.unique(frame.left.segmentation).tolist())
    assert world.panel_body in ids
    panel = frame.left.segmentation == world.panel_body
    d = frame.left.depth_m[panel]
    survey = ENV.cameras.survey_distance_m
    assert 0.7 * survey < np.median(d) < 1.3 * survey


@pytest.mark.parametrize(
    "spec, solids, mesh",
    [
        (HotStabSpec(), HotStabSpec.receptacle_solids, HotStabSpec.receptacle_mesh),
        (ValveClass4Spec(), ValveClass4Spec.bucket_solids, ValveClass4Spec.bucket_mesh),
    ],
)
@pytest.mark.parametrize("xyz", [(0.0, 0.02, 0.35), (0.01, 0.02, 0.12), (0.005, 0.0, 0.06),
                                 (0.08, 0.03, 0.30)])  # fmt: skip
def test_interface_meshes_draw_exactly_what_their_solids_draw(spec, solids, mesh, xyz):
    # The mesh is a faster drawing of the same surfaces: not one pixel may change.
    cam = APPENDIX_B_LEFT
    T_cam = translate(*xyz) @ FLIP
    proj = gl_projection_from_K(cam, 0.05, 20.0)
    images = []
    for with_mesh in (False, True):
        with BulletClient() as c:
            c.create_static_body(solids(spec), np.eye(4), mesh(spec) if with_mesh else None)
            rgb, depth, _ = c.render(gl_view_from_pose(T_cam), proj, cam.width_px, cam.height_px)
            images.append((rgb, depth))
    (rgb_solids, depth_solids), (rgb_mesh, depth_mesh) = images
    assert (rgb_solids != rgb_solids[0, 0]).any(2).mean() > 0.05  # the interface is in view
    np.testing.assert_array_equal(rgb_mesh, rgb_solids)
    np.testing.assert_allclose(depth_mesh, depth_solids, atol=1e-5)  # GL depth buffer units


def test_plane_composite_in_its_window_equals_the_whole_frame(monkeypatch):
    # The composite works only in the box the face projects into: it must miss no pixel,
    # also when the face reaches behind the camera (the sea floor under the vehicle).
    from ta40_task.sim import cameras

    cam = APPENDIX_B_LEFT
    rng = np.random.default_rng(8)
    texture = rng.integers(0, 255, (64, 96, 3), dtype=np.uint8)
    plane = cameras.TexturedPlane(texture, (1.2, 0.8), np.eye(4), shade=1.0, body_id=3)
    whole = (0, cam.width_px, 0, cam.height_px)
    seen = 0
    for _ in range(40):
        rpy = rng.uniform(-1.2, 1.2, 3)
        T_world_cam = translate(*rng.uniform([-1.0, -1.0, 0.05], [1.0, 1.0, 2.0])) @ FLIP
        T_world_cam[:3, :3] = T_world_cam[:3, :3] @ cv2.Rodrigues(rpy)[0]
        out = []
        for window in (cameras._image_window, lambda *a: whole):
            monkeypatch.setattr(cameras, "_image_window", window)
            rgb = np.zeros((cam.height_px, cam.width_px, 3), np.uint8)
            depth = np.full((cam.height_px, cam.width_px), np.inf, np.float32)
            seg = np.full((cam.height_px, cam.width_px), -1, np.int32)
            plane.composite(cam, T_world_cam, rgb, depth, seg)
            out.append((rgb, depth, seg))
        (rgb_w, depth_w, seg_w), (rgb_f, depth_f, seg_f) = out
        np.testing.assert_array_equal(seg_w, seg_f)
        np.testing.assert_array_equal(rgb_w[seg_f >= 0], rgb_f[seg_f >= 0])
        np.testing.assert_array_equal(depth_w, depth_f)
        seen += bool((seg_f >= 0).any())
    assert seen >= 10  # the poses put the face in view often enough to test something


def test_plane_from_png_is_decoded_once_per_file_version(tmp_path):
    from ta40_task.sim import cameras

    rng = np.random.default_rng(9)
    texture = rng.integers(0, 255, (300, 400, 3), dtype=np.uint8)
    path = tmp_path / "face.png"
    cv2.imwrite(str(path), cv2.cvtColor(texture, cv2.COLOR_RGB2BGR))
    args = ((0.4, 0.3), np.eye(4), 1.1, 7)
    a = cameras.TexturedPlane.from_png(path, *args)
    direct = cameras.TexturedPlane(texture, *args)
    assert len(a._levels) == len(direct._levels) == 3  # 300, 150 and 75 px tall
    for x, y in zip(a._levels, direct._levels, strict=True):
        np.testing.assert_array_equal(x, y)
        assert not x.flags.writeable  # shared between worlds: nobody may change it
    assert cameras.TexturedPlane.from_png(path, *args)._levels is a._levels
    cv2.imwrite(str(path), cv2.cvtColor(255 - texture, cv2.COLOR_RGB2BGR))
    os.utime(path, ns=(path.stat().st_atime_ns, path.stat().st_mtime_ns + 10**9))
    b = cameras.TexturedPlane.from_png(path, *args)
    np.testing.assert_array_equal(
        b._levels[0], cameras.TexturedPlane(255 - texture, *args)._levels[0]
    )
    with pytest.raises(FileNotFoundError, match="not a readable image"):
        (tmp_path / "junk.png").write_text("no image")
        cameras.TexturedPlane.from_png(tmp_path / "junk.png", *args)
