"""Vector helpers of the simulator and the generic form of Table 1 (the lines every ray
meets, the points every ray passes through) that each model's primitives carry."""

from __future__ import annotations

import numpy as np

from .. import plucker


# Rays and points of a support (a plane, a line) are accepted within this share of the scene
# depth: exact in exact arithmetic, ~1e-16 after a rigid motion.
_SUPPORT_TOL = 1e-9


def _unit(v):
    v = np.asarray(v, dtype=float)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _dot(u, v):
    return np.einsum("...i,...i->...", u, v)


def _rotate(points, R):
    """``points @ R.T`` for (N, 3) points: each row rotated by R. (numpy's matmul with a
    transposed 3x3 operand misses its fast path and is ~50x slower on large N.)"""
    return points @ np.ascontiguousarray(R.T)


def _random_directions(rng, n):
    return _unit(rng.standard_normal((n, 3)))


def _points_of(primitives, lines=(), points=()):
    """Add the generic form of Table 1 to a primitives dict: ``lines`` (k, 6) Plücker lines that
    every ray meets (lines at infinity have a = 0) and ``points`` (m, 4) homogeneous points that
    every ray passes through (w = 0: a direction)."""
    primitives["lines"] = np.array(lines, float).reshape(-1, 6)
    primitives["points"] = np.array(points, float).reshape(-1, 4)
    return primitives


def _line(point, direction):
    return plucker.from_origins(np.asarray(point, float)[None],
                                np.asarray(direction, float)[None])[0]


def _line_at_infinity(normal):
    """The line at infinity of the planes with this normal: ``(0, n)`` (meets every ray whose
    direction is orthogonal to n, by eq. 2)."""
    return np.concatenate([np.zeros(3), _unit(normal)])
