"""``ta40 render``: the wrist camera views of an environment, with the truth that explains them."""

from __future__ import annotations

import json
import os
from pathlib import Path

import cv2
import numpy as np

from ta40_task.config import load_env
from ta40_task.errors import TA40Error
from ta40_task.fileio import write_atomic
from ta40_task.versions import package_versions


class OutputError(TA40Error, OSError):
    """The output directory cannot be written."""


def render_to_dir(
    env: str, seed: int, out: str | os.PathLike[str], joints=None, *, water: bool = True
) -> dict:
    """Render both cameras and write images, depth maps and a ``meta.json``.

    Args:
        env: Environment id, name or YAML path.
        seed: Episode seed (docking offset, drift, noise).
        out: Output directory (created if needed).
        joints: Joint positions, 6 radians; ``None`` is the survey pose.
        water: Apply the underwater image model.

    Returns:
        The meta data written to ``meta.json``.
    """
    from ta40_task.sim.world import SubseaWorld

    cfg = load_env(env)
    out = Path(out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"--out {out}: cannot create the directory ({exc.strerror})") from exc
    q0 = None if joints is None else np.asarray(joints, dtype=float)
    with SubseaWorld(cfg, seed, q0=q0) as world:
        frame = world.capture_stereo(water=water)
        T_left, T_right = world.true_T_world_cameras()
        meta = {
            "env": cfg.id,
            "seed": seed,
            "joints_rad": world.true_q().tolist(),
            "water": cfg.water.type.value if water else "none",
            "K_left": world.rig.left.K.tolist(),
            "K_right": world.rig.right.K.tolist(),
            "T_world_left": T_left.tolist(),
            "T_world_right": T_right.tolist(),
            "T_world_base": world.true_T_world_base().tolist(),
            "T_world_panel": world.T_world_panel.tolist(),
            "camera_axes": "OpenCV: x right, y down, z forward",
            "depth": "metres along the optical axis",
            "versions": package_versions("ta40_task", "numpy", "pybullet"),
        }
    for side, img in (("left", frame.left), ("right", frame.right)):
        rgb = img.rgb

        def write_png(p: Path, rgb=rgb) -> None:
            if not cv2.imwrite(str(p), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR)):
                raise OutputError(f"--out {out}: cannot write {p.name}")

        write_atomic(out / f"{side}.png", write_png)
        depth = img.depth_m
        write_atomic(out / f"{side}_depth.npy", lambda p, d=depth: np.save(p, d))
    write_atomic(out / "meta.json", lambda p: p.write_text(json.dumps(meta, indent=2)))
    return meta
