"""The relative pose of two views of general cameras from ray correspondences (sections 4-6).

``estimate(corr)`` is the library call behind ``gencam estimate``: it picks each view's camera
class (classifying that view's rays, or a forced model, or given fits), moves the rays into
the classes' canonical frames, estimates the reduced essential matrix linearly
(:mod:`essential`), extracts R and t (:mod:`extract`), and expresses the pose in the input
frames, saying what the data determine and why.

``estimate_linear(corr, fit1, fit2)`` is its linear core, for callers that choose the classes
themselves or work on subsets (robust estimation): one pass over the rays, no side effects.

Modules: :mod:`.linear` (the linear estimate and its evidence: conditioning, null space,
extraction, homography and planarity tests), :mod:`.selection` (which classes the data
support: the nested F-test, the noise ladder, forced models against their sub-classes),
:mod:`.pipeline` (the orchestrator :func:`estimate`, its :class:`EstimateOptions` and
:class:`EstimateResult`).
"""

from .linear import NEAR_GAP, NULL_TOL, PLANAR_TOL, LinearEstimate, estimate_linear
from .pipeline import (RESIDUAL_SAMPLE, EstimateOptions, EstimateResult, estimate,
                       fit_from_json)
from .selection import LADDER, SELECTION_ALPHA, SUBCLASSES, nested_test

__all__ = ["LADDER", "NEAR_GAP", "NULL_TOL", "PLANAR_TOL", "RESIDUAL_SAMPLE",
           "SELECTION_ALPHA", "SUBCLASSES", "EstimateOptions", "EstimateResult",
           "LinearEstimate", "estimate", "estimate_linear", "fit_from_json", "nested_test"]
