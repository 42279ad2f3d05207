"""Calibrate a fleet of generated rigs in every water the site generator draws, through the gate.

Each rig is drawn as ``ta40 sites`` draws a fleet's rigs (``draw_rig`` from ``[fleet, 1, i]``
around ``subsea_panel``) and calibrated by the gated session (``run_calibration``) in clear
oceanic, coastal 1C and turbid 5C water. Every session is then scored against the true rig, and
the sweep counts the sessions the gate accepted although they are bad (reprojection rms over
``--max-rms-px`` or hand-eye error over ``--max-handeye-mm``) and the refusals with their reasons.

    python scripts/sweep_calibration.py --fleet 31313 --rigs 20 --out runs/calsweep.jsonl

One JSON line per session is appended to ``--out`` (a rerun skips the sessions already there);
the summary is printed as JSON.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import sys
import time
from pathlib import Path

import numpy as np

from ta40_task.apps.campaign import exit_with_parent

WATERS = ("clear_oceanic", "coastal_1c", "turbid_5c")


def _session(job: tuple[int, int, str]) -> dict:
    fleet, i, water = job
    from ta40_task.apps.sites import draw_rig
    from ta40_task.config import load_env
    from ta40_task.sim.calibration_site import (
        CalibrationRefusedError,
        CalibrationSiteError,
        run_calibration,
    )

    base = load_env("subsea_panel")
    rig = draw_rig(np.random.default_rng([fleet, 1, i]), base)
    config = base.with_overrides({"cameras": rig, "water": {"type": water}})
    row = {"fleet": fleet, "rig": i, "water": water, "baseline_mm": 1e3 * rig["baseline_m"],
           "fx_px": rig["left"]["fx"]}  # fmt: skip
    t0 = time.perf_counter()
    try:
        _, report = run_calibration(config, 0)
    except CalibrationRefusedError as e:
        row.update(accepted=False, reason=str(e), repairs=list(e.repairs))
    except CalibrationSiteError as e:
        row.update(accepted=False, reason=f"session failed: {e}", repairs=[])
    else:
        keep = ("reprojection_rms_px", "fx_err_px", "cx_err_px", "baseline_err_mm",
                "handeye_err_mm", "handeye_err_deg", "n_views_used", "repairs")  # fmt: skip
        row.update(accepted=True, **{k: report[k] for k in keep})
    row["wall_s"] = round(time.perf_counter() - t0, 1)
    return row


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--fleet", type=int, required=True, help="the fleet's seed")
    ap.add_argument("--rigs", type=int, default=20)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", type=Path, required=True, help="JSON lines, appended")
    ap.add_argument("--max-rms-px", type=float, default=1.0)
    ap.add_argument("--max-handeye-mm", type=float, default=2.0)
    args = ap.parse_args(argv)
    if args.rigs < 1 or args.workers < 1:
        ap.error("--rigs and --workers: expected positive integers")
    done = {}
    if args.out.exists():
        for line in args.out.read_text().splitlines():
            r = json.loads(line)
            done[(r["fleet"], r["rig"], r["water"])] = r
    jobs = [(args.fleet, i, w) for i in range(args.rigs) for w in WATERS]
    todo = [j for j in jobs if j not in done]
    args.out.parent.mkdir(parents=True, exist_ok=True)
    pool = mp.get_context("spawn").Pool(args.workers, initializer=exit_with_parent)
    with pool, args.out.open("a") as f:
        for row in pool.imap_unordered(_session, todo):
            f.write(json.dumps(row) + "\n")
            f.flush()
            done[(row["fleet"], row["rig"], row["water"])] = row
    rows = [done[j] for j in jobs]
    ok = [r for r in rows if r["accepted"]]
    bad = [r for r in ok if r["reprojection_rms_px"] > args.max_rms_px
           or r["handeye_err_mm"] > args.max_handeye_mm]  # fmt: skip
    summary = {
        "fleet": args.fleet, "pairs": len(rows), "accepted": len(ok),
        "accepted_share": len(ok) / len(rows),
        "accepted_bad": [{k: r[k] for k in ("rig", "water", "reprojection_rms_px",
                                            "handeye_err_mm")} for r in bad],
        "refused": [{k: r[k] for k in ("rig", "water", "baseline_mm", "reason")}
                    for r in rows if not r["accepted"]],
        "max_reprojection_rms_px": max((r["reprojection_rms_px"] for r in ok), default=None),
        "max_handeye_err_mm": max((r["handeye_err_mm"] for r in ok), default=None),
        "max_handeye_err_deg": max((r["handeye_err_deg"] for r in ok), default=None),
        "repaired": sum(1 for r in ok if r["repairs"]),
        "limits": {"rms_px": args.max_rms_px, "handeye_mm": args.max_handeye_mm},
    }  # fmt: skip
    json.dump(summary, sys.stdout, indent=2)
    print()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
