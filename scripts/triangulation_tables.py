"""Reproduce the dissertation's triangulation simulations, Tables 4 and 5 (section 5.3).

Usage:
    python scripts/triangulation_tables.py                    # both tables, plots in runs/tables
    python scripts/triangulation_tables.py --table 4 --seed 7 --out /tmp/tables
    python scripts/triangulation_tables.py --table 5 --k-scaling per-axis

Setup, after sections 5.3.1 and 5.3.2 (interpretations marked *):

* Appendix B intrinsics for the left and the right camera, no distortion; the two cameras
  parallel, the right one 50 mm along +x (Eq. 5.3.1; * the sign of t, extrinsic or pose, is not
  stated; by symmetry it does not matter), 100 mm for Table 5.
* Per distance d, n points (* 500: the text gives 500 only for Table 5) at Z = d exactly, X and Y
  uniform over the part of the Z = d plane that both cameras see.
* Projected with the same model (Eq. 3.2.9), * rounded to whole pixels (the only error source
  the text leaves: without it the triangulation is exact), triangulated with the same
  parameters, and scored by the RMS of the Euclidean errors (Eq. 5.3.2, read as the text
  describes it, not as its typeset formula).
* Table 5, "resolution": * the same camera resampled to W x H. By default (``--k-scaling
  vertical``) the focal length in pixels and cy scale with H / 480 (square pixels, vertical field
  of view kept; the 16:10 formats are wider), cx with W / 640: the dissertation's errors scale
  as 480 / H (1000 mm: 17.8 / 8.0 = 2.2 at 240 lines, 15.0 / 8.0 = 1.9 at 254, 7.6 / 8.0 = 0.95
  at 508), not as 640 / W. ``--k-scaling per-axis`` scales fx, cx by W / 640 and fy, cy by
  H / 480 instead.

Printed per table: one JSON object, then a readable table; written to ``--out``: the JSON and a
PNG plot of RMS error against distance (log scales).
"""

from __future__ import annotations

import argparse
import enum
import json
import math
import sys
from pathlib import Path

import numpy as np

# Lets the script run from a source tree where ta40_task is not installed.
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from ta40_task.vision.camera import APPENDIX_B_LEFT, APPENDIX_B_RIGHT, PinholeCamera
from ta40_task.vision.rig import StereoCalibration
from ta40_task.vision.triangulation import (
    CameraSide,
    TriangulationMethod,
    project,
    triangulate,
)

# Quoted figures, not results: dissertation, section 5.3.1, Tabela 4 ("Resultados da simulação
# de triangulação em distâncias"), 50 mm baseline, 640x480: (distance m, P_E RMS mm, max mm).
DISSERTATION_TABLE4 = (
    (0.100, 3.86, 3.93),
    (0.150, 6.64, 5.92),
    (0.200, 6.84, 11.65),
    (0.300, 18.03, 22.83),
    (0.500, 32.67, 43.63),
    (0.800, 48.41, 67.41),
    (1.000, 57.66, 68.12),
    (1.300, 98.56, 102.293),
    (1.600, 121.86, 142.36),
    (2.000, 203.02, 319.30),
)
TABLE4_BASELINE_M = 0.05
# Section 5.3.2, Tabela 5 ("Medida de erro de triangulação a partir da resolução e distância da
# câmera"), 100 mm baseline, 500 simulations per resolution: RMS mm at these distances.
TABLE5_DISTANCES_M = (1.0, 1.5, 2.0)
DISSERTATION_TABLE5 = {
    (320, 240): (17.8, 41.3, 73.5),
    (405, 254): (15.0, 32.9, 62.9),
    (640, 480): (8.0, 18.2, 32.4),
    (811, 508): (7.6, 18.4, 31.3),
}
TABLE5_BASELINE_M = 0.10
BASE_W, BASE_H = 640, 480
# RMS of the difference of two independent whole-pixel rounding errors, pixels.
SIGMA_DISPARITY_PX = math.sqrt(2.0 / 12.0)


class KScaling(enum.Enum):
    """How the 640x480 intrinsics are scaled to another resolution."""

    VERTICAL = "vertical"
    """fx, fy, cy scale with H / 480, cx with W / 640 (square pixels, vertical FOV kept)."""
    PER_AXIS = "per-axis"
    """fx, cx scale with W / 640; fy, cy with H / 480 (both fields of view kept)."""


def scaled_camera(cam: PinholeCamera, width: int, height: int, scaling: KScaling) -> PinholeCamera:
    """The 640x480 camera ``cam`` resampled to ``width`` x ``height`` pixels.

    Pixel centres: the top-left pixel's centre is (0, 0), so a coordinate maps as
    ``(c + 0.5) * s - 0.5``.
    """
    sx, sy = width / BASE_W, height / BASE_H
    sf_x, sf_y = (sy, sy) if scaling is KScaling.VERTICAL else (sx, sy)
    return PinholeCamera(
        fx=cam.fx * sf_x,
        fy=cam.fy * sf_y,
        cx=(cam.cx + 0.5) * sx - 0.5,
        cy=(cam.cy + 0.5) * sy - 0.5,
        width_px=width,
        height_px=height,
    )


def dissertation_rig(
    baseline_m: float, width: int = BASE_W, height: int = BASE_H, scaling=KScaling.VERTICAL
) -> StereoCalibration:
    """Appendix B cameras, parallel, the right one ``baseline_m`` along +x (Eq. 5.3.1)."""
    T = np.eye(4)
    T[0, 3] = baseline_m
    return StereoCalibration(
        left=scaled_camera(APPENDIX_B_LEFT, width, height, scaling),
        right=scaled_camera(APPENDIX_B_RIGHT, width, height, scaling),
        dist_left=np.zeros(5),
        dist_right=np.zeros(5),
        T_left_right=T,
        T_flange_left=np.eye(4),
        source="dissertation section 5.3 setup",
    )


def sample_points(
    calib: StereoCalibration, depth_m: float, n: int, rng: np.random.Generator
) -> np.ndarray:
    """n points at Z = ``depth_m``, uniform over what both (parallel) cameras image.

    Returns:
        Shape (n, 3), left camera frame, metres.
    """
    lo, hi = np.full(2, -np.inf), np.full(2, np.inf)
    for cam, x0 in ((calib.left, 0.0), (calib.right, calib.T_left_right[0, 3])):
        # Image extent: pixel edges -0.5 and W - 0.5.
        lo = np.maximum(
            lo, [x0 + (-0.5 - cam.cx) * depth_m / cam.fx, (-0.5 - cam.cy) * depth_m / cam.fy]
        )
        hi = np.minimum(
            hi,
            [
                x0 + (cam.width_px - 0.5 - cam.cx) * depth_m / cam.fx,
                (cam.height_px - 0.5 - cam.cy) * depth_m / cam.fy,
            ],
        )
    if np.any(hi <= lo):
        raise ValueError(f"depth_m: no overlap of the two images at {depth_m} m")
    xy = lo + (hi - lo) * rng.random((n, 2))
    return np.concatenate([xy, np.full((n, 1), depth_m)], axis=1)


def simulate(
    calib: StereoCalibration, depth_m: float, n: int, rng: np.random.Generator
) -> dict[str, float | int]:
    """One distance: project, round to whole pixels, triangulate with every method.

    Returns:
        Per method ``<method>_rms_mm`` and ``<method>_max_mm`` over the valid points,
        ``n_points``, ``n_valid`` (valid for every method), and the quantisation theory:
        ``theory_depth_rms_mm`` = z^2 dd / (f b) with dd = sqrt(1/6) px (independent rounding),
        ``theory_this_depth_mm`` with dd^2 = mean phi (1 - phi), phi the fractional part of each
        point's true disparity (at a fixed depth the two rounding errors are correlated).
    """
    p = sample_points(calib, depth_m, n, rng)
    uv_l = project(p, calib, CameraSide.LEFT)
    uv_r = project(p, calib, CameraSide.RIGHT)
    out: dict[str, float | int] = {"n_points": n}
    valid = np.ones(n, bool)
    results = {}
    for method in TriangulationMethod:
        res = triangulate(np.rint(uv_l), np.rint(uv_r), calib, method=method)
        results[method] = res
        valid &= res.valid
    for method, res in results.items():
        err_mm = 1e3 * np.linalg.norm(res.points_left[valid] - p[valid], axis=1)
        out[f"{method.value}_rms_mm"] = float(np.sqrt(np.mean(err_mm**2)))
        out[f"{method.value}_max_mm"] = float(err_mm.max())
    out["n_valid"] = int(valid.sum())
    f_px, b_m = calib.left.fx, calib.baseline_m
    scale_mm = 1e3 * depth_m**2 / (f_px * b_m)
    out["theory_depth_rms_mm"] = scale_mm * SIGMA_DISPARITY_PX
    phi = np.mod(uv_l[:, 0] - uv_r[:, 0], 1.0)
    out["theory_this_depth_mm"] = scale_mm * float(np.sqrt(np.mean(phi * (1.0 - phi))))
    return out


def table4(n: int, rng: np.random.Generator) -> dict:
    """Table 4: RMS error against distance, 640x480, 50 mm baseline."""
    calib = dissertation_rig(TABLE4_BASELINE_M)
    rows = []
    for depth_m, rms_mm, max_mm in DISSERTATION_TABLE4:
        row = {"distance_m": depth_m, "dissertation_rms_mm": rms_mm, "dissertation_max_mm": max_mm}
        row.update(simulate(calib, depth_m, n, rng))
        rows.append(row)
    return {
        "table": 4,
        "source": "dissertation section 5.3.1, Tabela 4 (quoted: dissertation_*)",
        "setup": {
            "resolution": [BASE_W, BASE_H],
            "baseline_m": TABLE4_BASELINE_M,
            "points_per_distance": n,
            "pixel_rounding": "nearest integer",
        },
        "rows": rows,
    }


def table5(n: int, rng: np.random.Generator, scaling: KScaling) -> dict:
    """Table 5: RMS error against image resolution and distance, 100 mm baseline."""
    rows = []
    for (w, h), quoted in DISSERTATION_TABLE5.items():
        calib = dissertation_rig(TABLE5_BASELINE_M, w, h, scaling)
        for depth_m, rms_mm in zip(TABLE5_DISTANCES_M, quoted, strict=True):
            row = {
                "resolution": [w, h],
                "fx_px": calib.left.fx,
                "distance_m": depth_m,
                "dissertation_rms_mm": rms_mm,
            }
            row.update(simulate(calib, depth_m, n, rng))
            rows.append(row)
    return {
        "table": 5,
        "source": "dissertation section 5.3.2, Tabela 5 (quoted: dissertation_*)",
        "setup": {
            "baseline_m": TABLE5_BASELINE_M,
            "points_per_case": n,
            "k_scaling": scaling.value,
            "pixel_rounding": "nearest integer",
        },
        "rows": rows,
    }


def format_table(result: dict) -> str:
    """A readable fixed-width rendering of ``table4`` / ``table5`` output."""
    if result["table"] == 4:
        head = (
            "d [m]",
            "diss RMS",
            "diss max",
            "mid RMS",
            "mid max",
            "DLT RMS",
            "opt RMS",
            "opt max",
            "theory",
            "th@d",
        )
        lines = [f"Table 4: RMS 3-D error [mm], {BASE_W}x{BASE_H}, 50 mm baseline"]
        keys = (
            "dissertation_rms_mm",
            "dissertation_max_mm",
            "midpoint_rms_mm",
            "midpoint_max_mm",
            "dlt_rms_mm",
            "optimal_rms_mm",
            "optimal_max_mm",
            "theory_depth_rms_mm",
            "theory_this_depth_mm",
        )
        lines.append(f"{head[0]:>6}" + "".join(f"{h:>10}" for h in head[1:]))
        for r in result["rows"]:
            lines.append(f"{r['distance_m']:6.2f}" + "".join(f"{r[k]:10.2f}" for k in keys))
    else:
        head = (
            "resolution",
            "d [m]",
            "diss RMS",
            "mid RMS",
            "DLT RMS",
            "opt RMS",
            "theory",
            "th@d",
        )
        lines = [
            f"Table 5: RMS 3-D error [mm], 100 mm baseline, K scaling "
            f"{result['setup']['k_scaling']}"
        ]
        keys = (
            "dissertation_rms_mm",
            "midpoint_rms_mm",
            "dlt_rms_mm",
            "optimal_rms_mm",
            "theory_depth_rms_mm",
            "theory_this_depth_mm",
        )
        lines.append(f"{head[0]:>10}{head[1]:>7}" + "".join(f"{h:>10}" for h in head[2:]))
        for r in result["rows"]:
            res = f"{r['resolution'][0]}x{r['resolution'][1]}"
            lines.append(
                f"{res:>10}{r['distance_m']:7.2f}" + "".join(f"{r[k]:10.2f}" for k in keys)
            )
    lines.append(
        "theory = z^2 dd / (f b), dd = sqrt(1/6) px; th@d: dd from this depth's disparity fractions"
    )
    return "\n".join(lines)


def plot(result: dict, path: Path) -> None:
    """RMS error against distance (log-log), ours per method and the dissertation's points."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 5), dpi=110)
    rows = result["rows"]
    if result["table"] == 4:
        d = [r["distance_m"] for r in rows]
        ax.plot(d, [r["dissertation_rms_mm"] for r in rows], "ks", label="dissertation Tab. 4 RMS")
        ax.plot(
            d,
            [r["dissertation_max_mm"] for r in rows],
            "k^",
            mfc="none",
            label="dissertation Tab. 4 max",
        )
        for method, style in zip(TriangulationMethod, ("-o", "--", "-"), strict=True):
            ax.plot(
                d,
                [r[f"{method.value}_rms_mm"] for r in rows],
                style,
                ms=4,
                label=f"ours {method.name} RMS",
            )
        ax.plot(
            d,
            [r["theory_depth_rms_mm"] for r in rows],
            ":",
            color="grey",
            label="z² δd/(f b), δd = √(1/6) px",
        )
        ax.set_title("Triangulation error vs distance (640x480, b = 50 mm)")
    else:
        colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
        for (wh, _), colour in zip(DISSERTATION_TABLE5.items(), colours, strict=False):
            sel = [r for r in rows if tuple(r["resolution"]) == wh]
            d = [r["distance_m"] for r in sel]
            name = f"{wh[0]}x{wh[1]}"
            ax.plot(
                d,
                [r["dissertation_rms_mm"] for r in sel],
                "s",
                color=colour,
                label=f"dissertation {name}",
            )
            ax.plot(
                d,
                [r["optimal_rms_mm"] for r in sel],
                "-",
                color=colour,
                label=f"ours OPTIMAL {name}",
            )
            ax.plot(d, [r["midpoint_rms_mm"] for r in sel], "--", color=colour, alpha=0.7)
            ax.plot(d, [r["theory_depth_rms_mm"] for r in sel], ":", color=colour, alpha=0.7)
        ax.set_title(
            "Triangulation error vs resolution (b = 100 mm)\n"
            "dashed: ours MIDPOINT, dotted: z² δd/(f b)"
        )
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("distance Z [m]")
    ax.set_ylabel("RMS 3-D error [mm]")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    """Run the simulations, print JSON and tables, write JSON and PNGs to ``--out``.

    Args:
        argv: Command-line arguments without the program name; ``None`` reads ``sys.argv``.

    Returns:
        Exit status 0.
    """
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--table", choices=("4", "5", "all"), default="all")
    parser.add_argument("--seed", type=int, default=2006, help="seed of the point sampling")
    parser.add_argument("--points", type=int, default=500, help="points per distance (and size)")
    parser.add_argument(
        "--k-scaling",
        choices=[s.value for s in KScaling],
        default=KScaling.VERTICAL.value,
        help="Table 5 intrinsics scaling",
    )
    parser.add_argument("--out", type=Path, default=Path("runs/tables"), help="output directory")
    args = parser.parse_args(argv)
    if args.points < 1:
        parser.error("--points: expected a positive integer")
    args.out.mkdir(parents=True, exist_ok=True)
    tables = (4, 5) if args.table == "all" else (int(args.table),)
    for number in tables:
        rng = np.random.default_rng([args.seed, number])
        if number == 4:
            result = table4(args.points, rng)
        else:
            result = table5(args.points, rng, KScaling(args.k_scaling))
        result["seed"] = args.seed
        print(json.dumps(result))
        print(format_table(result))
        print()
        (args.out / f"table{number}_triangulation.json").write_text(json.dumps(result, indent=2))
        plot(result, args.out / f"table{number}_triangulation.png")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
