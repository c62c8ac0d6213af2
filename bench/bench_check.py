"""`gencam check` speed: residuals and check() for 1e4, 1e5, 1e6 correspondences.

Data: a simulated non-central rig (``simulate("non_central", noise=1e-3)``) of 1e4
correspondences, repeated to reach 1e5 and 1e6 (the residuals cost the same for repeated rays,
and the simulator takes ~20 s for 1e6 distinct ones). Also the time to write the ``--per-ray``
CSV and of the whole command (HDF5 read, check, JSON written).
"""

from __future__ import annotations

import os
import shutil
import tempfile
import time

import numpy as np

from click.testing import CliRunner

from bench._util import measure, print_table
from gencam_cli import io, residuals
from gencam_cli.cli import main as cli_main
from gencam_cli.cli.check import write_per_ray
from gencam_cli.rays import CorrespondenceSet, RaySet
from gencam_cli.simulate import simulate

SIZES = (10_000, 100_000, 1_000_000)


def _repeat(rays: RaySet, n: int) -> RaySet:
    reps = -(-n // len(rays))
    return RaySet.from_origins(np.tile(rays.origins, (reps, 1))[:n],
                               np.tile(rays.directions, (reps, 1))[:n])


def correspondences(n: int, base: CorrespondenceSet) -> CorrespondenceSet:
    if n <= len(base):
        return base.subset(slice(0, n))
    return CorrespondenceSet(_repeat(base.view1, n), _repeat(base.view2, n), base.truth)


def main() -> None:
    base = simulate("non_central", n=10_000, noise=1e-3, seed=0).corr
    rows = []
    tmp = tempfile.mkdtemp(prefix="bench_check-")
    for n in SIZES:
        corr = correspondences(n, base)
        _, t_res, mem_res = measure(residuals.residuals, corr, corr.truth)
        result, t_check, mem_check = measure(residuals.check, corr, corr.truth,
                                             max_distance=0.01, max_angle_deg=0.5)
        # CPU time of this process too: the wall time is noisy on a shared machine.
        cpu = time.process_time()
        _, table = residuals.check(corr, corr.truth, max_distance=0.01, max_angle_deg=0.5,
                                   return_per_ray=True)
        t_cpu = time.process_time() - cpu
        start = time.perf_counter()  # not `measure`: tracemalloc slows Python-level formatting
        write_per_ray(table, os.path.join(tmp, "per_ray.csv"))
        t_csv = time.perf_counter() - start
        # The whole command in-process: read HDF5, check, write the JSON.
        h5 = os.path.join(tmp, "pair.h5")
        io.write_correspondences(h5, corr)
        start = time.perf_counter()
        run = CliRunner().invoke(cli_main, ["check", h5, "--pose", "truth", "--max-angle", "1",
                                            "-o", os.path.join(tmp, "check.json")])
        t_cli = time.perf_counter() - start
        assert run.exit_code == 0, run.output
        rows.append([f"{n:,}", t_res, t_check, t_cpu, n / t_check / 1e6, mem_check, t_csv, t_cli,
                     result["distance"]["median"], result["angle_deg"]["median"]])
    shutil.rmtree(tmp)
    print_table("gencam check: residuals of the truth on a noisy non-central rig "
                "(noise 1e-3, best of 3; the command once, HDF5 in, JSON out)",
                ["N", "residuals s", "check s", "check CPU s", "M corr/s", "check peak MiB",
                 "--per-ray CSV s", "command s", "median distance", "median angle deg"], rows)


if __name__ == "__main__":
    main()
