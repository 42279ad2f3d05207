"""Run the simulated calibration session and print its report (scored against the true rig).

Usage:
    python scripts/calibrate_report.py                    # subsea_panel, seed 0, 30 views, water
    python scripts/calibrate_report.py --seed 3 --n-views 20 --dry --env subsea_panel_turbid

Prints the report of ``ta40_task.sim.calibration_site.run_calibration`` as JSON on stdout, and
the wall-clock time and the goals met on stderr. Goals: reprojection <= 0.2 px, stereo yaw
<= 0.02 deg, baseline <= 0.1 mm, hand-eye <= 0.5 mm and <= 0.05 deg.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

# Lets the script run from a source tree where ta40_task is not installed.
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from ta40_task.config import load_env
from ta40_task.sim.calibration_site import DEFAULT_N_VIEWS, run_calibration

GOALS = {
    "reprojection_rms_px": 0.2,
    "stereo_yaw_err_deg": 0.02,
    "baseline_err_mm": 0.1,
    "handeye_err_mm": 0.5,
    "handeye_err_deg": 0.05,
}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", default="subsea_panel", help="environment name or YAML path")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--n-views", type=int, default=DEFAULT_N_VIEWS)
    parser.add_argument("--dry", action="store_true", help="no underwater image model")
    args = parser.parse_args(argv)
    t0 = time.perf_counter()
    _, report = run_calibration(
        load_env(args.env), seed=args.seed, n_views=args.n_views, water=not args.dry
    )
    elapsed = time.perf_counter() - t0
    print(json.dumps(report, indent=2))
    met = {k: report[k] <= limit for k, limit in GOALS.items()}
    print(f"calibration run: {elapsed:.1f} s; goals met: {met}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
