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

Units: scenes are a few units deep (2 to 15, "metres"); baselines 0.1 to 0.3 of the depth.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation

from . import plucker
from .catalog import CLASSES, DEGENERATE, MODELS, MOTIONS, RIG_PAIRS, SCENES  # noqa: F401
from .errors import InputError
from .rays import CorrespondenceSet, Pose, RaySet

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


# ---------------------------------------------------------------------------------------------
# Sub-cameras: a 2-D pinhole with radial distortion, a 1-D pinhole (one row of pixels)
# ---------------------------------------------------------------------------------------------

@dataclass(frozen=True, eq=False)
class Pinhole:
    """A pinhole camera with radial distortion, placed in a body frame.

    Parameters
    ----------
    center : ndarray, shape (3,)
        Optical centre, body frame.
    R_cam_b : ndarray, shape (3, 3)
        Rotation from body to camera coordinates (camera looks along its +Z).
    f : float
        Focal length in pixels; the image is ``width`` x ``height`` pixels, principal point at
        its centre.
    k1, k2 : float
        Radial distortion ``x_d = x (1 + k1 r^2 + k2 r^4)`` on normalised coordinates.
    rows : int
        2 for an ordinary camera; 1 for a line camera, whose rays lie in its plane
        ``y_cam = 0`` (the body's plane through the centre with normal ``R_cam_b[1]``).
    """

    center: np.ndarray
    R_cam_b: np.ndarray = field(default_factory=lambda: np.eye(3))
    f: float = 500.0
    k1: float = -0.15
    k2: float = 0.02
    width: int = 640
    height: int = 480
    rows: int = 2
    depth: tuple = (2.0, 10.0)

    def _distort(self, r):
        r2 = r * r
        return r * (1.0 + self.k1 * r2 + self.k2 * r2 * r2)

    def _undistort(self, rd):
        # Newton on r (1 + k1 r^2 + k2 r^4) = rd from r = rd: quadratic convergence where the
        # distortion is monotone (r < _r_max), which the image is kept within.
        r = rd.copy()
        for _ in range(12):
            r2 = r * r
            g = r * (1.0 + self.k1 * r2 + self.k2 * r2 * r2) - rd
            dg = 1.0 + 3.0 * self.k1 * r2 + 5.0 * self.k2 * r2 * r2
            r = r - g / dg
        return r

    def _r_max(self):
        """Normalised radius up to which the distortion is clearly monotone: the first root of
        d(r_d)/dr = 1 + 3 k1 r^2 + 5 k2 r^4 = 0.1 (a quadratic in r^2); inf if none."""
        u = [x.real for x in np.roots([5.0 * self.k2, 3.0 * self.k1, 0.9])
             if abs(x.imag) < 1e-12 and x.real > 0]
        return float(np.sqrt(min(u))) if u else np.inf

    def project(self, points_b):
        """Pixels ``(N, 2)`` of body points and whether each is in the image (and in front)."""
        X = _rotate(points_b - self.center, self.R_cam_b)
        z = X[:, 2]
        safe = np.where(z > 0, z, 1.0)
        x, y = X[:, 0] / safe, X[:, 1] / safe
        r = np.hypot(x, y)
        scale = np.where(r > 0, self._distort(r) / np.where(r > 0, r, 1.0), 1.0)
        u = self.f * x * scale + self.width / 2
        v = self.f * y * scale + self.height / 2
        ok = (z > 0) & (r < self._r_max()) & (u >= 0) & (u <= self.width)
        if self.rows == 2:
            ok &= (v >= 0) & (v <= self.height)
        else:
            ok &= np.abs(X[:, 1]) <= _SUPPORT_TOL * np.maximum(np.linalg.norm(X, axis=1), 1.0)
        return np.column_stack([u, v]), ok

    def rays_from_pixels(self, pixels):
        """Unit ray directions (body frame) of pixels ``(N, 2)``."""
        xd = (pixels[:, 0] - self.width / 2) / self.f
        yd = (pixels[:, 1] - self.height / 2) / self.f if self.rows == 2 else 0.0 * xd
        rd = np.hypot(xd, yd)
        r = self._undistort(rd)
        s = np.where(rd > 0, r / np.where(rd > 0, rd, 1.0), 1.0)
        d_cam = np.column_stack([xd * s, yd * s, np.ones_like(xd)])
        return _unit(d_cam @ self.R_cam_b)

    def through(self, points_b):
        """Origins, directions and visibility of the rays through body points."""
        _, ok = self.project(points_b)
        d = points_b - self.center
        return np.broadcast_to(self.center, d.shape).copy(), d, ok

    def scene(self, n, rng):
        """n body points in front of the camera: a uniform pixel at a uniform depth."""
        u = rng.uniform(0, self.width, n)
        v = rng.uniform(0, self.height, n) if self.rows == 2 else np.full(n, self.height / 2)
        d = self.rays_from_pixels(np.column_stack([u, v]))
        z = rng.uniform(*self.depth, n)
        d_cam = _rotate(d, self.R_cam_b)
        return self.center + d * (z / d_cam[:, 2])[:, None]


def _line_camera(center, R_cam_b=np.eye(3)):
    """A 1-D pinhole (one row of 640 pixels, 90 deg field of view, no distortion)."""
    return Pinhole(np.asarray(center, float), np.asarray(R_cam_b, float), f=320.0, k1=0.0,
                   k2=0.0, width=640, height=1, rows=1)


# ---------------------------------------------------------------------------------------------
# Models: each maps body points to rays (the inverse problem) and samples its scene
# ---------------------------------------------------------------------------------------------

class _Model:
    """A camera in its body frame. Subclasses define ``through``, ``scene``, ``primitives``."""

    name = ""          # the class it simulates
    model = ""         # the physical model
    n_cameras = 1      # sub-cameras of a rig
    support_dim = 3    # 3: sees a 3-D region; 2: a plane; 1: a line
    depth = 5.0        # a typical scene distance (sets baselines)
    R_c_b = np.eye(3)  # canonical frame of the class, X_c = R_c_b X_b + t_c_b
    t_c_b = np.zeros(3)
    look = np.array([0.0, 0.0, 1.0])  # the main viewing direction, seen from viewpoint()

    def through(self, points_b, cam):
        """Rays of sub-cameras ``cam`` (N,) through body points (N, 3): origins (N, 3),
        directions (N, 3), visible (N,) bool (invalid rows hold arbitrary finite values)."""
        raise NotImplementedError

    def choose(self, points_b, rng):
        """A sub-camera per point, drawn among those that see it (0 for one camera)."""
        n = len(points_b)
        if self.n_cameras == 1:
            return np.zeros(n, dtype=np.int64)
        seen = np.column_stack([_through(self, points_b, np.full(n, k))[2]
                                for k in range(self.n_cameras)])
        score = rng.random((n, self.n_cameras)) * seen
        return np.argmax(score, axis=1)

    def scene(self, n, rng):
        """n candidate scene points (body frame) in the region the camera is meant to see."""
        raise NotImplementedError

    def viewpoint(self):
        return np.zeros(3)

    def primitives(self) -> dict:
        raise NotImplementedError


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


class _PinholeModel(_Model):
    name, model = "central", "pinhole"

    def __init__(self, **options):
        self.cam = Pinhole(np.zeros(3), **options)

    def through(self, points_b, cam):
        return self.cam.through(points_b)

    def scene(self, n, rng):
        return self.cam.scene(n, rng)

    def primitives(self):
        return _points_of({"center": np.zeros(3)}, points=[[0, 0, 0, 1]])


class _Orthographic(_Model):
    """Orthographic camera: rays parallel to +Z, origins on the image plane Z = 0."""

    name, model = "central_infinite", "orthographic"

    def __init__(self, half_width=3.0, depth=(2.0, 10.0)):
        self.half_width, self.depth_range = half_width, depth

    def through(self, points_b, cam):
        o = points_b * np.array([1.0, 1.0, 0.0])
        d = np.broadcast_to([0.0, 0.0, 1.0], points_b.shape).copy()
        ok = ((points_b[:, 2] > 0.5) & (np.abs(points_b[:, 0]) <= self.half_width)
              & (np.abs(points_b[:, 1]) <= self.half_width))
        return o, d, ok

    def scene(self, n, rng):
        xy = rng.uniform(-self.half_width, self.half_width, (n, 2))
        return np.column_stack([xy, rng.uniform(*self.depth_range, n)])

    def viewpoint(self):
        return np.array([0.0, 0.0, -2.0])

    def primitives(self):
        return _points_of({"direction": np.array([0.0, 0.0, 1.0])}, points=[[0, 0, 1, 0]])


class _Rig(_Model):
    """Pinholes rigidly mounted together; ``axial`` if their centres are collinear."""

    def __init__(self, centers, rotations, name, model, R_c_b=np.eye(3), t_c_b=np.zeros(3)):
        self.cams = [Pinhole(np.asarray(c, float), np.asarray(R, float))
                     for c, R in zip(centers, rotations)]
        self.centers = np.array(centers, float)
        self.n_cameras = len(self.cams)
        self.name, self.model = name, model
        self.R_c_b, self.t_c_b = np.asarray(R_c_b, float), np.asarray(t_c_b, float)

    def through(self, points_b, cam):
        c = self.centers[cam]
        d = points_b - c
        ok = np.zeros(len(points_b), bool)
        for k, sub in enumerate(self.cams):  # a loop over sub-cameras, not rays
            sel = cam == k
            if sel.any():
                ok[sel] = sub.project(points_b[sel])[1]
        return c, d, ok

    def scene(self, n, rng):
        k = rng.integers(0, self.n_cameras, n)
        pts = np.empty((n, 3))
        for j, sub in enumerate(self.cams):
            sel = k == j
            pts[sel] = sub.scene(int(sel.sum()), rng)
        return pts

    def viewpoint(self):
        return self.centers.mean(axis=0)

    def primitives(self):
        prims = {"centers": self.centers.copy()}
        if self.name == "axial":
            p, u = self.centers[0], _unit(self.centers[-1] - self.centers[0])
            return _points_of({**prims, "axis": {"point": p, "direction": u}},
                              lines=[_line(p, u)])
        return _points_of(prims)


def _stereo(n_cameras=2, baseline=0.3):
    """Pinholes with collinear centres on the body X axis, all looking along +Z."""
    if n_cameras < 2:
        raise InputError(f"a stereo rig needs at least 2 cameras, got n_cameras={n_cameras}")
    xs = np.linspace(-baseline / 2, baseline / 2, n_cameras)
    centers = np.column_stack([xs, np.zeros(n_cameras), np.zeros(n_cameras)])
    # Canonical frame of the axial class: the axis (body X) on Z.
    R_c_b = np.array([[0.0, 0.0, -1.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]])
    return _Rig(centers, [np.eye(3)] * n_cameras, "axial", "stereo", R_c_b)


def _non_central_rig(n_cameras=3, radius=0.3):
    """Pinholes with non-collinear centres on a tilted circle, each turned a little outwards."""
    if n_cameras < 3:
        raise InputError(f"a non-central rig needs at least 3 cameras (non-collinear centres), "
                         f"got n_cameras={n_cameras}")
    phi = 2 * np.pi * np.arange(n_cameras) / n_cameras
    centers = np.column_stack([radius * np.cos(phi), radius * np.sin(phi),
                               0.3 * radius * np.sin(2 * phi + 0.5)])
    rotations = [Rotation.from_rotvec([-0.15 * np.sin(p), 0.15 * np.cos(p), 0]).as_matrix()
                 for p in phi]
    return _Rig(centers, rotations, "non_central", "rig")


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


class _SingleRay(_Model):
    """One ray: the body +Z axis."""

    name, model, support_dim = "single_ray", "single_ray", 1

    def through(self, points_b, cam):
        o = np.zeros_like(points_b)
        d = np.broadcast_to([0.0, 0.0, 1.0], points_b.shape).copy()
        z = points_b[:, 2]
        ok = (z > 0) & (np.hypot(points_b[:, 0], points_b[:, 1]) <= _SUPPORT_TOL * np.abs(z))
        return o, d, ok

    def scene(self, n, rng):
        return np.column_stack([np.zeros(n), np.zeros(n), rng.uniform(2.0, 10.0, n)])

    def primitives(self):
        return _points_of({"ray": {"point": np.zeros(3), "direction": np.array([0, 0, 1.0])}},
                          lines=[_line(np.zeros(3), [0, 0, 1])])


class _LineRig(_Model):
    """Line cameras (1-D pinholes) in the body plane Y = 0, and optionally an ordinary pinhole
    at the origin (camera 0): central_1d (one line camera), non_central_1d (several, centres
    in the plane), central_plus_1d (the pinhole and line cameras: rays through the origin or in
    the plane)."""

    support_dim = 2

    def __init__(self, line_centers, name, model, with_pinhole=False):
        self.lines = [_line_camera(c) for c in line_centers]
        self.pinhole = Pinhole(np.zeros(3)) if with_pinhole else None
        self.subs = ([self.pinhole] if with_pinhole else []) + self.lines
        self.centers = np.array([s.center for s in self.subs])
        self.n_cameras = len(self.subs)
        self.name, self.model = name, model
        if with_pinhole:
            self.support_dim = 3

    def through(self, points_b, cam):
        c = self.centers[cam]
        ok = np.zeros(len(points_b), bool)
        for k, sub in enumerate(self.subs):
            sel = cam == k
            if sel.any():
                ok[sel] = sub.project(points_b[sel])[1]
        return c, points_b - c, ok

    def choose(self, points_b, rng):
        if self.pinhole is None:
            return super().choose(points_b, rng)
        # Points of the plane go to a line camera that sees them, the others to the pinhole.
        seen = np.column_stack([_through(self, points_b, np.full(len(points_b), k))[2]
                                for k in range(1, self.n_cameras)])
        score = rng.random(seen.shape) * seen
        return np.where(seen.any(axis=1), 1 + np.argmax(score, axis=1), 0)

    def scene(self, n, rng):
        if self.pinhole is None:
            k = rng.integers(0, len(self.lines), n)
            pts = np.empty((n, 3))
            for j, sub in enumerate(self.lines):
                pts[k == j] = sub.scene(int((k == j).sum()), rng)
            return pts
        in_plane = rng.random(n) < 0.5
        pts = self.pinhole.scene(n, rng)
        pts[in_plane, 1] = 0.0    # the plane Y = 0, inside the line cameras' view
        return pts

    def primitives(self):
        plane = {"point": np.zeros(3), "normal": np.array([0.0, 1.0, 0.0])}
        # Three lines of the plane, not concurrent, meet every ray of the plane (Table 1).
        in_plane = [_line([0, 0, 0], [1, 0, 0]), _line([0, 0, 0], [0, 0, 1]),
                    _line([1, 0, 0], [-1, 0, 1])]
        if self.name == "central_1d":
            return _points_of({"center": self.centers[0], "plane": plane},
                              lines=[_line([0, 0, 1], [1, 0, 0])], points=[[0, 0, 0, 1]])
        if self.name == "central_plus_1d":
            return _points_of({"center": np.zeros(3), "plane": plane, "centers": self.centers},
                              lines=in_plane[:2])
        return _points_of({"plane": plane, "centers": self.centers}, lines=in_plane)


def _build(name, model=None, **options) -> _Model:
    if name not in MODELS:
        raise InputError(f"unknown camera class {name!r}; expected one of {', '.join(CLASSES)}")
    model = model or MODELS[name][0]
    if model not in MODELS[name]:
        raise InputError(f"unknown model {model!r} for class {name}; expected one of "
                         f"{', '.join(MODELS[name])}")
    builders = {
        "pinhole": _PinholeModel, "orthographic": _Orthographic,
        "sphere_mirror": _SphereMirror, "stereo": _stereo,
        "curved_pushbroom": _CurvedPushbroom, "telecentric_scanner": _TelecentricScanner,
        "crossed_slits": _CrossedSlits,
        "pushbroom": _Pushbroom, "rig": _non_central_rig, "ellipsoid_mirror": _EllipsoidMirror,
        "single_ray": _SingleRay,
        "line_camera": lambda: _LineRig([[0, 0, 0]], "central_1d", "line_camera"),
        "line_rig": lambda: _LineRig([[-0.3, 0, 0], [0.3, 0, 0], [0, 0, -0.2]],
                                     "non_central_1d", "line_rig"),
        "pinhole_plus_line_rig": lambda: _LineRig([[-0.3, 0, 0.05], [0.3, 0, 0.05]],
                                                  "central_plus_1d", "pinhole_plus_line_rig",
                                                  with_pinhole=True),
        "helical": _helical, "elliptic": _elliptic,
    }
    try:
        return builders[model](**options)
    except TypeError as e:
        raise InputError(f"bad options for model {model}: {e}") from None


# ---------------------------------------------------------------------------------------------
# The public camera: a model placed in a view frame
# ---------------------------------------------------------------------------------------------

def _transform_primitives(prims, R, t):
    """Primitives of the body frame in the view frame (X_v = R X_b + t)."""
    out = {}
    for key, value in prims.items():
        if key == "center":
            out[key] = R @ value + t
        elif key == "centers":
            out[key] = value @ R.T + t
        elif key in ("direction", "plane_normal"):
            out[key] = R @ value
        elif key in ("axis", "ray"):
            out[key] = {"point": R @ value["point"] + t, "direction": R @ value["direction"]}
        elif key == "plane":
            out[key] = {"point": R @ value["point"] + t, "normal": R @ value["normal"]}
        elif key == "slits":
            out[key] = [{"plane_normal": R @ s["plane_normal"]} if "plane_normal" in s else
                        {"point": R @ s["point"] + t, "direction": R @ s["direction"]}
                        for s in value]
        elif key in ("complex", "complexes", "lines"):
            # A linear complex transforms like a line (rigid motions keep eq. 2's form).
            out[key] = plucker.transform(value, R, t)
        elif key == "points":
            out[key] = np.column_stack([value[:, :3] @ R.T + np.outer(value[:, 3], t),
                                        value[:, 3]])
        elif key == "mirror":
            m = dict(value)
            m["center"] = R @ value["center"] + t
            if "R_b_e" in m:
                m["R_v_e"] = R @ m.pop("R_b_e")
            out[key] = m
        else:
            out[key] = value
    return out


@dataclass(frozen=True, eq=False)
class SimCamera:
    """A simulated camera in its view frame.

    Attributes
    ----------
    name : str
        The class it simulates (a name of :data:`CLASSES`).
    model : str
        The physical model (:data:`MODELS`).
    primitives : dict
        In the view frame: ``center`` (3,); ``direction`` (3,, unit) for a centre at infinity;
        ``axis`` ``{"point", "direction"}``; ``plane_normal`` (3,) for an axis at infinity
        (ray directions are orthogonal to it); ``slits`` a list of ``{"point", "direction"}``
        or ``{"plane_normal"}`` (the slit at infinity); ``complex`` (6,) or ``complexes``
        (2, 6); ``plane`` ``{"point", "normal"}`` and ``ray`` for the 1-D classes; ``centers``
        (m, 3) of a rig's pinholes; ``mirror``. Always: ``lines`` (k, 6), Plücker lines (lines
        at infinity have a = 0) that every ray meets, and ``points`` (m, 4), homogeneous points
        that every ray passes through (w = 0: a direction) - Table 1's description.
    R_v_b, t_v_b : ndarray, shapes (3, 3), (3,)
        Body to view frame, ``X_v = R_v_b @ X_b + t_v_b``.
    n_cameras : int
        Sub-cameras of a rig (1 otherwise); rays carry the index in ``RaySet.camera``.
    """

    name: str
    model: str
    primitives: dict
    R_v_b: np.ndarray
    t_v_b: np.ndarray
    n_cameras: int
    _body: _Model = field(repr=False)

    def _to_body(self, points_v):
        return (np.asarray(points_v, float) - self.t_v_b) @ self.R_v_b

    def _rays(self, o_b, d_b, cam):
        o = _rotate(o_b, self.R_v_b) + self.t_v_b
        d = _unit(_rotate(d_b, self.R_v_b))
        return RaySet.from_origins(o, d, cam if self.n_cameras > 1 else None)

    def visible(self, points, camera=None, rng=None):
        """Which points (N, 3, view frame) the camera sees, and through which sub-camera."""
        X_b = self._to_body(points)
        cam = self._pick(X_b, camera, rng)
        return _through(self._body, X_b, cam)[2], cam

    def _pick(self, X_b, camera, rng):
        if camera is not None:
            cam = np.broadcast_to(np.asarray(camera, np.int64), (len(X_b),)).copy()
            if cam.size and (cam.min() < 0 or cam.max() >= self.n_cameras):
                raise InputError(f"camera index out of range 0..{self.n_cameras - 1}")
            return cam
        return self._body.choose(X_b, rng if rng is not None else np.random.default_rng(0))

    def rays_through(self, points, camera=None, rng=None) -> RaySet:
        """The rays that see ``points`` (N, 3, view frame), in the view frame, unit directions.

        ``camera`` (int or (N,)) picks the sub-camera of a rig; by default each point goes to
        a sub-camera that sees it (drawn with ``rng``). Raises InputError if some point is not
        seen (use :meth:`visible` first).
        """
        X_b = self._to_body(points)
        cam = self._pick(X_b, camera, rng)
        o, d, ok = _through(self._body, X_b, cam)
        if not ok.all():
            raise InputError(f"{int((~ok).sum())} of {len(ok)} points are not seen by the "
                             f"{self.model} camera")
        return self._rays(o, d, cam)

    def sample_rays(self, n, rng) -> RaySet:
        """n rays of the camera (view frame), through scene points of its intended region."""
        return self._rays(*_visible_rays(self._body, n, rng)[1:4])

    def sample_points(self, n, rng) -> np.ndarray:
        """n scene points (view frame) that the camera sees."""
        X_b = _visible_rays(self._body, n, rng)[0]
        return _rotate(X_b, self.R_v_b) + self.t_v_b


# Points per block of the inverse problems: the iterative solvers touch each array dozens of
# times, and blocks that stay in cache run several times faster than one pass over 1e5 rows.
_BLOCK = 4096


def _through(body, points_b, cam):
    """``body.through`` block by block (a loop over blocks of rays, not over rays)."""
    if len(points_b) <= _BLOCK:
        return body.through(points_b, cam)
    parts = [body.through(points_b[i:i + _BLOCK], cam[i:i + _BLOCK])
             for i in range(0, len(points_b), _BLOCK)]
    return tuple(np.concatenate(p) for p in zip(*parts))


def _batch_size(missing, drawn, kept):
    """Candidates to draw for ``missing`` more points, from the share kept so far (rejection
    sampling: draw a little more than the expected need, at least 64)."""
    share = max(kept / drawn, 0.02) if drawn else 0.5
    return max(int(1.2 * missing / share) + 16, 64)


def _visible_rays(body, n, rng, max_rounds=200):
    """Scene points the body sees and their rays: (X_b, o_b, d_b, cam), each of length n."""
    got, count, drawn = [], 0, 0
    for _ in range(max_rounds):
        if count >= n:
            break
        m = _batch_size(n - count, drawn, count)
        drawn += m
        X = body.scene(m, rng)
        cam = body.choose(X, rng)
        o, d, ok = _through(body, X, cam)
        got.append((X[ok], o[ok], d[ok], cam[ok]))
        count += int(ok.sum())
    if count < n:
        raise InputError(f"the {body.model} camera sees too little of its scene")
    return tuple(np.concatenate(parts)[:n] for parts in zip(*got))


def _random_frame(rng, scale):
    return Rotation.random(random_state=rng).as_matrix(), rng.standard_normal(3) * scale


def make_camera(name, rng=None, model=None, canonical=False, **options) -> SimCamera:
    """A simulated camera of class ``name``, placed in a random view frame.

    Parameters
    ----------
    name : str
        A class of :data:`CLASSES`.
    rng : numpy.random.Generator, optional
        Draws the view frame (default ``default_rng(0)``).
    model : str, optional
        A physical model of :data:`MODELS` ``[name]`` (default: the first).
    canonical : bool
        Put the view frame on the class's canonical frame (paper, section 4) instead of a
        random one.
    **options
        Passed to the model (e.g. ``n_cameras``, ``baseline`` for rigs, ``radius``,
        ``distance`` for the spherical mirror).
    """
    rng = np.random.default_rng(0) if rng is None else rng
    body = _build(name, model, **options)
    if canonical:
        R_v_b, t_v_b = body.R_c_b, body.t_c_b
    else:
        R_v_b, t_v_b = _random_frame(rng, body.depth)
    return _place(body, R_v_b, t_v_b)


def _place(body, R_v_b, t_v_b) -> SimCamera:
    R_v_b, t_v_b = np.asarray(R_v_b, float), np.asarray(t_v_b, float)
    return SimCamera(body.name, body.model, _transform_primitives(body.primitives(), R_v_b, t_v_b),
                     R_v_b, t_v_b, body.n_cameras, body)


# ---------------------------------------------------------------------------------------------
# Two views
# ---------------------------------------------------------------------------------------------

@dataclass(frozen=True, eq=False)
class Simulation:
    """A simulated two-view scene.

    Attributes
    ----------
    corr : CorrespondenceSet
        The rays (view frames, unit directions), ``truth`` the true Pose
        (``X_2 = R_2_1 @ X_1 + t_2_1``).
    camera1, camera2 : SimCamera
        The cameras in their view frames (the same physical camera when the classes match:
        then ``camera2`` is ``camera1`` with view 2's frame equal to view 1's relative to it).
    points1 : ndarray, shape (N, 3)
        The scene points in view-1 coordinates (for outliers: the point ray 1 sees).
    inlier : ndarray of bool, shape (N,)
        False for the correspondences replaced by wrong matches.
    motion : tuple of ndarray
        ``(R_b1_b2, t_b1_b2)``: camera 2's body frame in camera 1's body frame.
    """

    corr: CorrespondenceSet
    camera1: SimCamera
    camera2: SimCamera
    points1: np.ndarray
    inlier: np.ndarray
    motion: tuple

    @property
    def truth(self) -> Pose:
        return self.corr.truth


def _random_motion(rng, kind, body1, body2, degenerate):
    """Camera 2's body in camera 1's body, ``X_b1 = R @ X_b2 + t``: camera 2 looks where
    camera 1 looks (its look direction turned onto camera 1's), from camera 1's viewpoint moved
    by a baseline of 0.1 to 0.3 of the scene depth, turned by 5 to 20 deg about a random axis
    through that viewpoint. ``degenerate`` in {None, "planar", "screw"} keeps the plane Y = 0
    (rotation about Y, baseline in the plane) or the Z axis (rotation about and translation
    along Z) of two degenerate cameras (whose supports are there, looking along +Z)."""
    angle = np.radians(rng.uniform(5.0, 20.0)) * rng.choice([-1.0, 1.0])
    baseline = rng.uniform(0.1, 0.3) * max(body1.depth, body2.depth)
    if degenerate == "planar":
        axis, phi = np.array([0.0, 1.0, 0.0]), rng.uniform(0, 2 * np.pi)
        t = baseline * np.array([np.cos(phi), 0.0, np.sin(phi)])
    elif degenerate == "screw":
        axis = np.array([0.0, 0.0, 1.0])
        t = baseline * np.array([0.0, 0.0, rng.choice([-1.0, 1.0])])
    else:
        axis = _random_directions(rng, 1)[0]
        t = baseline * _random_directions(rng, 1)[0]
    if kind == "translation":
        angle = 0.0
    R_align = np.eye(3)
    if body1 is not body2 and not np.allclose(body1.look, body2.look):
        R_align = Rotation.align_vectors([body1.look], [body2.look])[0].as_matrix()
    R = Rotation.from_rotvec(axis * angle).as_matrix() @ R_align
    if degenerate == "screw":
        return R, t
    return R, body1.viewpoint() + t - R @ body2.viewpoint()


def _apply_noise(rays: RaySet, noise, noise_deg, rng) -> RaySet:
    """Move each origin orthogonally to its ray by a 2-D Gaussian of std ``noise`` per axis
    (file units) and tilt each direction by a 2-D Gaussian of std ``noise_deg`` per axis
    (degrees, tangent plane): the line moves by a Rayleigh(noise) distance, the direction by a
    Rayleigh(noise_deg) angle."""
    d = _unit(rays.directions)
    n = len(d)
    helper = np.where(np.abs(d[:, :1]) < 0.9, [[1.0, 0, 0]], [[0, 1.0, 0]])
    e1 = _unit(np.cross(d, helper))
    e2 = np.cross(d, e1)
    g = rng.standard_normal((n, 4))
    o = rays.origins + noise * (g[:, :1] * e1 + g[:, 1:2] * e2)
    tan = np.tan(np.radians(noise_deg))
    d = _unit(d + tan * (g[:, 2:3] * e1 + g[:, 3:4] * e2))
    return RaySet.from_origins(o, d, rays.camera)


def simulate(class1, class2=None, n=100, noise=0.0, noise_deg=0.0, outliers=0.0, seed=0,
             scene="random", motion="general", rig_pairs="any", canonical=False, model1=None,
             model2=None, options1=None, options2=None, name="") -> Simulation:
    """Two views of a scene: N ray correspondences with their true pose.

    Parameters
    ----------
    class1, class2 : str
        Camera classes (:data:`CLASSES`) of views 1 and 2; ``class2`` defaults to ``class1``,
        and then both views are the same physical camera, moved.
    n : int
        Number of correspondences.
    noise : float
        Std per axis of each ray's displacement orthogonal to itself (file units).
    noise_deg : float
        Std per axis of each ray direction's tilt (degrees).
    outliers : float in [0, 1)
        Share of correspondences whose view-2 ray is replaced by the ray through another,
        random scene point (``round(outliers * n)`` of them, at random places).
    seed : int
        Seeds ``numpy.random.default_rng``: the same seed gives bit-identical output.
    scene : {"random", "planar"}
        Scene points in the camera's viewing volume, or on one plane (a calibration board).
    motion : {"general", "translation"}
        A random rotation of 5-20 deg and baseline of 0.1-0.3 scene depth, or no rotation
        (``R_2_1 = I``; for two different cameras view 2's frame is turned to make it so, so
        with ``canonical`` only view 1 is then in its canonical frame). Two degenerate views
        (:data:`DEGENERATE`) get a motion that keeps what they see: planar (about the plane's
        normal, within it), or a screw along the ray for two single_ray views.
    rig_pairs : {"any", "same", "cross"}
        For a rig seen in both views: each view picks any sub-camera that sees the point, or
        the same sub-camera in both views (locally central), or different ones.
    canonical : bool
        Put the views in their classes' canonical frames instead of random frames.
    model1, model2, options1, options2
        Physical model and its options per view (see :func:`make_camera`).

    Returns
    -------
    Simulation
    """
    class2 = class1 if class2 is None else class2
    if class2 == class1:
        model2 = model1 if model2 is None else model2
        options2 = options1 if options2 is None else options2
    _check_options(class1, class2, n, noise, noise_deg, outliers, scene, motion, rig_pairs)
    rng = np.random.default_rng(seed)
    same = class1 == class2 and model1 == model2 and options1 == options2
    body1 = _build(class1, model1, **(options1 or {}))
    body2 = body1 if same else _build(class2, model2, **(options2 or {}))

    # View frames: a rig is one rigid body, so the same camera keeps the same body->view frame.
    if canonical:
        frame1, frame2 = (body1.R_c_b, body1.t_c_b), (body2.R_c_b, body2.t_c_b)
    else:
        frame1 = _random_frame(rng, body1.depth)
        frame2 = frame1 if same else _random_frame(rng, body2.depth)
    if scene == "planar" and min(body1.support_dim, body2.support_dim) < 3:
        raise InputError(f"a planar scene needs cameras that see a 3-D region, not "
                         f"{class1 if body1.support_dim < 3 else class2}")
    kind = None   # two degenerate views: a motion that keeps their support
    if class1 in DEGENERATE and class2 in DEGENERATE:
        kind = "screw" if class1 == class2 == "single_ray" else "planar"
    R_b1_b2, t_b1_b2 = _random_motion(rng, motion, body1, body2, kind)
    if motion == "translation" and not same:
        # R_2_1 = R_v2_b2 R_b1_b2^T R_v1_b1^T must be I.
        frame2 = (frame1[0] @ R_b1_b2, frame2[1])
    cam1, cam2 = _place(body1, *frame1), _place(body2, *frame2)

    X_b1, (o1, d1, c1), (o2, d2, c2) = _common_points(body1, body2, R_b1_b2, t_b1_b2, n, scene,
                                                     rig_pairs, same, rng)
    n_out = int(round(outliers * n))
    inlier = np.ones(n, bool)
    if n_out:
        where = rng.choice(n, n_out, replace=False)
        _, _, (o_w, d_w, c_w) = _common_points(body1, body2, R_b1_b2, t_b1_b2, n_out, scene,
                                               rig_pairs, same, rng)
        o2[where], d2[where], c2[where] = o_w, d_w, c_w
        inlier[where] = False

    view1 = cam1._rays(o1, d1, c1)
    view2 = cam2._rays(o2, d2, c2)
    if noise or noise_deg:
        view1 = _apply_noise(view1, noise, noise_deg, rng)
        view2 = _apply_noise(view2, noise, noise_deg, rng)
    truth = _pose(frame1, frame2, (R_b1_b2, t_b1_b2))
    points1 = _rotate(X_b1, frame1[0]) + frame1[1]
    corr = CorrespondenceSet(view1, view2, truth, name or f"simulated:{class1}/{class2}:{seed}")
    return Simulation(corr, cam1, cam2, points1, inlier, (R_b1_b2, t_b1_b2))


def _pose(frame1, frame2, motion) -> Pose:
    """R_2_1, t_2_1 from X_v1 = R1 X_b1 + t1, X_b1 = Rm X_b2 + tm, X_v2 = R2 X_b2 + t2."""
    (R1, t1), (R2, t2), (Rm, tm) = frame1, frame2, motion
    R_2_1 = R2 @ Rm.T @ R1.T
    t_2_1 = t2 - R_2_1 @ (R1 @ tm + t1)
    return Pose(R_2_1, t_2_1)


def _common_points(body1, body2, R_b1_b2, t_b1_b2, n, scene, rig_pairs, same, rng,
                   max_rounds=400):
    """n scene points (body-1 frame) seen by both cameras, with both rays (body frames)."""
    # Draw candidates where the more constrained camera looks (its support), else half from
    # each camera's scene.
    sources = [1] if body1.support_dim < body2.support_dim else \
        [2] if body2.support_dim < body1.support_dim else [1, 2]
    if scene == "planar":
        # A board (calibration target) through a point both cameras see, facing camera 1
        # within ~25 deg, half a scene distance wide.
        center = _common_points(body1, body2, R_b1_b2, t_b1_b2, 1, "random", rig_pairs, same,
                                rng)[0][0]
        normal = _unit(_unit(center - body1.viewpoint()) + 0.4 * _random_directions(rng, 1)[0])
        e1 = _unit(np.cross(normal, _random_directions(rng, 1)[0]))
        board = center, e1, np.cross(normal, e1), 0.5 * np.linalg.norm(center - body1.viewpoint())
    got, count, drawn = [], 0, 0
    for round_ in range(max_rounds):
        if count >= n:
            break
        m = _batch_size(n - count, drawn, count)
        drawn += m
        src = sources[round_ % len(sources)]
        if scene == "planar":
            center, e1, e2, half = board
            uv = rng.uniform(-half, half, (m, 2))
            X = center + uv[:, :1] * e1 + uv[:, 1:] * e2
        elif src == 1:
            X = body1.scene(m, rng)
        else:
            X = _rotate(body2.scene(m, rng), R_b1_b2) + t_b1_b2
        X2 = (X - t_b1_b2) @ R_b1_b2
        k1 = body1.choose(X, rng)
        if same and body1.n_cameras > 1 and rig_pairs != "any" and not isinstance(
                body1, _LineRig):
            k2 = k1.copy() if rig_pairs == "same" else \
                (k1 + rng.integers(1, body1.n_cameras, len(k1))) % body1.n_cameras
        else:
            k2 = body2.choose(X2, rng)
        r1, r2 = _through(body1, X, k1), _through(body2, X2, k2)
        ok = r1[2] & r2[2]
        got.append((X[ok], r1[0][ok], r1[1][ok], k1[ok], r2[0][ok], r2[1][ok], k2[ok]))
        count += int(ok.sum())
    if count < n:
        raise InputError(f"could not find {n} scene points seen by both the {body1.model} and the "
                         f"{body2.model} camera (found {count})")
    X, o1, d1, k1, o2, d2, k2 = (np.concatenate(p)[:n] for p in zip(*got))
    return X, (o1, d1, k1), (o2, d2, k2)


def _check_options(class1, class2, n, noise, noise_deg, outliers, scene, motion, rig_pairs):
    for c in (class1, class2):
        if c not in MODELS:
            raise InputError(f"unknown camera class {c!r}; expected one of {', '.join(CLASSES)}")
    if not (isinstance(n, (int, np.integer)) and n >= 1):
        raise InputError(f"n must be an integer >= 1, got {n!r}")
    if not (np.isfinite(noise) and noise >= 0 and np.isfinite(noise_deg) and noise_deg >= 0):
        raise InputError(f"noise must be finite and >= 0, got noise={noise}, noise_deg={noise_deg}")
    if not 0 <= outliers < 1:
        raise InputError(f"outliers must be a share in [0, 1), got {outliers}")
    for value, allowed, what in ((scene, SCENES, "scene"), (motion, MOTIONS, "motion"),
                                 (rig_pairs, RIG_PAIRS, "rig_pairs")):
        if value not in allowed:
            raise InputError(f"unknown {what} {value!r}; expected one of {', '.join(allowed)}")


def simulate_rays(name, n, seed=0, noise=0.0, noise_deg=0.0, canonical=False, model=None,
                  **options):
    """One camera's ray set: (RaySet in the view frame, SimCamera).

    ``noise`` and ``noise_deg`` as in :func:`simulate`; ``options`` go to the model.
    """
    _check_options(name, name, n, noise, noise_deg, 0.0, "random", "general", "any")
    rng = np.random.default_rng(seed)
    camera = make_camera(name, rng, model=model, canonical=canonical, **options)
    rays = camera.sample_rays(n, rng)
    if noise or noise_deg:
        rays = _apply_noise(rays, noise, noise_deg, rng)
    return rays, camera
