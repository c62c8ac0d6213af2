"""Accuracy and speed of robust estimation and refinement (gencam_cli/robust/, refine.py).

Tables (medians over seeded trials):

1. rotation and translation error vs noise (0 to 2 px at the simulator's 500 px focal
   length), no outliers: linear only, linear + refinement, robust + refinement, and the
   maximum-likelihood reference (refinement started at the truth, on the true inliers);
2. the same vs outlier share (0 to 50 %) at 1 px;
3. runtimes for N = 100 to 100,000 on a 3-pinhole rig (non_central): robust + refinement at
   30 % outliers, linear + refinement without outliers.

Translation error: ``|t - t_true| / |t_true|``; for central views (t a unit vector between
the centres) the angle between the estimated and true baselines (the translation between the
canonical frames, centre to centre) in degrees. Each view's class is forced (``--model``), as a
user who knows the camera would, so the tables measure estimation, not classification.

``python -m bench.run robust`` runs this module; ``BENCH_QUICK=1`` runs a smaller version.
"""

from __future__ import annotations

import math
import os
import time

import numpy as np
from scipy.spatial.transform import Rotation

from bench._util import measure, print_table
from gencam_cli import classes, robust
from gencam_cli import estimate as est
from gencam_cli import refine as rf
from gencam_cli.simulate import simulate

CLASSES = ("central", "axial", "axial_infinite", "x_slit", "x_slit_infinite", "non_central")
FOCAL_PX = 500.0
QUICK = bool(os.environ.get("BENCH_QUICK"))
TRIALS = 2 if QUICK else 3
N_ACCURACY = 300


def px_to_deg(px: float) -> float:
    return math.degrees(px / FOCAL_PX)


def rotation_error_deg(R, R_true) -> float:
    return float(np.degrees(Rotation.from_matrix(R @ R_true.T).magnitude()))


def translation_error(t, t_true, scale_free: bool) -> float:
    if scale_free:
        if not np.linalg.norm(t) > 0:
            return float("nan")   # no baseline direction (a rank-deficient linear verdict)
        u, v = t / np.linalg.norm(t), t_true / np.linalg.norm(t_true)
        return float(np.degrees(np.arccos(np.clip(u @ v, -1.0, 1.0))))
    return float(np.linalg.norm(t - t_true) / np.linalg.norm(t_true))


def _fits(sim, name):
    return (classes.fit_class(sim.corr.view1, name), classes.fit_class(sim.corr.view2, name))


def run_methods(name, px, outliers, seed, n=N_ACCURACY):
    """Errors (rot, trans) and times of each method on one seeded scene."""
    sim = simulate(name, n=n, seed=seed, noise_deg=px_to_deg(px), outliers=outliers)
    corr, truth = sim.corr, sim.truth
    fit1, fit2 = _fits(sim, name)
    scale_free = name == "central"
    out = {}

    def record(key, pose, seconds):
        t, t_true = pose.t_2_1, truth.t_2_1
        if scale_free:  # compare baselines: the translations between the centres
            t = robust.canonical_pose(pose.R_2_1, pose.t_2_1, fit1, fit2)[1]
            t_true = robust.canonical_pose(truth.R_2_1, truth.t_2_1, fit1, fit2)[1]
        out[key] = (rotation_error_deg(pose.R_2_1, truth.R_2_1),
                    translation_error(t, t_true, scale_free), seconds)

    start = time.perf_counter()
    lin = est.estimate_linear(corr, fit1, fit2)
    t_lin = time.perf_counter() - start
    record("linear", lin.pose, t_lin)
    rank_deficient = not (lin.determined["rotation"] and lin.determined["translation"])
    start = time.perf_counter()
    try:
        ref = robust.estimate_robust(corr, fit1, fit2, start=lin.pose, robust=False,
                                     rank_deficient=rank_deficient)
        record("linear+refine", ref.pose, t_lin + time.perf_counter() - start)
    except Exception:  # a broken linear start: counted as a failure, not hidden
        out["linear+refine"] = (math.nan, math.nan, math.nan)
    start = time.perf_counter()
    rob = robust.estimate_robust(corr, fit1, fit2, start=lin.pose, seed=seed)
    record("robust+refine", rob.pose, t_lin + time.perf_counter() - start)
    # The maximum-likelihood reference: refine from the truth on the true inliers.
    corr_c = robust.to_canonical(corr.subset(sim.inlier), fit1, fit2)
    ml = rf.refine(corr_c, corr_c.truth)
    record("ML reference", robust.view_pose(ml.pose.R_2_1, ml.pose.t_2_1, fit1, fit2), 0.0)
    return out


METHODS = ("linear", "linear+refine", "robust+refine", "ML reference")


def _medians(results):
    rows = {}
    for m in METHODS:
        vals = np.array([r[m] for r in results], dtype=float)
        rows[m] = np.nanmedian(vals, axis=0)
    return rows


def accuracy_tables():
    noise_levels = (0.0, 0.5, 1.0, 2.0)
    shares = (0.0, 0.1, 0.3, 0.5)
    columns = ["class", "condition"] + [f"{m} rot/trans" for m in METHODS] + [
        "robust/ML rot", "robust s"]
    for title, conditions in (
            (f"Error vs noise (no outliers), N = {N_ACCURACY}, median of {TRIALS} trials; "
             "rot in deg, trans relative (central: deg)", [(px, 0.0) for px in noise_levels]),
            (f"Error vs outlier share at 1 px, N = {N_ACCURACY}, median of {TRIALS} trials",
             [(1.0, s) for s in shares])):
        rows = []
        for name in CLASSES:
            for px, share in conditions:
                res = [run_methods(name, px, share, seed) for seed in range(TRIALS)]
                med = _medians(res)
                cells = [f"{med[m][0]:.3g} / {med[m][1]:.3g}" for m in METHODS]
                ml = med["ML reference"][0]
                ratio = med["robust+refine"][0] / ml if ml > 0 else float("nan")
                label = f"{px:g} px" if share == 0.0 and title.startswith("Error vs noise") \
                    else f"{100 * share:g} %"
                rows.append([name, label, *cells,
                             f"{ratio:.3g}" if math.isfinite(ratio) else "-",
                             f"{med['robust+refine'][2]:.3f}"])
        print_table(title, columns, rows)


def runtime_table():
    sizes = (100, 1_000, 10_000) if QUICK else (100, 1_000, 10_000, 100_000)
    rows = []
    for n in sizes:
        sim = simulate("non_central", n=n, seed=7, noise_deg=px_to_deg(1.0), outliers=0.3)
        fit1, fit2 = _fits(sim, "non_central")
        lin = est.estimate_linear(sim.corr, fit1, fit2)
        rob, t_rob, mem_rob = measure(robust.estimate_robust, sim.corr, fit1, fit2,
                                      start=lin.pose, seed=0, repeat=1)
        clean = simulate("non_central", n=n, seed=8, noise_deg=px_to_deg(1.0))

        def linear_refine(corr=clean.corr):
            f1, f2 = _fits(clean, "non_central")
            lin2 = est.estimate_linear(corr, f1, f2)
            return robust.estimate_robust(corr, f1, f2, start=lin2.pose, robust=False)

        ref, t_ref, mem_ref = measure(linear_refine, repeat=1)
        rows.append([f"{n:,}", t_rob, rob.ransac.iterations,
                     rotation_error_deg(rob.pose.R_2_1, sim.truth.R_2_1), mem_rob, t_ref,
                     rotation_error_deg(ref.pose.R_2_1, clean.truth.R_2_1), mem_ref])
    print_table("Runtime, non_central rig, 1 px: robust + refinement at 30 % outliers "
                "(linear start included) | linear + refinement, no outliers (fits included)",
                ["N", "robust s", "samples", "rot err deg", "peak MiB", "lin+ref s",
                 "rot err deg", "peak MiB"], rows)


def main():
    accuracy_tables()
    runtime_table()


if __name__ == "__main__":
    main()
