"""Robust pose estimation, by responsibility:

- :mod:`.loop`: the generic LO-RANSAC loop (MSAC scoring, preemptive probes, local
  optimisation, the pool of distinct hypotheses) over the generalized eigensolver;
- :mod:`.global_solve`: the pose from all correspondences from rotations spread over SO(3);
- :mod:`.mixture`: the final refinement on a Gaussian-plus-uniform likelihood fitted by EM,
  hidden outliers, the outliers' uniformity test and depth odds;
- :mod:`.pipeline`: ``estimate_robust`` / ``from_linear`` behind ``estimate(robust=...)``,
  thresholds;
- :mod:`.frames`: the canonical frames the work is done in;
- :mod:`.precision`: the precision verdict (``determined`` within bounds; also of a pose
  that was not refined) and the check of central views' rays against their centre.

Every public name is importable from ``gencam_cli.robust`` as before the split. Module
constants are read where they are defined: patch ``robust.loop.SCORE_ROWS``, not
``robust.SCORE_ROWS``.
"""

from .global_solve import (AMBIGUITY_RATIO, GLOBAL_CANDIDATES, GLOBAL_SEARCH_ROWS,
                           GlobalSolution, global_starts, solve_global)
from .loop import (DEFAULT_THRESHOLD_DEG, ESSENTIAL_STARTS_UNTIL, FULL_SCORES, LO_MAX_RAYS,
                   POOL_SIZE, PROBE_SIZE, SCORE_ROWS, RansacResult, _draw_samples, ransac,
                   required_iterations)
from .mixture import (DEPTH_MIN_OUTLIERS, LEVERAGE_LIMIT, OUTLIER_SIGMAS,
                      REFINE_ROWS, STUDENTIZED_LIMIT, UNIFORM_TEST_MIN, WINDOW_SIGMAS,
                      _outliers_uniform, fit_mixture, mixture_loss)
from .pipeline import (AUTO_ROBUST_FACTOR, AUTO_ROBUST_MIN, DEPTH_BOUNDS, GOOD_SHARE,
                       PLANE_PARALLEL_CLASSES, PLANE_PARALLEL_DEG, RobustEstimate,
                       canonical_pose, directions_near_plane, estimate_robust,
                       found_good_hypothesis, from_linear, hypothesis_choice, ransac_runs)
from .frames import to_canonical, view_pose
from .precision import (DETERMINED_BOUNDS, MISFIT_ALPHA, central_misfit, misfit_note,
                        precision_verdict, unrefined_precision)

__all__ = [
    "AMBIGUITY_RATIO", "AUTO_ROBUST_FACTOR", "AUTO_ROBUST_MIN", "DEFAULT_THRESHOLD_DEG",
    "DEPTH_BOUNDS", "DEPTH_MIN_OUTLIERS", "DETERMINED_BOUNDS", "ESSENTIAL_STARTS_UNTIL",
    "FULL_SCORES", "GLOBAL_CANDIDATES", "GLOBAL_SEARCH_ROWS", "GOOD_SHARE",
    "GlobalSolution", "LEVERAGE_LIMIT", "LO_MAX_RAYS", "MISFIT_ALPHA", "OUTLIER_SIGMAS",
    "PLANE_PARALLEL_CLASSES", "PLANE_PARALLEL_DEG", "POOL_SIZE", "PROBE_SIZE", "REFINE_ROWS",
    "RansacResult", "RobustEstimate", "SCORE_ROWS", "STUDENTIZED_LIMIT", "UNIFORM_TEST_MIN",
    "WINDOW_SIGMAS", "canonical_pose", "central_misfit", "directions_near_plane",
    "estimate_robust", "fit_mixture", "found_good_hypothesis", "from_linear", "global_starts",
    "hypothesis_choice", "misfit_note", "mixture_loss", "precision_verdict", "ransac",
    "ransac_runs", "required_iterations",
    "solve_global", "to_canonical", "unrefined_precision", "view_pose",
]
