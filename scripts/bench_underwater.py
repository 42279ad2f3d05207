"""Time ``ta40_task.vision.underwater.degrade`` on a 640x480 frame, one JSON line per water type.

Usage:
    python scripts/bench_underwater.py            # median over 20 runs, OpenCV on one thread
    python scripts/bench_underwater.py --runs 50

The scene is a textured panel tilted from 0.8 m to 2.5 m with open water (infinite depth) above
it, seen through a 60 deg (horizontal) pinhole camera, with the default ``WaterModel`` of each
water type (two lamps, blur, marine snow and noise all on).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import cv2
import numpy as np

# Lets the script run from a source tree where ta40_task is not installed.
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from ta40_task.vision.underwater import WaterModel, WaterType, degrade

HEIGHT, WIDTH = 480, 640


def bench_scene() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The benchmark frame.

    Returns:
        ``(rgb, depth_m, K)``: render (480, 640, 3) uint8; depth (480, 640) float32, metres,
        +inf for open water; intrinsics (3, 3) float64, pixels.
    """
    fx = 0.5 * WIDTH / np.tan(np.radians(30.0))
    K = np.array([[fx, 0.0, (WIDTH - 1) / 2], [0.0, fx, (HEIGHT - 1) / 2], [0.0, 0.0, 1.0]])
    v, u = np.mgrid[0:HEIGHT, 0:WIDTH]
    checker = ((u // 40 + v // 40) % 2).astype(np.float32)
    texture = np.random.default_rng(0).random((HEIGHT, WIDTH), dtype=np.float32)
    grey = 40.0 + 150.0 * checker + 40.0 * texture
    rgb = np.stack([grey * 0.9, grey, grey * 0.8], axis=-1).astype(np.uint8)
    depth = (0.8 + 1.7 * u / (WIDTH - 1)).astype(np.float32)
    depth[: HEIGHT // 4] = np.inf
    return rgb, depth, K


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark and print one JSON object per line.

    Args:
        argv: Command-line arguments without the program name; ``None`` reads ``sys.argv``.

    Returns:
        Exit status 0.
    """
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=20, help="timed runs per water type")
    args = parser.parse_args(argv)
    cv2.setNumThreads(1)  # the budget is per core
    rgb, depth, K = bench_scene()
    for water in WaterType:
        model = WaterModel(water)
        rng = np.random.default_rng(1)
        for _ in range(3):  # warm-up: fills the per-image-size ray cache
            degrade(rgb, depth, K, model, rng)
        times = []
        for _ in range(args.runs):
            t0 = time.perf_counter()
            degrade(rgb, depth, K, model, rng)
            times.append(time.perf_counter() - t0)
        record = {
            "ms_per_image": round(float(np.median(times)) * 1e3, 2),
            "water": water.value,
            "shape": [HEIGHT, WIDTH],
            "runs": args.runs,
            "opencv_threads": cv2.getNumThreads(),
        }
        print(json.dumps(record))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
