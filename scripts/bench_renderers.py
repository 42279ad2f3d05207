"""Renderer candidates on our scene: TinyRenderer against PyBullet's EGL plugin (Mesa).

The wrist camera poses of one seeded closed-loop episode are recorded, then rendered again with
each renderer in a fresh world of the same site (the panel face and the floor are composited
after the render either way, so only the meshes differ). Prints JSON: per renderer the median,
95th percentile and maximum time per image (ms), and how far the EGL images are from
TinyRenderer's once composited (mean absolute difference, grey levels). EGL needs the system's
libEGL; without it its entry says why.

Usage: python scripts/bench_renderers.py [--env subsea_panel] [--task hot_stab] [--seed 101]
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import pkgutil
import sys
import time

import numpy as np
import pybullet

from ta40_task.apps.run import EpisodeRunner
from ta40_task.config import load_env
from ta40_task.control.executor import Mode
from ta40_task.sim import world as world_mod
from ta40_task.sim.cameras import gl_projection_from_K, gl_view_from_pose
from ta40_task.versions import package_versions


def camera_poses(env: str, task: str, seed: int) -> list[np.ndarray]:
    """The wrist camera poses (4, 4) of every image one closed-loop episode renders."""
    poses: list[np.ndarray] = []
    render = world_mod.SubseaWorld._render

    def recording(self, cam, T_world_cam, *args):
        poses.append(np.array(T_world_cam))
        return render(self, cam, T_world_cam, *args)

    world_mod.SubseaWorld._render = recording
    try:
        EpisodeRunner(env, task).run(seed, Mode.CLOSED)
    finally:
        world_mod.SubseaWorld._render = render
    return poses


@contextlib.contextmanager
def _stdout_to_stderr():
    """The EGL plugin prints from C onto file descriptor 1: keep it off the JSON."""
    sys.stdout.flush()
    saved = os.dup(1)
    os.dup2(2, 1)
    try:
        yield
    finally:
        sys.stdout.flush()
        os.dup2(saved, 1)
        os.close(saved)


def render_all(env: str, seed: int, poses: list[np.ndarray], egl: bool) -> dict:
    """Render every pose twice (the first warms up), timing the second (the renderer alone);
    then the image as the cameras give it, composited, without the water model."""
    cfg = load_env(env)
    with _stdout_to_stderr(), world_mod.SubseaWorld(cfg, seed) as w:
        c = w.client
        if egl:
            loader = pkgutil.get_loader("eglRenderer")
            if loader is None or pybullet.loadPlugin(
                loader.get_filename(), "_eglRendererPlugin", physicsClientId=c.id
            ) < 0:
                return {"available": False, "why": "the EGL plugin did not load (no libEGL?)"}
        cam = w.rig.left
        proj = gl_projection_from_K(cam, w.rig.near_m, w.rig.far_m)
        times, images = [], []
        for T in poses:
            view = gl_view_from_pose(T)
            c.render(view, proj, cam.width_px, cam.height_px)
            t0 = time.perf_counter()
            c.render(view, proj, cam.width_px, cam.height_px)
            times.append(1e3 * (time.perf_counter() - t0))
            images.append(w.render_view(cam, T, water=False).rgb)
    a = np.asarray(times)
    return {"available": True, "median_ms": float(np.median(a)),
            "p95_ms": float(np.percentile(a, 95)), "max_ms": float(a.max()),
            "_images": images}  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--env", default="subsea_panel")
    ap.add_argument("--task", default="hot_stab")
    ap.add_argument("--seed", type=int, default=101)
    args = ap.parse_args()
    poses = camera_poses(args.env, args.task, args.seed)
    tiny = render_all(args.env, args.seed, poses, egl=False)
    egl = render_all(args.env, args.seed, poses, egl=True)
    tiny_images = tiny.pop("_images")
    if egl.get("available"):
        diffs = [np.abs(a.astype(int) - b.astype(int)).mean()
                 for a, b in zip(tiny_images, egl.pop("_images"), strict=True)]  # fmt: skip
        egl["mean_abs_diff_from_tiny_dn"] = float(np.mean(diffs))
    print(json.dumps({
        "benchmark": "renderers", "env": args.env, "task": args.task, "seed": args.seed,
        "images": len(poses), "tiny_renderer": tiny, "egl": egl,
        "versions": package_versions("ta40_task", "pybullet"),
    }, indent=1))  # fmt: skip


if __name__ == "__main__":
    main()
