"""`make bench-peers`: gencam's robust estimate against PoseLib on the same rig data.

PoseLib (``pip install poselib``; benchmark-only, never imported by the package) estimates
the relative pose of a multi-camera rig from per-camera image points with
``estimate_generalized_relative_pose`` (LO-RANSAC over the 6-point minimal solver, then
bundle refinement). Its input is built from gencam's rays: each camera of the rig is the
common origin of the rays that carry its id, with an orientation whose +Z is their mean
direction, and each ray becomes a normalised image point of that camera (a PINHOLE camera
with focal 1, so thresholds are in units of 1 / focal: 1 px at 500 px = 0.002).

Both get the same inlier threshold (about 3 px) and the same seeded scenes (4-pinhole rig,
1 px noise, 30 % outliers), and both errors are measured against the truth; the table gives
the medians over trials and the ratios gencam / PoseLib. Five trials say little about
accuracy (one wrong match kept moves a median by 1.5x), so a last table runs more seeded rigs
through gencam's default pipeline (what ``gencam estimate`` runs) and PoseLib's call, and
counts, for each, the seeds beyond 1.2x the maximum-likelihood optimum (the refinement from
the truth on the true inliers, as in :mod:`bench.bench_classes_outliers`). Fully non-central rays (one camera
per ray, e.g. a pinhole behind an ellipsoidal mirror) are beyond PoseLib's generalized
sampler, which needs several correspondences per camera pair (with one camera per ray it
never returns): that row has gencam alone.
"""

from __future__ import annotations

import json
import math
import os
import sys
import tempfile
import time

import numpy as np
from scipy.spatial.transform import Rotation

from bench import poselib_process
from bench._util import print_table, run_process
from bench.poselib_process import FOCAL_PX, THRESHOLD_PX
from bench.bench_classes_outliers import ml_optimum
from gencam_cli import classes, io, robust
from gencam_cli import estimate as est
from gencam_cli.simulate import simulate

QUICK = bool(os.environ.get("BENCH_QUICK"))
TRIALS = 2 if QUICK else 5
#: Seeded rigs of the accuracy table, per N (first seed 500, as the trials).
ACCURACY_SEEDS = {1_000: 5, 10_000: 2} if QUICK else {1_000: 30, 10_000: 10}


def rotation_error_deg(R, R_true) -> float:
    return float(np.degrees(Rotation.from_matrix(R @ R_true.T).magnitude()))


def translation_error(t, t_true) -> float:
    return float(np.linalg.norm(t - t_true) / np.linalg.norm(t_true))


def views(corr) -> tuple[dict, dict]:
    """The two views of ``corr`` as the arrays :func:`bench.poselib_process.problem` reads."""
    return tuple({"origins": v.origins, "directions": v.directions, "camera": v.camera}
                 for v in (corr.view1, corr.view2))


def run_poselib(poselib, corr, seed):
    """PoseLib's call alone (the problem built before the clock starts): (R, t, seconds)."""
    problem = poselib_process.problem(poselib, *views(corr))
    opt = {"max_epipolar_error": THRESHOLD_PX / FOCAL_PX, "seed": seed}
    start = time.perf_counter()
    pose, info = poselib.estimate_generalized_relative_pose(*problem, opt, {})
    seconds = time.perf_counter() - start
    # PoseLib's pose maps rig-1 coordinates to rig-2 coordinates: X_2 = R X_1 + t.
    return np.asarray(pose.R), np.asarray(pose.t), seconds


def run_gencam(corr, seed):
    """LO-RANSAC + refinement (robust.estimate_robust), no linear start: like PoseLib's
    call, it starts from the correspondences alone."""
    start = time.perf_counter()
    fit1, fit2 = classes.non_central(), classes.non_central()
    res = robust.estimate_robust(corr, fit1, fit2, seed=seed)
    return res.pose.R_2_1, res.pose.t_2_1, time.perf_counter() - start


def run_processes(corr, tmp, seed):
    """The default ``gencam estimate`` as users run it, and a PoseLib script
    (:mod:`bench.poselib_process`), each a whole process on one HDF5 file of the same
    correspondences: ((R, t, wall seconds, CPU seconds) of gencam, PoseLib's wall seconds)."""
    path = os.path.join(tmp, "pair.h5")
    io.write_correspondences(path, corr)
    wall, cpu, _, out = run_process([sys.executable, "-m", "gencam_cli", "estimate", path])
    result = json.loads(out)
    peer_wall, _, _, _ = run_process([sys.executable, "-m", "bench.poselib_process", path,
                                      str(seed)])
    return (np.asarray(result["R"]), np.asarray(result["t"]), wall, cpu), peer_wall


def rig(n, seed):
    """The seeded scene of every table: a 4-pinhole rig, 1 px noise, 30 % wrong matches."""
    return simulate("non_central", n=n, seed=seed, noise_deg=math.degrees(1.0 / FOCAL_PX),
                    outliers=0.3, options1={"n_cameras": 4})


def accuracy_rows(poselib) -> list:
    """Per N of :data:`ACCURACY_SEEDS`: rotation errors (deg) of gencam's default pipeline
    and of PoseLib's call over the seeds, against the ML optimum of each seed."""
    rows = []
    for n, count in ACCURACY_SEEDS.items():
        err = []
        for seed in range(500, 500 + count):
            sim = rig(n, seed)
            res = est.estimate(sim.corr, robust=None, refine=True)  # `gencam estimate`
            R_p, _, _ = run_poselib(poselib, sim.corr, seed)
            err.append((rotation_error_deg(res.pose.R_2_1, sim.truth.R_2_1),
                        rotation_error_deg(R_p, sim.truth.R_2_1), ml_optimum(sim)))
        g, p, ml = np.array(err).T
        rows.append([f"4-pinhole rig, N = {n:,}", str(count), float(np.median(g)),
                     float(np.median(p)), float(np.median(ml)), str(int((g > 1.2 * ml).sum())),
                     str(int((p > 1.2 * ml).sum())), float((g / ml).max()),
                     float((p / ml).max()), str(int((g < p).sum()))])
    return rows


def main():
    try:
        import poselib
    except ImportError:
        print("bench.peers: PoseLib is not installed (pip install poselib, or make bench-peers)")
        return
    sizes = (1_000, 10_000) if not QUICK else (1_000,)
    rows, process_rows = [], []
    for n in sizes:
        stats = {"gencam": [], "poselib": [], "process": []}
        for trial in range(TRIALS):
            sim = rig(n, 500 + trial)
            truth = sim.truth
            for name, run in (("gencam", lambda c, s: run_gencam(c, s)),
                              ("poselib", lambda c, s: run_poselib(poselib, c, s))):
                R, t, seconds = run(sim.corr, trial)
                stats[name].append((rotation_error_deg(R, truth.R_2_1),
                                    translation_error(t, truth.t_2_1), seconds))
            with tempfile.TemporaryDirectory() as tmp:
                (R, t, wall, cpu), peer_wall = run_processes(sim.corr, tmp, trial)
            stats["process"].append((rotation_error_deg(R, truth.R_2_1), wall, cpu,
                                     peer_wall))
        g = np.median(np.array(stats["gencam"]), axis=0)
        p = np.median(np.array(stats["poselib"]), axis=0)
        w = np.median(np.array(stats["process"]), axis=0)
        rows.append([f"4-pinhole rig, N = {n:,}", g[0], p[0], g[0] / p[0], g[1], p[1],
                     g[1] / p[1], g[2], p[2], g[2] / p[2]])
        process_rows.append([f"4-pinhole rig, N = {n:,}", w[0], p[0], w[1], w[2], p[2],
                             w[1] / p[2], w[3], w[1] / w[3]])
    # Fully non-central rays: one camera per ray.
    sim = simulate("non_central", model1="ellipsoid_mirror", n=1_000, seed=600,
                   noise_deg=math.degrees(1.0 / FOCAL_PX), outliers=0.3)
    R, t, seconds = run_gencam(sim.corr, 0)
    rows.append(["ellipsoid mirror (1 camera per ray), N = 1,000",
                 rotation_error_deg(R, sim.truth.R_2_1), "n/a", "-",
                 translation_error(t, sim.truth.t_2_1), "n/a", "-", seconds,
                 "never returns", "-"])
    print_table(f"gencam vs PoseLib: 1 px noise, 30 % outliers, threshold {THRESHOLD_PX} px, "
                f"median of {TRIALS} trials, wall time on this machine",
                ["data", "gencam rot deg", "PoseLib rot deg", "ratio", "gencam t rel",
                 "PoseLib t rel", "ratio", "gencam s", "PoseLib s", "ratio"], rows)
    print_table(f"the default `gencam estimate FILE.h5` as users run it (whole process: "
                f"start-up, reading, classification, robust, refinement, JSON) against "
                f"PoseLib's call, and against a PoseLib script on the same file "
                f"(bench/poselib_process.py, whole process: start-up, h5py, the call), "
                f"median of {TRIALS} trials",
                ["data", "gencam rot deg", "PoseLib rot deg", "gencam wall s", "gencam cpu s",
                 "PoseLib call s", "ratio to call", "PoseLib process s",
                 "ratio to process"], process_rows)
    print_table("rotation error (deg) over many seeded rigs (seeds from 500; 1 px, 30 % "
                "outliers): gencam's default pipeline (robust + refine, as `gencam estimate`) "
                "and PoseLib's call against the ML optimum (refined from the truth on the "
                "true inliers)",
                ["data", "seeds", "gencam median", "PoseLib median", "optimum median",
                 "gencam > 1.2x opt.", "PoseLib > 1.2x opt.", "gencam worst x opt.",
                 "PoseLib worst x opt.", "gencam closer"], accuracy_rows(poselib))


if __name__ == "__main__":
    main()
