"""The dissertation's Table 6, side by side: base calibration from the wrist cameras at four arm
poses.

The dissertation placed coloured spheres at known positions, triangulated them from the stereo
pair (midpoint method) at four arm configurations, moved them into the base frame by FK, and
reported the position error (12.4 to 29.4 mm). Here, at the same four configurations (its Table
6 angles), a target carrying the panel texture stands 1 m in front of the cameras at a known
place, and the base is recovered two ways:

- the dissertation's: SIFT stereo matches, midpoint triangulation, unweighted rigid registration
  (Kabsch, in a RANSAC) of the triangulated points to the target's map points;
- ours: the full localiser (matches in both images, guided matching, robust reprojection
  refinement).

Both use the same calibration file, encoders and nominal model. Prints JSON; writes a PNG.

Usage:
    python scripts/table6_base_calibration.py [--env subsea_panel] [--seed 0]
        [--calibration FILE] [--out runs/tables]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from ta40_task.config import load_env
from ta40_task.control.localiser import build_localiser
from ta40_task.kinematics import fk
from ta40_task.kinematics.se3 import translate
from ta40_task.panel.cad import PanelCAD
from ta40_task.vision.features import stereo_match
from ta40_task.vision.pose import rigid_ransac
from ta40_task.vision.rig import StereoCalibration
from ta40_task.vision.triangulation import TriangulationMethod, triangulate

TABLE6_Q_DEG = [
    [16.9, 18.5, 58.7, 51.2, 27.6, 167.3],
    [44.6, 51.8, 15.9, 81.4, 64.0, 10.0],
    [15.3, -3.0, -10.7, 9.4, 128.2, 0.0],
    [25.9, 29.7, 20.5, 47.4, 60.0, -42.6],
]
TABLE6_ERR_MM = [12.4, 29.4, 13.2, 12.6]
TARGET_DISTANCE_M = 1.0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", default="subsea_panel")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--calibration", default=None, help="calibration file (default: the site's)"
    )
    parser.add_argument("--out", default="runs/tables")
    args = parser.parse_args(argv)

    from ta40_task.sim.world import SubseaWorld, default_cache_dir

    cfg = load_env(args.env).with_overrides(
        {"drift": {"profile": "none"}, "water": {"type": "none"}}
    )
    if args.calibration:
        calib = StereoCalibration.load(args.calibration)
    else:
        from ta40_task.sim.calibration_site import calibration_for_env

        calib = calibration_for_env(load_env(args.env), seed=0)
    rng = np.random.default_rng(args.seed)
    cad = PanelCAD.from_config(cfg)
    rows = []
    with SubseaWorld(cfg, args.seed, q0=np.radians(TABLE6_Q_DEG[0])) as world:
        loc = build_localiser(cad, calib, world.robot, default_cache_dir())
        texture = cad.texture()
        plate = None
        for q_deg, diss in zip(TABLE6_Q_DEG, TABLE6_ERR_MM, strict=True):
            world.arm.set_q(np.radians(q_deg))  # a static pose, as the dissertation's renders
            T_world_left, _ = world.true_T_world_cameras()
            # The target faces the cameras, 1 m ahead (a rigid, known place for this test).
            T_world_target = (
                T_world_left @ translate(z=TARGET_DISTANCE_M) @ np.diag([1, -1, -1, 1.0])
            )
            if plate is None:
                plate = world.add_textured_plate(texture, cad.size_m, T_world_target)
            else:
                world.move_textured_plate(plate, T_world_target)
            frame = world.capture_stereo(water=False)
            q = world.read_joints()
            T_target_base_true = np.linalg.inv(T_world_target) @ world.true_T_world_base()
            ours = loc.localise(frame.left.rgb, frame.right.rgb, q)
            ours_err = (
                1e3 * float(np.linalg.norm(ours.T_panel_base[:3, 3] - T_target_base_true[:3, 3]))
                if ours.ok
                else math.nan
            )
            # The dissertation's way: triangulate stereo matches, register 3-D to 3-D.
            from ta40_task.vision.features import detect

            fl = detect(frame.left.rgb, loc.config.features)
            fr = detect(frame.right.rgb, loc.config.features)
            sl, sr = stereo_match(fl, fr, calib, loc.config.features)
            il, ml = loc._index.match(fl.descriptors[sl], loc.config.features.ratio)
            tri = triangulate(
                fl.uv_px[sl][il], fr.uv_px[sr][il], calib, TriangulationMethod.MIDPOINT
            )
            T_target_left, inl = rigid_ransac(
                tri.points_left[tri.valid], loc.map.points_panel[ml][tri.valid], 0.03, 500, rng
            )
            T_base_left = fk(q, world.robot) @ calib.T_flange_left
            T_target_base = T_target_left @ np.linalg.inv(T_base_left)
            diss_err = 1e3 * float(np.linalg.norm(T_target_base[:3, 3] - T_target_base_true[:3, 3]))
            rows.append({
                "q_deg": q_deg,
                "dissertation_err_mm": diss,
                "midpoint_kabsch_err_mm": diss_err,
                "midpoint_kabsch_inliers": int(inl.sum()),
                "ours_err_mm": ours_err,
                "ours_inliers": ours.panel.inliers_left + ours.panel.inliers_right,
                "ours_status": ours.reason,
            })  # fmt: skip
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    result = {"table": 6, "env": cfg.id, "seed": args.seed, "calibration": calib.source,
              "target_distance_m": TARGET_DISTANCE_M, "rows": rows}  # fmt: skip
    (out / "table6.json").write_text(json.dumps(result, indent=2))
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    x = np.arange(len(rows))
    fig, ax = plt.subplots(figsize=(6, 3.5))
    ax.bar(x - 0.25, [r["dissertation_err_mm"] for r in rows], 0.25, label="dissertation")
    ax.bar(x, [r["midpoint_kabsch_err_mm"] for r in rows], 0.25, label="midpoint + Kabsch")
    ax.bar(x + 0.25, [r["ours_err_mm"] for r in rows], 0.25, label="ours")
    ax.set_xticks(x, [f"pose {i + 1}" for i in x])
    ax.set_ylabel("base position error (mm)")
    ax.set_yscale("log")
    ax.legend()
    fig.tight_layout()
    fig.savefig(out / "table6.png", dpi=120)
    print(json.dumps(result, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
