"""Time and peak memory of the linear estimate per class, N = 1e3 .. 1e6, and the whole
``gencam estimate`` process on 1,000,000 non-central correspondences in HDF5.

Data: ``simulate`` scenes (noise 0.01 deg) of up to 20,000 correspondences, tiled to larger N
(the cost of the linear estimate depends on N only, not on which rows repeat; accuracy is
reported at the simulated size). Targets: the library's linear estimate of 1e6 non-central
correspondences under 0.2 s; the whole process (start-up, reading, estimate, residuals,
JSON) under 1 s.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time

import numpy as np
from scipy.spatial.transform import Rotation

from bench._util import measure, print_table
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


def process_table():
    n = 1_000_000
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "non_central_1e6.h5")
        sim = simulate.simulate("non_central", n=_SIMULATED, seed=1, noise_deg=0.01)
        io.write_correspondences(path, _tiled(sim.corr, n))
        gencam = [sys.executable, "-m", "gencam_cli"]
        times = {}
        for label, args in (("--version (start-up only)", ["--version"]),
                            ("estimate --model non_central", ["estimate", path, "--model",
                                                              "non_central", "-o",
                                                              os.path.join(tmp, "out.json")])):
            best = float("inf")
            for _ in range(3):
                start = time.perf_counter()
                subprocess.run(gencam + args, check=True, capture_output=True)
                best = min(best, time.perf_counter() - start)
            times[label] = best
        rows = [[label, f"{n:,}" if "estimate" in label else "-", t, "< 1 s" if "estimate" in label
                 else ""] for label, t in times.items()]
    print_table("gencam estimate, whole process (best of 3), HDF5 input", ["command", "N",
                "seconds", "target"], rows)


def main():
    library_table()
    process_table()


if __name__ == "__main__":
    main()
