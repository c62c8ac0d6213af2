"""Whole-process time and peak memory of ``gencam classify``, ``gencam estimate`` (linear:
``--no-robust --no-refine``; default: robust + refine) and ``gencam check`` against N, on
the same simulated files (``gencam simulate``'s rig, 1 px at 500 px, 30 % wrong matches,
HDF5). The benchmark process itself imports no numpy, so that its children's peak RSS is
their own.

Each cell is ``min / median`` over ``REPEAT`` runs of the whole command (start-up, imports,
reading, the work, writing the JSON), with CPU seconds beside wall seconds: the machine is
shared, and CPU time is what a loaded machine distorts least. Issue 13's targets: the
default estimate of 1e6 rows under 5 s and 1 GiB peak, the linear one under 1 s, linear
growth with a small constant.
"""

from __future__ import annotations

import os
import sys
import tempfile

from bench._util import min_median, print_table, run_process

QUICK = bool(os.environ.get("BENCH_QUICK"))
SIZES = (1_000, 10_000) if QUICK else (1_000, 10_000, 100_000, 1_000_000)
REPEAT = 1 if QUICK else 3
GENCAM = [sys.executable, "-m", "gencam_cli"]


def _commands(path: str, pose: str):
    return {"classify": ["classify", path],
            "estimate linear": ["estimate", path, "--no-robust", "--no-refine"],
            "estimate linear, --model non_central": ["estimate", path, "--model", "non_central",
                                                     "--no-robust", "--no-refine"],
            "estimate default": ["estimate", path],
            "check": ["check", path, "--pose", pose]}


def main(sizes=SIZES, repeat=REPEAT):
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for n in sizes:
            # The data come from `gencam simulate` in a process of its own: a child forked
            # from a parent that holds a million simulated rays counts the parent's pages in
            # its peak RSS until it execs.
            path = os.path.join(tmp, f"rig_{n}.h5")
            run_process(GENCAM + ["simulate", "--class1", "non_central", "--model1", "rig",
                                  "--n", str(n), "--noise-deg", "0.115", "--outliers", "0.3",
                                  "--seed", "1", "-o", path])
            pose = os.path.join(tmp, f"pose_{n}.json")
            with open(pose, "w") as f:
                f.write(run_process(GENCAM + ["estimate", path])[3])
            for name, args in _commands(path, pose).items():
                runs = [run_process(GENCAM + args) for _ in range(repeat)]
                rows.append([name, f"{n:,}", min_median(r[0] for r in runs),
                             min_median(r[1] for r in runs),
                             min_median(r[2] for r in runs)])
    print_table(f"whole process against N (min / median of {repeat}; shared 2-core machine)",
                ["command", "N", "wall s", "cpu s", "peak RSS MiB"], rows)
    return rows


if __name__ == "__main__":
    main()
