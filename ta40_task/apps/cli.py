"""The ``ta40`` command.

Every subcommand prints a human-readable summary, or JSON with ``--json``. A user mistake ends
with a one-line reason on stderr and a non-zero exit status, never a traceback. JSON output is
strict (no ``NaN`` or ``Infinity``: None where a value does not apply) and is the only thing on
stdout, whatever the simulator prints meanwhile.
"""

from __future__ import annotations

import argparse
import contextlib
import ctypes
import io
import json
import os
import sys
from collections.abc import Iterator, Sequence
from pathlib import Path

from ta40_task.errors import TA40Error
from ta40_task.fileio import dumps_strict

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


def _non_negative_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a non-negative number, got {text!r}") from None
    if not value >= 0 or value == float("inf"):
        raise argparse.ArgumentTypeError(f"expected a non-negative number, got {text!r}")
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

    b_sim = bench_sub.add_parser("sim", help="physics steps per second and stereo render time")
    b_sim.add_argument("--env", default="subsea_panel", help="environment id, name or YAML path")
    b_sim.add_argument("--seed", type=_non_negative_int, default=0)
    b_sim.add_argument("--steps", type=_positive_int, default=2400, help="physics steps timed")
    b_sim.add_argument("--pairs", type=_positive_int, default=10, help="stereo pairs timed")
    b_sim.add_argument("--json", action="store_true", help="print the summary as JSON")
    b_sim.set_defaults(func=_cmd_bench_sim)

    b_env = bench_sub.add_parser(
        "env", help="env.step with state observations, against panda-gym's PandaPush-v3"
    )
    b_env.add_argument("--env", default="subsea_panel", help="environment id, name or YAML path")
    b_env.add_argument("--seed", type=_non_negative_int, default=0)
    b_env.add_argument("--steps", type=_positive_int, default=200, help="steps per round")
    b_env.add_argument("--rounds", type=_positive_int, default=5, help="rounds, alternated")
    b_env.add_argument("--json", action="store_true", help="print the summary as JSON")
    b_env.set_defaults(func=_cmd_bench_env)

    b_ep = bench_sub.add_parser(
        "episode", help="an episode's wall time by stage, and fixes against their budgets"
    )
    b_ep.add_argument("--env", default="subsea_panel", help="environment id, name or YAML path")
    b_ep.add_argument("--task", default="hot_stab", help="task name or YAML path")
    b_ep.add_argument("--episodes", type=_positive_int, default=10)
    b_ep.add_argument("--seed", type=_non_negative_int, default=0, help="seed of episode 0")
    b_ep.add_argument("--mode", choices=["closed", "open", "oracle"], default="closed")
    b_ep.add_argument("--baseline", type=Path, help="an earlier --json output to compare with")
    b_ep.add_argument("--tolerance", type=_non_negative_float, default=0.2,
                      help="share a stage may grow by before it is flagged")  # fmt: skip
    b_ep.add_argument("--json", action="store_true", help="print the summary as JSON")
    b_ep.set_defaults(func=_cmd_bench_episode)

    render = sub.add_parser("render", help="render the wrist cameras of an environment")
    render.add_argument("--env", required=True, help="environment id, name or YAML path")
    render.add_argument("--seed", type=_non_negative_int, default=0)
    render.add_argument("--out", required=True, help="output directory")
    render.add_argument(
        "--joints", type=_joints, default=None,
        help="q1,...,q6 in radians (default: the survey pose)",
    )  # fmt: skip
    render.add_argument("--no-water", action="store_true", help="skip the underwater model")
    render.add_argument("--json", action="store_true", help="print the meta data as JSON")
    render.set_defaults(func=_cmd_render)

    cal = sub.add_parser("calibrate-cameras", help="stereo and hand-eye calibration of the rig")
    cal.add_argument("--env", required=True, help="environment id, name or YAML path")
    cal.add_argument("--seed", type=_non_negative_int, default=0)
    cal.add_argument("--views", type=_positive_int, default=30, help="arm poses viewing the board")
    cal.add_argument("--no-water", action="store_true", help="calibrate in clear water")
    cal.add_argument("--out", default=None, help="calibration file to write (JSON)")
    cal.add_argument("--json", action="store_true", help="print the report as JSON")
    cal.set_defaults(func=_cmd_calibrate_cameras)

    loc = sub.add_parser("localise", help="localise the base in seeded dockings, scored")
    loc.add_argument("--env", required=True, help="environment id, name or YAML path")
    loc.add_argument("--episodes", type=_positive_int, default=20)
    loc.add_argument("--seed", type=_non_negative_int, default=0)
    loc.add_argument(
        "--calibration",
        default=None,
        help="calibration file (default: calibrate the rig for this site, cached)",
    )
    loc.add_argument("--json", action="store_true", help="print the summary as JSON")
    loc.set_defaults(func=_cmd_localise)

    val = sub.add_parser("validate", help="check a task program over the docking envelope")
    val.add_argument("task", help="task name (hot_stab, valve_turn) or YAML path")
    val.add_argument("--env", required=True, help="environment id, name or YAML path")
    val.add_argument(
        "--samples",
        type=_non_negative_int,
        default=None,
        help="dockings drawn from the envelope besides its 64 corners and the nominal dock "
             "(default: validate's own, as the pytest plugin uses)",
    )
    val.add_argument("--seed", type=_non_negative_int, default=0)
    val.add_argument("--json", action="store_true", help="print the report as JSON")
    val.add_argument("--trajectory", type=Path, metavar="FILE",
                     help="write the nominal dock's planned joint trajectory (.csv or .json)")
    val.add_argument("--envelope-png", type=Path, metavar="FILE",
                     help="draw the dockings tried and the safe envelope (.png)")
    val.set_defaults(func=_cmd_validate)

    run = sub.add_parser("run", help="run one task episode on the simulated site, scored")
    run.add_argument("--env", required=True, help="environment id, name or YAML path")
    run.add_argument("--task", required=True, help="task name or YAML path")
    run.add_argument("--seed", type=_non_negative_int, default=0)
    run.add_argument("--mode", choices=["closed", "open", "oracle"], default="closed")
    run.add_argument("--gui", action="store_true", help="show PyBullet's GUI")
    model_help = "calibrated arm model from ta40 calibrate (default: the nominal DH model)"
    run.add_argument("--robot-model", type=Path, metavar="FILE", help=model_help)
    run.add_argument("--video", type=Path, metavar="FILE",
                     help="film the episode from behind the ROV into this MP4 file")  # fmt: skip
    run.add_argument("--json", action="store_true", help="print the outcome as JSON")
    run.set_defaults(func=_cmd_run)

    cal = sub.add_parser("calibrate", help="kinematic calibration of the arm (GEC method)")
    cal.add_argument("--env", required=True, help="environment id, name or YAML path")
    cal.add_argument("--poses", type=_positive_int, default=40, help="measured poses")
    cal.add_argument("--noise-mm", type=_non_negative_float, default=0.1,
                     help="tracker noise, 1 sigma per axis (tracker method)")  # fmt: skip
    cal.add_argument("--method", choices=["tracker", "camera"], default="tracker",
                     help="tracker: an external tracker on the flange origin; camera: the wrist "
                          "camera viewing a board on the ROV")  # fmt: skip
    cal.add_argument("--measure", choices=["position", "pose"], default="position",
                     help="tracker method: the flange origin's position (25 errors), or its "
                          "full pose with a 6-DOF probe (30 errors, the flange's orientation "
                          "among them: what the wrist cameras need); noise --noise-mm in mm "
                          "and the same number in mrad")  # fmt: skip
    cal.add_argument("--seed", type=_non_negative_int, default=0)
    cal.add_argument("--out", type=Path, default=Path("ta40_arm_model.json"),
                     help="where to save the identified model (JSON)")  # fmt: skip
    cal.add_argument("--json", action="store_true", help="print the report as JSON")
    cal.set_defaults(func=_cmd_calibrate)

    camp = sub.add_parser("campaign", help="many seeded episodes: success statistics under drift")
    camp.add_argument("--env", required=True, help="environment id, name or YAML path")
    camp.add_argument("--task", required=True, help="task name or YAML path")
    camp.add_argument("--episodes", type=_positive_int, default=20, help="per sweep value")
    camp.add_argument("--seed", type=_non_negative_int, default=0, help="seed of episode 0")
    camp.add_argument("--mode", choices=["closed", "open", "oracle"], default="closed")
    camp.add_argument("--workers", type=_positive_int, default=2)
    camp.add_argument("--backend", choices=["local", "ray"], default="local")
    camp.add_argument("--address", help="Ray cluster address (default: a local Ray instance)")
    camp.add_argument("--out", type=Path, required=True, help="output directory")
    camp.add_argument("--resume", action="store_true", help="continue the campaign in --out")
    camp.add_argument("--sweep", metavar="FIELD=V1,V2,...",
                      help="sweep an environment field, e.g. drift.sigma_mm=0,5,10,20")  # fmt: skip
    camp.add_argument("--robot-model", type=Path, metavar="FILE", help=model_help)
    camp.add_argument("--json", action="store_true", help="print the summary as JSON")
    camp.set_defaults(func=_cmd_campaign)

    sites = sub.add_parser("sites", help="judge the setup and the loop on seeded random sites")
    sites.add_argument("--count", type=_positive_int, default=100, help="sites")
    sites.add_argument("--seed", type=_non_negative_int, default=0, help="seeds the sites")
    sites.add_argument("--task", choices=["hot_stab", "valve_turn"], default="hot_stab")
    sites.add_argument("--closed", type=_positive_int, default=1, help="closed-loop episodes each")
    sites.add_argument("--open", type=_non_negative_int, default=1, help="open-loop episodes each")
    sites.add_argument("--workers", type=_positive_int, default=2)
    sites.add_argument("--rigs", type=_non_negative_int, default=0,
                       help="a fleet of this many rigs that the sites share in turn, "
                            "calibrated once per rig and water (0: each site its own)")  # fmt: skip
    sites.add_argument("--out", type=Path, required=True,
                       help="output directory (sites already recorded there are kept)")  # fmt: skip
    sites.add_argument("--json", action="store_true", help="print the summary as JSON")
    sites.set_defaults(func=_cmd_sites)

    env = sub.add_parser("envelope", help="up to what sea state a task holds: an adaptive search")
    env.add_argument("env", help="environment id, name or YAML path")
    env.add_argument("--task", required=True, help="task name or YAML path")
    env.add_argument("--axis", action="append", required=True, metavar="FIELD=LO:HI:STEP",
                     help="a sea-state field of the environment file and its grid, e.g. "
                          "drift.gust_amplitude_mm=0:300:20; repeat for more")  # fmt: skip
    env.add_argument("--min-success", type=float, default=0.9,
                     help="the success a level must keep (default 0.9)")  # fmt: skip
    env.add_argument("--tolerance", type=float, default=0.1,
                     help="a level passes early once its Wilson lower bound reaches "
                          "min-success minus this (default 0.1)")  # fmt: skip
    env.add_argument("--batch", type=_positive_int, default=10, help="episodes added at a time")
    env.add_argument("--max-episodes", type=_positive_int, default=50,
                     help="most episodes at one level")  # fmt: skip
    env.add_argument("--alpha", type=float, default=None,
                     help="operational limit = alpha x design limit (default 0.89, DNV-ST-N001)")
    env.add_argument("--seed", type=_non_negative_int, default=0, help="seed of episode 0")
    env.add_argument("--workers", type=_positive_int, default=2)
    env.add_argument("--backend", choices=["local", "ray"], default="local")
    env.add_argument("--address", help="Ray cluster address (default: a local Ray instance)")
    env.add_argument("--out", type=Path, required=True, help="output directory")
    env.add_argument("--resume", action="store_true", help="continue the search in --out")
    env.add_argument("--json", action="store_true", help="print envelope.json")
    env.set_defaults(func=_cmd_envelope)

    plan = sub.add_parser("plan", help="the dive plan: one self-contained HTML page and its JSON")
    plan.add_argument("env", help="environment id, name or YAML path")
    plan.add_argument("--task", action="append", required=True, metavar="TASK",
                      help="a program (name or YAML path); repeat for more")  # fmt: skip
    plan.add_argument("--out", type=Path, required=True, help="directory for plan.html")
    plan.add_argument("--envelope", type=Path, action="append", default=[], metavar="DIR",
                      help="an earlier ta40 envelope search of this site for one of the "
                           "programs; repeat for more")  # fmt: skip
    plan.add_argument("--axis", action="append", default=[], metavar="FIELD=LO:HI:STEP",
                      help="search this sea-state axis now for every program without an "
                           "earlier search (ta40 envelope's rule); repeat for more")  # fmt: skip
    plan.add_argument("--seed", type=_non_negative_int, default=0)
    plan.add_argument("--workers", type=_positive_int, default=2)
    plan.add_argument("--json", action="store_true", help="print plan.json")
    plan.set_defaults(func=_cmd_plan)

    site = sub.add_parser("site", help="what a site offers before anything moves, and warnings")
    site.add_argument("env", help="environment id, name or YAML path")
    site.add_argument("--out", type=Path, required=True, help="directory for site.json and PNGs")
    site.add_argument("--task", action="append", default=[], metavar="TASK",
                      help="a program of yours (name or YAML path): its reach per interface; "
                           "repeat for more")  # fmt: skip
    site.add_argument("--json", action="store_true", help="print the report as JSON")
    site.set_defaults(func=_cmd_site)
    return parser


def _cmd_envelope(args: argparse.Namespace) -> int:
    from ta40_task.apps.campaign import Backend
    from ta40_task.apps.envelope import (
        DEFAULT_ALPHA,
        Axis,
        EnvelopeSpec,
        StoppingRule,
        run_envelope,
    )

    spec = EnvelopeSpec(
        env=args.env, task=args.task, axes=tuple(Axis.parse(a) for a in args.axis),
        rule=StoppingRule(args.min_success, args.tolerance, args.batch, args.max_episodes),
        seed=args.seed, workers=args.workers, backend=Backend(args.backend), out=args.out,
        alpha=DEFAULT_ALPHA if args.alpha is None else args.alpha, address=args.address,
        resume=args.resume,
    )  # fmt: skip
    report = run_envelope(spec)
    if args.json:
        _print_json(report)
        return 0
    for a in report["axes"]:
        if a["design_limit"] is None:
            limit = f"below the grid: it fails at {a['lo']:g}"
        elif a["beyond_grid"]:
            limit = f"at least {a['design_limit']:g} (the grid's top; it holds there)"
        else:
            limit = (f"design limit {a['design_limit']:g}, operational {a['operational_limit']:.3g}"
                     f" (alpha {report['alpha']:g}); it fails at {a['first_failing']:g}")
        print(f"{a['axis']}: {limit}; {a['episodes']} episodes, {a['damaged']} damaged")
        for r in a["levels"]:
            print(f"  {r['value']:>8g}  {r['successes']:>3}/{r['episodes']:<3} "
                  f"({100 * r['wilson95'][0]:.0f}..{100 * r['wilson95'][1]:.0f} %)  "
                  f"{r['damaged']} damaged  {r['decision']}")
    print(f"results in {args.out}")
    return 0


def _cmd_plan(args: argparse.Namespace) -> int:
    from ta40_task.apps.campaign import Backend
    from ta40_task.apps.envelope import Axis, EnvelopeSpec, StoppingRule
    from ta40_task.apps.plan import make_plan

    spec = None
    if args.axis:
        spec = EnvelopeSpec(
            env=args.env, task=args.task[0], axes=tuple(Axis.parse(a) for a in args.axis),
            rule=StoppingRule(), seed=args.seed, workers=args.workers, backend=Backend.LOCAL,
            out=args.out / "envelope", resume=True,
        )  # fmt: skip
    plan = make_plan(args.env, tuple(args.task), args.out, envelope_dirs=tuple(args.envelope),
                     search=spec, seed=args.seed)  # fmt: skip
    if args.json:
        _print_json(plan)
        return 0
    for p in plan["programs"]:
        r = p["report"]
        print(f"{p['task']}: {r['verdict']}, predicted success "
              f"{100 * r['predicted_success']['p']:.0f} %")  # fmt: skip
        for lim in p["limits"]:
            print(f"  {lim['axis']}: design limit {lim['design_limit']}, operational "
                  f"{lim['operational_limit']:.3g}" if lim["operational_limit"] is not None
                  else f"  {lim['axis']}: no level held")  # fmt: skip
    print(f"{len(plan['warnings'])} warnings; the plan in {args.out / 'plan.html'}")
    return 0


def _cmd_site(args: argparse.Namespace) -> int:
    from ta40_task.apps.site_report import site_report

    report = site_report(args.env, args.out, tasks=tuple(args.task))
    if args.json:
        _print_json(report)
    else:
        s, c = report["survey_views"], report["calibration_views"]
        print(f"{report['env']}: {s['feasible']} of {s['searched']} survey views feasible; "
              f"{c['views_planned']} of {c['asked']} calibration views planned")  # fmt: skip
        for name, r in report["interfaces"].items():
            print(f"  {name:<8} {r['program']:<10} reached from {r['reachable_fraction']:.0%} "
                  f"of the envelope; {r['features_around']:.0f} features per cell around it")
        for prog, per in report["programs"].items():
            for name, r in per.items():
                print(f"  {prog}: {name} reached from {r['reachable_fraction']:.0%} of the "
                      "envelope")
        for w in report["warnings"]:
            print(f"  warning: {w}")
        print(f"  report in {args.out / 'site.json'}")
    return 0


def _cmd_sites(args: argparse.Namespace) -> int:
    from ta40_task.apps.sites import SiteTrial, run_trial
    from ta40_task.config import TaskName

    trial = SiteTrial(count=args.count, seed=args.seed, task=TaskName(args.task),
                      closed=args.closed, open=args.open, workers=args.workers,
                      rigs=args.rigs)  # fmt: skip
    summary = run_trial(trial, args.out)
    if args.json:
        _print_json(summary)
        return 0
    a = summary["all"]
    print(f"{a['sites']} sites, {summary['calibration_sessions']} calibration sessions; "
          f"{a['damaged_closed']} closed-loop episodes damaged; summary in "
          f"{args.out / 'summary.json'}")  # fmt: skip

    def line(label: str, b: dict, extra: str = "") -> None:
        rate = "n/a" if b["success_rate"] is None else (
            f"{b['success_rate']:.0%} (95 % {b['wilson95'][0]:.0%}..{b['wilson95'][1]:.0%})")
        failed = f", {b['setup_failed']} whose setup failed" if b["setup_failed"] else ""
        print(f"  {label:<32} {b['sites']:>4} sites{failed}: {b['successes']}/{b['episodes']} "
              f"closed-loop episodes succeeded, {rate}{extra}")  # fmt: skip

    print("by verdict:")
    for verdict, b in summary["by_verdict"].items():
        if b["sites"]:
            line(verdict, b)
    pred = summary["prediction"]
    print("by predicted success:" + ("" if pred["brier"] is None
                                     else f" (Brier score {pred['brier']:.3f})"))  # fmt: skip
    for name, b in pred["bins"].items():
        if b["sites"]:
            inside = b["prediction_inside_wilson95"]
            line(name, b, f"; mean predicted {b['mean_predicted']:.0%}, "
                          f"{'inside' if inside else 'OUTSIDE'} the interval")  # fmt: skip
    for why in summary["setup_refusals"]:
        print(f"  setup refused: {why}")
    return 0


def _cmd_calibrate(args: argparse.Namespace) -> int:
    from ta40_task.arm_model import save_arm_model
    from ta40_task.config import load_env
    from ta40_task.sim.arm_calibration import run_camera_session, run_tracker_session
    from ta40_task.sim.calibration_site import calibration_for_env

    if args.out.suffix.lower() != ".json":
        raise UsageError(f"--out {args.out}: expected a .json file name")
    if args.method != "tracker" and args.measure != "position":
        raise UsageError("ta40 calibrate: --measure pose needs --method tracker")
    cfg = load_env(args.env)
    if args.method == "tracker":
        result, report = run_tracker_session(
            cfg, args.seed, args.poses, args.noise_mm, measure_pose=args.measure == "pose"
        )
    else:
        calib = calibration_for_env(cfg, seed=0)
        result, report = run_camera_session(cfg, args.seed, args.poses, calib)
    report["model_file"] = str(save_arm_model(args.out, result, report))
    if args.json:
        _print_json(report)
    else:
        print(f"{report['n_params']} errors from {args.poses} poses (condition "
              f"{report['condition_number']:.1f}): held-out RMS {report['rms_before_mm']:.2f} mm "
              f"before, {report['rms_after_mm']:.3f} mm after; model in {args.out}")  # fmt: skip
    return 0


def _cmd_campaign(args: argparse.Namespace) -> int:
    from ta40_task.apps.campaign import Backend, CampaignSpec, Sweep, run_campaign
    from ta40_task.control.executor import Mode

    spec = CampaignSpec(
        env=args.env, task=args.task, episodes=args.episodes, seed=args.seed,
        mode=Mode(args.mode), workers=args.workers, backend=Backend(args.backend),
        out=args.out, address=args.address, resume=args.resume,
        sweep=None if args.sweep is None else Sweep.parse(args.sweep),
        robot_model=args.robot_model,
    )  # fmt: skip
    summary = run_campaign(spec)
    if args.json:
        _print_json(summary)
        return 0
    lo, hi = summary["wilson95"]
    rows = [
        ("task / env", f"{summary['task']} on {summary['env']} ({summary['mode']})"),
        ("episodes", f"{summary['episodes']} (seeds "
                     + ", ".join(f"{a}..{b}" if b > a else f"{a}" for a, b in
                                 summary["seed_ranges"]) + ")"),
        ("success", f"{summary['successes']}/{summary['episodes']} = "
                    f"{100 * summary['success_rate']:.1f} %  (Wilson 95 % {100 * lo:.1f}.."
                    f"{100 * hi:.1f} %)"),
        ("failures by cause", ", ".join(f"{k} {v}" for k, v in
                                        summary["failures_by_cause"].items()) or "none"),
    ]  # fmt: skip
    if len(summary["steps"]) > 1:
        for k, st in enumerate(summary["steps"]):
            rows.append((f"step {k + 1} ({st['interface']})",
                         f"{st['successes']}/{summary['episodes']} succeeded, "
                         f"{st['completed']} carried out: {st['name']}"))  # fmt: skip
    if summary["seat_checks"]:
        rows.append(("camera mount", f"{summary['seats_doubted']} of {summary['seat_checks']} "
                                     "seats put the tool off its stop"))  # fmt: skip
    fix = summary["base_err_mm"]["survey_fix"]
    if fix["n"]:
        rows.append(("survey fix error", f"median {fix['median']:.2f} mm, p95 {fix['p95']:.2f} mm"))
    budgets = [f"{kind} p99 {f['p99']:.0f} ms, {f['over_budget']} of {f['n']} over "
               f"{f['budget_ms']:.0f} ms" for kind, f in summary["fix_processing_ms"].items()
               if f["n"]]  # fmt: skip
    if budgets:
        rows.append(("fix processing", "; ".join(budgets)))
    if summary["episodes_per_min"] is not None:
        rows.append(("throughput", f"{summary['episodes_per_min']:.1f} episodes/min, real-time "
                                   f"factor {summary['real_time_factor']:.1f}"))  # fmt: skip
    for v in summary.get("sweep", {}).get("by_value", []):
        rows.append((f"{summary['sweep']['path']}={v['value']:g}",
                     f"{v['successes']}/{v['episodes']} succeeded"))  # fmt: skip
    rows.append(("results", str(args.out)))
    width = max(len(k) for k, _ in rows)
    for key, value in rows:
        print(f"{key:<{width}}  {value}")
    return 0


def _print_json(obj: object) -> None:
    """Print ``obj`` as strict JSON: non-finite numbers become null, never ``NaN``."""
    print(dumps_strict(obj, indent=2))


@contextlib.contextmanager
def _stdout_for_json_only() -> Iterator[None]:
    """Keep stdout for the JSON alone: while the command runs, whatever is written to file
    descriptor 1 (PyBullet's GUI and C code print there) goes to stderr, and what Python
    prints is held back and written to the real stdout at the end."""
    sys.stdout.flush()
    try:
        saved = os.dup(1)
    except OSError:  # no stdout at all: nothing to keep clean
        yield
        return
    real, held = sys.stdout, io.StringIO()
    os.dup2(2, 1)
    sys.stdout = held
    try:
        yield
    finally:
        sys.stdout = real
        _flush_c_stdio()  # C's buffer would otherwise reach the real stdout at exit
        os.dup2(saved, 1)
        os.close(saved)
        real.write(held.getvalue())
        real.flush()


def _flush_c_stdio() -> None:
    with contextlib.suppress(OSError, AttributeError, TypeError):  # no C library (not POSIX)
        ctypes.CDLL(None).fflush(None)


def _check_run_inputs(args: argparse.Namespace) -> None:
    """Validate every input of ``ta40 run`` before anything is built (the calibration and the
    localiser take seconds to minutes): each error names the file, the field and the reason."""
    from ta40_task.arm_model import load_arm_model
    from ta40_task.config import load_env
    from ta40_task.panel.cad import PanelCAD
    from ta40_task.tasks.plan import check_frames
    from ta40_task.tasks.schema import load_task

    if args.video is not None and args.video.suffix.lower() != ".mp4":
        raise UsageError(f"--video {args.video}: expected a .mp4 file name")
    if args.gui:
        from ta40_task.errors import DisplayUnavailableError
        from ta40_task.sim.bullet import require_display

        try:
            require_display()
        except DisplayUnavailableError as exc:
            raise DisplayUnavailableError(f"--gui: {exc}") from None
    cfg = load_env(args.env)
    check_frames(load_task(args.task), PanelCAD.from_config(cfg))
    if args.robot_model is not None:
        load_arm_model(args.robot_model)


def _cmd_run(args: argparse.Namespace) -> int:
    from ta40_task.apps.run import run_episode
    from ta40_task.control.executor import Mode

    _check_run_inputs(args)
    result = run_episode(args.env, args.task, args.seed, Mode(args.mode), gui=args.gui,
                         video=args.video, robot_model=args.robot_model)  # fmt: skip
    if args.json:
        _print_json(result.to_json())
    else:
        print(f"{result.task} ({result.mode.value}): success={result.success} "
              f"reason={result.reason} base_err={result.base_err_mm:.2f} mm "
              f"sim {result.sim_time_s:.1f} s in {result.wall_time_s:.1f} s")  # fmt: skip
        if len(result.steps) > 1:
            for k, st in enumerate(result.steps):
                state = "success" if st.success else (
                    "not carried out" if not st.completed else "failed")  # fmt: skip
                print(f"  step {k + 1} {st.name} ({st.interface}): {state}")
    return 0


def _cmd_validate(args: argparse.Namespace) -> int:
    from ta40_task.apps.validate import validate_program

    samples = {} if args.samples is None else {"samples": args.samples}
    report = validate_program(args.task, args.env, seed=args.seed, trajectory_out=args.trajectory,
                              envelope_png=args.envelope_png, **samples)  # fmt: skip
    if args.json:
        _print_json(report)
    else:
        _print_verdict(report)
    if report["verdict"] != "infeasible":
        return 0
    # Like every failure, one line on stderr; the report above says the rest.
    print(f"ta40: validate {args.task}: infeasible: {report['verdict_reasons'][0]}",
          file=sys.stderr)  # fmt: skip
    return EXIT_FAILED


def _print_verdict(report: dict) -> None:
    """``ta40 validate``'s report for a person: the verdict, its box, the prediction."""
    verdict = report["verdict"]
    box = report["docking_box"]
    if verdict == "feasible if docked within BOX":
        x, y, z, roll, pitch, yaw = box["half_widths_mm_deg"]
        verdict = (f"feasible if docked within +-{x:.0f}, {y:.0f}, {z:.0f} mm and +-{roll:.1f}, "
                   f"{pitch:.1f}, {yaw:.1f} deg of the nominal dock ({box['scale']:.0%} of the "
                   "envelope)")  # fmt: skip
    p = report["predicted_success"]
    reach, passed = report["envelope_reach"], report["envelope_pass"]
    print(f"{report['task']} on {report['env']}: {verdict}")
    print(f"  predicted closed-loop success {p['p']:.0%} (95 % {p['interval'][0]:.0%} to "
          f"{p['interval'][1]:.0%}), for a docking drawn from the envelope")  # fmt: skip
    if reach["of"]:
        print(f"  the executor can carry it out from {reach['passed']} of {reach['of']} drawn "
              f"dockings, with the margins from {passed['passed']}")  # fmt: skip
    preview = report["survey_preview"]
    if preview is not None:
        print(f"  survey preview: {preview['localised']} of {preview['surveys']} localised, "
              f"{preview['water']} water, {preview['calibration']}")  # fmt: skip
    loop = p["factors"]["loop"]
    print(f"  the loop's record: {loop['passed']} of {loop['of']} on {loop['source']}, "
          f"{loop['share']:.3f} for its next episode")  # fmt: skip
    for why in report["verdict_reasons"]:
        print(f"  - {why}")
    for why in report["warnings"]:
        print(f"  warning: {why}")
    for name, rate in report["waypoint_pass_rate"].items():
        print(f"  {name:<14} {100 * rate:5.1f}% of dockings pass")


def _cmd_calibrate_cameras(args: argparse.Namespace) -> int:
    from ta40_task.config import load_env
    from ta40_task.sim.calibration_site import CalibrationRefusedError, run_calibration

    cfg = load_env(args.env)
    try:
        calib, report = run_calibration(cfg, args.seed, args.views, water=not args.no_water)
    except CalibrationRefusedError as exc:
        # The figures that failed, then the one line of every failure.
        report = {"accepted": False, "refusal": str(exc), "gate": exc.gate,
                  "repairs": list(exc.repairs)}  # fmt: skip
        if args.json:
            _print_json(report)
        else:
            _print_gate(exc.gate)
        print(f"ta40: {args.env}: {_one_line(str(exc))}", file=sys.stderr)
        return EXIT_FAILED
    if args.out:
        report["calibration_file"] = str(calib.save(args.out))
    if args.json:
        _print_json(report)
    else:
        for key, value in report.items():
            if isinstance(value, float):
                print(f"{key:<22}  {value:.4g}")
        for repair in report["repairs"]:
            print(f"repaired: {repair}")
        _print_gate(report["gate"])
    return 0


def _print_gate(gate: dict | None) -> None:
    """A calibration gate's figures against their limits, one a line."""
    if gate is None:
        return
    print("gate " + ("passed" if gate["passed"] else "FAILED"))
    for name, f in gate["figures"].items():
        value = "n/a" if f["value"] is None else f"{f['value']:.4g}"
        print(f"  {name:<20}  {value:>10}  limit {f['limit']:g}  {'ok' if f['ok'] else 'FAIL'}")


def _cmd_localise(args: argparse.Namespace) -> int:
    from ta40_task.apps.localise import run_localise
    from ta40_task.vision.rig import StereoCalibration

    calib = StereoCalibration.load(args.calibration) if args.calibration else None
    result = run_localise(args.env, args.episodes, args.seed, calib,
                          calibration_source=args.calibration or "")  # fmt: skip
    if args.json:
        _print_json(result)
    else:
        fails = result["failures_by_reason"]
        print(f"localised {result['localised']}/{result['n']} (failures {fails})")
        for key in ("pos_err_mm", "rot_err_deg", "latency_ms"):
            print(
                f"{key:<12}  "
                + "  ".join(f"{k} {v:.3g}" for k, v in result[key].items() if v is not None)
            )
    return 0


def _joints(text: str):
    import math

    parts = text.split(",")
    try:
        values = [float(p) for p in parts]
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected 6 comma-separated radians, got {text!r}"
        ) from None
    if len(values) != 6 or not all(math.isfinite(v) for v in values):
        raise argparse.ArgumentTypeError(f"expected 6 comma-separated radians, got {text!r}")
    return values


def _cmd_bench_sim(args: argparse.Namespace) -> int:
    from ta40_task.apps.bench import bench_sim

    result = bench_sim(args.env, args.seed, args.steps, args.pairs)
    if args.json:
        _print_json(result)
    else:
        for key in ("physics_steps_per_s", "real_time_factor", "stereo_pair_ms",
                    "stereo_pair_water_ms"):  # fmt: skip
            print(f"{key:<22}  {result[key]:.1f}")
    return 0


def _cmd_bench_env(args: argparse.Namespace) -> int:
    from ta40_task.apps.bench import bench_env

    result = bench_env(args.env, args.seed, args.steps, args.rounds)
    if args.json:
        _print_json(result)
    else:
        for name, f in result["envs"].items():
            print(f"{name:<24}  {f['steps_per_s']:.0f} steps/s  "
                  f"{f['sim_s_per_wall_s']:.1f} simulated s per wall s")  # fmt: skip
        ratio = result["sim_s_per_wall_s_vs_panda"]
        print("against PandaPush-v3: " + ("not installed (pip install .[bench])" if ratio is None
                                          else f"{ratio:.2f}x"))  # fmt: skip
    return 0


def _cmd_bench_episode(args: argparse.Namespace) -> int:
    from ta40_task.apps.bench import (
        BenchBaselineError,
        baseline_figures,
        bench_episode,
        compare_budget,
    )

    baseline = None
    if args.baseline is not None:  # read before anything runs: a bad file wastes no episodes
        try:
            baseline = json.loads(args.baseline.read_text())
        except UnicodeDecodeError:
            raise BenchBaselineError(f"{args.baseline}: not a text file") from None
        except json.JSONDecodeError as exc:
            raise BenchBaselineError(f"{args.baseline}: not JSON ({exc.msg}, line {exc.lineno})"
                                     ) from None  # fmt: skip
        if not isinstance(baseline, dict) or baseline.get("benchmark") != "episode":
            raise BenchBaselineError(f"{args.baseline}: not an output of ta40 bench episode --json")
        try:
            baseline = baseline_figures(baseline)
        except BenchBaselineError as exc:
            raise BenchBaselineError(f"{args.baseline}: {exc}") from None
    result = bench_episode(args.env, args.task, args.episodes, args.seed, args.mode)
    if baseline is not None:
        result["regressions"] = compare_budget(result, baseline, args.tolerance)
        result["baseline"] = str(args.baseline)
        result["tolerance"] = args.tolerance
    if args.json:
        _print_json(result)
    else:
        for stage, spread in result["stages_s"].items():
            print(f"{stage:<18}  median {spread['median']:.3f} s  p95 {spread['p95']:.3f} s")
        for kind, f in result["fixes"].items():
            if f["n"]:
                print(f"{kind + ' fixes':<18}  median {f['median_ms']:.0f} ms  p99 "
                      f"{f['p99_ms']:.0f} ms  budget {f['budget_ms']:.0f} ms  "
                      f"overran {len(f['overruns'])} of {f['n']}")  # fmt: skip
        ref = result["tracker_refreshes"]
        if ref["n"]:
            print(f"{'tracker refreshes':<18}  median {ref['median_ms']:.0f} ms  p99 "
                  f"{ref['p99_ms']:.0f} ms  ({ref['n']}, after their fixes' estimates)")
        for reg in result.get("regressions", []):
            print(f"REGRESSION {reg['stage']} {reg['figure']}: {reg['baseline_s']:.3f} s -> "
                  f"{reg['now_s']:.3f} s")  # fmt: skip
    return 1 if result.get("regressions") else 0


def _cmd_render(args: argparse.Namespace) -> int:
    from ta40_task.apps.render import render_to_dir

    meta = render_to_dir(args.env, args.seed, args.out, args.joints, water=not args.no_water)
    if args.json:
        _print_json(meta)
    else:
        print(
            f"wrote left.png, right.png, left_depth.npy, right_depth.npy, meta.json to {args.out}"
        )
    return 0


def _cmd_bench_ik(args: argparse.Namespace) -> int:
    from ta40_task.apps.bench import bench_ik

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
        _print_json(result)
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
        with _stdout_for_json_only() if getattr(args, "json", False) else contextlib.nullcontext():
            return int(args.func(args))
    except UsageError as exc:
        print(_one_line(str(exc)), file=sys.stderr)
        return EXIT_USAGE
    except TA40Error as exc:
        print(f"ta40: {_one_line(str(exc))}", file=sys.stderr)
        return EXIT_FAILED
    except OSError as exc:  # a file the command writes or reads that the library did not name
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"ta40: {where}{_one_line(exc.strerror or str(exc))}", file=sys.stderr)
        return EXIT_FAILED
    except KeyboardInterrupt:
        print("ta40: interrupted", file=sys.stderr)
        return 130


def _one_line(text: str) -> str:
    """The error contract is one line: a message quoting a value with a newline keeps to it."""
    return " ".join(text.split("\n"))


if __name__ == "__main__":
    sys.exit(main())
