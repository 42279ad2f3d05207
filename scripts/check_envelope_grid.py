"""Check a ``ta40 envelope`` search against a brute-force grid of fixed campaigns.

    python scripts/check_envelope_grid.py runs/env_hs/envelope.json runs/grid_a runs/grid_b ...

Each grid directory is a ``ta40 campaign --sweep FIELD=LEVELS`` of the same task, environment
and first seed as the search (a level found in two directories is refused). A grid level's
campaign passes if nothing was damaged and its success reaches the search's
``min_success``; the grid's limit is the highest level that passed below the lowest that
failed (``envelope.grid_limit``). Prints a JSON report: per axis, both limits, whether they
agree within one grid step, and the episodes each used. Exits 1 if they disagree, 2 on bad
input.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections import defaultdict
from pathlib import Path

from ta40_task.apps.campaign import EPISODES_FILE, read_records
from ta40_task.apps.envelope import EnvelopeError, grid_limit
from ta40_task.apps.records import OutcomeClass
from ta40_task.fileio import dumps_strict


def grid_levels(dirs: list[Path], task: str, seed: int) -> dict[float, list]:
    """The records of every grid directory, by sweep level: ``task``'s, from ``seed`` on."""
    levels: dict[float, list] = defaultdict(list)
    owner: dict[float, Path] = {}
    for d in dirs:
        path = d / EPISODES_FILE
        if not path.is_file():
            raise EnvelopeError(f"{d}: no {EPISODES_FILE}")
        for r in read_records(path):
            if r.sweep_value is None:
                raise EnvelopeError(f"{path}: seed {r.seed} has no sweep level")
            if owner.setdefault(r.sweep_value, d) != d:
                other = owner[r.sweep_value]
                raise EnvelopeError(f"{path}: level {r.sweep_value:g} is also in {other}")
            if r.task != task or r.seed < seed:
                raise EnvelopeError(f"{path}: seed {r.seed} of {r.task} is not the search's "
                                    f"({task}, seeds from {seed})")  # fmt: skip
            levels[r.sweep_value].append(r)
    return levels


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("envelope", type=Path, help="the search's envelope.json")
    ap.add_argument("grid", type=Path, nargs="+", help="campaign directories of the grid")
    a = ap.parse_args(argv)
    try:
        report = json.loads(a.envelope.read_text())
        rule = report["rule"]
        levels = grid_levels(a.grid, report["task"], report["seed"])
        out = {"envelope": str(a.envelope), "task": report["task"], "env": report["env"],
               "seed": report["seed"], "min_success": rule["min_success"], "axes": []}  # fmt: skip
        ok = True
        for axis in report["axes"]:
            grid = {}
            for value in axis["grid"]:
                records = levels.get(float(value))
                if not records:
                    raise EnvelopeError(f"grid: no campaign at {axis['axis']}={value:g}")
                k = sum(r.success for r in records)
                damaged = sum(r.outcome_class is OutcomeClass.DAMAGED for r in records)
                grid[float(value)] = (k, len(records), damaged)
            g = grid_limit(grid, rule["min_success"])
            e = axis["design_limit"]
            agree = (g is None) == (e is None) and (g is None or abs(g - e) <= axis["step"] + 1e-9)
            ok = ok and agree
            grid_episodes = sum(n for _, n, _ in grid.values())
            out["axes"].append({
                "axis": axis["axis"], "step": axis["step"],
                "grid": {f"{v:g}": {"successes": k, "episodes": n, "damaged": d}
                         for v, (k, n, d) in grid.items()},
                "grid_limit": g, "envelope_limit": e, "agree_within_a_step": agree,
                "grid_episodes": grid_episodes, "envelope_episodes": axis["episodes"],
                "share_of_grid": axis["episodes"] / grid_episodes,
                "grid_damaged": sum(d for _, _, d in grid.values()),
            })  # fmt: skip
    except (OSError, KeyError, ValueError, EnvelopeError) as exc:
        print(f"check_envelope_grid: {exc}", file=sys.stderr)
        return 2
    print(dumps_strict(out, indent=2))
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
