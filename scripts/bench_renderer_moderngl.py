"""A renderer candidate on our scene: moderngl on Mesa's software rasteriser (llvmpipe, EGL),
against TinyRenderer, image for image inside one closed-loop episode.

Every wrist-camera image the episode renders is drawn a second time by moderngl, from the
geometry the simulator adapter records (``BulletClient.drawn_parts``) and the arm's URDF
visuals, at the same camera pose and with the arm where it is; the episode itself is unchanged
(the script checks its record against a plain run). Prints JSON: each renderer's time per image
(median, p95, most; moderngl's includes reading back colour and depth), and how far the two
depth maps agree away from the outlines of things (shading is not matched: the colours are
not compared).

Needs ``pip install .[bench]`` (moderngl) and the system's libEGL (Mesa); without them it says
why. llvmpipe is held to ``--threads`` (1, as a campaign worker's vision is).

Usage: python scripts/bench_renderer_moderngl.py [--env subsea_panel] [--task hot_stab]
    [--seed 101] [--threads 1]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import time

import numpy as np


def _box(T: np.ndarray, half: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float)
    corners *= np.asarray(half, float)
    V, N = [], []
    for f in ((0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)):
        a, b, c, d = (corners[i] for i in f)
        n = np.cross(b - a, c - a)
        n /= np.linalg.norm(n)
        V += [a, b, c, a, c, d]
        N += [n] * 6
    return np.array(V) @ T[:3, :3].T + T[:3, 3], np.array(N) @ T[:3, :3].T


def _cylinder(T: np.ndarray, r: float, length: float, slices: int = 32):
    V, N = [], []
    h = length / 2
    for k in range(slices):
        a0, a1 = 2 * math.pi * k / slices, 2 * math.pi * (k + 1) / slices
        p0 = np.array([math.cos(a0), math.sin(a0), 0.0])
        p1 = np.array([math.cos(a1), math.sin(a1), 0.0])
        lo0, lo1 = r * p0 - [0, 0, h], r * p1 - [0, 0, h]
        hi0, hi1 = r * p0 + [0, 0, h], r * p1 + [0, 0, h]
        V += [lo0, lo1, hi1, lo0, hi1, hi0]
        N += [p0, p1, p1, p0, p1, p0]
        V += [np.array([0, 0, -h]), lo1, lo0, np.array([0, 0, h]), hi0, hi1]
        N += [np.array([0, 0, -1.0])] * 3 + [np.array([0, 0, 1.0])] * 3
    return np.array(V) @ T[:3, :3].T + T[:3, 3], np.array(N) @ T[:3, :3].T


def _triangles(part) -> tuple[np.ndarray, np.ndarray]:
    """Vertex positions and normals (3 per triangle) of a ``DrawnPart``, in its link frame."""
    from ta40_task.panel.interfaces import Box

    if part.mesh is not None:
        idx = np.asarray(part.mesh.triangles).reshape(-1)
        return np.asarray(part.mesh.vertices_m)[idx], np.asarray(part.mesh.normals)[idx]
    pieces = [
        _box(np.asarray(s.T), s.half_extents_m) if isinstance(s, Box)
        else _cylinder(np.asarray(s.T), s.radius_m, s.length_m)
        for s in part.solids
    ]  # fmt: skip
    return np.vstack([v for v, _ in pieces]), np.vstack([n for _, n in pieces])


class ModernGLScene:
    """The world's drawn geometry on the GPU API of a software GL; draws and reads back."""

    def __init__(self, world, moderngl) -> None:
        import pybullet

        from ta40_task.sim.bullet import AMBIENT_LIGHT, DIFFUSE_LIGHT, pose_to_matrix

        c = world.client
        objects = [(p.body, p.link, *_triangles(p), p.rgba) for p in c.drawn_parts()]
        for v in pybullet.getVisualShapeData(world.arm.body, physicsClientId=c.id):
            link, kind, dims = v[1], v[2], v[3]
            T = pose_to_matrix(v[5], v[6])  # in the link's URDF frame, as measured
            if kind == pybullet.GEOM_CYLINDER:
                objects.append((world.arm.body, link, *_cylinder(T, dims[1], dims[0]), v[7]))
            elif kind == pybullet.GEOM_BOX:
                objects.append((world.arm.body, link, *_box(T, np.asarray(dims) / 2), v[7]))
        self.client = c
        self.ctx = moderngl.create_standalone_context(backend="egl")
        self.prog = self.ctx.program(
            vertex_shader="""
#version 330
uniform mat4 mvp; uniform mat3 rot; in vec3 in_pos; in vec3 in_n; out vec3 n;
void main() { n = rot * in_n; gl_Position = mvp * vec4(in_pos, 1.0); }""",
            fragment_shader=f"""
#version 330
in vec3 n; out vec4 colour; uniform vec3 albedo;
void main() {{
    float lit = {AMBIENT_LIGHT} + {DIFFUSE_LIGHT} * max(normalize(n).z, 0.0);
    colour = vec4(albedo * lit, 1.0);
}}""",
        )  # fmt: skip
        cam = world.rig.left
        self.size = (cam.width_px, cam.height_px)
        self.fbo = self.ctx.framebuffer(self.ctx.renderbuffer(self.size),
                                        self.ctx.depth_renderbuffer(self.size))  # fmt: skip
        self.objects = []
        for body, link, V, N, rgba in objects:
            buf = self.ctx.buffer(np.hstack([V, N]).astype("f4").tobytes())
            vao = self.ctx.vertex_array(self.prog, [(buf, "3f 3f", "in_pos", "in_n")])
            self.objects.append((body, link, vao, tuple(rgba[:3])))
        self.triangles = sum(len(o[2]) for o in objects) // 3

    def render(self, view: np.ndarray, proj: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(rgb (H, W, 3) uint8, depth buffer (H, W) float32 in [0, 1])``, row 0 at the top,
        for row-major GL view and projection matrices."""
        import moderngl

        self.fbo.use()
        self.ctx.enable(moderngl.DEPTH_TEST)
        self.fbo.clear(0.0, 0.0, 0.0, 1.0, depth=1.0)
        PV = proj @ view
        for body, link, vao, albedo in self.objects:
            T = self.client.link_pose(body, link)
            self.prog["mvp"].write((PV @ T).T.astype("f4").tobytes())
            self.prog["rot"].write(T[:3, :3].T.astype("f4").tobytes())
            self.prog["albedo"].value = albedo
            vao.render()
        w, h = self.size
        rgb = np.frombuffer(self.fbo.read(components=3), np.uint8).reshape(h, w, 3)[::-1]
        depth = np.frombuffer(self.fbo.read(attachment=-1, components=1, dtype="f4"),
                              np.float32).reshape(h, w)[::-1]  # fmt: skip
        return rgb, depth


def _agreement(d_a: np.ndarray, d_b: np.ndarray, far_m: float) -> tuple[float, float]:
    """Share of the pixels away from outlines where both depth maps see nothing or the same
    surface (within 2 mm), and the share the first sees something in."""
    import cv2

    hit_a, hit_b = d_a < 0.99 * far_m, d_b < 0.99 * far_m
    same = (hit_a == hit_b) & (~hit_a | (np.abs(d_a - d_b) < 0.002))
    grad = np.abs(cv2.Sobel(d_a, cv2.CV_32F, 1, 0)) + np.abs(cv2.Sobel(d_a, cv2.CV_32F, 0, 1))
    outline = cv2.dilate((grad > 0.02).astype(np.uint8), np.ones((5, 5), np.uint8)) > 0
    return float(same[~outline].mean()), float(hit_a.mean())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--env", default="subsea_panel")
    ap.add_argument("--task", default="hot_stab")
    ap.add_argument("--seed", type=int, default=101)
    ap.add_argument("--threads", type=int, default=1, help="llvmpipe's threads")
    args = ap.parse_args()
    os.environ["LP_NUM_THREADS"] = str(args.threads)  # read when the context is made

    from ta40_task.apps.run import EpisodeRunner
    from ta40_task.control.executor import Mode
    from ta40_task.sim import world as world_mod
    from ta40_task.sim.cameras import gl_projection_from_K, gl_view_from_pose, linearise_depth
    from ta40_task.versions import package_versions

    out: dict = {"benchmark": "renderer_moderngl", "env": args.env, "task": args.task,
                 "seed": args.seed, "llvmpipe_threads": args.threads}  # fmt: skip
    try:
        import moderngl

        moderngl.create_standalone_context(backend="egl").release()
    except Exception as exc:  # any failure to get a context is the answer
        print(json.dumps({**out, "available": False, "why": f"{type(exc).__name__}: {exc}"}))
        return
    runner = EpisodeRunner(args.env, args.task)
    plain = runner.run(args.seed, Mode.CLOSED)
    render = world_mod.SubseaWorld._render
    scene: list[ModernGLScene] = []
    times: dict[str, list[float]] = {"tiny_renderer": [], "moderngl": []}
    agree, covered = [], []

    def both(self, cam, T_world_cam, *rest):
        if not scene:
            scene.append(ModernGLScene(self, moderngl))
        proj = gl_projection_from_K(cam, self.rig.near_m, self.rig.far_m)
        view = gl_view_from_pose(T_world_cam)
        t0 = time.perf_counter()
        _, buf_tiny, _ = self.client.render(view, proj, cam.width_px, cam.height_px)
        t1 = time.perf_counter()
        _, buf_gl = scene[0].render(view, proj)
        t2 = time.perf_counter()
        times["tiny_renderer"].append(1e3 * (t1 - t0))
        times["moderngl"].append(1e3 * (t2 - t1))
        a, c = _agreement(linearise_depth(buf_tiny, self.rig.near_m, self.rig.far_m),
                          linearise_depth(buf_gl, self.rig.near_m, self.rig.far_m),
                          self.rig.far_m)  # fmt: skip
        agree.append(a)
        covered.append(c)
        return render(self, cam, T_world_cam, *rest)

    world_mod.SubseaWorld._render = both
    try:
        record = runner.run(args.seed, Mode.CLOSED)
    finally:
        world_mod.SubseaWorld._render = render
    for k, v in times.items():
        a = np.asarray(v)
        out[k] = {"median_ms": float(np.median(a)), "p95_ms": float(np.percentile(a, 95)),
                  "max_ms": float(a.max())}  # fmt: skip
    out.update(
        available=True, images=len(agree), triangles=scene[0].triangles,
        depth_agreement={"median": float(np.median(agree)), "min": float(np.min(agree))},
        covered_median=float(np.median(covered)),
        episode_unchanged=record.final_err_mm == plain.final_err_mm
        and record.fixes == plain.fixes,
        versions={**package_versions("ta40_task", "pybullet", "moderngl"),
                  "renderer": scene[0].ctx.info["GL_RENDERER"]},
    )  # fmt: skip
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
