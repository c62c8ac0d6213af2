"""Every class and mixed pair under outliers, against the maximum-likelihood optimum (issue 10).

For each camera pair of :data:`PAIRS` and outlier share of :data:`SHARES`, seeded scenes of
``N`` correspondences at 0.5 px-equivalent noise (0.057 deg) run through what
``gencam estimate`` does by default (classification, robust estimation, refinement), and the
rotation error is compared with the maximum-likelihood optimum: the refinement
(:func:`refine.refine`, angular error) started at the truth on the true inliers only.

Columns: the median rotation errors (degrees) of gencam and of the optimum, the share of
seeds within 1.2x the optimum (or within 0.002 deg of it, below which both are rounding and
noise of the optimum), the worst ratio among seeds gencam calls rotation-determined, the
seeds off by more than 3x while saying so (the "confident wrong answers", to be 0), the
worst error among the rotation-determined seeds in gencam's own reported standard deviation
(the largest about any axis: whether the std it reports covers its error), and the seeds it
calls undetermined. The last line also counts the confident wrong answers whose pose,
refined on the true inliers, reaches a lower cost than the optimum: there the data's least
squares has a lower minimum farther from the truth, which no estimator can tell from it.

``python -m bench.bench_classes_outliers [--seeds 10] [--first-seed 0] [--n 200]
[--noise 0.001]`` (``--noise``: a displacement of every ray too, in file units);
``BENCH_QUICK=1`` runs 3 seeds; ``--first-seed 10`` the held-out seeds 10-19.
"""

from __future__ import annotations

import argparse
import os
import time
import warnings

import numpy as np
from scipy.spatial.transform import Rotation

from bench._util import print_table
from gencam_cli import estimate as est
from gencam_cli import refine as rf
from gencam_cli.simulate import simulate

#: (label, class1, class2, model1, model2, options1, options2).
PAIRS = (
    ("central", "central", None, None, None, None, None),
    ("axial (sphere mirror)", "axial", None, None, None, None, None),
    ("axial (stereo rig)", "axial", None, "stereo", None, None, None),
    ("axial_infinite (curved push-broom)", "axial_infinite", None, None, None, None, None),
    ("axial_infinite (telecentric scanner)", "axial_infinite", None, "telecentric_scanner",
     None, None, None),
    ("x_slit", "x_slit", None, None, None, None, None),
    ("x_slit_infinite (push-broom)", "x_slit_infinite", None, None, None, None, None),
    ("non_central (rig)", "non_central", None, None, None, None, None),
    ("central / axial (sphere mirror)", "central", "axial", None, None, None, None),
    ("central / non_central", "central", "non_central", None, None, None, None),
    ("axial / non_central", "axial", "non_central", "stereo", None, None, None),
    ("central / x_slit", "central", "x_slit", None, None, None, None),
)
SHARES = (0.3, 0.5)
NOISE_DEG = 0.057
#: Below this (degrees) an error counts as at the optimum whatever the ratio.
FLOOR_DEG = 0.002


def rotation_error_deg(R, R_true) -> float:
    return float(np.degrees(Rotation.from_matrix(R @ R_true.T).magnitude()))


def _optimum(sim):
    """The true inliers and the refinement from the truth on them (the ML optimum)."""
    corr = sim.corr.subset(np.flatnonzero(sim.inlier))
    return corr, rf.refine(corr, sim.truth, residual="angular")


def ml_optimum(sim) -> float:
    """Rotation error of the refinement from the truth on the true inliers."""
    return rotation_error_deg(_optimum(sim)[1].pose.R_2_1, sim.truth.R_2_1)


def at_data_optimum(sim, pose, optimum=None) -> bool:
    """Whether ``pose`` sits at another minimum of the true inliers' least squares, no higher
    than the optimum's: refined there it stays (moves by under a tenth of its distance to
    the optimum) at a cost no higher than the refinement from the truth. That least squares
    can have two minima, and the one nearer the truth need not be the lower (an estimator
    that does not know the truth can only find the lower). ``optimum``: :func:`_optimum`'s
    pair, when the caller has it."""
    corr, optimum = optimum or _optimum(sim)
    here = rf.refine(corr, pose, residual="angular")
    gap = rotation_error_deg(pose.R_2_1, optimum.pose.R_2_1)
    moved = rotation_error_deg(pose.R_2_1, here.pose.R_2_1)
    return moved < 0.1 * gap and here.cost_after <= optimum.cost_after * (1 + 1e-9)


def trial(pair, share, seed, n, noise=0.0):
    """One seeded scene of ``pair`` (``noise``: each ray's displacement, file units, besides
    the directions' :data:`NOISE_DEG`): (error, optimum, determined, seconds, hypotheses,
    at the data's lower minimum, error in reported rotation std)."""
    _, c1, c2, m1, m2, o1, o2 = pair
    sim = simulate(c1, c2, n=n, noise=noise, noise_deg=NOISE_DEG, outliers=share, seed=seed,
                   model1=m1, model2=m2, options1=o1, options2=o2)
    start = time.perf_counter()
    res = est.estimate(sim.corr, robust=None, refine=True, seed=0)
    seconds = time.perf_counter() - start
    err = rotation_error_deg(res.pose.R_2_1, sim.truth.R_2_1)
    hyp = (res.robust or {}).get("robust", {}).get("hypotheses", "-")
    optimum = _optimum(sim)
    ml = rotation_error_deg(optimum[1].pose.R_2_1, sim.truth.R_2_1)
    std = (res.robust or {}).get("refine", {}).get("precision", {}).get("rotation_std_deg")
    return (err, ml, bool(res.determined["rotation"]), seconds, hyp,
            at_data_optimum(sim, res.pose, optimum), err / std if std else float("nan"))


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=3 if os.environ.get("BENCH_QUICK") else 10)
    parser.add_argument("--first-seed", type=int, default=0,
                        help="seeds first-seed .. first-seed + seeds - 1 (10: held-out seeds)")
    parser.add_argument("--n", type=int, default=200)
    parser.add_argument("--only", default="", help="run only pairs whose label has this")
    parser.add_argument("--noise", type=float, default=0.0,
                        help="also move each ray by this (file units): a calibration's "
                             "position noise, which makes a pinhole's origins scatter")
    parser.add_argument("--verbose", action="store_true", help="print every seed's errors")
    args = parser.parse_args(argv)
    warnings.simplefilter("ignore")
    rows, bad_total, good_total, total, wrong_lower, worst_std_all = [], 0, 0, 0, 0, 0.0
    for pair in PAIRS:
        if args.only and args.only not in pair[0]:
            continue
        for share in SHARES:
            seeds = range(args.first_seed, args.first_seed + args.seeds)
            out = [trial(pair, share, seed, args.n, args.noise) for seed in seeds]
            if args.verbose:
                for seed, o in zip(seeds, out):
                    print(f"{pair[0]} {share:.0%} seed {seed}: gencam {o[0]:.4f} optimum "
                          f"{o[1]:.4f} determined {o[2]} lower minimum {o[5]} "
                          f"err/std {o[6]:.2f}", flush=True)
            err, ml, det, sec, hyp, lower, in_std = (np.array([o[i] for o in out])
                                                     for i in range(7))
            ratio = err / np.maximum(ml, 1e-12)
            good = (ratio <= 1.2) | (err <= ml + FLOOR_DEG)
            wrong = det & (ratio > 3.0) & (err > ml + FLOOR_DEG)
            wrong_lower += int((wrong & lower).sum())
            worst = float(ratio[det].max()) if det.any() else float("nan")
            worst_std = float(np.nanmax(in_std[det])) if det.any() else float("nan")
            rows.append([pair[0], f"{share:.0%}", float(np.median(err)), float(np.median(ml)),
                         f"{good.mean():.0%}", worst, str(int(wrong.sum())), worst_std,
                         str(int((~det).sum())), float(np.median(sec)),
                         "/".join(sorted(set(map(str, hyp))))])
            bad_total += int(wrong.sum())
            worst_std_all = float(np.nanmax([worst_std_all, worst_std]))
            good_total += int(good.sum())
            total += len(out)
    position = f" and {args.noise:g} in position" if args.noise else ""
    print_table(f"Rotation error (deg), N = {args.n}, {NOISE_DEG} deg noise{position}, "
                f"{args.seeds} seeds: gencam (robust + refine) against the ML optimum",
                ["pair", "outliers", "gencam", "optimum", "<= 1.2x", "worst ratio (det.)",
                 "> 3x det.", "worst err / std (det.)", "undet.", "s", "hypotheses"], rows)
    print(f"within 1.2x: {good_total}/{total}; off by > 3x while determined: {bad_total}, "
          f"of which at a least-squares minimum of the true inliers no higher than the "
          f"optimum's (the data's own optimum, not the estimator's miss): {wrong_lower}; "
          f"the worst error while determined, in its reported std: {worst_std_all:.2f}")


if __name__ == "__main__":
    main()
