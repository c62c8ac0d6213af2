"""Ray file I/O: read and write times and peak memory of correspondence sets, CSV and HDF5.

Random rays (uniform origins, Gaussian directions) in both forms; I/O speed does not depend on
the camera model. Times are the best of a few runs (one at 1e6): wall clock, and this process's
CPU time, which the other jobs on a shared machine disturb far less. Peak memory is
tracemalloc's during one run (numpy and Python allocations; h5py's C buffers are not traced).
"""

from __future__ import annotations

import io
import os
import sys
import tempfile
import time

import numpy as np

from bench._util import measure, print_table
from gencam_cli import io as gio
from gencam_cli.rays import CorrespondenceSet, Pose, RaySet

SIZES = (10_000, 100_000, 1_000_000)
FORMATS = (("csv", "origins"), ("csv", "plucker"), ("h5", "origins"), ("h5", "plucker"))


def random_correspondences(n: int, seed: int = 0) -> CorrespondenceSet:
    rng = np.random.default_rng(seed)

    def view():
        return RaySet.from_origins(rng.uniform(-1, 1, (n, 3)), rng.normal(size=(n, 3)))

    return CorrespondenceSet(view(), view(), Pose(np.eye(3), np.zeros(3)))


def read_from_stdin(data: bytes):
    """read_correspondences('-') with ``data`` as standard input (as a pipe would give it)."""
    saved = sys.stdin
    sys.stdin = io.TextIOWrapper(io.BytesIO(data))
    try:
        return gio.read_correspondences("-")
    finally:
        sys.stdin = saved


def measure_with_cpu(fn, *args, repeat: int):
    """:func:`bench._util.measure` plus the best CPU seconds of the timed runs (the first,
    traced run excluded)."""
    cpu = []

    def run():
        start = time.process_time()
        result = fn(*args)
        cpu.append(time.process_time() - start)
        return result

    result, wall, peak = measure(run, repeat=repeat)
    return result, wall, min(cpu[1:]), peak


def main() -> None:
    rows = []
    with tempfile.TemporaryDirectory() as directory:
        for n in SIZES:
            corr = random_correspondences(n)
            repeat = 3 if n < 1_000_000 else 1
            for ext, form in FORMATS:
                path = os.path.join(directory, f"pairs_{n}_{form}.{ext}")
                _, w_write, c_write, mem_write = measure_with_cpu(
                    gio.write_correspondences, path, corr, form, repeat=repeat)
                back, w_read, c_read, mem_read = measure_with_cpu(
                    gio.read_correspondences, path, repeat=repeat)
                assert len(back) == n
                size = os.path.getsize(path) / 2**20
                rows.append([f"{n:,}", ext, form, f"{size:.1f}", w_write, c_write, w_read,
                             c_read, f"{mem_write:.0f}", f"{mem_read:.0f}"])
                if ext == "csv" and form == "origins":
                    with open(path, "rb") as f:
                        data = f.read()
                    back, w_read, c_read, mem_read = measure_with_cpu(read_from_stdin, data,
                                                                      repeat=repeat)
                    assert len(back) == n
                    rows.append([f"{n:,}", "csv on stdin", form, f"{size:.1f}", "", "",
                                 w_read, c_read, "", f"{mem_read:.0f}"])
                    del data
                os.remove(path)
    print_table("read_correspondences / write_correspondences (best of 3 runs; 1 at 1e6)",
                ["pairs", "format", "form", "file MiB", "write s", "write CPU s", "read s",
                 "read CPU s", "write peak MiB", "read peak MiB"], rows)


if __name__ == "__main__":
    main()
