"""Slit and scanning models: crossed slits, the push-broom (straight and curved), the
telecentric scanner."""

from __future__ import annotations

import numpy as np

from ..errors import InputError
from .body import _Model
from .geometry import _line, _line_at_infinity, _points_of, _unit


class _CrossedSlits(_Model):
    """Crossed slits: slit 1 on Z, slit 2 through (0, Y, 0) with direction (cos a, 0, sin a);
    the camera looks along +Y, past slit 2. Each ray is the line through X meeting both."""

    name, model = "x_slit", "crossed_slits"
    look = np.array([0.0, 1.0, 0.0])

    def __init__(self, Y=1.0, angle_deg=60.0, depth=(3.0, 12.0)):
        a = np.radians(angle_deg)
        if not (Y > 0 and abs(np.cos(a)) > 1e-6):
            raise InputError("crossed slits need Y > 0 and non-parallel slits")
        self.p1, self.d1 = np.zeros(3), np.array([0.0, 0.0, 1.0])
        self.p2, self.d2 = np.array([0.0, Y, 0.0]), np.array([np.cos(a), 0.0, np.sin(a)])
        self.Y, self.depth_range = float(Y), depth

    def through(self, points_b, cam):
        # The plane through slit 2 and X cuts slit 1 at the ray's origin.
        n2 = np.cross(self.d2, points_b - self.p2)
        den = n2 @ self.d1
        safe = np.where(np.abs(den) > 1e-12, den, 1.0)
        s = -(n2 @ (self.p1 - self.p2)) / safe
        o = self.p1 + s[:, None] * self.d1
        d = points_b - o
        ok = (np.abs(den) > 1e-6 * np.linalg.norm(n2, axis=1)) & (points_b[:, 1] > 2.0 * self.Y)
        ok &= np.abs(d[:, 1]) > 0.5 * np.linalg.norm(d, axis=1)     # a 120 deg field of view
        return o, d, ok

    def scene(self, n, rng):
        y = rng.uniform(*self.depth_range, n)
        xz = rng.uniform(-0.6, 0.6, (n, 2)) * y[:, None]
        return np.column_stack([xz[:, 0], y, xz[:, 1]])

    def primitives(self):
        return _points_of({"slits": [{"point": self.p1, "direction": self.d1},
                                     {"point": self.p2, "direction": self.d2}]},
                          lines=[_line(self.p1, self.d1), _line(self.p2, self.d2)])


class _Pushbroom(_Model):
    """Linear push-broom: a 1-D perspective sensor looking along +X, translated along the Z
    axis (the finite slit); each scan plane has normal ``(0, cos T, sin T)``."""

    name, model = "x_slit_infinite", "pushbroom"
    look = np.array([1.0, 0.0, 0.0])

    def __init__(self, theta_deg=70.0, length=6.0, depth=(2.0, 10.0), half_fov_deg=40.0):
        t = np.radians(theta_deg)
        if abs(np.sin(t)) < 1e-6:
            raise InputError("push-broom scan planes must not contain the trajectory")
        self.normal = np.array([0.0, np.cos(t), np.sin(t)])
        self.length, self.depth_range = length, depth
        self.cos_fov = np.cos(np.radians(half_fov_deg))

    def through(self, points_b, cam):
        s = (points_b @ self.normal) / self.normal[2]   # the scan plane through X
        o = np.column_stack([np.zeros_like(s), np.zeros_like(s), s])
        d = points_b - o
        ok = (np.abs(s) <= self.length) & (_unit(d)[:, 0] >= self.cos_fov)
        return o, d, ok

    def scene(self, n, rng):
        s = rng.uniform(-self.length, self.length, n)
        psi = rng.uniform(-np.arccos(self.cos_fov), np.arccos(self.cos_fov), n)
        side = np.cross(self.normal, [1.0, 0.0, 0.0])   # in the scan plane, orthogonal to X
        d = np.cos(psi)[:, None] * [1.0, 0.0, 0.0] + np.sin(psi)[:, None] * side
        return np.column_stack([0 * s, 0 * s, s]) + d * rng.uniform(*self.depth_range, n)[:, None]

    def viewpoint(self):
        return np.array([-2.0, 0.0, 0.0])

    def primitives(self):
        return _points_of({"slits": [{"point": np.zeros(3), "direction": np.array([0, 0, 1.0])},
                                     {"plane_normal": self.normal.copy()}]},
                          lines=[_line(np.zeros(3), [0, 0, 1]), _line_at_infinity(self.normal)])


class _CurvedPushbroom(_Model):
    """A push-broom whose 1-D sensor (looking along +Z) moves along the parabola
    ``c(s) = (s, k s^2, 0)``, scanning the planes X = s: every ray direction is orthogonal to
    X (axis at infinity) and, the trajectory being curved, no finite line meets all rays."""

    name, model = "axial_infinite", "curved_pushbroom"

    def __init__(self, curvature=0.25, length=4.0, depth=(2.0, 10.0), half_fov_deg=40.0):
        if curvature == 0:
            raise InputError("a straight trajectory is the x_slit_infinite push-broom")
        self.k, self.length, self.depth_range = curvature, length, depth
        self.tan_fov = np.tan(np.radians(half_fov_deg))

    def through(self, points_b, cam):
        s = points_b[:, 0]
        o = np.column_stack([s, self.k * s * s, np.zeros_like(s)])
        d = points_b - o
        ok = ((np.abs(s) <= self.length) & (d[:, 2] > 0)
              & (np.abs(d[:, 1]) <= self.tan_fov * d[:, 2]))
        return o, d, ok

    def scene(self, n, rng):
        s = rng.uniform(-self.length, self.length, n)
        z = rng.uniform(*self.depth_range, n)
        y = self.k * s * s + rng.uniform(-self.tan_fov, self.tan_fov, n) * z
        return np.column_stack([s, y, z])

    def primitives(self):
        n = np.array([1.0, 0.0, 0.0])
        return _points_of({"plane_normal": n}, lines=[_line_at_infinity(n)])


class _TelecentricScanner(_Model):
    """A telecentric line scanner on a turntable: a vertical 1-D sensor at distance ``radius``
    from the vertical (Z) turning axis whose pixels all look along one horizontal direction,
    ``offset_deg`` from the outward radial one; the table turns a full circle. Every ray is
    horizontal (the axis at infinity of the horizontal planes) and, with an offset, tangent
    to a cylinder about Z, so no finite line meets all rays: axial_infinite."""

    name, model = "axial_infinite", "telecentric_scanner"
    look = np.array([1.0, 0.0, 0.0])

    def __init__(self, radius=1.0, offset_deg=30.0, height=1.5, depth=(2.0, 8.0)):
        if not radius > 0 or not 0 < abs(offset_deg) < 90:
            raise InputError("the scanner needs radius > 0 and 0 < |offset_deg| < 90 "
                             "(0 is the x_slit_infinite scanner through the axis)")
        self.r, self.alpha = float(radius), np.radians(offset_deg)
        self.height, self.depth_range = float(height), depth

    def through(self, points_b, cam):
        # In the horizontal plane: X = Rz(phi) ((r, 0) + lam (cos a, sin a)), lam > 0.
        rho2 = points_b[:, 0] ** 2 + points_b[:, 1] ** 2
        ca, sa = np.cos(self.alpha), np.sin(self.alpha)
        lam = -self.r * ca + np.sqrt(np.maximum(self.r ** 2 * (ca * ca - 1.0) + rho2, 0.0))
        beta = np.arctan2(lam * sa, self.r + lam * ca)
        phi = np.arctan2(points_b[:, 1], points_b[:, 0]) - beta
        o = np.column_stack([self.r * np.cos(phi), self.r * np.sin(phi), points_b[:, 2]])
        d = points_b - o
        ok = (rho2 > (1.0 + 1e-6) * self.r ** 2) & (lam > 0) & (
            np.abs(points_b[:, 2]) <= self.height)
        return o, d, ok

    def scene(self, n, rng):
        psi = rng.uniform(-np.pi, np.pi, n)
        rho = self.r + rng.uniform(*self.depth_range, n)
        z = rng.uniform(-self.height, self.height, n)
        return np.column_stack([rho * np.cos(psi), rho * np.sin(psi), z])

    def viewpoint(self):
        return np.zeros(3)

    def primitives(self):
        n = np.array([0.0, 0.0, 1.0])
        return _points_of({"plane_normal": n}, lines=[_line_at_infinity(n)])
