"""One seeded scene generator for every camera class: tests, benchmarks, sample_data, CLI.

Each camera is built physically where a physical model exists (pinholes with radial distortion,
a pinhole looking at a spherical or ellipsoidal mirror, crossed slits, push-brooms, rigs), in
its own *body* frame, then placed in an arbitrary *view* frame (``X_v = R_v_b @ X_b + t_v_b``).
A correspondence is a scene point X seen by view 1 (a ray of camera 1 through X, in the view-1
frame) and by view 2 (a ray of camera 2 through ``X_2 = R_2_1 @ X_1 + t_2_1``, in the view-2
frame). Finding the ray that sees a given point is the inverse problem of each model, solved
for all points at once (no Python loop over rays).

Body frames are the paper's canonical frames (section 4) where the model allows it: the
pinhole's centre at the origin looking along +Z; the orthographic direction +Z; the mirror's
axis on Z; crossed slits with slit 1 on Z and slit 2 through ``(0, Y, 0)`` with direction
``(X, 0, Z)``; the push-broom trajectory on Z with scan planes of normal ``(0, cos T, sin T)``;
the curved push-broom's scan planes orthogonal to X. Rigs keep a physical body frame and
``canonical=True`` then uses their canonical frame (e.g. the stereo baseline on Z).

Every draw comes from ``numpy.random.default_rng(seed)``: the same seed gives bit-identical
output.

The package: :mod:`.geometry` (vector helpers, Table 1's lines and points), :mod:`.body` (the
Pinhole sub-camera, the ``_Model`` base, block-wise inverse problems, rejection sampling), the
models by family (:mod:`.central`, :mod:`.mirrors`, :mod:`.scanners`, :mod:`.complexes`,
:mod:`.degenerate`), :mod:`.camera` (a model built by name and placed in a view frame) and
:mod:`.scene` (two views: motion, common points, outliers, noise; :func:`simulate`).

Units: scenes are a few units deep (2 to 15, "metres"); baselines 0.1 to 0.3 of the depth.
"""

from __future__ import annotations

from ..catalog import CLASSES, DEGENERATE, MODELS, MOTIONS, RIG_PAIRS, SCENES
from .body import Pinhole
from .camera import SimCamera, make_camera
from .scene import Simulation, simulate, simulate_rays

__all__ = ["CLASSES", "DEGENERATE", "MODELS", "MOTIONS", "RIG_PAIRS", "SCENES", "Pinhole",
           "SimCamera", "Simulation", "make_camera", "simulate", "simulate_rays"]
