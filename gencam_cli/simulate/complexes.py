"""Cameras whose rays lie in linear complexes: one complex (helical rays), two (the elliptic
congruence)."""

from __future__ import annotations

import numpy as np

from ..errors import InputError
from .body import _Model
from .geometry import _dot, _points_of, _unit


class _ComplexCamera(_Model):
    """Rays in linear complexes, chosen per point as close as possible to a pinhole at the
    origin looking along +Z: one complex C (the null plane of X holds the ray: a helical ray
    set), or two (the ray is the intersection of both null planes: a linear congruence, here
    an elliptic one, whose two directrices are complex conjugate lines)."""

    def __init__(self, complexes, name, model, depth=(2.0, 10.0), half_fov_deg=45.0):
        self.C = np.atleast_2d(np.asarray(complexes, float))
        self.name, self.model, self.depth_range = name, model, depth
        self.cos_fov = np.cos(np.radians(half_fov_deg))

    def _null_normal(self, C, X):
        """Normal of the null plane of X: rays through X with direction d lie in the complex
        iff ``d . (c_b + X x c_a) = 0`` (eq. 2 with ``a = d``, ``b = d x X``)."""
        return C[3:] + np.cross(X, C[:3])

    def through(self, points_b, cam):
        X = points_b
        if len(self.C) == 1:
            m = _unit(self._null_normal(self.C[0], X))
            d = X - _dot(X, m)[:, None] * m
        else:
            d = np.cross(self._null_normal(self.C[0], X), self._null_normal(self.C[1], X))
            d = d * np.sign(_dot(d, X))[:, None]
        du = _unit(d)
        o = X - _dot(X, du)[:, None] * du        # the ray's point closest to the origin
        ok = (X[:, 2] > 0) & (du[:, 2] >= self.cos_fov) & (_dot(du, X) > 0)
        return o, d, ok

    def scene(self, n, rng):
        t = np.tan(np.arccos(self.cos_fov)) * 0.9
        z = rng.uniform(*self.depth_range, n)
        xy = rng.uniform(-t, t, (n, 2)) * z[:, None]
        return np.column_stack([xy, z])

    def primitives(self):
        C = self.C / np.linalg.norm(self.C, axis=1, keepdims=True)
        if len(C) == 1:
            return _points_of({"complex": C[0]})
        return _points_of({"complexes": C})


def _helical(pitch=1.0):
    """The complex ``C = (e1, pitch e1)``: its axis is the body X axis, ``c_a . c_b = pitch``
    (not a line for pitch != 0)."""
    if pitch == 0:
        raise InputError("a linear complex of pitch 0 is the set of lines meeting its axis "
                         "(axial)")
    return _ComplexCamera([[1.0, 0, 0, pitch, 0, 0]], "linear_complex", "helical")


def _elliptic(pitch=1.0):
    """Two complexes ``(e1, p e1)`` and ``(e2, p e2)``: every member of their pencil has
    ``c_a . c_b = p (1 + l^2) > 0``, none is a line, so the congruence is elliptic."""
    if pitch == 0:
        raise InputError("the elliptic congruence needs pitch != 0")
    return _ComplexCamera([[1.0, 0, 0, pitch, 0, 0], [0, 1.0, 0, 0, pitch, 0]],
                          "elliptic_congruence", "elliptic")
