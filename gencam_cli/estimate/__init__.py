"""The relative pose of two views of general cameras from ray correspondences: the package
behind ``gencam estimate`` (:mod:`.pipeline`)."""

from .pipeline import (LADDER, NEAR_GAP, NULL_TOL, PLANAR_TOL, RESIDUAL_SAMPLE,
                       SELECTION_ALPHA, SUBCLASSES, EstimateResult, LinearEstimate, estimate,
                       estimate_linear, fit_from_json, nested_test)

__all__ = ["LADDER", "NEAR_GAP", "NULL_TOL", "PLANAR_TOL", "RESIDUAL_SAMPLE",
           "SELECTION_ALPHA", "SUBCLASSES", "EstimateResult", "LinearEstimate", "estimate",
           "estimate_linear", "fit_from_json", "nested_test"]
