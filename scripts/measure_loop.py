"""Measure the closed loop's record on the reference site, the factor ``ta40 validate``'s
predicted success takes for what the loop itself does where the arm reaches and the cameras
localise.

For each tool (the hot stab, ``hot_stab``; the torque tool, ``valve_turn``) a closed-loop
campaign runs on ``subsea_panel``, and its successes, damaged episodes, seeds and the commit are
written to ``ta40_task/apps/loop_record.json`` (atomically). Run it again after changing the loop
(``control/``): the record is the loop's, not the site's.

    python scripts/measure_loop.py --episodes 200 --workers 2 --out runs/loop

Prints the record as JSON.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

from ta40_task.apps.campaign import Backend, CampaignSpec, run_campaign, wilson95
from ta40_task.apps.validate import LOOP_RECORD, LOOP_RECORD_FORMAT
from ta40_task.control.execution import Mode
from ta40_task.fileio import dumps_strict, write_atomic

TASKS = {"hot_stab": ("hot_stab", 31_000_000), "torque_tool": ("valve_turn", 31_100_000)}
"""The tool, the program its record is measured with, and the campaign's first seed."""
ENV = "subsea_panel"


def _commit() -> str | None:
    try:
        out = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True,
                             text=True, check=True, cwd=Path(__file__).parent)  # fmt: skip
    except (OSError, subprocess.CalledProcessError):
        return None
    return out.stdout.strip() or None


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=200)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", type=Path, default=Path("runs/loop"), help="campaign directories")
    ap.add_argument("--resume", action="store_true", help="continue campaigns in --out")
    args = ap.parse_args(argv)
    if args.episodes < 1 or args.workers < 1:
        ap.error("--episodes and --workers: expected positive integers")
    by_tool = {}
    for tool, (task, seed) in TASKS.items():
        summary = run_campaign(CampaignSpec(
            env=ENV, task=task, episodes=args.episodes, seed=seed, mode=Mode.CLOSED,
            workers=args.workers, backend=Backend.LOCAL, out=args.out / task, resume=args.resume,
        ), progress=False)  # fmt: skip
        n, k = summary["episodes"], summary["successes"]
        by_tool[tool] = {
            "env": ENV, "task": task, "episodes": n, "successes": k,
            "damaged": summary["outcome_classes"].get("damaged", 0),
            "wilson95": list(wilson95(k, n)), "seeds": [seed, seed + args.episodes - 1],
            "failures_by_cause": summary["failures_by_cause"],
        }  # fmt: skip
    record = {
        "format": LOOP_RECORD_FORMAT,
        "what": "closed-loop success on the reference site, per tool: the loop's own record",
        "command": f"python scripts/measure_loop.py --episodes {args.episodes}",
        "commit": _commit(),
        "by_tool": by_tool,
    }
    text = dumps_strict(record, indent=2) + "\n"
    write_atomic(LOOP_RECORD, lambda p: Path(p).write_text(text))
    json.dump(record, sys.stdout, indent=2)
    print()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
