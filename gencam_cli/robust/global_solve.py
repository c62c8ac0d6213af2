"""The global solve: the pose from all correspondences (assumed inliers) without a linear
estimate, by the generalized eigensolver from rotations spread over SO(3) (:func:`solve_global`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import minimal
from ..blas import single_threaded_blas
from ..errors import InputError
from ..raypairs import RayPairs, front_share
from ..rays import CorrespondenceSet, Pose
from ..refine import refine
from .loop import _SAME_ROTATION_COS

#: A distinct solution whose cost is within this factor of the best's fits as well.
AMBIGUITY_RATIO = 1.5
# Costs below this per correspondence are rounding noise (0.5 r^2, radians^2).
_COST_FLOOR = 1e-24

#: Candidates of :func:`solve_global` refined geometrically (the distinct ones with the
#: smallest algebraic cost).
GLOBAL_CANDIDATES = 6
#: The multi-start search of :func:`solve_global` runs on a seeded sample of this many
#: correspondences (48 eigensolver starts and up to 6 refinements on all of 160,000 inliers
#: took 24 s); only the chosen solutions are then refined on every correspondence.
GLOBAL_SEARCH_ROWS = 5000


def global_starts(R_extra=None) -> np.ndarray:
    """Starting rotations that cover SO(3): the 24 rotations of the cube, each also turned
    by 45 degrees about (1, 1, 1), plus any given, shape (K, 3, 3)."""
    from scipy.spatial.transform import Rotation

    cube = Rotation.create_group("O")
    turn = Rotation.from_rotvec(np.radians(45.0) * np.ones(3) / np.sqrt(3.0))
    starts = [cube.as_matrix(), (cube * turn).as_matrix()]
    if R_extra is not None:
        starts.append(np.asarray(R_extra, dtype=float).reshape(-1, 3, 3))
    return np.concatenate(starts)


@single_threaded_blas
def solve_global(corr: CorrespondenceSet, R_extra=None, residual: str = "angular",
                 cheirality: bool = True):
    """The pose from all correspondences (assumed inliers) without a linear estimate.

    For data whose linear system is rank-deficient although the pose is unique (a rig whose
    correspondences are all within one camera, or all across cameras, above a plane): the
    generalized eigensolver runs on every correspondence at once from 48 rotations spread over
    SO(3) (plus ``R_extra``), the distinct solutions with the smallest algebraic cost are
    refined on the geometric error (:func:`refine.refine`), and the one with the smallest
    cost among those with most correspondences in front of both rays wins. Beyond
    :data:`GLOBAL_SEARCH_ROWS` correspondences that search runs on a seeded sample and the
    winners are refined on all. What the data determine is then read off the refined
    Jacobian.

    Parameters
    ----------
    corr : CorrespondenceSet
        N >= 8 correspondences.
    R_extra : ndarray, shape (K, 3, 3), optional
        More starting rotations (a linear estimate's, a prior).
    residual : {"angular", "distance"}
    cheirality : bool
        Prefer solutions that put the meeting points in front of the rays (module docstring).

    Returns
    -------
    GlobalSolution
        The winner with its determinacy evidence, and any distinct solution that fits as
        well.
    """
    where = f"{corr.name}: " if corr.name else ""
    if len(corr) < minimal.SAMPLE_SIZE:
        raise InputError(f"{where}the nonlinear solve needs at least {minimal.SAMPLE_SIZE} "
                         f"correspondences, got {len(corr)}")
    all_rays = RayPairs.from_correspondences(corr)
    rays = all_rays
    if len(corr) > GLOBAL_SEARCH_ROWS:
        rays = all_rays.subset(np.sort(np.random.default_rng(0).choice(
            len(corr), GLOBAL_SEARCH_ROWS, replace=False)))
    judge = cheirality or rays.central()
    chosen = _distinct_candidates(rays, global_starts(R_extra), judge)
    if not chosen:
        raise InputError(f"{where}no finite pose from the nonlinear solve")
    solved = _refined(rays, chosen, residual, judge)
    if not solved:
        raise InputError(f"{where}no finite pose from the nonlinear solve")
    best, alternatives = _as_good(solved, len(rays))
    if rays is not all_rays:
        best, *alternatives = [refine(all_rays, r.pose, residual=residual)
                               for r in [best] + alternatives]
    return GlobalSolution(best, alternatives)


def _distinct_candidates(rays: RayPairs, starts: np.ndarray, judge: bool) -> list[Pose]:
    """Step 1: the eigensolver on every row at once from ``starts`` (K, 3, 3); up to
    :data:`GLOBAL_CANDIDATES` finite candidates with distinct rotations, in order of the share
    of rows in front of both rays (rounded to 0.01; with ``judge``), then of algebraic cost
    (the eigenvalue). Spurious exact solutions make every pair meet at a ray origin, e.g.
    t = 0 and a rotation about a stereo rig's axis: cheirality ranks them last."""
    solver = minimal.GeneralizedEigensolver(rays, starts)
    R, t, lam = solver.solve(np.arange(len(rays))[None]).flat()
    finite = np.all(np.isfinite(t), axis=1)
    R, t, lam = R[finite], t[finite], lam[finite]
    front = front_share(rays, R, t) if judge else np.ones(len(R))
    chosen = []
    for k in np.lexsort((lam, -np.round(front, 2))):
        if any((np.trace(R[j].T @ R[k]) - 1) / 2 > _SAME_ROTATION_COS for j in chosen):
            continue
        chosen.append(k)
        if len(chosen) == GLOBAL_CANDIDATES:
            break
    return [Pose(R[k], t[k]) for k in chosen]


def _refined(rays: RayPairs, chosen: list[Pose], residual: str, judge: bool) -> list:
    """Step 2: each candidate refined on the geometric error, keyed ``(-share in front
    (rounded to 0.01; 0 without ``judge``), cost)``, best first."""
    solved = []
    for pose in chosen:
        try:
            ref = refine(rays, pose, residual=residual)
        except InputError:
            continue
        share = float(front_share(rays, ref.pose.R_2_1[None], ref.pose.t_2_1[None])[0])
        solved.append(((-round(share, 2) if judge else 0.0, ref.cost_after), ref))
    solved.sort(key=lambda e: e[0])
    return solved


def _as_good(solved: list, n: int):
    """Step 3: the best refinement and the distinct ones that fit as well (within
    :data:`AMBIGUITY_RATIO` of its cost, as many rays in front, a distinct rotation): the
    data do not choose between them, e.g. the two-fold ambiguity of central views of a
    plane."""
    (front_key, cost), best = solved[0]
    alternatives = []
    for (fk, c), ref in solved[1:]:
        if fk <= front_key + 0.01 and c <= AMBIGUITY_RATIO * cost + _COST_FLOOR * n:
            if all((np.trace(a.pose.R_2_1.T @ ref.pose.R_2_1) - 1) / 2 <= _SAME_ROTATION_COS
                   for a in [best] + alternatives):
                alternatives.append(ref)
    return best, alternatives


@dataclass(frozen=True, eq=False)
class GlobalSolution:
    """The result of :func:`solve_global`.

    Attributes
    ----------
    refinement : refine.Refinement
        The best solution, with its Jacobian evidence (a continuum of solutions shows as a
        null space there).
    alternatives : list of refine.Refinement
        Distinct solutions that fit as well (a discrete ambiguity the Jacobian cannot show).
    """

    refinement: "object"
    alternatives: list

    @property
    def unique(self) -> bool:
        return not self.alternatives and self.refinement.null_space_dim == 0

    def to_json(self) -> dict:
        return {"unique": self.unique,
                "null_space_dim": self.refinement.null_space_dim,
                "alternatives": [{**a.pose.to_json(), "cost": a.cost_after,
                                  "rms": a.rms_after} for a in self.alternatives]}

