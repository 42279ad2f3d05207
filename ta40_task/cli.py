"""The ``ta40`` command.

Every subcommand prints a human-readable summary, or JSON with ``--json``. A user mistake ends
with a one-line reason on stderr and a non-zero exit status, never a traceback.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence

from ta40_task.errors import TA40Error

EXIT_USAGE = 2
EXIT_FAILED = 1


class UsageError(Exception):
    """A command-line argument is wrong."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, not argparse's usage dump
        raise UsageError(f"{self.prog}: {message}")


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}") from None
    if value <= 0:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}")
    return value


def _non_negative_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a non-negative integer, got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"expected a non-negative integer, got {text!r}")
    return value


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="ta40", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    bench = sub.add_parser("bench", help="speed and accuracy benchmarks (JSON with --json)")
    bench_sub = bench.add_subparsers(dest="bench", required=True, parser_class=_Parser)
    b_ik = bench_sub.add_parser("ik", help="analytic IK against PyBullet's numerical IK")
    b_ik.add_argument("--n", type=_positive_int, default=100_000, help="poses in the batch")
    b_ik.add_argument("--seed", type=_non_negative_int, default=0)
    b_ik.add_argument(
        "--pybullet-n",
        type=_positive_int,
        default=1000,
        help="poses given to PyBullet at its defaults",
    )
    b_ik.add_argument(
        "--pybullet-tuned-n",
        type=_positive_int,
        default=200,
        help="poses given to PyBullet at the tuned setting",
    )
    b_ik.add_argument("--repeats", type=_positive_int, default=5, help="timed batch runs")
    b_ik.add_argument("--json", action="store_true", help="print the summary as JSON")
    b_ik.set_defaults(func=_cmd_bench_ik)
    return parser


def _cmd_bench_ik(args: argparse.Namespace) -> int:
    from ta40_task.bench import bench_ik

    if args.pybullet_n > args.n or args.pybullet_tuned_n > args.n:
        raise UsageError("ta40 bench ik: --pybullet-n and --pybullet-tuned-n must not exceed --n")
    result = bench_ik(
        n=args.n,
        seed=args.seed,
        pybullet_n=args.pybullet_n,
        pybullet_tuned_n=args.pybullet_tuned_n,
        repeats=args.repeats,
    )
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        _print_ik_table(result)
    return 0


def _print_ik_table(r: dict) -> None:
    rows = [
        ("poses (seed)", f"{r['n']} ({r['seed']})"),
        ("analytic IK, 8 branches", f"{r['analytic_per_s']:,.0f} poses/s"),
        ("analytic latency, one pose", f"{r['analytic_latency_us']:.0f} us"),
        ("max pose error (exact branches)", f"{r['max_pose_error_m']:.2e} m"),
        ("all solutions exact", str(r["all_solutions_exact"])),
        (
            "PyBullet IK, defaults",
            f"{r['pybullet_per_s']:,.0f} /s, "
            f"{100 * r['pybullet_solved_fraction']:.1f}% solved (n={r['pybullet_n']})",
        ),
        (
            "PyBullet IK, tuned",
            f"{r['pybullet_tuned_per_s']:,.0f} /s, "
            f"{100 * r['pybullet_tuned_solved_fraction']:.1f}% solved (n={r['pybullet_tuned_n']})",
        ),
        ("speedup over PyBullet defaults", f"{r['speedup']:,.0f}x"),
    ]
    width = max(len(k) for k, _ in rows)
    for key, value in rows:
        print(f"{key:<{width}}  {value}")


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``ta40`` console script."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
        return int(args.func(args))
    except UsageError as exc:
        print(str(exc), file=sys.stderr)
        return EXIT_USAGE
    except TA40Error as exc:
        print(f"ta40: {exc}", file=sys.stderr)
        return EXIT_FAILED
    except KeyboardInterrupt:
        print("ta40: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
