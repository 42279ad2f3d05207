"""Task success of the executor over seeded episodes, per task and mode, with its speed.

Every mode runs the same seeds (the same dockings and drift), so closed, open and oracle are
compared episode for episode. Episodes run in worker processes (spawned, each with its own
physics client); each worker builds the site, calibration and localiser once per task.

    python scripts/bench_executor.py --episodes 50 --workers 2 --json

prints one JSON object: for each task and mode the episodes, successes, success rate with its
Wilson 95 % interval, failures by cause, and the speed (simulated over wall time per episode,
building the episode's world included; the once-per-worker setup is reported apart) with
the median wall time of each part of an episode (physics, rendering, the water model, the rest
of the simulation, the controller, and building and scoring).
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import sys
import time
from collections import Counter
from pathlib import Path

import numpy as np

_RUNNERS: dict = {}


def _episode(job: tuple[str, str, int, str]) -> dict:
    from ta40_task.executor import Mode
    from ta40_task.run import EpisodeRunner

    env, task, seed, mode = job
    if (env, task) not in _RUNNERS:
        _RUNNERS[(env, task)] = EpisodeRunner(env, task)
    return _RUNNERS[(env, task)].run(seed, Mode(mode))


def _summary(records: list[dict]) -> dict:
    from ta40_task.campaign import wilson95

    n = len(records)
    wins = sum(r["success"] for r in records)
    rtf = np.array([r["real_time_factor"] for r in records])
    wall = np.array([r["wall_time_s"] for r in records])
    sim = np.array([r["sim_time_s"] for r in records])
    lo, hi = wilson95(wins, n)
    return {
        "episodes": n,
        "successes": wins,
        "success_rate": wins / n if n else None,
        "wilson95": [lo, hi],
        "failures_by_cause": dict(Counter(r["reason"] for r in records if not r["success"])),
        "failed_seeds": [r["seed"] for r in records if not r["success"]],
        "sim_time_s_median": float(np.median(sim)),
        "wall_time_s_median": float(np.median(wall)),
        "real_time_factor_median": float(np.median(rtf)),
        "real_time_factor_min": float(rtf.min()),
        "real_time_factor_total": float(sim.sum() / wall.sum()),
        "relocalisations_median": float(np.median([r["relocalisations"] for r in records])),
        # Where an episode's wall time goes: each part's median, seconds (medians of parts need
        # not add up to the median wall time).
        "wall_breakdown_s_median": {
            k: float(np.median([r["wall_breakdown_s"][k] for r in records]))
            for k in records[0]["wall_breakdown_s"]
        },
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", default="subsea_panel")
    parser.add_argument("--tasks", nargs="+", default=["hot_stab", "valve_turn"])
    parser.add_argument("--modes", nargs="+", default=["closed", "open", "oracle"],
                        choices=["closed", "open", "oracle"])  # fmt: skip
    parser.add_argument("--episodes", type=int, default=50)
    parser.add_argument("--seed", type=int, default=0, help="first seed; episodes use seed..")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", type=Path, help="also write every episode record (JSON lines)")
    parser.add_argument("--json", action="store_true", help="print the summary as JSON")
    args = parser.parse_args(argv)
    if args.episodes < 1 or args.workers < 1:
        parser.error("--episodes and --workers: expected at least 1")

    from ta40_task.bench import package_versions

    seeds = range(args.seed, args.seed + args.episodes)
    jobs = [(args.env, task, s, mode) for task in args.tasks for mode in args.modes for s in seeds]
    t0 = time.perf_counter()
    ctx = multiprocessing.get_context("spawn")
    with ctx.Pool(args.workers) as pool:
        records = pool.map(_episode, jobs, chunksize=1)
    elapsed = time.perf_counter() - t0
    if args.out is not None:
        with args.out.open("w") as f:
            for r in records:
                f.write(json.dumps(r, default=float) + "\n")
    results = {
        task: {mode: _summary([r for r in records if r["task"] == task and r["mode"] == mode])
               for mode in args.modes}
        for task in args.tasks
    }  # fmt: skip
    summary = {
        "benchmark": "executor",
        "env": args.env,
        "seed": args.seed,
        "episodes_per_task_and_mode": args.episodes,
        "workers": args.workers,
        "elapsed_s": elapsed,
        "setup_s_median": float(np.median([r["setup_s"] for r in records])),
        "results": results,
        "versions": package_versions(
            "ta40_task", "numpy", "pybullet", "opencv-python-headless", "ruckig", "gymnasium"
        ),
    }
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        for task, modes in results.items():
            for mode, s in modes.items():
                lo, hi = s["wilson95"]
                print(f"{task:<11} {mode:<7} {s['successes']:>3}/{s['episodes']:<3} "
                      f"[{lo:.2f}, {hi:.2f}]  RTF {s['real_time_factor_median']:.1f}  "
                      f"{s['failures_by_cause']}")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
