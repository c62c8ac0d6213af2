"""The real stereo rig of ``../shared/data/real_stereo`` (issue 10, case 8): gencam's default
estimate against the maximum-likelihood optimum and PoseLib on every file.

Each file holds the rays of a calibrated two-camera rig seen at two frames (all camera
combinations, cross-camera only, same-camera only); its truth comes from a PnP of the
chessboard and is itself only good to ~0.05-0.3 degrees, so the reference is the optimum on
the same rays: the refinement (angular error) started from the truth over all rows (the
corners have no wrong matches). Columns: rotation error (degrees) of gencam (what
``gencam estimate FILE`` does), of the optimum, their ratio (1.2 at most is the target), of
PoseLib's ``estimate_generalized_relative_pose`` when installed (``pip install poselib``; built
as in :mod:`bench.peers`, 3 px threshold), gencam's inliers, and its seconds.

``python -m bench.bench_real_stereo [DIR]``.
"""

from __future__ import annotations

import sys
import time
import warnings
from pathlib import Path

import numpy as np

from bench._util import print_table
from bench import poselib_process
from bench.peers import rotation_error_deg, views
from gencam_cli import estimate as est
from gencam_cli import io
from gencam_cli import refine as rf

DEFAULT_DIR = Path(__file__).resolve().parent.parent / ".." / "shared" / "data" / "real_stereo"


def run_poselib(poselib, corr):
    return poselib_process.estimate(poselib, *views(corr), seed=0)[0]


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    folder = Path(argv[0]) if argv else DEFAULT_DIR
    files = sorted(folder.glob("pair_*.csv"))
    if not files:
        print(f"bench.bench_real_stereo: no pair_*.csv in {folder}")
        return
    try:
        import poselib
    except ImportError:
        poselib = None
    warnings.simplefilter("ignore")
    rows, ratios = [], []
    for path in files:
        corr = io.read_correspondences(str(path))
        start = time.perf_counter()
        res = est.estimate(corr, robust=None, refine=True)
        seconds = time.perf_counter() - start
        err = rotation_error_deg(res.pose.R_2_1, corr.truth.R_2_1)
        ml = rf.refine(corr, corr.truth, residual="angular")
        ml_err = rotation_error_deg(ml.pose.R_2_1, corr.truth.R_2_1)
        pl = "-" if poselib is None else rotation_error_deg(run_poselib(poselib, corr),
                                                            corr.truth.R_2_1)
        n_in = (res.robust or {}).get("n_inliers", len(corr))
        ratios.append(err / ml_err)
        rows.append([path.stem, err, ml_err, err / ml_err, pl, f"{n_in}/{len(corr)}", seconds])
    print_table("Real stereo rig: rotation error (deg) against the PnP truth",
                ["file", "gencam", "optimum", "ratio", "PoseLib", "inliers", "s"], rows)
    print(f"files within 1.2x the optimum: {sum(r <= 1.2 for r in ratios)}/{len(ratios)}")


if __name__ == "__main__":
    main()
