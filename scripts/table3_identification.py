"""The dissertation's Table 3 experiment, and the same extended with noise and held-out poses.

Each run injects random generalized errors, measures the flange origin at random poses, and
identifies the 25 independent errors (``ta40_task.kinematics.identify``).

1. As the dissertation: errors in the 25 independent parameters, noise-free positions from the
   linearised model, one linear solve; the largest parameter error over the runs.
2. The exact error chain (still noise-free), after Levenberg-Marquardt: the largest parameter
   error and the held-out position error.
3. All 42 errors present (as on a real arm), tracker noise, poses chosen for observability:
   the held-out RMS before and after.

    python scripts/table3_identification.py --runs 500 --json
"""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np

from ta40_task.kinematics import TA40, fk
from ta40_task.kinematics.calibration import (
    ERROR_LABELS,
    dissertation_columns,
    fk_with_errors,
    identification_jacobian,
    identify,
    select_poses,
)
from ta40_task.versions import package_versions


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=500)
    parser.add_argument("--poses", type=int, default=40)
    parser.add_argument("--noise-mm", type=float, default=0.1)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    if args.runs < 1 or args.poses < 9 or args.noise_mm < 0:
        parser.error("--runs >= 1, --poses >= 9 and --noise-mm >= 0 expected")
    rng = np.random.default_rng(args.seed)
    keep = list(dissertation_columns())
    lin_err, lm_err, lm_held = [], [], []
    before, after = [], []
    for _ in range(args.runs):
        q = rng.uniform(TA40.q_min, TA40.q_max, (args.poses, 6))
        held = rng.uniform(TA40.q_min, TA40.q_max, (100, 6))
        truth = np.zeros(42)
        truth[keep] = rng.uniform(-3e-3, 3e-3, 25)
        J = identification_jacobian(q).reshape(-1, 42)
        p_lin = (fk(q)[:, :3, 3].reshape(-1) + J @ truth).reshape(-1, 3)
        lin = identify(q, p_lin, max_iterations=0)
        got = np.array([lin.errors[ERROR_LABELS[c]] for c in keep])
        lin_err.append(np.abs(got - truth[keep]).max())
        exact = identify(q, fk_with_errors(q, truth)[:, :3, 3])
        lm_err.append(np.abs(exact.model.eps.reshape(-1) - truth).max())
        gap = exact.model.fk(held)[:, :3, 3] - fk_with_errors(held, truth)[:, :3, 3]
        lm_held.append(np.linalg.norm(gap, axis=1).max())
        # A real arm: all 42 errors, noise, selected poses.
        eps = np.hstack([rng.uniform(-3e-3, 3e-3, (7, 3)), rng.uniform(-3e-3, 3e-3, (7, 3))])
        pool = rng.uniform(TA40.q_min, TA40.q_max, (600, 6))
        qs = pool[select_poses(pool, args.poses)]
        meas = fk_with_errors(qs, eps)[:, :3, 3] + rng.normal(0, args.noise_mm * 1e-3, (len(qs), 3))
        res = identify(qs, meas)
        true_p = fk_with_errors(held, eps)[:, :3, 3]

        def rms(p, true_p=true_p):
            return float(np.sqrt(np.mean(np.sum((p - true_p) ** 2, axis=1))))

        before.append(rms(fk(held)[:, :3, 3]))
        after.append(rms(res.model.fk(held)[:, :3, 3]))
    out = {
        "script": "table3_identification",
        "runs": args.runs,
        "poses": args.poses,
        "seed": args.seed,
        "dissertation_table3": {
            "max_param_err": float(max(lin_err)),
            "dissertation_reported": 1e-13,
            "what": "25 independent errors, linearised noise-free positions, one linear solve",
        },
        "exact_chain_lm": {
            "max_param_err": float(max(lm_err)),
            "max_heldout_pos_err_m": float(max(lm_held)),
        },
        "real_arm": {
            "noise_mm": args.noise_mm,
            "heldout_rms_before_mm_median": 1e3 * float(np.median(before)),
            "heldout_rms_after_mm_median": 1e3 * float(np.median(after)),
            "heldout_rms_after_mm_max": 1e3 * float(np.max(after)),
            "what": "all 42 errors (uniform +-3 mm / mrad), poses chosen for observability",
        },
        "versions": package_versions("ta40_task", "numpy", "scipy"),
    }
    if args.json:
        print(json.dumps(out, indent=2))
    else:
        print(f"Table 3 (linearised, noise-free): max parameter error {max(lin_err):.2e} "
              f"(dissertation ~1e-13)")  # fmt: skip
        print(f"exact chain + LM: max parameter error {max(lm_err):.2e}, held-out "
              f"{max(lm_held):.2e} m")  # fmt: skip
        print(f"all 42 errors, {args.noise_mm} mm noise: held-out RMS "
              f"{out['real_arm']['heldout_rms_before_mm_median']:.2f} mm -> "
              f"{out['real_arm']['heldout_rms_after_mm_median']:.3f} mm (median)")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
