"""Catadioptric models: a pinhole looking at a spherical mirror (axial) or an ellipsoidal one
(non-central)."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from ..errors import InputError
from .body import _Model
from .geometry import _dot, _line, _points_of, _random_directions, _rotate, _unit


class _SphereMirror(_Model):
    """A pinhole at the origin looking along +Z at a spherical mirror of radius r centred at
    ``(0, 0, D)``. Reflected rays meet the Z axis (through pinhole and sphere centre)."""

    name, model = "axial", "sphere_mirror"
    look = np.array([1.0, 0.0, 0.0])   # the mirror sees all round, except behind itself

    def __init__(self, radius=1.0, distance=4.0, scene_range=(2.5, 12.0)):
        if not distance > radius > 0:
            raise InputError(f"the mirror needs distance > radius > 0, got {distance}, {radius}")
        self.r, self.D, self.scene_range = float(radius), float(distance), scene_range
        self.S = np.array([0.0, 0.0, self.D])

    def _reflect(self, theta):
        """Mirror point (rho, z) at polar angle theta (from -Z, seen from the sphere centre)
        in the half-plane of the axis, its normal, and the reflected direction."""
        m_rho, m_z = self.r * np.sin(theta), self.D - self.r * np.cos(theta)
        n_rho, n_z = np.sin(theta), -np.cos(theta)
        norm = np.hypot(m_rho, m_z)
        u_rho, u_z = m_rho / norm, m_z / norm
        un = u_rho * n_rho + u_z * n_z
        return m_rho, m_z, u_rho - 2 * un * n_rho, u_z - 2 * un * n_z

    def through(self, points_b, cam):
        rho = np.hypot(points_b[:, 0], points_b[:, 1])
        z = points_b[:, 2]

        def f(theta):  # cross product of the reflected direction with (X - M): zero on the ray
            m_rho, m_z, v_rho, v_z = self._reflect(theta)
            return v_rho * (z - m_z) - v_z * (rho - m_rho)

        # The visible cap ends where the line of sight grazes the sphere: cos = r / D.
        lo = np.zeros_like(rho)
        hi = np.full_like(rho, np.arccos(self.r / self.D) * (1 - 1e-9))
        f_lo = f(lo)
        bracket = f_lo * f(hi) < 0
        # Bisection isolates the root (12 halvings: an interval < 2 rad down to < 5e-4), then
        # Newton (central-difference slope) converges quadratically to the last bits; a step
        # that would leave the bracket falls back to its midpoint.
        for _ in range(12):
            mid = 0.5 * (lo + hi)
            f_mid = f(mid)
            left = f_lo * f_mid <= 0
            hi = np.where(left, mid, hi)
            lo = np.where(left, lo, mid)
            f_lo = np.where(left, f_lo, f_mid)
        theta = 0.5 * (lo + hi)
        h = 1e-7
        for _ in range(6):
            f_theta = f(theta)
            left = f_lo * f_theta <= 0          # keep the bracket around the root
            hi = np.where(left, theta, hi)
            lo = np.where(left, lo, theta)
            f_lo = np.where(left, f_lo, f_theta)
            slope = (f(theta + h) - f(theta - h)) / (2 * h)
            new = theta - f_theta / np.where(slope != 0, slope, 1.0)
            theta = np.where((new >= lo) & (new <= hi), new, 0.5 * (lo + hi))
        m_rho, m_z, v_rho, v_z = self._reflect(theta)
        cphi = np.where(rho > 0, points_b[:, 0] / np.where(rho > 0, rho, 1.0), 1.0)
        sphi = np.where(rho > 0, points_b[:, 1] / np.where(rho > 0, rho, 1.0), 0.0)
        M = np.column_stack([m_rho * cphi, m_rho * sphi, m_z])
        d = points_b - M
        ahead = v_rho * (rho - m_rho) + v_z * (z - m_z) > 0
        outside = np.linalg.norm(points_b - self.S, axis=1) > self.r * 1.05
        return M, d, bracket & ahead & outside & (rho > 1e-6 * self.r)

    def scene(self, n, rng):
        return self.S + _random_directions(rng, n) * rng.uniform(*self.scene_range, n)[:, None]

    def viewpoint(self):
        return self.S

    def normal_at(self, M):
        return _unit(M - self.S)

    def primitives(self):
        return _points_of({"axis": {"point": np.zeros(3), "direction": np.array([0.0, 0, 1])},
                           "mirror": {"center": self.S.copy(), "radius": self.r}},
                          lines=[_line(np.zeros(3), [0, 0, 1])])


class _EllipsoidMirror(_Model):
    """A pinhole at the origin looking at an ellipsoidal mirror with three different semi-axes,
    off its axes (so the reflected rays have no common line: non_central)."""

    name, model = "non_central", "ellipsoid_mirror"
    look = np.array([1.0, 0.0, 0.0])

    def __init__(self, semi_axes=(1.0, 0.75, 0.55), center=(0.35, -0.2, 4.0),
                 rotvec=(0.3, -0.2, 0.5), scene_range=(2.5, 12.0)):
        self.A = np.asarray(semi_axes, float)
        if len(set(self.A.tolist())) < 3:
            raise InputError(f"the ellipsoid needs three different semi-axes, got {semi_axes}")
        self.S = np.asarray(center, float)
        self.R_b_e = Rotation.from_rotvec(rotvec).as_matrix()   # ellipsoid frame -> body
        self.scene_range = scene_range

    def point_of_normal(self, n):
        """The mirror point whose outward unit normal is n (N, 3): ``S + R A^2 m / |A m|``."""
        m = n @ self.R_b_e                      # normal in the ellipsoid frame
        x_e = (self.A ** 2) * m / np.sqrt(_dot((self.A ** 2) * m, m))[:, None]
        return self.S + _rotate(x_e, self.R_b_e)

    def normal_at(self, M):
        x_e = (M - self.S) @ self.R_b_e
        return _unit(_rotate(x_e / self.A ** 2, self.R_b_e))

    def _bisector(self, n, X):
        """Fermat's principle: the path camera -> M -> X is stationary on the surface iff the
        normal at M bisects the directions to the camera and to X."""
        M = self.point_of_normal(n)
        return M, _unit(_unit(-M) + _unit(X - M))

    def through(self, points_b, cam):
        X = points_b
        # Start from the sphere-like guess (normal bisecting the directions from the centre),
        # iterate the bisector (a contraction for a mirror small against the distances), then
        # Gauss-Newton on the tangential residual for the last digits.
        n = _unit(_unit(-self.S) + _unit(X - self.S))
        for _ in range(15):
            n = self._bisector(n, X)[1]
        e1 = _unit(np.cross(n, np.where(np.abs(n[:, :1]) < 0.9, [[1.0, 0, 0]], [[0, 1.0, 0]])))
        e2 = np.cross(n, e1)
        p = np.zeros((len(X), 2))

        def residual(p):
            nn = _unit(n + p[:, :1] * e1 + p[:, 1:] * e2)
            b = self._bisector(nn, X)[1]
            return np.column_stack([_dot(b, e1), _dot(b, e2)]) - p / np.sqrt(
                1 + _dot(p, p))[:, None]

        h = 1e-7
        for _ in range(5):
            r = residual(p)
            J = np.stack([(residual(p + h * np.eye(2)[k]) - residual(p - h * np.eye(2)[k]))
                          / (2 * h) for k in range(2)], axis=2)
            ok_J = np.abs(np.linalg.det(J)) > 1e-300
            J = np.where(ok_J[:, None, None], J, np.eye(2))
            p = p - np.linalg.solve(J, r[:, :, None])[:, :, 0]
        n = _unit(n + p[:, :1] * e1 + p[:, 1:] * e2)
        M, b = self._bisector(n, X)
        converged = np.linalg.norm(np.cross(b, n), axis=1) < 1e-12
        to_cam, to_x = _unit(-M), _unit(X - M)
        x_e = (X - self.S) @ self.R_b_e
        outside = _dot(x_e / self.A, x_e / self.A) > 1.1
        ok = converged & (_dot(n, to_cam) > 0.05) & (_dot(n, to_x) > 0.05) & outside
        return M, X - M, ok

    def scene(self, n, rng):
        return self.S + _random_directions(rng, n) * rng.uniform(*self.scene_range, n)[:, None]

    def viewpoint(self):
        return self.S

    def primitives(self):
        return _points_of({"mirror": {"center": self.S.copy(), "semi_axes": self.A.copy(),
                                      "R_b_e": self.R_b_e.copy()}})
