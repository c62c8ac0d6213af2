"""Camera classes as subspaces of line space, each with its canonical frame (paper, sections 3-4).

- :mod:`.canonical`: the classes of Table 3 and their canonical frames and bases
  (:class:`ClassFit`, :func:`central`, :func:`axial`, ...; section 4).
- :mod:`.frame`, :mod:`.primitives`, :mod:`.candidates`: fitting the primitive of each class
  (points, lines, slits, linear complexes that touch all rays) in the normalised frame of the
  rays, and the residuals of each candidate.
- :mod:`.classification`: :func:`classify` (section 3, Table 1, its degenerate rows) and
  :func:`fit_class`.

Every public name is importable from here, ``gencam_cli.classes.X``.
"""

from .canonical import (ALL_CLASSES, DEGENERATE_CLASSES, LINEAR_COMPLEX, MODEL_CLASSES,
                        ClassFit, axial, axial_infinite, central, central_infinite,
                        from_primitive, linear_complex, non_central, x_slit, x_slit_infinite)
from .candidates import CANDIDATES, FIT_SAMPLE
from .classification import (DEFAULT_REL_TOL, Classification, classify, default_tol,
                             degenerate_error, extent, fit_class)
from .frame import CHUNK, MIN_RAYS

__all__ = [
    "ALL_CLASSES", "CANDIDATES", "CHUNK", "DEFAULT_REL_TOL", "DEGENERATE_CLASSES",
    "FIT_SAMPLE", "LINEAR_COMPLEX", "MIN_RAYS", "MODEL_CLASSES", "ClassFit", "Classification",
    "axial", "axial_infinite", "central", "central_infinite", "classify", "default_tol",
    "degenerate_error", "extent", "fit_class", "from_primitive", "linear_complex",
    "non_central", "x_slit", "x_slit_infinite",
]
