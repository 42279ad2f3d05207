"""Measure the closed loop's record, the factor ``ta40 validate``'s predicted success takes for
what the loop itself does where the arm reaches and the cameras localise.

For each tool (the hot stab, ``hot_stab``; the torque tool, ``valve_turn``) a closed-loop
campaign runs on ``subsea_panel``: its successes, damaged episodes, seeds and the commit are the
record on the reference site. A finished site trial (``ta40 sites``) of the same code can be
folded in with ``--sites DIR``: the loop's record over the trial's sites that ``validate``
called feasible, in all and by face style, which is what ``validate`` predicts from for any
site but the reference one. The record is written to ``ta40_task/apps/loop_record.json``
(atomically). Run it again after changing the loop (``control/``): the record is the loop's,
not the site's.

    python scripts/measure_loop.py --episodes 200 --workers 2 --out runs/loop
    python scripts/measure_loop.py --keep-reference --sites runs/sites_hot_stab

``--keep-reference`` keeps the reference campaigns' record as it is and only folds the trials
in. Prints the record as JSON.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

from ta40_task.apps.campaign import Backend, CampaignSpec, run_campaign, wilson95
from ta40_task.apps.sites import loop_on_sites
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
    ap.add_argument("--sites", type=Path, action="append", default=[], metavar="DIR",
                    help="a finished ta40 sites trial to fold in (its task's tool); repeatable")
    ap.add_argument("--keep-reference", action="store_true",
                    help="keep the reference campaigns' record instead of running them")
    ap.add_argument("--record", type=Path, default=LOOP_RECORD, help="the record file")
    args = ap.parse_args(argv)
    if args.episodes < 1 or args.workers < 1:
        ap.error("--episodes and --workers: expected positive integers")
    try:
        trials = [_trial(d) for d in args.sites]
    except ValueError as exc:
        ap.error(str(exc))
    tools = [t for t, _ in trials]
    if len(set(tools)) != len(tools):
        ap.error("--sites: two trials of the same tool's program")
    if args.keep_reference:
        try:
            old = json.loads(args.record.read_text())
            by_tool = {t: {k: v for k, v in e.items() if k != "sites"}
                       for t, e in old["by_tool"].items()}  # fmt: skip
            command, commit = old.get("command"), old.get("commit")
        except (OSError, ValueError, KeyError, TypeError, AttributeError) as exc:
            ap.error(f"--keep-reference: {args.record} holds no loop record to keep "
                     f"({type(exc).__name__})")  # fmt: skip
    else:
        by_tool = _reference(args)
        command = f"python scripts/measure_loop.py --episodes {args.episodes}"
        commit = _commit()
    for tool, sites in trials:
        by_tool[tool]["sites"] = sites
    record = {
        "format": LOOP_RECORD_FORMAT,
        "what": "closed-loop success per tool: on the reference site, and over generated sites "
                "validate called feasible (sites): the loop's own record",
        "command": command,
        "commit": commit,
        "by_tool": by_tool,
    }
    text = dumps_strict(record, indent=2) + "\n"
    write_atomic(args.record, lambda p: Path(p).write_text(text))
    json.dump(record, sys.stdout, indent=2)
    print()
    return 0


def _trial(directory: Path) -> tuple[str, dict]:
    """A finished site trial's tool and its record (``loop_on_sites``).

    Raises:
        ValueError: If the directory holds no finished trial, or its task is not a tool's
            program; the message names the directory.
    """
    try:
        summary = json.loads((directory / "summary.json").read_text())
        lines = (directory / "sites.jsonl").read_text().splitlines()
        records = [json.loads(line) for line in lines if line.strip()]
    except (OSError, ValueError) as exc:
        raise ValueError(f"--sites {directory}: no finished ta40 sites trial "
                         f"({type(exc).__name__})") from None  # fmt: skip
    tool = next((t for t, (task, _) in TASKS.items() if task == summary.get("task")), None)
    if tool is None:
        raise ValueError(f"--sites {directory}: task {summary.get('task')!r}, expected one of "
                         f"{sorted(task for task, _ in TASKS.values())}")  # fmt: skip
    if len(records) != summary.get("count"):
        raise ValueError(f"--sites {directory}: {len(records)} site records of "
                         f"{summary.get('count')}: finish the trial first")  # fmt: skip
    return tool, {**loop_on_sites(records, summary), "command": _sites_command(summary),
                  "folded_at_commit": _commit()}


def _sites_command(summary: dict) -> str:
    return (f"ta40 sites --count {summary['count']} --seed {summary['seed']} --task "
            f"{summary['task']} --closed {summary['closed_per_site']} --open "
            f"{summary['open_per_site']} --rigs {summary['rigs']}")


def _reference(args) -> dict:
    """The reference campaigns, one per tool: their record."""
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
    return by_tool


if __name__ == "__main__":
    raise SystemExit(main())
