"""Camera classes as subspaces of line space, each with its canonical frame (paper, sections 3-4).

A camera class is the set of lines that touch some primitive (a centre, an axis, two slits, a
linear complex). In the class's *canonical frame* those lines span a linear subspace of the
6-D Plücker space with a simple basis: canonical Plücker vectors are ``L_c = basis @ l`` for the
reduced coordinates ``l``, which are simply some of the coordinates of ``L_c``
(``l = L_c[coords]``). Dimensions k: non_central 6, axial 5, axial_infinite 5, linear complex 5,
x_slit 4, x_slit_infinite 4, central 3, central_infinite 3.

Frames: ``R_c_v, t_c_v`` map view coordinates to canonical ones, ``X_c = R_c_v @ X_v + t_c_v``.
Primitives are stored in the view frame (the input's frame).

Canonical frames (section 4):
- central: centre at the origin; rays ``(a, 0)``.
- central_infinite: centre at infinity in direction Z, ``(0, 0, 1, 0)``; rays
  ``(0, 0, a3, b1, b2, 0)``.
- axial: axis on Z; rays have ``b3 = 0``.
- axial_infinite: the axis is the line at infinity ``(0, 0, 0, 1, 0, 0)`` (directions
  orthogonal to X); rays have ``a1 = 0``.
- linear complex ``C`` (``a . c_b + b . c_a = 0`` for every ray; ``C`` not a line): its axis on
  Z through the origin, where it reads ``C = (e3, h e3)`` with pitch ``h = c_a.c_b / |c_a|^2``;
  rays have ``b3 = -h a3`` (h = 0 is the axial case).
- x_slit: first slit on Z, second through ``(0, Y, 0)`` with direction ``(X, 0, Z)`` (section 4.3,
  with CONVENTIONS' correction of its Plücker vector); rays ``b1 = W a1 - Y a3``, ``b3 = 0``,
  ``W = Y Z / X``; reduced coordinates ``(a1, a2, a3, b2)``.
- x_slit_infinite: finite slit on Z, slit at infinity ``(0, 0, 0, 0, cos T, sin T)`` (the line at
  infinity of the planes with normal ``(0, cos T, sin T)``); rays ``a2 = W a3``, ``W = -tan T``,
  ``b3 = 0``; reduced ``(a1, a3, b1, b2)``. When ``|tan T| > 1`` (e.g. a push-broom whose scan
  planes are orthogonal to its trajectory, T = 90 deg) the paper's W is infinite or
  ill-conditioned, so the same subspace is written ``a3 = V a2`` with ``V = -cot T`` and reduced
  ``(a1, a2, b1, b2)``; ``params["form"]`` says which.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation

from . import plucker
from .errors import DegenerateError, InputError

#: The classes of CONVENTIONS.md that have an essential matrix (Table 3), most general first.
MODEL_CLASSES = ("non_central", "axial", "axial_infinite", "x_slit", "x_slit_infinite",
                 "central", "central_infinite")
#: Table 1's degenerate rows: no two-view estimation is possible from such rays alone.
DEGENERATE_CLASSES = ("single_ray", "central_1d", "non_central_1d", "central_plus_1d")
#: Every class name of CONVENTIONS.md.
ALL_CLASSES = MODEL_CLASSES + DEGENERATE_CLASSES
#: Non-central rays inside a linear complex: reported as class ``non_central`` with
#: ``"linear_complex": true``, estimated with their own 5-D subspace.
LINEAR_COMPLEX = "linear_complex"

_E = np.eye(6)


@dataclass(frozen=True, eq=False)
class ClassFit:
    """One camera class fitted to (or given for) a ray set.

    Attributes
    ----------
    name : str
        A name of :data:`MODEL_CLASSES` or :data:`LINEAR_COMPLEX`.
    primitives : dict
        The primitive in the view frame: ``center`` (3,); ``direction`` (3,, unit) for a centre
        at infinity; ``axis`` ``{"point", "direction"}``; ``plane_normal`` (3,, unit) for an
        axis at infinity (ray directions are orthogonal to it); ``slits`` a list of two
        ``{"point", "direction"}`` or ``{"plane_normal"}`` (the slit at infinity);
        ``complex`` (6,) for a linear complex.
    R_c_v, t_c_v : ndarray, shapes (3, 3), (3,)
        The canonical frame: ``X_c = R_c_v @ X_v + t_c_v``.
    params : dict
        The class's intrinsic parameters in the canonical frame (``W``, ``Y``, ``pitch``, ...).
    basis : ndarray, shape (6, k)
        Canonical Plücker vectors of the class's rays are ``basis @ l``.
    coords : tuple of int, length k
        ``l = L_c[coords]``: which canonical coordinates are the reduced ones.
    residuals : dict
        Fit quality (filled by the fitting functions): ``rms``, ``max``, ``units``.
    """

    name: str
    primitives: dict
    R_c_v: np.ndarray
    t_c_v: np.ndarray
    params: dict
    basis: np.ndarray
    coords: tuple
    residuals: dict = field(default_factory=dict)

    @property
    def dim(self) -> int:
        """k, the dimension of the class's subspace of line space."""
        return self.basis.shape[1]

    def canonical_lines(self, lines_v: np.ndarray) -> np.ndarray:
        """Plücker lines of the view frame in the canonical frame, (N, 6) -> (N, 6)."""
        return plucker.transform(lines_v, self.R_c_v, self.t_c_v)

    def reduce(self, lines_v: np.ndarray) -> np.ndarray:
        """Reduced coordinates of view-frame lines, (N, 6) -> (N, k)."""
        return self.canonical_lines(lines_v)[:, list(self.coords)]

    def with_residuals(self, **residuals) -> "ClassFit":
        return ClassFit(self.name, self.primitives, self.R_c_v, self.t_c_v, self.params,
                        self.basis, self.coords, dict(residuals))

    def to_json(self) -> dict:
        """The primitive and the canonical frame, JSON-ready (numpy arrays become lists)."""
        return {
            "class": "non_central" if self.name == LINEAR_COMPLEX else self.name,
            **_jsonable(self.primitives),
            "canonical_frame": {"R_c_v": self.R_c_v.tolist(), "t_c_v": self.t_c_v.tolist(),
                                "params": _jsonable(self.params)},
            "basis_dim": self.dim,
        }


def _jsonable(obj):
    if isinstance(obj, dict):
        return {k: _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    return obj


def _unit(v) -> np.ndarray:
    v = np.asarray(v, dtype=float)
    n = np.linalg.norm(v)
    if not n > 0:
        raise InputError(f"expected a non-zero vector, got {v.tolist()}")
    return v / n


def _rotation_to_z(u: np.ndarray) -> np.ndarray:
    """The smallest rotation taking the unit vector u onto +Z."""
    rot, _ = Rotation.align_vectors([[0.0, 0.0, 1.0]], [u])
    return rot.as_matrix()


def _rotation_about_z(angle: float) -> np.ndarray:
    return Rotation.from_rotvec([0.0, 0.0, angle]).as_matrix()


def _fit(name, primitives, R_c_v, t_c_v, params, basis_columns, coords) -> ClassFit:
    basis = np.column_stack(basis_columns)
    return ClassFit(name, primitives, np.asarray(R_c_v, float), np.asarray(t_c_v, float),
                    params, basis, tuple(coords))


def central(center) -> ClassFit:
    """Central camera with a finite centre (view frame): canonical frame has it at the origin."""
    c = np.asarray(center, dtype=float)
    return _fit("central", {"center": c}, np.eye(3), -c, {}, [_E[0], _E[1], _E[2]], (0, 1, 2))


def central_infinite(direction) -> ClassFit:
    """All rays parallel to ``direction``: canonical frame has it along Z."""
    u = _unit(direction)
    return _fit("central_infinite", {"direction": u}, _rotation_to_z(u), np.zeros(3), {},
                [_E[2], _E[3], _E[4]], (2, 3, 4))


def _axis_frame(point, direction):
    """Rotation and translation putting the line (point, direction) on the Z axis."""
    u = _unit(direction)
    R = _rotation_to_z(u)
    # Use the axis point closest to the view origin, so the frame does not depend on which
    # point of the axis was given.
    p = np.asarray(point, dtype=float)
    p = p - (p @ u) * u
    return u, p, R, -R @ p


def axial(point, direction) -> ClassFit:
    """Axial camera, axis through ``point`` along ``direction``: canonical axis is Z."""
    u, p, R, t = _axis_frame(point, direction)
    return _fit("axial", {"axis": {"point": p, "direction": u}}, R, t, {},
                [_E[0], _E[1], _E[2], _E[3], _E[4]], (0, 1, 2, 3, 4))


def axial_infinite(plane_normal) -> ClassFit:
    """Axis at infinity: every ray direction is orthogonal to ``plane_normal``, which the
    canonical frame puts on X (axis ``(0, 0, 0, 1, 0, 0)``, rays with ``a1 = 0``)."""
    n = _unit(plane_normal)
    rot, _ = Rotation.align_vectors([[1.0, 0.0, 0.0]], [n])
    return _fit("axial_infinite", {"plane_normal": n}, rot.as_matrix(), np.zeros(3), {},
                [_E[1], _E[2], _E[3], _E[4], _E[5]], (1, 2, 3, 4, 5))


def linear_complex(complex_) -> ClassFit:
    """Rays of the linear complex ``C = (c_a, c_b)``: ``a . c_b + b . c_a = 0`` for each ray.

    The complex's axis is the line ``(c_a, c_b - h c_a)`` with pitch ``h = c_a.c_b/|c_a|^2``
    (a length, file units); in the canonical frame it is Z and rays have ``b3 = -h a3``.
    A complex with ``c_a = 0`` is the axial_infinite class; one with ``h = 0`` is axial.
    """
    C = np.asarray(complex_, dtype=float)
    c_a, c_b = C[:3], C[3:]
    na2 = c_a @ c_a
    if not na2 > 1e-24 * (C @ C):
        raise InputError("a linear complex with c_a = 0 is the axial_infinite class")
    h = float((c_a @ c_b) / na2)
    axis_line = np.concatenate([c_a, c_b - h * c_a])
    (point,), (direction,) = plucker.to_origins(axis_line[None])
    u, p, R, t = _axis_frame(point, direction)
    # The canonical direction of the axis is +Z; if c_a pointed the other way the complex
    # reads (-e3, -h e3), the same complex, so h is unchanged.
    return _fit(LINEAR_COMPLEX, {"complex": C / np.sqrt(C @ C), "axis": {"point": p,
                "direction": u}, "pitch": h}, R, t, {"pitch": h},
                [_E[0], _E[1], _E[2] - h * _E[5], _E[3], _E[4]], (0, 1, 2, 3, 4))


def x_slit(slit1, slit2) -> ClassFit:
    """Crossed slits, two finite skew lines given as (point, direction) pairs (view frame).

    Canonical frame (section 4.3): slit 1 on Z; slit 2 meets the Y axis at ``(0, Y, 0)``,
    ``Y > 0``, with direction ``(X, 0, Z)``; ``W = Y Z / X``.
    """
    u1, p1, R0, t0 = _axis_frame(*slit1)
    p2 = R0 @ np.asarray(slit2[0], float) + t0
    u2 = R0 @ _unit(slit2[1])
    # Common perpendicular of the Z axis and slit 2: slit 2's point closest to Z, q2, and its
    # foot on Z, (0, 0, z0).
    z = np.array([0.0, 0.0, 1.0])
    q1, q2 = plucker.closest_points(plucker.from_origins(np.zeros((1, 3)), z[None]),
                                    plucker.from_origins(p2[None], u2[None]))
    q1, q2 = q1[0], q2[0]
    perp = q2 - q1
    Y = float(np.hypot(perp[0], perp[1]))
    sine = np.linalg.norm(np.cross(z, u2))
    if not (Y > 0 and sine > 1e-12):
        raise InputError("the two slits meet or are parallel (coplanar): not an x_slit camera")
    Rz = _rotation_about_z(np.pi / 2 - np.arctan2(perp[1], perp[0]))
    R = Rz @ R0
    t = Rz @ (t0 - np.array([0.0, 0.0, q1[2]]))
    X, _, Zc = Rz @ u2
    W = float(Y * Zc / X)
    slits = [{"point": p1, "direction": u1},
             {"point": R.T @ (np.array([0.0, Y, 0.0]) - t), "direction": _unit(slit2[1])}]
    return _fit("x_slit", {"slits": slits}, R, t, {"W": W, "Y": Y},
                [_E[0] + W * _E[3], _E[1], _E[2] - Y * _E[3], _E[4]], (0, 1, 2, 4))


def x_slit_infinite(slit, plane_normal) -> ClassFit:
    """One finite slit (point, direction) and one at infinity: the line at infinity of the
    planes with normal ``plane_normal`` (every ray direction is orthogonal to it), e.g. a
    linear push-broom camera (trajectory, scan planes)."""
    u, p, R0, t0 = _axis_frame(*slit)
    n0 = R0 @ _unit(plane_normal)
    # Rotate about Z so that the normal's XY part points along +Y: n = (0, cos T, sin T).
    phi = np.pi / 2 - np.arctan2(n0[1], n0[0]) if np.hypot(n0[0], n0[1]) > 1e-15 else 0.0
    Rz = _rotation_about_z(phi)
    R, t = Rz @ R0, Rz @ t0
    n = Rz @ n0
    cos_t, sin_t = max(n[1], 0.0), n[2]
    if abs(sin_t) < 1e-12:
        raise InputError("the finite slit meets the slit at infinity (its direction is orthogonal "
                         "to the plane normal): the rays are coplanar, not an x_slit camera")
    theta = float(np.arctan2(sin_t, cos_t))
    prims = {"slits": [{"point": p, "direction": u}, {"plane_normal": _unit(plane_normal)}]}
    if abs(sin_t) <= abs(cos_t):  # the paper's form: a2 = W a3
        W = float(-sin_t / cos_t)
        return _fit("x_slit_infinite", prims, R, t, {"theta": theta, "W": W, "form": "a2=W*a3"},
                    [_E[0], W * _E[1] + _E[2], _E[3], _E[4]], (0, 2, 3, 4))
    V = float(-cos_t / sin_t)  # the same subspace written a3 = V a2, well conditioned near T = 90 deg
    return _fit("x_slit_infinite", prims, R, t, {"theta": theta, "V": V, "form": "a3=V*a2"},
                [_E[0], _E[1] + V * _E[2], _E[3], _E[4]], (0, 1, 3, 4))


def non_central() -> ClassFit:
    """No constraint: the canonical frame is the view frame and the basis is the identity."""
    return _fit("non_central", {}, np.eye(3), np.zeros(3), {}, list(_E), tuple(range(6)))


# ---------------------------------------------------------------------------------------------
# Fitting classes to rays, and classify (section 3, Table 1)
# ---------------------------------------------------------------------------------------------
#
# Everything below works in a *normalised frame*: origin at the centroid c of the ray origins,
# lengths divided by the ray set's extent s (the RMS distance of the rays from c), directions
# of unit length. There, Plücker lines are (a, b) with |a| = 1 and |b| ~ 1, so the moment
# matrix and its singular values do not depend on where the origin is or on the units.
# Primitives are mapped back to the input frame (p = s p_n + c) before the canonical
# constructors above are called; residuals are mapped back to file units (x s).

#: Candidate classes of :func:`classify`, grouped by the dimension of the linear span of their
#: rays in line space (the most constrained first), with (constraints one ray puts on the
#: primitive, parameters of the primitive): a class is only *tested* by N rays when
#: ``N * per_ray > params``; below that, generic rays fit it exactly and a fit says nothing
#: (four generic lines always have two common transversals, i.e. look like an x_slit).
CANDIDATES = {
    "single_ray": (1, 4, 4),
    "central_1d": (2, 3, 5),
    "central": (3, 2, 3),
    "central_infinite": (3, 2, 2),
    "non_central_1d": (3, 2, 3),
    "central_plus_1d": (4, 2, 5),
    "x_slit": (4, 2, 8),
    "x_slit_infinite": (4, 2, 6),
    "axial": (5, 1, 4),
    "axial_infinite": (5, 1, 2),
    "non_central": (6, 0, 0),
}
#: The linear complex (5 parameters, one constraint per ray) is a property of non_central rays.
_COMPLEX_COUNTS = (5, 1, 5)

#: Rays used by the iterative (least-squares) fits when N is larger; closed-form fits and the
#: reported residuals always use every ray.
FIT_SAMPLE = 20000
#: Default tolerance, relative to the ray set's extent (see :func:`classify`).
DEFAULT_REL_TOL = 1e-9
#: Smallest N that :func:`classify` accepts: one ray cannot tell any class from another.
MIN_RAYS = 2

_UNITS_LENGTH = "file units"
_UNITS_ANGLE = "radians"
_UNITS_MIXED = "file units (angles x extent)"


@dataclass(frozen=True, eq=False)
class _Normalised:
    """Rays in the normalised frame: ``a`` (N, 3) unit, ``b`` (N, 3) moments, ``M`` = sum of
    ``L L^T`` (6, 6); the frame is ``X_n = (X_v - c) / s``."""

    a: np.ndarray
    b: np.ndarray
    M: np.ndarray
    c: np.ndarray
    s: float

    @property
    def n(self) -> int:
        return len(self.a)

    def subset(self, index) -> "_Normalised":
        a, b = self.a[index], self.b[index]
        L = np.concatenate([a, b], axis=1)
        return _Normalised(a, b, L.T @ L, self.c, self.s)

    # Normalised frame -> input frame.
    def point(self, p_n):
        return self.s * np.asarray(p_n) + self.c

    def line(self, p_n, u):
        return {"point": self.point(p_n), "direction": _unit(u)}


def _validated_lines(rays) -> np.ndarray:
    """The rays' Plücker lines (N, 6), refusing what no fit can use."""
    L = np.asarray(rays.plucker, dtype=float)
    if L.ndim != 2 or L.shape[1] != 6:
        raise InputError(f"expected rays as an (N, 6) Plücker array, got shape {L.shape}")
    bad = ~np.isfinite(L).all(axis=1)
    if bad.any():
        raise InputError(f"ray {int(np.argmax(bad))}: non-finite coordinate (NaN or inf); "
                         f"{int(bad.sum())} such rays")
    zero = ~(plucker.norm(L[:, :3]) > 0)
    if zero.any():
        raise InputError(f"ray {int(np.argmax(zero))}: zero direction; {int(zero.sum())} such rays")
    return L


def _normalise(rays) -> _Normalised:
    L = _validated_lines(rays)
    a = L[:, :3] / plucker.norm(L[:, :3])[:, None]
    b = L[:, 3:] / plucker.norm(L[:, :3])[:, None]
    origins = np.asarray(rays.origins, dtype=float)
    if not np.isfinite(origins).all():
        raise InputError("non-finite ray origin")
    c = origins.mean(axis=0)
    # Moving the origin to c: b' = a x (o - c) = b + c x a.
    b = b + _cross_vec(c, a)
    s = float(np.sqrt(np.mean(np.einsum("ij,ij->i", b, b))))
    spread = float(np.sqrt(np.mean(np.einsum("ij,ij->i", origins - c, origins - c))))
    s = max(s, spread)
    if not s > 1e-6 * np.linalg.norm(c):
        # Every ray passes through one point and every origin is that point: no spatial
        # extent; measure lengths against the point's distance from the origin instead.
        s = float(np.linalg.norm(c)) or 1.0
    b = b / s
    Ln = np.concatenate([a, b], axis=1)
    return _Normalised(a, b, Ln.T @ Ln, c, s)


def _cross_vec(v, A):
    """``v x A[i]`` for one vector v (3,) and A (N, 3), as one matrix product."""
    return A @ plucker.skew(v).T


def _eigh(S):
    """Eigenvalues (ascending) and eigenvectors (columns) of a symmetric matrix."""
    w, V = np.linalg.eigh((S + S.T) / 2)
    return w, V


# -- distances in the normalised frame (|a| = 1) ------------------------------------------------

def _point_distance(nr: _Normalised, p):
    """Distance of each ray from the point p: ``|p x a + b|``."""
    r = _cross_vec(p, nr.a) + nr.b
    return np.sqrt(np.einsum("ij,ij->i", r, r))


def _line_signed(nr: _Normalised, p, u):
    """Signed distance of each ray from the line (point p, unit direction u): the reciprocal
    product over the sine (eq. 2); rays within 1e-10 of parallel go to ``plucker.distance``."""
    m = np.cross(u, p)
    rec = nr.a @ m + nr.b @ u
    sine = plucker.norm(_cross_vec(u, nr.a))
    par = sine <= plucker._PARALLEL_SINE
    out = rec / np.where(par, 1.0, sine)
    if par.any():
        line = np.concatenate([u, m])[None]
        out[par] = plucker.distance(np.concatenate([nr.a[par], nr.b[par]], axis=1), line)
    return out


def _angle_to_direction(nr: _Normalised, u):
    """Angle (radians) between each ray and the direction ±u."""
    return np.arctan2(plucker.norm(_cross_vec(u, nr.a)), np.abs(nr.a @ u))


def _angle_to_plane(nr: _Normalised, n):
    """Angle (radians) between each ray and planes of unit normal n."""
    return np.arcsin(np.clip(np.abs(nr.a @ n), 0.0, 1.0))


def _feet(nr: _Normalised):
    """Each ray's point closest to the normalised origin (the centroid): ``b x a``."""
    return np.cross(nr.b, nr.a)


def _plane_distance(nr: _Normalised, n, delta, feet=None):
    """RMS distance from the plane ``n . x = delta`` of the two points ``q +- a`` of each ray
    (q its foot, i.e. one extent either side of the centroid's foot point); zero iff the ray
    lies in the plane."""
    q = _feet(nr) if feet is None else feet
    return np.sqrt((q @ n - delta) ** 2 + (nr.a @ n) ** 2)


# -- closed-form fits (all rays, from the moment matrix where possible) -------------------------

def _central_point(nr: _Normalised):
    """The point minimising the sum of squared distances to the rays:
    ``sum(I - a a^T) p = sum(b x a)`` (the feet b x a are orthogonal to a). None if the rays
    are (nearly) all parallel."""
    M_aa, M_ab = nr.M[:3, :3], nr.M[:3, 3:]
    A = nr.n * np.eye(3) - M_aa
    rhs = np.array([M_ab[2, 1] - M_ab[1, 2], M_ab[0, 2] - M_ab[2, 0], M_ab[1, 0] - M_ab[0, 1]])
    w, V = _eigh(A)
    if not w[0] > 1e-12 * nr.n:
        return None
    return V @ ((V.T @ rhs) / w)


def _direction_axes(nr: _Normalised):
    """Eigenvectors of ``sum a a^T``: the most common ray direction (last column) and the
    normal of the plane the directions are closest to (first column)."""
    _, V = _eigh(nr.M[:3, :3])
    return V[:, 2], V[:, 0]


def _plane_fit(nr: _Normalised, feet, through=None):
    """The plane minimising :func:`_plane_distance` (optionally through a given point):
    ``(n, delta)`` with n the smallest eigenvector of the scatter of the feet plus
    ``sum a a^T``."""
    centre = feet.mean(axis=0) if through is None else through
    q = feet - centre
    _, V = _eigh(q.T @ q + nr.a.T @ nr.a)
    n = V[:, 0]
    return n, float(n @ centre)


# -- least-squares refinement of a line --------------------------------------------------------

def _as_line(X):
    """A 6-vector (a, b) in paper convention, projected onto the Plücker quadric, as (point,
    unit direction); None when it is (nearly) at infinity."""
    xa, xb = X[:3], X[3:]
    na = np.linalg.norm(xa)
    if not na > 1e-8 * np.linalg.norm(X):
        return None
    xb = xb - (xa @ xb) / (na * na) * xa
    u = xa / na
    p = np.cross(xb / na, u)   # b = u x p with p . u = 0  =>  p = b x u
    return p, u


def _refine_line(nr: _Normalised, p0, u0):
    """Least squares on the distance of the rays to a line (scipy ``least_squares``), in a
    4-parameter chart around (p0, u0): the line through ``p0 + R^T (x, y, 0)`` with direction
    ``R^T (alpha, beta, 1)``, where R takes u0 to Z."""
    from scipy.optimize import least_squares

    R = _rotation_to_z(u0)

    def line(theta):
        x, y, al, be = theta
        return p0 + R.T @ np.array([x, y, 0.0]), _unit(R.T @ np.array([al, be, 1.0]))

    def fun(theta):
        return _line_signed(nr, *line(theta))

    r0 = fun(np.zeros(4))
    # Nothing to refine below rounding (noise-free rays and an exact null vector), and "lm"
    # needs at least as many residuals as parameters.
    if nr.n < 4 or np.sqrt(np.mean(r0 * r0)) <= 1e-14:
        return p0 - (p0 @ u0) * u0, u0
    sol = least_squares(fun, np.zeros(4), method="lm", xtol=1e-12, ftol=1e-12, gtol=1e-12,
                        max_nfev=100)
    p, u = line(sol.x)
    if np.sum(sol.fun ** 2) > np.sum(r0 ** 2):
        p, u = p0, u0
    return p - (p @ u) * u, u


def _pencil(nr: _Normalised):
    """The pencil spanned by the two smallest singular vectors: lines X = [X1 X2] w touching
    every ray, and the binary quadratic form ``w^T Q w`` (Q_ij = X_i^T OMEGA X_j) whose roots
    are the pencil's lines (section 3). Returns (X (6, 2), eigenvalues of Q, eigenvectors)."""
    _, V = _eigh(nr.M)
    X = plucker.OMEGA @ V[:, :2]
    Q = X.T @ plucker.OMEGA @ X
    q, E = _eigh(Q)
    return X, q, E


def _pencil_type(q, thresh):
    """Name of the pencil's restriction of the Plücker quadric from Q's eigenvalues."""
    small = np.abs(q) <= thresh
    if small.all():
        return "pencil_of_lines"
    if small.any():
        return "parabolic"
    return "hyperbolic" if q[0] * q[1] < 0 else "elliptic"


def _pencil_roots(X, q, E):
    """The two real lines of a hyperbolic pencil (6-vectors), or None."""
    if not q[0] < 0 < q[1]:
        return None
    w1 = np.sqrt(q[1]) * E[:, 0] + np.sqrt(-q[0]) * E[:, 1]
    w2 = np.sqrt(q[1]) * E[:, 0] - np.sqrt(-q[0]) * E[:, 1]
    return X @ w1, X @ w2


# -- candidates --------------------------------------------------------------------------------

@dataclass
class _Candidate:
    """One candidate class fitted in the normalised frame.

    ``parts`` are per-ray residuals ``(label, values (N,), kind)``, kind "length" (normalised
    units) or "angle" (radians); ``primitives`` are in the input frame; ``reason`` says why
    the class could not be fitted at all (then parts is empty); ``separation`` is, for the
    two-primitive classes, how far apart the primitives are (file units; they must be
    distinguishable at the tolerance).
    """

    name: str
    primitives: dict = field(default_factory=dict)
    parts: list = field(default_factory=list)
    reason: str | None = None
    separation: float | None = None

    def summary(self, s: float) -> dict:
        """rms and max per part and overall (``rms_equiv``: file units, angles x extent)."""
        if self.reason is not None:
            return {"fitted": False, "reason": self.reason}
        parts, sq, mx = {}, [], 0.0
        for label, v, kind in self.parts:
            v = np.abs(v)
            scale = s if kind == "length" else 1.0
            rms, vmax = float(np.sqrt(np.mean(v * v))) * scale, float(v.max()) * scale
            parts[label] = {"rms": rms, "max": vmax,
                            "units": _UNITS_LENGTH if kind == "length" else _UNITS_ANGLE}
            sq.append((rms if kind == "length" else rms * s) ** 2)
            mx = max(mx, vmax if kind == "length" else vmax * s)
        kinds = {k for _, _, k in self.parts}
        rms_equiv = float(np.sqrt(np.mean(sq))) if sq else 0.0
        if kinds == {"angle"}:
            out = {"rms": rms_equiv / s, "max": mx / s, "units": _UNITS_ANGLE}
        else:
            out = {"rms": rms_equiv, "max": mx,
                   "units": _UNITS_LENGTH if kinds <= {"length"} else _UNITS_MIXED}
        if len(parts) > 1:
            out["parts"] = parts
        out["rms_equiv"] = rms_equiv
        return out


def _sign_fixed(v):
    """v with its largest component positive (a deterministic sign for an eigenvector)."""
    return v if v[np.argmax(np.abs(v))] >= 0 else -v


def _fit_central(nr, nr_fit, ctx):
    p = _central_point(nr)
    if p is None:
        return _Candidate("central", reason="the rays are parallel: the centre is at infinity")
    return _Candidate("central", {"center": nr.point(p)},
                      [("center", _point_distance(nr, p), "length")])


def _fit_central_infinite(nr, nr_fit, ctx):
    u, _ = _direction_axes(nr)
    u = u if np.sum(nr.a @ u) >= 0 else -u
    return _Candidate("central_infinite", {"direction": u},
                      [("direction", _angle_to_direction(nr, u), "angle")])


def _fit_axial_infinite(nr, nr_fit, ctx):
    _, n = _direction_axes(nr)
    n = _sign_fixed(n)
    return _Candidate("axial_infinite", {"plane_normal": n},
                      [("plane_normal", _angle_to_plane(nr, n), "angle")])


def _fit_axial(nr, nr_fit, ctx):
    line = _as_line(plucker.OMEGA @ ctx["V"][:, 0])
    if line is None:
        return _Candidate("axial", reason="the line touching the rays best is at infinity "
                                          "(see axial_infinite)")
    p, u = _refine_line(nr_fit, *line)
    return _Candidate("axial", {"axis": nr.line(p, u)},
                      [("axis", _line_signed(nr, p, u), "length")])


def _slit_separation(nr, line1, line2):
    """How far apart two lines are over the data (normalised): distance plus sine of angle."""
    L1 = np.concatenate([line1[1], np.cross(line1[1], line1[0])])[None]
    L2 = np.concatenate([line2[1], np.cross(line2[1], line2[0])])[None]
    sine = np.linalg.norm(np.cross(line1[1], line2[1]))
    return float(plucker.distance(L1, L2)[0] + sine)


def _fit_x_slit(nr, nr_fit, ctx):
    X, q, E = ctx["pencil"]
    roots = _pencil_roots(X, q, E)
    if roots is None:
        return _Candidate("x_slit", reason=f"the pencil of the two smallest singular vectors "
                                           f"has no two real lines ({ctx['pencil_type']})")
    lines = [_as_line(r) for r in roots]
    if any(line is None for line in lines):
        return _Candidate("x_slit", reason="one slit is at infinity (see x_slit_infinite)")
    lines = [_refine_line(nr_fit, *line) for line in lines]
    return _Candidate("x_slit", {"slits": [nr.line(*line) for line in lines]},
                      [(f"slit{k + 1}", _line_signed(nr, *line), "length")
                       for k, line in enumerate(lines)],
                      separation=nr.s * _slit_separation(nr, *lines))


def _fit_x_slit_infinite(nr, nr_fit, ctx):
    _, n = _direction_axes(nr)
    n = _sign_fixed(n)
    X, q, E = ctx["pencil"]
    roots = _pencil_roots(X, q, E)
    if roots is None:
        return _Candidate("x_slit_infinite", reason=f"the pencil of the two smallest singular "
                          f"vectors has no two real lines ({ctx['pencil_type']})")
    finite = max(roots, key=lambda r: np.linalg.norm(r[:3]) / np.linalg.norm(r))
    line = _as_line(finite)
    if line is None:
        return _Candidate("x_slit_infinite", reason="both slits are at infinity")
    p, u = _refine_line(nr_fit, *line)
    return _Candidate("x_slit_infinite", {"slits": [nr.line(p, u), {"plane_normal": n}]},
                      [("slit", _line_signed(nr, p, u), "length"),
                       ("slit_at_infinity", _angle_to_plane(nr, n), "angle")],
                      separation=nr.s * float(abs(u @ n)))


def _fit_single_ray(nr, nr_fit, ctx):
    _, V = _eigh(nr.M)
    line = _as_line(V[:, -1])
    if line is None:
        return _Candidate("single_ray", reason="the dominant line is at infinity")
    p, u = line
    u = u if np.sum(nr.a @ u) >= 0 else -u
    # RMS distance from the line of the two points q +- a of each ray (q: its foot).
    r = _cross_vec(-u, _feet(nr)) + np.cross(u, p)
    off = plucker.norm(_cross_vec(u, nr.a))
    dist = np.sqrt(np.einsum("ij,ij->i", r, r) + off * off)
    return _Candidate("single_ray", {"ray": nr.line(p, u)}, [("ray", dist, "length")])


def _fit_central_1d(nr, nr_fit, ctx):
    u, n = _direction_axes(nr)
    n = _sign_fixed(n)
    p = _central_point(nr)
    feet = ctx["feet"]()
    # Centre at infinity (parallel rays in one plane): direction u and the plane.
    delta = float(np.mean(feet @ n))
    u = u if np.sum(nr.a @ u) >= 0 else -u
    at_inf = _Candidate("central_1d", {"direction": u, "plane": {"point": nr.point(delta * n),
                        "normal": n}},
                        [("direction", _angle_to_direction(nr, u), "angle"),
                         ("plane", _plane_distance(nr, n, delta, feet), "length")])
    if p is None:
        return at_inf
    finite = _Candidate("central_1d", {"center": nr.point(p), "plane": {"point": nr.point(p),
                        "normal": n}},
                        [("center", _point_distance(nr, p), "length"),
                         ("plane", _angle_to_plane(nr, n), "angle")])
    s = nr.s
    return min((finite, at_inf), key=lambda c: c.summary(s)["rms_equiv"])


def _fit_non_central_1d(nr, nr_fit, ctx):
    feet = ctx["feet"]()
    n, delta = _plane_fit(nr, feet)
    n = _sign_fixed(n)
    delta = float(n @ feet.mean(axis=0))
    return _Candidate("non_central_1d", {"plane": {"point": nr.point(delta * n), "normal": n}},
                      [("plane", _plane_distance(nr, n, delta, feet), "length")])


def _fit_central_plus_1d(nr, nr_fit, ctx):
    X, _, _ = ctx["pencil"]
    lines = [_as_line(X[:, k]) for k in range(2)]
    if any(line is None for line in lines):
        return _Candidate("central_plus_1d", reason="a line of the pencil is at infinity")
    (p1, u1), (p2, u2) = lines
    if np.linalg.norm(np.cross(u1, u2)) < 1e-8:
        return _Candidate("central_plus_1d", reason="the pencil's lines are parallel: its "
                                                    "centre is at infinity")
    L1 = np.concatenate([u1, np.cross(u1, p1)])[None]
    L2 = np.concatenate([u2, np.cross(u2, p2)])[None]
    c1, c2 = plucker.closest_points(L1, L2)
    P, n = (c1[0] + c2[0]) / 2, _unit(np.cross(u1, u2))
    # Alternate: rays closer to the point refit it, the others refit the plane through it.
    for _ in range(5):
        feet = _feet(nr_fit)
        through = _point_distance(nr_fit, P) <= _plane_distance(nr_fit, n, n @ P, feet)
        if through.sum() >= 2:
            P_new = _central_point(nr_fit.subset(through))
            P = P if P_new is None else P_new
        if (~through).sum() >= 2:
            n, _ = _plane_fit(nr_fit.subset(~through), feet[~through], through=P)
    n = _sign_fixed(n)
    d = np.minimum(_point_distance(nr, P), _plane_distance(nr, n, n @ P, ctx["feet"]()))
    return _Candidate("central_plus_1d", {"center": nr.point(P), "plane": {
        "point": nr.point(P), "normal": n}}, [("center_or_plane", d, "length")])


def _fit_non_central(nr, nr_fit, ctx):
    return _Candidate("non_central", {}, [("none", np.zeros(nr.n), "length")])


def _fit_linear_complex(nr, nr_fit, ctx):
    C_n = plucker.OMEGA @ ctx["V"][:, 0]
    na = np.linalg.norm(C_n[:3])
    if not na > 1e-8:
        return _Candidate(LINEAR_COMPLEX, reason="the complex has c_a = 0 (see axial_infinite)")
    r = (nr.a @ C_n[3:] + nr.b @ C_n[:3]) / na
    # Back to the input frame: a complex maps like a line (b scales with lengths).
    C = plucker.transform(np.concatenate([C_n[:3], nr.s * C_n[3:]]), np.eye(3), nr.c)
    return _Candidate(LINEAR_COMPLEX, {"complex": C / np.linalg.norm(C)},
                      [("complex", r, "length")])


_FITTERS = {
    "single_ray": _fit_single_ray, "central_1d": _fit_central_1d, "central": _fit_central,
    "central_infinite": _fit_central_infinite, "non_central_1d": _fit_non_central_1d,
    "central_plus_1d": _fit_central_plus_1d, "x_slit": _fit_x_slit,
    "x_slit_infinite": _fit_x_slit_infinite, "axial": _fit_axial,
    "axial_infinite": _fit_axial_infinite, "non_central": _fit_non_central,
    LINEAR_COMPLEX: _fit_linear_complex,
}


def _class_fit(cand: _Candidate) -> ClassFit:
    """The canonical-frame ClassFit of a fitted model-class candidate (input frame)."""
    pr = cand.primitives
    if cand.name == "central":
        return central(pr["center"])
    if cand.name == "central_infinite":
        return central_infinite(pr["direction"])
    if cand.name == "axial":
        return axial(pr["axis"]["point"], pr["axis"]["direction"])
    if cand.name == "axial_infinite":
        return axial_infinite(pr["plane_normal"])
    if cand.name == "x_slit":
        s1, s2 = pr["slits"]
        return x_slit((s1["point"], s1["direction"]), (s2["point"], s2["direction"]))
    if cand.name == "x_slit_infinite":
        s1, s2 = pr["slits"]
        return x_slit_infinite((s1["point"], s1["direction"]), s2["plane_normal"])
    if cand.name == LINEAR_COMPLEX:
        return linear_complex(pr["complex"])
    if cand.name == "non_central":
        return non_central()
    raise ValueError(f"{cand.name} has no canonical frame")


def _context(nr: _Normalised, seed: int):
    """What several fitters share: the moment matrix's eigenvectors, the pencil, the feet,
    and the seeded subsample for the iterative fits."""
    w, V = _eigh(nr.M)
    # The singular values straight from the data along M's eigenvectors: sqrt of M's
    # eigenvalues cannot resolve below ~1e-8 of the largest (squaring loses half the digits).
    sv = plucker.norm((np.concatenate([nr.a, nr.b], axis=1) @ V).T) / np.sqrt(nr.n)
    pencil = _pencil(nr)
    cache = {}

    def feet():
        if "feet" not in cache:
            cache["feet"] = _feet(nr)
        return cache["feet"]

    if nr.n > FIT_SAMPLE:
        idx = np.sort(np.random.default_rng(seed).choice(nr.n, FIT_SAMPLE, replace=False))
        nr_fit = nr.subset(idx)
    else:
        nr_fit = nr
    return {"sv": sv, "V": V, "pencil": pencil, "feet": feet}, nr_fit


def fit_class(rays, name: str, seed: int = 0) -> ClassFit:
    """Fit one class of :data:`MODEL_CLASSES` (or :data:`LINEAR_COMPLEX`) to a ray set by
    least squares on the distance of the rays to its primitive.

    Parameters
    ----------
    rays : RaySet
        N rays in the view frame (file units).
    name : str
        The class to fit.
    seed : int
        Seed of the subsample used by the iterative fits when N > :data:`FIT_SAMPLE`.

    Returns
    -------
    ClassFit
        The canonical-frame fit (built by :func:`central`, :func:`axial`, ...) with
        ``residuals = {"rms", "max", "units"}``: the distance of the rays to the primitive in
        file units, or for a primitive at infinity the angle in radians (see
        :func:`classify`); ``"parts"`` breaks down two-primitive classes.

    Raises
    ------
    InputError
        Unknown name, a Table 1 degenerate row (no essential matrix), too few or bad rays.
    DegenerateError
        The class cannot be fitted to these rays at all (e.g. an x_slit on rays whose pencil
        has no real lines), with the evidence.
    """
    if name not in MODEL_CLASSES and name != LINEAR_COMPLEX:
        if name in DEGENERATE_CLASSES:
            raise InputError(f"{name} is a degenerate class of Table 1 with no essential "
                             f"matrix; use classify to fit it")
        raise InputError(f"unknown class {name!r}; expected one of "
                         f"{', '.join(MODEL_CLASSES + (LINEAR_COMPLEX,))}")
    nr = _normalise(rays)
    if nr.n < MIN_RAYS:
        raise InputError(f"{nr.n} ray: at least {MIN_RAYS} are needed to fit a class")
    ctx, nr_fit = _context(nr, seed)
    cand = _FITTERS[name](nr, nr_fit, ctx)
    if cand.reason is not None:
        raise DegenerateError(f"cannot fit {name}: {cand.reason}",
                              evidence=_evidence(nr, ctx, None))
    summary = cand.summary(nr.s)
    try:
        fit = _class_fit(cand)
    except InputError as e:
        raise DegenerateError(f"cannot fit {name}: {e}", evidence=_evidence(nr, ctx, None))
    return fit.with_residuals(**{k: v for k, v in summary.items() if k != "rms_equiv"})


def _singular_values(nr: _Normalised, sv) -> np.ndarray:
    """Singular values of the N x 6 system in the normalised frame over sqrt(N), descending."""
    return np.sort(sv)[::-1]


def _evidence(nr, ctx, tol):
    sv = _singular_values(nr, ctx["sv"])
    out = {"singular_values": sv.tolist(), "n_rays": nr.n, "extent": nr.s}
    if tol is not None:
        out["null_dim"] = int(np.sum(sv <= tol / nr.s))
    return out


# -- classify ----------------------------------------------------------------------------------

@dataclass(frozen=True, eq=False)
class Classification:
    """The class of a ray set, with the evidence behind it.

    Attributes
    ----------
    name : str
        A class of :data:`ALL_CLASSES` (a linear complex is ``non_central`` with
        ``linear_complex`` True).
    fit : ClassFit or None
        The chosen class's canonical-frame fit (``classes.linear_complex`` for rays of a
        linear complex, ``non_central()`` otherwise for non-central rays); None for the
        degenerate rows of Table 1, which have no essential matrix.
    fits : dict
        Every candidate: name -> ClassFit (model classes) or a dict ``{"primitives",
        "residuals"}`` (degenerate rows, and candidates that could not be fitted, whose
        residuals say why).
    primitives : dict
        The chosen class's primitive in the input frame.
    singular_values : ndarray, shape (6,)
        Of the N x 6 system ``L_i^T OMEGA X = 0`` in the normalised frame (centroid origin,
        lengths over the extent), divided by sqrt(N); descending.
    null_dim : int
        How many of them are at most ``tol / extent``: the dimension of the space of lines
        (or linear complexes) touching every ray.
    linear_complex : bool
        The rays are non-central but lie in one linear complex (17-point estimation is
        degenerate on them).
    tol : float
        The tolerance that decided (file units; angles are compared as angle x extent).
    tol_default : bool
        Whether ``tol`` is the default ``1e-9 x extent`` (+ rounding of the coordinates).
    extent : float
        The ray set's extent: RMS distance of the rays from the centroid of their origins.
    n_rays : int
    pencil : str or None
        When null_dim is 2: the type of the pencil of lines/complexes ("hyperbolic" = two real
        slits, "elliptic" = an elliptic linear congruence, "parabolic", "pencil_of_lines").
    untested : list of str
        Classes that N rays are too few to test (any generic rays fit them exactly).
    """

    name: str
    fit: ClassFit | None
    fits: dict
    primitives: dict
    singular_values: np.ndarray
    null_dim: int
    linear_complex: bool
    tol: float
    tol_default: bool
    extent: float
    n_rays: int
    pencil: str | None = None
    pencil_form: np.ndarray | None = None
    untested: list = field(default_factory=list)
    residuals: dict = field(default_factory=dict)

    def to_json(self) -> dict:
        """The CONVENTIONS.md result of ``gencam classify`` (JSON-ready)."""
        out = {"class": self.name, "n_rays": self.n_rays,
               "linear_complex": self.linear_complex}
        if self.fit is not None:
            out.update(self.fit.to_json())
            out["class"] = self.name
        else:
            out.update(_jsonable(self.primitives))
        out.update({
            "tol": self.tol, "tol_default": self.tol_default, "extent": self.extent,
            "residuals": _jsonable(self.residuals),
            "singular_values": self.singular_values.tolist(), "null_dim": self.null_dim,
            "untested": list(self.untested),
        })
        if self.pencil is not None:
            out["pencil"] = {"type": self.pencil, "form_eigenvalues": self.pencil_form.tolist()}
            if self.pencil == "elliptic":
                out["pencil"]["note"] = ("the rays form an elliptic linear congruence: "
                                         "non-central, but the 17-point system is degenerate")
            elif self.pencil == "parabolic":
                out["pencil"]["note"] = ("a parabolic linear congruence: one double line "
                                         "touches every ray, with a second-order contact")
        return out


def default_tol(rays) -> float:
    """The default tolerance of :func:`classify` for a ray set (file units)."""
    return _default_tol(_normalise(rays))


def _default_tol(nr: _Normalised) -> float:
    # 1e-9 of the extent, plus the rounding of coordinates far from the origin.
    return DEFAULT_REL_TOL * nr.s + 64 * np.finfo(float).eps * float(np.linalg.norm(nr.c))


def classify(rays, tol: float | None = None, seed: int = 0) -> Classification:
    """The most constrained camera class (section 3, Table 1) that fits a ray set.

    Every candidate of :data:`CANDIDATES` is fitted by least squares on the distance of the
    rays to its primitive (closed form for points, planes and directions; lines refined with
    ``scipy.optimize.least_squares`` from the null space of the moment matrix); the class
    chosen is the most constrained one (smallest span in line space) that N rays can test and
    whose RMS residual is at most ``tol``; ties go to the smaller residual.

    Parameters
    ----------
    rays : RaySet
        N >= 2 rays in the view frame, file units.
    tol : float, optional
        Largest RMS distance (file units) from the rays to an accepted primitive. Angles (for
        primitives at infinity) are compared as angle x extent, i.e. against ``tol / extent``
        radians. Default: ``1e-9 x extent + 64 eps |centroid|``, for noise-free calibrations,
        where extent is the RMS distance of the rays from the centroid of their origins.
        Give the noise level (or a little above) for measured rays.
    seed : int
        Seed of the subsample (:data:`FIT_SAMPLE` rays) used by the iterative fits.

    Returns
    -------
    Classification

    Raises
    ------
    InputError
        Fewer than 2 rays, a NaN or infinite coordinate, a zero direction, a bad tolerance.
    """
    nr = _normalise(rays)
    if nr.n < MIN_RAYS:
        raise InputError(f"{nr.n} ray: at least {MIN_RAYS} are needed to tell any class "
                         f"from another")
    tol_default = tol is None
    if tol is None:
        tol = _default_tol(nr)
    tol = float(tol)
    if not (np.isfinite(tol) and tol >= 0):
        raise InputError(f"tolerance must be a finite number >= 0, got {tol}")

    ctx, nr_fit = _context(nr, seed)
    sv = _singular_values(nr, ctx["sv"])
    null_dim = int(np.sum(sv <= tol / nr.s))
    _, q, _ = ctx["pencil"]
    pencil_type = _pencil_type(q, max(tol / nr.s, 1e-12))
    ctx["pencil_type"] = pencil_type

    cands = {name: _FITTERS[name](nr, nr_fit, ctx) for name in CANDIDATES}
    summaries = {name: c.summary(nr.s) for name, c in cands.items()}
    untested = [name for name, (_, per_ray, params) in CANDIDATES.items()
                if params and nr.n * per_ray <= params]

    def accepted(name):
        c, sm = cands[name], summaries[name]
        if c.reason is not None or name in untested or sm["rms_equiv"] > tol:
            return False
        return c.separation is None or c.separation > tol

    chosen = None
    for level in sorted({lv for lv, _, _ in CANDIDATES.values()}):
        ok = [n for n, (lv, _, _) in CANDIDATES.items() if lv == level and accepted(n)]
        if ok:
            chosen = min(ok, key=lambda n: summaries[n]["rms_equiv"])
            break

    # Non-central rays may still lie in one linear complex.
    cx = _fit_linear_complex(nr, nr_fit, ctx)
    cx_summary = cx.summary(nr.s)
    lc = (chosen == "non_central" and cx.reason is None
          and nr.n * _COMPLEX_COUNTS[1] > _COMPLEX_COUNTS[2] and cx_summary["rms_equiv"] <= tol)

    fits, residuals = {}, {}
    for name, c in cands.items():
        sm = {k: v for k, v in summaries[name].items() if k != "rms_equiv"}
        if c.separation is not None and c.reason is None:
            sm["separation"] = c.separation
        sm["tested"] = name not in untested
        residuals[name] = sm
        fits[name] = _fit_or_dict(c, sm)
    residuals[LINEAR_COMPLEX] = {k: v for k, v in cx_summary.items() if k != "rms_equiv"}
    residuals[LINEAR_COMPLEX]["tested"] = nr.n * _COMPLEX_COUNTS[1] > _COMPLEX_COUNTS[2]
    fits[LINEAR_COMPLEX] = _fit_or_dict(cx, residuals[LINEAR_COMPLEX])

    chosen_cand = cx if lc else cands[chosen]
    fit = fits[LINEAR_COMPLEX if lc else chosen]
    if not isinstance(fit, ClassFit):
        fit = None
    return Classification(
        name=chosen, fit=fit, fits=fits, primitives=chosen_cand.primitives,
        singular_values=sv, null_dim=null_dim, linear_complex=bool(lc), tol=tol,
        tol_default=tol_default, extent=nr.s, n_rays=nr.n,
        pencil=pencil_type if null_dim == 2 else None,
        pencil_form=q if null_dim == 2 else None, untested=untested, residuals=residuals)


def _fit_or_dict(cand: _Candidate, summary: dict):
    """A ClassFit with residuals for a fitted model class, else a plain dict."""
    if cand.reason is None and (cand.name in MODEL_CLASSES or cand.name == LINEAR_COMPLEX):
        try:
            res = {k: v for k, v in summary.items() if k in ("rms", "max", "units", "parts")}
            return _class_fit(cand).with_residuals(**res)
        except InputError as e:
            summary = {**summary, "canonical_frame_error": str(e)}
    return {"primitives": cand.primitives, "residuals": summary}
