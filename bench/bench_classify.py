"""``classify``: time and peak memory for 1e4, 1e5 and 1e6 rays; accuracy of the primitive.

Data: seeded ray sets from ``simulate_rays`` (a pinhole, a stereo pair = axial, crossed slits,
a push-broom = x_slit_infinite, a three-camera rig = non_central), noise-free for the first
timing table (the default tolerance decides), with 1e-4 noise (tol 5e-4) for the second (1e6
rays: the least-squares fits then run to convergence) and for the accuracy table.
Target: 1,000,000 rays in under 1 s on the 2-core machine.

- *seconds*: best of 3 wall-clock runs of ``classes.classify`` on rays already in memory.
- *cpu s*: process CPU time of one run (less sensitive to other jobs on shared cores).
- *peak MiB*: tracemalloc peak of one run (numpy's and Python's allocations); the rays
  themselves (N x 6 Plücker + origins and directions, 72 bytes a ray) are not counted.
- *error*: distance from the fitted centre / axis / finite slits to the truth (file units;
  for a line, the distance of the truth's point to it plus 5 x the sine of their angle).
- *ladder*: with the sample data's noise (1 mm, 0.057 deg), how often each class is found at
  the tolerances ``gencam estimate`` classifies noisy rays again at (1e-4..1e-2 x extent).
"""

from __future__ import annotations

import time

import numpy as np

from bench._util import measure, print_table
from gencam_cli import classes
from gencam_cli.simulate import simulate_rays

CASES = [("central", None), ("axial", "stereo"), ("x_slit", None), ("x_slit_infinite", None),
         ("non_central", "rig")]
SIZES = (10_000, 100_000, 1_000_000)


def _line_error(got, truth):
    u = np.asarray(truth["direction"]) / np.linalg.norm(truth["direction"])
    v = np.asarray(got["direction"]) / np.linalg.norm(got["direction"])
    return float(np.linalg.norm(np.cross(np.asarray(truth["point"]) - got["point"], v))
                 + 5 * np.linalg.norm(np.cross(u, v)))


def primitive_error(prims: dict, truth: dict) -> float:
    if "center" in prims:
        return float(np.linalg.norm(prims["center"] - truth["center"]))
    if "axis" in prims:
        return _line_error(prims["axis"], truth["axis"])
    if "slits" in prims and "slits" in truth:
        finite = [s for s in prims["slits"] if "point" in s]
        true = [s for s in truth["slits"] if "point" in s]
        return max(min(_line_error(s, t) for t in true) for s in finite)
    return float("nan")   # no primitive (non_central), or a wrong class


def timing(noise=0.0, sizes=SIZES):
    rows = []
    tol = 5 * noise if noise else None
    for name, model in CASES:
        for n in sizes:
            rays, cam = simulate_rays(name, n, seed=1, model=model, noise=noise)
            cpu = time.process_time()
            classes.classify(rays, tol=tol)
            cpu = time.process_time() - cpu
            result, seconds, peak = measure(classes.classify, rays, tol=tol)
            rows.append([name, f"{n:,}", seconds, cpu, peak, result.name,
                         primitive_error(result.primitives, cam.primitives)])
    title = (f"classify, noise {noise} (tol {tol})" if noise else
             "classify, noise-free (default tol)")
    print_table(title, ["class", "rays", "seconds", "cpu s", "peak MiB", "found", "error"],
                rows)


def accuracy():
    rows = []
    sigma = 1e-4
    for name, model in CASES[:4]:
        for n in (100, 1_000, 10_000, 100_000):
            errors, found = [], set()
            for seed in range(3):
                rays, cam = simulate_rays(name, n, seed=seed, model=model, noise=sigma)
                result = classes.classify(rays, tol=5 * sigma)
                found.add(result.name)
                errors.append(primitive_error(result.primitives, cam.primitives))
            rows.append([name, f"{n:,}", float(np.median(errors)), ",".join(sorted(found))])
    print_table(f"classify with noise {sigma} (tol {5 * sigma}): median primitive error of 3 "
                f"seeds", ["class", "rays", "error", "found"], rows)


#: Sample-data noise (sample_data/README.md): 1 mm and 0.057 deg (0.5 px); the rays of one
#: centre have none in position.
LADDER_CASES = [("x_slit_infinite", 1e-3), ("axial_infinite", 1e-3), ("non_central_1d", 1e-3),
                ("central_plus_1d", 1e-3), ("central_1d", 0.0), ("single_ray", 0.0),
                ("axial", 1e-3), ("x_slit", 1e-3)]


def ladder(n=300, seeds=10):
    """How often each class is found at estimate's re-classification tolerances (1e-4, 1e-3,
    1e-2 x extent) under the sample data's noise: the loosest must find every class."""
    rows = []
    for name, noise in LADDER_CASES:
        found = {k: [] for k in (1e-4, 1e-3, 1e-2)}
        seconds = []
        for seed in range(seeds):
            rays, _ = simulate_rays(name, n, seed=seed, noise=noise, noise_deg=0.057)
            ext = classes.extent(rays)
            for k in found:
                t0 = time.perf_counter()
                found[k].append(classes.classify(rays, k * ext).name)
                seconds.append(time.perf_counter() - t0)
        rows.append([name, noise, *[f"{found[k].count(name)}/{seeds}" for k in found],
                     ",".join(sorted(set(found[1e-2]) - {name})) or "-",
                     float(np.median(seconds))])
    print_table(f"classify at the noise ladder's tolerances ({n} rays, noise as sample_data, "
                f"{seeds} seeds): how often the class is found",
                ["class", "noise", "1e-4", "1e-3", "1e-2", "else at 1e-2", "median s"], rows)


def main():
    timing()
    timing(noise=1e-4, sizes=(1_000_000,))
    accuracy()
    ladder()


if __name__ == "__main__":
    main()
