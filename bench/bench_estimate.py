"""Time and peak memory of the linear estimate per class, N = 1e3 .. 1e6, and the whole
``gencam estimate`` process on 1,000,000 non-central correspondences in HDF5.

Data: ``simulate`` scenes (noise 0.01 deg) of up to 20,000 correspondences, tiled to larger N
(the cost of the linear estimate depends on N only, not on which rows repeat; accuracy is
reported at the simulated size). Targets: the library's linear estimate of 1e6 non-central
correspondences under 0.2 s; the whole process with ``--no-robust --no-refine`` (start-up,
reading, estimate, residuals, JSON) under 1 s; the default (robust + refine) under 5 s and
1 GiB of peak RSS.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time

import numpy as np
from scipy.spatial.transform import Rotation

from bench._util import compile_bytecode, measure, print_table
from gencam_cli import io, simulate
from gencam_cli.estimate import estimate_linear, fit_from_json
from gencam_cli.rays import CorrespondenceSet, RaySet

CLASSES = ("non_central", "axial", "axial_infinite", "x_slit", "x_slit_infinite", "central",
           "central_infinite", "linear_complex")
SIZES = (1_000, 10_000, 100_000, 1_000_000)
_SIMULATED = 20_000


def _fit(camera):
    name = camera.name
    return fit_from_json({"class": "non_central" if name == "linear_complex" else name,
                          "linear_complex": name == "linear_complex", **camera.primitives})


def _tiled(corr, n):
    reps = -(-n // len(corr))
    o1 = np.tile(corr.view1.origins, (reps, 1))[:n]
    o2 = np.tile(corr.view2.origins, (reps, 1))[:n]
    v1 = RaySet(o1, np.tile(corr.view1.directions, (reps, 1))[:n],
                np.tile(corr.view1.plucker, (reps, 1))[:n])
    v2 = RaySet(o2, np.tile(corr.view2.directions, (reps, 1))[:n],
                np.tile(corr.view2.plucker, (reps, 1))[:n])
    return CorrespondenceSet(v1, v2, corr.truth)


def _rotation_error_deg(R, R_true):
    return float(np.degrees(np.linalg.norm(Rotation.from_matrix(R @ R_true.T).as_rotvec())))


def library_table():
    rows = []
    for cls in CLASSES:
        sim = simulate.simulate(cls, n=_SIMULATED, seed=0, noise_deg=0.01)
        f1, f2 = _fit(sim.camera1), _fit(sim.camera2)
        for n in SIZES:
            corr = _tiled(sim.corr, n) if n > _SIMULATED else sim.corr.subset(np.arange(n))
            lin, best, peak = measure(estimate_linear, corr, f1, f2, repeat=2)
            err = _rotation_error_deg(lin.pose.R_2_1, sim.truth.R_2_1)
            rows.append([cls, f"{n:,}", best * 1e3, best / n * 1e9, peak,
                         peak * 2**20 / (n * 8 * 18), err if n <= _SIMULATED else "(tiled)"])
    print_table("estimate_linear: time and peak memory (tracemalloc) per class",
                ["class", "N", "ms", "ns/corr", "peak MiB", "peak / (N x 18 floats)",
                 "rot err deg"], rows)


def _run_measured(argv):
    """Wall time and peak RSS (MiB) of one child process (bytecode compiled beforehand)."""
    compile_bytecode()
    start = time.perf_counter()
    proc = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    _, _, usage = os.wait4(proc.pid, 0)
    proc.returncode = 0
    return time.perf_counter() - start, usage.ru_maxrss / 1024.0


def process_table():
    """The whole process on 1e6 rows: start-up, the linear estimate alone, and the default
    (robust + refine: sampled RANSAC scoring and mixture rounds, one refinement on all rows),
    with peak RSS and the rotation error of the default against the simulation's truth."""
    n = 1_000_000
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "non_central_1e6.h5")
        sim = simulate.simulate("non_central", n=_SIMULATED, seed=1, noise_deg=0.01)
        io.write_correspondences(path, _tiled(sim.corr, n))
        gencam = [sys.executable, "-m", "gencam_cli"]
        out = os.path.join(tmp, "out.json")
        base = ["estimate", path, "--model", "non_central", "-o", out]
        runs = (("--version (start-up only)", ["--version"], ""),
                ("estimate --model non_central --no-robust --no-refine",
                 base + ["--no-robust", "--no-refine"], "< 1 s"),
                ("estimate --model non_central (default: robust + refine)", base,
                 "< 5 s, < 1 GiB"))
        rows = []
        for label, args, target in runs:
            best, peak = float("inf"), 0.0
            for _ in range(3):
                seconds, rss = _run_measured(gencam + args)
                best, peak = min(best, seconds), max(peak, rss)
            err = "-"
            if args is base:
                err = _rotation_error_deg(np.array(io.read_json(out)["R"]), sim.truth.R_2_1)
            rows.append([label, f"{n:,}" if "estimate" in label else "-", best, peak, err,
                         target])
    print_table("gencam estimate, whole process (best of 3), HDF5 input (tiled rows)",
                ["command", "N", "seconds", "peak RSS MiB", "rot err deg", "target"], rows)


def main():
    library_table()
    process_table()


if __name__ == "__main__":
    main()
