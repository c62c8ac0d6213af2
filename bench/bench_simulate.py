"""The scene generator: time, peak memory and exactness of `simulate` for each physical model.

Each row simulates N correspondences (two views of one camera, general motion, random frames,
0.05 deg direction noise off so the residual is the generator's own rounding). "eq5 max" is the
largest |L2^T E_n L1| over the set with unit-direction lines (0 in exact arithmetic); "trace
max" is, for the mirrors, the largest sine between the ray found by the inverse problem and the
forward-traced reflection of the pinhole's ray (the physics check). Times are the best of a
few runs; peak memory is tracemalloc's during one run.
"""

from __future__ import annotations

import numpy as np

from bench._util import measure, print_table
from gencam_cli import plucker
from gencam_cli import simulate as S

SIZES = (10_000, 100_000)


def eq5_max(sim) -> float:
    R, t = sim.truth.R_2_1, sim.truth.t_2_1
    E = np.block([[-plucker.skew(t) @ R, R], [R, np.zeros((3, 3))]])
    L1 = plucker.normalize(sim.corr.view1.plucker)
    L2 = plucker.normalize(sim.corr.view2.plucker)
    return float(np.abs(np.einsum("ni,ij,nj->n", L2, E, L1)).max())


def trace_max(sim) -> float | None:
    body = sim.camera1._body
    if not hasattr(body, "normal_at"):
        return None
    X_b = (sim.points1 - sim.camera1.t_v_b) @ sim.camera1.R_v_b
    o, d, _ = body.through(X_b, np.zeros(len(X_b), np.int64))
    u = o / np.linalg.norm(o, axis=1, keepdims=True)
    n = body.normal_at(o)
    reflected = u - 2 * np.sum(u * n, axis=1)[:, None] * n
    d = d / np.linalg.norm(d, axis=1, keepdims=True)
    return float(np.linalg.norm(np.cross(reflected, d), axis=1).max())


def main() -> None:
    rows = []
    for name in S.CLASSES:
        for model in S.MODELS[name]:
            for n in SIZES:
                sim, seconds, peak = measure(S.simulate, name, n=n, seed=1, model1=model,
                                             repeat=2 if n < 100_000 else 1)
                tr = trace_max(sim)
                rows.append([name, model, str(n), seconds, n / seconds / 1e3, peak,
                             eq5_max(sim), "-" if tr is None else f"{tr:.1e}"])
    print_table("simulate: two views, noise-free",
                ["class", "model", "N", "seconds", "k corr/s", "peak MiB", "eq5 max",
                 "trace max"], rows)


if __name__ == "__main__":
    main()
