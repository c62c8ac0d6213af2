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

from .. import plucker
from ..errors import DegenerateError, InputError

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

    @classmethod
    def from_json(cls, obj: dict, where: str = "") -> "ClassFit":
        """The ClassFit of a ``gencam classify`` result (or of :meth:`to_json`): the class and
        its primitive in the view frame, rebuilt with the canonical constructors
        (:func:`central`, :func:`axial`, ...).

        Parameters
        ----------
        obj : dict
            The JSON object: ``"class"`` and the class's primitive keys (view frame, file
            units); ``"linear_complex": true`` with ``"complex"`` for a linear complex.
        where : str
            Named in error messages (e.g. the file).

        Raises
        ------
        InputError
            Not a classify result of a class with an essential matrix, or a primitive missing
            or malformed.
        """
        prefix = f"{where}: " if where else ""
        name = obj.get("class") if isinstance(obj, dict) else None
        if name in DEGENERATE_CLASSES:
            raise InputError(f"{prefix}class {name} is a degenerate class of Table 1: no "
                             f"essential matrix, no pose from it")
        if name not in MODEL_CLASSES:
            raise InputError(f"{prefix}expected a classify result with \"class\" one of "
                             f"{', '.join(MODEL_CLASSES)}, got {name!r}")

        def vec(*keys):
            value = obj
            for key in keys:
                if not isinstance(value, (dict, list)) or (isinstance(value, dict)
                                                            and key not in value):
                    raise InputError(f"{prefix}class {name}: missing "
                                     f"{'.'.join(map(str, keys))}")
                value = value[key]
            try:
                out = np.asarray(value, dtype=float)
            except (TypeError, ValueError):
                raise InputError(f"{prefix}class {name}: {'.'.join(map(str, keys))} is not "
                                 f"numeric") from None
            if out.ndim != 1 or not np.all(np.isfinite(out)):
                raise InputError(f"{prefix}class {name}: {'.'.join(map(str, keys))} must be "
                                 f"a finite vector, got {value!r}")
            return out

        if name == "central":
            return central(vec("center"))
        if name == "central_infinite":
            return central_infinite(vec("direction"))
        if name == "axial":
            return axial(vec("axis", "point"), vec("axis", "direction"))
        if name == "axial_infinite":
            return axial_infinite(vec("plane_normal"))
        if name == "x_slit":
            return x_slit((vec("slits", 0, "point"), vec("slits", 0, "direction")),
                          (vec("slits", 1, "point"), vec("slits", 1, "direction")))
        if name == "x_slit_infinite":
            return x_slit_infinite((vec("slits", 0, "point"), vec("slits", 0, "direction")),
                                   vec("slits", 1, "plane_normal"))
        if obj.get("linear_complex"):
            return linear_complex(vec("complex"))
        return non_central()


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
#
# Speed: all rays are visited in a few vectorised passes over chunks of CHUNK rays (the
# moments; the residuals of the candidates that can decide; one Gauss-Newton step for the
# chosen class's lines), which keeps the temporaries in cache; the iterative fits (scipy's
# least_squares) use a seeded subsample of FIT_SAMPLE rays, and first a coarse one.

#: Candidate classes of :func:`classify`, with (dimension of the linear span of their rays
#: in line space, constraints one ray puts on the primitive, parameters of the primitive).
#: The most constrained (smallest span) wins. A class is only *tested* by N rays when
#: ``N * per_ray > params``: below that, generic rays fit it exactly and the fit says nothing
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
#: The linear complex (5 parameters, one constraint per ray): a property of non_central rays.
_COMPLEX_COUNTS = (5, 1, 5)

#: Rays used by the iterative (least-squares) fits when N is larger; closed-form fits and the
#: reported residuals always use every ray.
FIT_SAMPLE = 20000
#: Rays per chunk of the vectorised passes over all rays.
CHUNK = 1 << 15
#: The rays in the normalised frame (48 bytes a ray) are kept between passes up to this
#: size, and recomputed for each pass beyond.
_CACHE_BYTES = 1 << 30
#: Default tolerance, relative to the ray set's extent (see :func:`classify`).
DEFAULT_REL_TOL = 1e-9
#: Smallest N that :func:`classify` accepts: one ray cannot tell any class from another.
MIN_RAYS = 2

_UNITS_LENGTH = "file units"
_UNITS_ANGLE = "radians"
_UNITS_MIXED = "file units (angles x lever)"


@dataclass(frozen=True, eq=False)
class _Rays:
    """Some rays in the normalised frame: ``a`` (K, 3) unit directions, ``b`` (K, 3)."""

    a: np.ndarray
    b: np.ndarray

    @property
    def n(self) -> int:
        return len(self.a)

    @property
    def feet(self) -> np.ndarray:
        """Each ray's point closest to the normalised origin (the centroid): ``b x a``."""
        if "_feet" not in self.__dict__:
            object.__setattr__(self, "_feet", np.cross(self.b, self.a))
        return self.__dict__["_feet"]

    def moments(self) -> np.ndarray:
        L = np.concatenate([self.a, self.b], axis=1)
        return L.T @ L

    def subset(self, index) -> "_Rays":
        return _Rays(self.a[index], self.b[index])


@dataclass(frozen=True, eq=False)
class _Frame:
    """All N rays: their validated Plücker lines (input frame), the normalised frame
    ``X_n = (X_v - c) / s`` and the moments accumulated over every ray in it."""

    lines: np.ndarray
    c: np.ndarray
    s: float
    M: np.ndarray          # sum of L L^T, (6, 6)
    a_sum: np.ndarray      # sum of a, (3,)
    feet_sum: np.ndarray   # sum of the feet q = b x a, (3,)
    feet_scatter: np.ndarray  # sum of q q^T, (3, 3)
    cache: list | None = None  # the chunks in the normalised frame, when kept

    @property
    def n(self) -> int:
        return len(self.lines)

    def rays(self, index=slice(None)) -> _Rays:
        return _to_frame(self.lines[index], self.c, self.s)

    def chunks(self):
        if self.cache is not None:
            yield from self.cache
            return
        for start in range(0, self.n, CHUNK):
            yield self.rays(slice(start, start + CHUNK))

    # Normalised frame -> input frame.
    def point(self, p_n):
        return self.s * np.asarray(p_n, dtype=float) + self.c

    def line(self, p_n, u):
        return {"point": self.point(p_n), "direction": _unit(u)}

    def plane(self, n, delta):
        return {"point": self.point(delta * np.asarray(n)), "normal": _unit(n)}


def _cross(u, v):
    """``u x v`` over the last axis with broadcasting (..., 3); np.cross's axis handling
    costs more than the arithmetic on the chunks used here."""
    u, v = np.asarray(u), np.asarray(v)
    shape = np.broadcast_shapes(u.shape, v.shape)
    out = np.empty(shape)
    u0, u1, u2 = u[..., 0], u[..., 1], u[..., 2]
    v0, v1, v2 = v[..., 0], v[..., 1], v[..., 2]
    out[..., 0] = u1 * v2 - u2 * v1
    out[..., 1] = u2 * v0 - u0 * v2
    out[..., 2] = u0 * v1 - u1 * v0
    return out


def _to_frame(lines, c, s) -> _Rays:
    """Lines (K, 6) of the input frame in the normalised frame (unit a)."""
    inv = 1.0 / plucker.norm(lines[:, :3])[:, None]
    a = lines[:, :3] * inv
    # Moving the origin to c: b' = a x (o - c) = b + c x a; then lengths over s.
    b = lines[:, 3:] * inv + _cross(c, a)
    if s != 1.0:
        b *= 1.0 / s
    return _Rays(a, b)


def _frame(rays) -> _Frame:
    """Validate the rays and accumulate their moments in the normalised frame (one pass)."""
    L = np.asarray(rays.plucker, dtype=float)
    if L.ndim != 2 or L.shape[1] != 6:
        raise InputError(f"expected rays as an (N, 6) Plücker array, got shape {L.shape}")
    n = len(L)
    if n < MIN_RAYS:
        raise InputError(f"{n} ray{'s' if n != 1 else ''}: at least {MIN_RAYS} are needed to "
                         f"tell any camera class from another")
    origins = np.asarray(rays.origins, dtype=float)
    c = origins.mean(axis=0)
    if not np.isfinite(c).all():
        bad = ~np.isfinite(origins).all(axis=1)
        raise InputError(f"ray {int(np.argmax(bad))}: non-finite origin (NaN or inf); "
                         f"{int(bad.sum())} such rays")
    M0, a_sum, f_sum, f_sc, spread2 = np.zeros((6, 6)), np.zeros(3), np.zeros(3), \
        np.zeros((3, 3)), 0.0
    # A NaN, an infinity or a zero direction makes the sums non-finite: checked once at the
    # end, and only then is the first bad ray looked for.
    keep = n * 48 <= _CACHE_BYTES
    cache = []
    with np.errstate(divide="ignore", invalid="ignore"):
        for start in range(0, n, CHUNK):
            ch = _to_frame(L[start:start + CHUNK], c, 1.0)
            if keep:
                cache.append(ch)
            M0 += ch.moments()
            a_sum += ch.a.sum(axis=0)
            f_sum += ch.feet.sum(axis=0)
            f_sc += ch.feet.T @ ch.feet
            d = origins[start:start + CHUNK] - c
            spread2 += float(np.einsum("ij,ij->", d, d))
    if not (np.isfinite(M0).all() and np.isfinite(f_sc).all()):
        bad = ~np.isfinite(L).all(axis=1)
        if bad.any():
            raise InputError(f"ray {int(np.argmax(bad))}: non-finite coordinate (NaN or "
                             f"inf); {int(bad.sum())} such rays")
        zero = ~(plucker.norm(L[:, :3]) > 0)
        if zero.any():
            raise InputError(f"ray {int(np.argmax(zero))}: zero direction; {int(zero.sum())} "
                             f"such rays")
        raise InputError("the rays' moments overflow: coordinates too large")
    s = max(float(np.sqrt(np.trace(M0[3:, 3:]) / n)), float(np.sqrt(spread2 / n)))
    if not s > 1e-10 * np.linalg.norm(c):
        # Every ray passes through one point and every origin is that point (s is rounding):
        # no spatial extent; measure lengths against the point's distance from the origin.
        s = float(np.linalg.norm(c)) or 1.0
    for ch in cache:
        np.multiply(ch.b, 1.0 / s, out=ch.b)
        ch.__dict__.pop("_feet", None)   # recomputed, in the scaled frame, when needed
    D = np.concatenate([np.ones(3), np.full(3, 1.0 / s)])
    return _Frame(L, c, s, M0 * np.outer(D, D), a_sum, f_sum / s, f_sc / s**2,
                  cache if keep else None)


def _eigh(S):
    """Eigenvalues (ascending) and eigenvectors (columns) of a symmetric matrix."""
    return np.linalg.eigh((S + S.T) / 2)


# -- distances in the normalised frame (|a| = 1) ------------------------------------------------

def _point_distance(r: _Rays, p):
    """Distance of each ray from the point p: ``|p x a + b|``."""
    return plucker.norm(_cross(p, r.a) + r.b)


def _line_signed(r: _Rays, p, u):
    """Signed distance of each ray from the line (point p, unit direction u): the reciprocal
    product over the sine (eq. 2); rays within 1e-10 of parallel go to ``plucker.distance``."""
    m = _cross(u, p)
    rec = r.a @ m + r.b @ u
    # sine^2 = 1 - cos^2 (|a| = |u| = 1) is one matrix-vector product; it loses digits near
    # parallel, where the cross product is used instead.
    cos = r.a @ u
    sine = np.sqrt(np.maximum(1.0 - cos * cos, 0.0))
    near = sine < 1e-4
    if near.any():
        sine[near] = plucker.norm(_cross(u, r.a[near]))
    par = sine <= plucker._PARALLEL_SINE
    out = rec / np.where(par, 1.0, sine)
    if par.any():
        line = np.concatenate([u, m])[None]
        out[par] = plucker.distance(np.concatenate([r.a[par], r.b[par]], axis=1), line)
    return out


def _angle_to_direction(r: _Rays, u):
    """Angle (radians) between each ray and the direction ±u."""
    return np.arctan2(plucker.norm(_cross(u, r.a)), np.abs(r.a @ u))


def _angle_to_plane(r: _Rays, n):
    """Angle (radians) between each ray and planes of unit normal n."""
    return np.arcsin(np.clip(np.abs(r.a @ n), 0.0, 1.0))


def _plane_distance(r: _Rays, n, delta, lever):
    """RMS distance from the plane ``n . x = delta`` of the two points ``q +- lever a`` of
    each ray (q its foot): zero iff the ray lies in the plane."""
    return np.hypot(r.feet @ n - delta, lever * (r.a @ n))


def _line_distance_both_ends(r: _Rays, p, u, lever):
    """RMS distance from the line (p, u) of the two points ``q +- lever a`` of each ray (q its
    foot): zero iff the ray is that line."""
    d = _cross(r.feet, u) + _cross(u, p)
    e = _cross(u, r.a)
    return np.sqrt(np.einsum("ij,ij->i", d, d) + lever**2 * np.einsum("ij,ij->i", e, e))


# -- closed-form fits --------------------------------------------------------------------------

def _central_point(M, n):
    """The point minimising the sum of squared distances to the rays, from their moments:
    ``sum(I - a a^T) p = sum(b x a)`` (the feet b x a are orthogonal to a). None if the rays
    are (nearly) all parallel."""
    M_aa, M_ab = M[:3, :3], M[:3, 3:]
    A = n * np.eye(3) - M_aa
    rhs = np.array([M_ab[2, 1] - M_ab[1, 2], M_ab[0, 2] - M_ab[2, 0], M_ab[1, 0] - M_ab[0, 1]])
    w, V = _eigh(A)
    if not w[0] > 1e-12 * n:
        return None
    return V @ ((V.T @ rhs) / w)


def _direction_axes(M):
    """Eigenvectors of ``sum a a^T``: the most common ray direction and the normal of the
    plane the directions are closest to."""
    _, V = _eigh(M[:3, :3])
    return V[:, 2], V[:, 0]


def _plane_through(r: _Rays, P):
    """Unit normal of the plane through P minimising :func:`_plane_distance` over rays r."""
    q = r.feet - P
    _, V = _eigh(q.T @ q + r.a.T @ r.a)
    return V[:, 0]


def _sign_fixed(v):
    """v with its largest component positive (a deterministic sign for an eigenvector)."""
    return v if v[np.argmax(np.abs(v))] >= 0 else -v


def _along(u, a_sum):
    """±u, pointing the way most rays do."""
    return u if u @ a_sum >= 0 else -u


# -- lines: from 6-vectors, and least-squares refinement ---------------------------------------

def _as_line(X):
    """A 6-vector (a, b) in the paper's convention, projected onto the Plücker quadric, as
    (point closest to the origin, unit direction); None when it is (nearly) at infinity."""
    xa, xb = X[:3], X[3:]
    na = np.linalg.norm(xa)
    if not na > 1e-8 * np.linalg.norm(X):
        return None
    xb = xb - (xa @ xb) / (na * na) * xa
    u = xa / na
    return _cross(xb / na, u), u   # b = u x p with p . u = 0  =>  p = b x u


def _line_chart(u):
    """The chart of :func:`_refine_line` at a line of unit direction u: ``e1, e2``,
    orthonormal and orthogonal to u (any such pair: the fits do not depend on it)."""
    helper = np.array([1.0, 0.0, 0.0]) if abs(u[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = _unit(_cross(u, helper))
    return e1, _cross(u, e1)


def _line_rows(a, b, p, u, e1, e2):
    """Signed distances of the rays (a, b) (|a| = 1) from the line (p, u) and their exact
    Jacobian (N, 4) in the chart ``(x, y, alpha, beta)``: the line through
    ``p + x e1 + y e2`` with direction ``unit(u + alpha e1 + beta e2)``. Rays within
    1e3 x ``plucker._PARALLEL_SINE`` of parallel to the line are left out (their distance
    is not the reciprocal product over the sine); returns (mask of the rows kept, r, J)."""
    # Every term is a product of a or b with a fixed vector: two matrix products.
    A = a @ np.column_stack([u, e1, e2, _cross(u, p), _cross(u, e1), _cross(u, e2),
                             _cross(e1, p), _cross(e2, p)])
    B = b @ np.column_stack([u, e1, e2])
    cos = A[:, 0]
    sine = np.sqrt(np.maximum(1.0 - cos * cos, 0.0))
    near = sine < 1e-4      # where 1 - cos^2 has lost its digits: the cross product
    if near.any():
        sine[near] = plucker.norm(_cross(a[near], u))
    ok = sine > 1e3 * plucker._PARALLEL_SINE
    A, B, sine, cos = A[ok], B[ok], sine[ok], cos[ok]
    rec = A[:, 3] + B[:, 0]
    # d sine / d alpha = (a x u) . (a x e1) / sine = -(a . e1)(a . u) / sine (e1 _|_ u).
    ds1 = -A[:, 1] * cos / sine
    ds2 = -A[:, 2] * cos / sine
    J = np.column_stack([A[:, 4], A[:, 5], A[:, 6] + B[:, 1] - rec * ds1 / sine,
                         A[:, 7] + B[:, 2] - rec * ds2 / sine]) / sine[:, None]
    return ok, rec / sine, J


def _refine_line(r: _Rays, p0, u0):
    """Least squares on the distance of rays r to a line: Levenberg-Marquardt
    (:func:`lm.minimize`) with the exact Jacobian of :func:`_line_rows`, re-centred on the
    current line after each step. Returns (point, unit direction)."""
    from .. import lm

    def evaluate(line):
        p, u = line
        ok, r_ok, J = _line_rows(r.a, r.b, p, u, *_line_chart(u))
        r_all = np.empty(r.n)
        r_all[ok] = r_ok
        if not ok.all():   # nearly parallel to the line: plucker.distance (_line_signed)
            r_all[~ok] = _line_signed(r.subset(~ok), p, u)
        factor = lm.fold(lm.empty_factor(4), J, r_ok)
        return lm.Factor(line, factor, 0.5 * float(r_all @ r_all),
                         finite=bool(np.all(np.isfinite(r_all))))

    def retract(line, dx):
        p, u = line
        e1, e2 = _line_chart(u)
        u_new = _unit(u + dx[2] * e1 + dx[3] * e2)
        p_new = p + dx[0] * e1 + dx[1] * e2
        return p_new - (p_new @ u_new) * u_new, u_new

    start = evaluate((p0, u0))
    # Nothing to refine at rounding level (noise-free rays and an exact null vector), nor
    # with fewer residuals than parameters.
    if r.n < 4 or not np.sqrt(2.0 * start.cost / r.n) > 1e-14:
        return p0 - (p0 @ u0) * u0, u0
    end, _, _ = lm.minimize(start, evaluate, retract, max_passes=400, dof=r.n - 4,
                            ftol=1e-12)
    p, u = end.state if end.cost < start.cost else (p0, u0)
    return p - (p @ u) * u, u


#: Rays of the first, coarse stage of a line fit; the fit continues on the whole subsample
#: only if this stage's RMS is within _SAMPLE_MARGIN x tol (a class that fits all rays within
#: tol fits any sample of them about as well).
_COARSE_SAMPLE = 2000
#: A candidate whose RMS on a subsample exceeds this many tolerances is rejected without a
#: pass over all rays: the RMS of a random subsample of thousands of rays estimates the whole
#: set's to a few per cent (and a single wild ray in the subsample inflates it by at most
#: sqrt(N / n_subsample)).
_SAMPLE_MARGIN = 10.0


def _fit_line(sample: "_Rays", ctx, p0, u0):
    """A line touching the rays: least squares on a coarse sample, then on the whole sample
    unless the coarse fit is already far outside the tolerance."""
    # Several classes start from the same line of the same null space (axial, x_slit and
    # x_slit_infinite): each distinct fit runs once per classification.
    key = (id(sample), np.asarray(p0, float).tobytes(), np.asarray(u0, float).tobytes())
    fits = ctx.setdefault("line_fits", {})
    if key not in fits:   # the sample is kept with its fit, so that its id stays its own
        fits[key] = (sample, _fit_line_once(sample, ctx, p0, u0))
    return fits[key][1]


def _fit_line_once(sample: "_Rays", ctx, p0, u0):
    coarse = ctx["coarse"]
    if coarse is not None:
        p0, u0 = _refine_line(coarse, p0, u0)
        rc = _line_signed(coarse, p0, u0)
        if np.sqrt(np.mean(rc * rc)) > _SAMPLE_MARGIN * ctx["tol_n"]:
            return p0, u0
    return _refine_line(sample, p0, u0)


def _pencil(V):
    """The pencil spanned by the two smallest singular vectors: lines ``X = [X1 X2] w``
    touching every ray, and the binary quadratic form ``w^T Q w`` (``Q_ij = X_i^T OMEGA X_j``)
    whose roots are the pencil's lines. Returns (X (6, 2), eigenvalues of Q, eigenvectors)."""
    X = plucker.OMEGA @ V[:, :2]
    q, E = _eigh(X.T @ plucker.OMEGA @ X)
    return X, q, E


def _pencil_type(q, thresh):
    """What the quadric's restriction to the pencil is, from Q's eigenvalues."""
    small = np.abs(q) <= thresh
    if small.all():
        return "pencil_of_lines"
    if small.any():
        return "parabolic"
    return "hyperbolic" if q[0] * q[1] < 0 else "elliptic"


def _pencil_roots(X, q, E):
    """The two real lines (6-vectors) of a hyperbolic pencil, or None."""
    if not q[0] < 0 < q[1]:
        return None
    w1 = np.sqrt(q[1]) * E[:, 0] + np.sqrt(-q[0]) * E[:, 1]
    w2 = np.sqrt(q[1]) * E[:, 0] - np.sqrt(-q[0]) * E[:, 1]
    return X @ w1, X @ w2


def _plucker_line(p, u):
    return np.concatenate([u, _cross(u, p)])[None]


# -- candidates --------------------------------------------------------------------------------

@dataclass
class _Candidate:
    """One candidate class, fitted.

    ``primitives`` are in the input frame; ``residual(rays)`` gives, for rays of the
    normalised frame, the per-ray residuals ``[(label, values (K,), kind)]``, kind "length"
    (normalised units) or "angle" (radians); ``reason`` says why the class could not be
    fitted at all; ``separation`` is, for two-primitive classes, how far apart the primitives
    are (file units): they must be distinguishable at the tolerance.
    """

    name: str
    primitives: dict = field(default_factory=dict)
    residual: object = None
    reason: str | None = None
    separation: float | None = None
    #: For classes with finite lines: the lines [(p, u)] and ``rebuild(lines)``, the same
    #: candidate with other lines (used to polish them on all rays).
    lines: list | None = None
    rebuild: object = None


def _fail(name, reason):
    return _Candidate(name, reason=reason)


def _fit_central(fr, sample, ctx):
    p = _central_point(fr.M, fr.n)
    if p is None:
        return _fail("central", "the rays are parallel: the centre is at infinity")
    return _Candidate("central", {"center": fr.point(p)},
                      lambda r: [("center", _point_distance(r, p), "length")])


def _fit_central_infinite(fr, sample, ctx):
    u = _along(_direction_axes(fr.M)[0], fr.a_sum)
    return _Candidate("central_infinite", {"direction": u},
                      lambda r: [("direction", _angle_to_direction(r, u), "angle")])


def _fit_axial_infinite(fr, sample, ctx):
    n = _sign_fixed(_direction_axes(fr.M)[1])
    return _Candidate("axial_infinite", {"plane_normal": n},
                      lambda r: [("plane_normal", _angle_to_plane(r, n), "angle")])


def _fit_axial(fr, sample, ctx):
    # Starting lines: the smallest singular vector (a 1-D null space), and the lines of the
    # pencil of the two smallest (a 2-D null space: two slits, or the double line of a
    # parabolic congruence, which the smallest vector alone need not be).
    X, q, E = ctx["pencil"]
    starts = [plucker.OMEGA @ ctx["V"][:, 0], X @ E[:, np.argmin(np.abs(q))]]
    starts += list(_pencil_roots(X, q, E) or ())
    lines = [line for line in map(_as_line, starts) if line is not None]
    if not lines:
        return _fail("axial", "the line touching the rays best is at infinity "
                              "(see axial_infinite)")
    probe = ctx["coarse"] or sample
    line = min(lines, key=lambda pu: float(np.mean(_line_signed(probe, *pu) ** 2)))
    return _axial_candidate(fr, [_fit_line(sample, ctx, *line)])


def _axial_candidate(fr, lines):
    (p, u), = lines
    return _Candidate("axial", {"axis": fr.line(p, u)},
                      lambda r: [("axis", _line_signed(r, p, u), "length")],
                      lines=lines, rebuild=lambda new: _axial_candidate(fr, new))


def _fit_x_slit(fr, sample, ctx):
    roots = _pencil_roots(*ctx["pencil"])
    if roots is None:
        return _fail("x_slit", f"the pencil of the two smallest singular vectors has no two "
                               f"real lines ({ctx['pencil_type']})")
    lines = [_as_line(X) for X in roots]
    if any(line is None for line in lines):
        return _fail("x_slit", "one slit is at infinity (see x_slit_infinite)")
    return _x_slit_candidate(fr, [_fit_line(sample, ctx, *line) for line in lines])


def _x_slit_candidate(fr, lines):
    (p1, u1), (p2, u2) = lines
    # Skew slits: apart (intersecting slits are central_plus_1d) and not parallel (parallel
    # ones meet at infinity); the lesser of their distance and their sine x extent.
    sep = min(plucker.distance(_plucker_line(p1, u1), _plucker_line(p2, u2))[0],
              np.linalg.norm(_cross(u1, u2)))
    return _Candidate("x_slit", {"slits": [fr.line(p1, u1), fr.line(p2, u2)]},
                      lambda r: [("slit1", _line_signed(r, p1, u1), "length"),
                                 ("slit2", _line_signed(r, p2, u2), "length")],
                      separation=fr.s * float(sep), lines=lines,
                      rebuild=lambda new: _x_slit_candidate(fr, new))


def _fit_x_slit_infinite(fr, sample, ctx):
    n = _sign_fixed(_direction_axes(fr.M)[1])
    roots = _pencil_roots(*ctx["pencil"])
    if roots is None:
        return _fail("x_slit_infinite", f"the pencil of the two smallest singular vectors has "
                                        f"no two real lines ({ctx['pencil_type']})")
    finite = max(roots, key=lambda X: np.linalg.norm(X[:3]) / np.linalg.norm(X))
    line = _as_line(finite)
    if line is None:
        return _fail("x_slit_infinite", "both slits are at infinity")
    return _x_slit_infinite_candidate(fr, [_fit_line(sample, ctx, *line)], n)


def _x_slit_infinite_candidate(fr, lines, n):
    (p, u), = lines
    return _Candidate("x_slit_infinite", {"slits": [fr.line(p, u), {"plane_normal": n}]},
                      lambda r: [("slit", _line_signed(r, p, u), "length"),
                                 ("slit_at_infinity", _angle_to_plane(r, n), "angle")],
                      separation=fr.s * float(abs(u @ n)), lines=lines,
                      rebuild=lambda new: _x_slit_infinite_candidate(fr, new, n))


def _polish_lines(fr: _Frame, lines):
    """One Gauss-Newton step on all rays for each line (p, u) (normalised frame), from a fit
    on the subsample: the normal equations of the signed distances, with the analytic
    Jacobian in the chart of :func:`_refine_line`, accumulated over chunks in one pass."""
    frames = [(p, u, *_line_chart(u)) for p, u in lines]
    JTJ = np.zeros((len(lines), 4, 4))
    JTr = np.zeros((len(lines), 4))
    for r in fr.chunks():
        for k, (p, u, e1, e2) in enumerate(frames):
            _, res, J = _line_rows(r.a, r.b, p, u, e1, e2)
            JTJ[k] += J.T @ J
            JTr[k] += J.T @ res
    out = []
    for k, (p, u, e1, e2) in enumerate(frames):
        try:
            x, y, al, be = -np.linalg.solve(JTJ[k], JTr[k])
        except np.linalg.LinAlgError:
            out.append((p, u))
            continue
        u_new = _unit(u + al * e1 + be * e2)
        p_new = p + x * e1 + y * e2
        out.append((p_new - (p_new @ u_new) * u_new, u_new))
    return out


def _fit_single_ray(fr, sample, ctx):
    line = _as_line(ctx["V"][:, -1])
    if line is None:
        return _fail("single_ray", "the dominant line is at infinity")
    p, u = line
    u = _along(u, fr.a_sum)
    return _Candidate("single_ray", {"ray": fr.line(p, u)},
                      lambda r: [("ray", _line_distance_both_ends(r, p, u, ctx["lever_n"]),
                                  "length")])


def _fit_central_1d(fr, sample, ctx):
    u, n = _direction_axes(fr.M)
    n, u = _sign_fixed(n), _along(u, fr.a_sum)
    p = _central_point(fr.M, fr.n)
    # Centre at infinity (parallel rays in one plane): the direction u, and the plane along
    # u that the feet of the rays scatter least from.
    mean = fr.feet_sum / fr.n
    B = _eigh(np.eye(3) - np.outer(u, u))[1][:, 1:]     # orthonormal basis of u's normal plane
    scatter = B.T @ (fr.feet_scatter - fr.n * np.outer(mean, mean)) @ B
    n_inf = _sign_fixed(B @ _eigh(scatter)[1][:, 0])
    delta = float(n_inf @ mean)
    at_inf = _Candidate("central_1d", {"direction": u, "plane": fr.plane(n_inf, delta)},
                        lambda r: [("direction", _angle_to_direction(r, u), "angle"),
                                   ("plane", _plane_distance(r, n_inf, delta, 0.0), "length")])
    if p is None:
        return at_inf
    finite = _Candidate("central_1d", {"center": fr.point(p), "plane": fr.plane(n, n @ p)},
                        lambda r: [("center", _point_distance(r, p), "length"),
                                   ("plane", _angle_to_plane(r, n), "angle")])
    return min((finite, at_inf), key=lambda cand: _summary(
        _accumulate(cand, [sample]), sample.n, fr.s, ctx["lever_n"])["rms_equiv"])


def _fit_non_central_1d(fr, sample, ctx):
    mean = fr.feet_sum / fr.n
    S = fr.feet_scatter - fr.n * np.outer(mean, mean) + fr.M[:3, :3]
    n = _sign_fixed(_eigh(S)[1][:, 0])
    delta = float(n @ mean)
    return _Candidate("non_central_1d", {"plane": fr.plane(n, delta)},
                      lambda r: [("plane", _plane_distance(r, n, delta, ctx["lever_n"]),
                                  "length")])


def _fit_central_plus_1d(fr, sample, ctx):
    """Rays through a point P or in a plane through it: the pencil of lines through P in the
    plane touches them all (section 3, Table 1's two coplanar lines). P may be at infinity
    (rays parallel to u, or in a plane along u)."""
    X, _, _ = ctx["pencil"]
    lever = ctx["lever_n"]
    _, sa, Vt = np.linalg.svd(X[:3, :])
    if not sa[0] > 0:
        return _fail("central_plus_1d", "the pencil is at infinity")
    if sa[1] < 1e-6 * sa[0]:
        return _central_plus_1d_at_infinity(fr, sample, X @ Vt[0], X @ Vt[1], lever)
    lines = [_as_line(X @ Vt[0]), _as_line(X @ Vt[1])]
    if any(line is None for line in lines):
        return _fail("central_plus_1d", "a line of the pencil is at infinity")
    (p1, u1), (p2, u2) = lines
    c1, c2 = plucker.closest_points(_plucker_line(p1, u1), _plucker_line(p2, u2))
    P, n = (c1[0] + c2[0]) / 2, _unit(_cross(u1, u2))
    # Alternate: the rays nearer the point refit it, the others the plane through it.
    for _ in range(5):
        through = _point_distance(sample, P) <= _plane_distance(sample, n, n @ P, lever)
        if through.sum() >= 2:
            sub = sample.subset(through)
            P_new = _central_point(sub.moments(), sub.n)
            P = P if P_new is None else P_new
        if (~through).sum() >= 2:
            n = _plane_through(sample.subset(~through), P)
    n = _sign_fixed(n)
    return _Candidate("central_plus_1d", {"center": fr.point(P), "plane": fr.plane(n, n @ P)},
                      lambda r: [("center_or_plane", np.minimum(
                          _point_distance(r, P), _plane_distance(r, n, n @ P, lever)),
                          "length")])


def _central_plus_1d_at_infinity(fr, sample, X_finite, X_infinite, lever):
    """central_plus_1d whose point is at infinity: rays parallel to u, or in a plane along
    u. The pencil holds parallel lines of that plane and its line at infinity ``(0, n)``."""
    line = _as_line(X_finite)
    if line is None:
        return _fail("central_plus_1d", "the pencil has no finite line")
    p, u = line
    n = X_infinite[3:] - (X_infinite[3:] @ u) * u
    if not np.linalg.norm(n) > 0:
        return _fail("central_plus_1d", "the pencil's plane is undetermined")
    n = _unit(n)
    delta = float(n @ p)
    # Alternate: the rays nearer parallel refit u, the others the plane along u.
    for _ in range(5):
        parallel = (lever * _angle_to_direction(sample, u)
                    <= _plane_distance(sample, n, delta, lever))
        if parallel.sum() >= 1:
            sub = sample.subset(parallel)
            u = _along(_direction_axes(sub.moments())[0], sub.a.sum(axis=0))
        if (~parallel).sum() >= 2:
            sub = sample.subset(~parallel)
            B = _eigh(np.eye(3) - np.outer(u, u))[1][:, 1:]   # basis of u's normal plane
            q = sub.feet - sub.feet.mean(axis=0)
            S = B.T @ (q.T @ q + lever**2 * sub.a.T @ sub.a) @ B
            n = B @ _eigh(S)[1][:, 0]
            delta = float(n @ sub.feet.mean(axis=0))
    if _sign_fixed(n) @ n < 0:
        n, delta = -n, -delta
    return _Candidate("central_plus_1d", {"direction": u, "plane": fr.plane(n, delta)},
                      lambda r: [("direction_or_plane", np.minimum(
                          lever * _angle_to_direction(r, u),
                          _plane_distance(r, n, delta, lever)), "length")])


def _fit_non_central(fr, sample, ctx):
    return _Candidate("non_central", {}, lambda r: [])


def _fit_linear_complex(fr, sample, ctx):
    C_n = plucker.OMEGA @ ctx["V"][:, 0]
    na = np.linalg.norm(C_n[:3])
    if not na > 1e-8:
        return _fail(LINEAR_COMPLEX, "the complex has c_a = 0 (see axial_infinite)")
    # Back to the input frame: a complex maps like a line (its b scales with lengths).
    C = plucker.transform(np.concatenate([C_n[:3], fr.s * C_n[3:]]), np.eye(3), fr.c)
    return _Candidate(LINEAR_COMPLEX, {"complex": C / np.linalg.norm(C)},
                      lambda r: [("complex", (r.a @ C_n[3:] + r.b @ C_n[:3]) / na, "length")])


_FITTERS = {
    "single_ray": _fit_single_ray, "central_1d": _fit_central_1d, "central": _fit_central,
    "central_infinite": _fit_central_infinite, "non_central_1d": _fit_non_central_1d,
    "central_plus_1d": _fit_central_plus_1d, "x_slit": _fit_x_slit,
    "x_slit_infinite": _fit_x_slit_infinite, "axial": _fit_axial,
    "axial_infinite": _fit_axial_infinite, "non_central": _fit_non_central,
    LINEAR_COMPLEX: _fit_linear_complex,
}


# -- residuals over all rays -------------------------------------------------------------------

def _accumulate(cand: _Candidate, chunks, acc=None):
    """Add the candidate's residuals over ``chunks`` to ``acc``: label -> [sum of squares,
    max, kind]."""
    acc = {} if acc is None else acc
    for r in chunks:
        for label, v, kind in cand.residual(r):
            v = np.abs(v)
            entry = acc.setdefault(label, [0.0, 0.0, kind])
            # einsum, not v @ v: a BLAS dot is threaded, and far slower on small chunks.
            entry[0] += float(np.einsum("i,i->", v, v))
            entry[1] = max(entry[1], float(v.max()))
    return acc


def _summary(acc: dict, n: int, s: float, lever_n: float) -> dict:
    """rms and max per part (primitive) and overall, in file units or radians.

    The overall rms is the worst part's (every primitive must touch the rays within the
    tolerance, not only on average); ``rms_equiv`` (file units, angles x lever) is what the
    tolerance is compared with."""
    parts, sq, mx = {}, [], 0.0
    for label, (ss, vmax, kind) in acc.items():
        scale = s if kind == "length" else 1.0
        rms = float(np.sqrt(ss / n))
        parts[label] = {"rms": rms * scale, "max": vmax * scale,
                        "units": _UNITS_LENGTH if kind == "length" else _UNITS_ANGLE}
        lever = s if kind == "length" else s * lever_n
        sq.append((rms * lever) ** 2)
        mx = max(mx, vmax * lever)
    kinds = {entry[2] for entry in acc.values()}
    rms_equiv = float(np.sqrt(max(sq))) if sq else 0.0
    if kinds == {"angle"}:
        out = {"rms": rms_equiv / (s * lever_n), "max": mx / (s * lever_n),
               "units": _UNITS_ANGLE}
    else:
        out = {"rms": rms_equiv, "max": mx,
               "units": _UNITS_LENGTH if kinds <= {"length"} else _UNITS_MIXED}
    if len(parts) > 1:
        out["parts"] = parts
    out["rms_equiv"] = rms_equiv
    return out


def _class_fit(cand: _Candidate) -> ClassFit:
    """The canonical-frame ClassFit of a fitted model-class candidate."""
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


def _context(fr: _Frame, seed: int, tol_n: float = np.inf, lever_n: float = 1.0):
    """What several fitters share (the moment matrix's eigenvectors, its pencil, the
    tolerance and the lever in normalised units) and the seeded subsamples for the iterative
    fits."""
    w, V = _eigh(fr.M)
    rng = np.random.default_rng(seed)
    if fr.n > FIT_SAMPLE:
        sample = fr.rays(np.sort(rng.choice(fr.n, FIT_SAMPLE, replace=False)))
    else:
        sample = fr.rays()
    coarse = None
    if sample.n > 2 * _COARSE_SAMPLE and np.isfinite(tol_n):
        coarse = sample.subset(np.sort(rng.choice(sample.n, _COARSE_SAMPLE, replace=False)))
    return {"w": w, "V": V, "pencil": _pencil(V), "tol_n": tol_n, "lever_n": lever_n,
            "coarse": coarse}, sample


def _singular_values(V, chunks, n):
    """Singular values of the N x 6 system ``L_i^T OMEGA X = 0`` over sqrt(N), descending,
    measured on the data along the moment matrix's eigenvectors V: the square roots of its
    eigenvalues cannot resolve below ~1e-8 of the largest (squaring loses half the digits)."""
    ss = np.zeros(6)
    for r in chunks:
        ss += _sv_squares(r, V)
    return np.sort(np.sqrt(ss / n))[::-1]


def _sv_squares(r: _Rays, V):
    """``sum_i (L_i . V[:, k])^2`` for each column k (matrix-vector products: unthreaded)."""
    out = np.empty(V.shape[1])
    for k in range(V.shape[1]):
        y = r.a @ V[:3, k] + r.b @ V[3:, k]
        out[k] = np.einsum("i,i->", y, y)
    return out


def fit_class(rays, name: str, seed: int = 0) -> ClassFit:
    """Fit one class of :data:`MODEL_CLASSES` (or :data:`LINEAR_COMPLEX`) to a ray set by
    least squares on the distance of the rays to its primitive.

    Parameters
    ----------
    rays : RaySet
        N >= 2 rays in the view frame (file units).
    name : str
        The class to fit.
    seed : int
        Seed of the subsample used by the iterative fits when N > :data:`FIT_SAMPLE`.

    Returns
    -------
    ClassFit
        The canonical-frame fit (built by :func:`central`, :func:`axial`, ...) with
        ``residuals = {"rms", "max", "units"}`` over all rays: the distance of the rays to the
        primitive in file units, or for a primitive at infinity the angle in radians (see
        :func:`classify`); ``"parts"`` breaks two-primitive classes down.

    Raises
    ------
    InputError
        Unknown name, a degenerate row of Table 1 (no essential matrix), too few or bad rays.
    DegenerateError
        The class cannot be fitted to these rays at all (e.g. an x_slit on rays whose pencil
        has no real lines), with the evidence.
    """
    if name not in MODEL_CLASSES and name != LINEAR_COMPLEX:
        if name in DEGENERATE_CLASSES:
            raise InputError(f"{name} is a degenerate class of Table 1, with no essential "
                             f"matrix; classify fits it")
        raise InputError(f"unknown class {name!r}; expected one of "
                         f"{', '.join(MODEL_CLASSES + (LINEAR_COMPLEX,))}")
    fr = _frame(rays)
    ctx, sample = _context(fr, seed)
    ctx["pencil_type"] = _pencil_type(ctx["pencil"][1], 1e-12)
    cand = _FITTERS[name](fr, sample, ctx)

    def evidence():
        return {"n_rays": fr.n, "extent": fr.s,
                "singular_values": _singular_values(ctx["V"], fr.chunks(), fr.n).tolist()}

    if cand.reason is not None:
        raise DegenerateError(f"cannot fit {name}: {cand.reason}", evidence=evidence())
    summary = _summary(_accumulate(cand, fr.chunks()), fr.n, fr.s, 1.0)
    if sample.n < fr.n and cand.lines is not None and summary["rms_equiv"] > 1e-13 * fr.s:
        cand, summary = _polished(fr, cand, summary, 1.0)
    try:
        fit = _class_fit(cand)
    except InputError as e:
        raise DegenerateError(f"cannot fit {name}: {e}", evidence=evidence()) from None
    return fit.with_residuals(**{k: v for k, v in summary.items() if k != "rms_equiv"})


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
        The tolerance that decided (file units; angles are compared as angle x lever).
    tol_default : bool
        Whether ``tol`` is the default ``1e-9 x extent`` (+ rounding of the coordinates).
    lever : float
        Angles count as angle x lever (file units): the angle tolerance is ``tol / lever``.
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
    lever: float = 1.0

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
            "tol": self.tol, "tol_default": self.tol_default,
            "tol_angle": self.tol / self.lever, "lever": self.lever, "extent": self.extent,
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
                out["pencil"]["note"] = ("a parabolic linear congruence: every ray meets "
                                         "the pencil's one (double) line, the axis, but the "
                                         "rays span only 4 dimensions of line space, so "
                                         "an axial estimate may be degenerate on them")
        return out


def degenerate_error(classification: "Classification", view: int, where: str = "",
                     rel_tol: float | None = None) -> DegenerateError:
    """The error for rays that ``classify`` put in a degenerate row of Table 1 (no essential
    matrix, no pose from them alone), with the classification's evidence.

    Parameters
    ----------
    classification : Classification
        A result whose ``fit`` is None (its class is one of :data:`DEGENERATE_CLASSES`).
    view : int
        Which view's rays (1 or 2), named in the message.
    where : str
        The correspondence set's name (file, dataset), named first in the message.
    rel_tol : float, optional
        The tolerance relative to the rays' extent at which they were classified, when it
        was chosen by the caller (estimate's noise ladder) rather than given by the user.

    Returns
    -------
    DegenerateError
        ``evidence``: ``view``, ``class``, ``tol`` (file units), ``tol_relative``,
        ``null_dim``, ``singular_values``.
    """
    c = classification
    prefix = f"{where}: " if where else ""
    within = f" within {rel_tol:g} of their extent" if rel_tol is not None else ""
    hint = " (force --model or --tol to estimate anyway)" if rel_tol is not None else ""
    return DegenerateError(
        f"{prefix}the rays of view {view} are of the degenerate class {c.name} (Table 1)"
        f"{within}: no essential matrix, no pose from them alone{hint}",
        evidence={"view": view, "class": c.name, "tol": c.tol,
                  "tol_relative": c.tol / c.extent if c.extent > 0 else None,
                  "null_dim": c.null_dim, "singular_values": c.singular_values.tolist()})


def extent(rays) -> float:
    """A ray set's extent (file units): the RMS distance of the rays from the centroid of
    their origins (at least the origins' RMS spread), the length tolerances are relative to."""
    return _frame(rays).s


def default_tol(rays) -> float:
    """The default tolerance of :func:`classify` for a ray set (file units)."""
    return _default_tol(_frame(rays))


def _default_tol(fr: _Frame) -> float:
    # 1e-9 of the extent, plus the rounding of coordinates far from the origin.
    return DEFAULT_REL_TOL * fr.s + 64 * np.finfo(float).eps * float(np.linalg.norm(fr.c))


#: Two primitives (slits) closer than this many tolerances cannot be told apart by rays
#: that touch each within the tolerance: such an x_slit is taken for the axial class.
_SEPARATION_MARGIN = 10.0
#: The default lever (see :func:`classify`) is at least this many tolerances: the angle
#: tolerance is at most 1 / _LEVER_MIN rad, the relative tolerance of the loosest rung of
#: estimate's noise ladder (1e-2), so that up to it lengths and angles are judged alike.
_LEVER_MIN = 100.0


def classify(rays, tol: float | None = None, seed: int = 0, full_residuals: bool = False,
             tol_angle: float | None = None) -> Classification:
    """The most constrained camera class (section 3, Table 1) that fits a ray set.

    Every candidate of :data:`CANDIDATES` is fitted by least squares on the distance of the
    rays to its primitive (closed forms for points, planes and directions; lines refined with
    ``scipy.optimize.least_squares`` from the null space of the moment matrix of the system
    ``L_i^T OMEGA X = 0``); the class chosen is the most constrained one (smallest span in
    line space) that N rays can test and whose RMS residual over all rays is at most ``tol``
    for each of its primitives (two slits must moreover be skew by more than 10 tol); ties go
    to the smaller residual. Non-central rays are checked for a linear complex.

    For N > :data:`FIT_SAMPLE`, lines are fitted on a seeded subsample and the chosen class's
    lines get one Gauss-Newton step on all rays; candidates more general than the chosen
    class are then only reported (fitted on a small subsample, residuals on the subsample,
    marked ``"n_rays"``), unless ``full_residuals``.

    Parameters
    ----------
    rays : RaySet
        N >= 2 rays in the view frame, file units.
    tol : float, optional
        Largest RMS distance (file units) from the rays to an accepted primitive. Default:
        ``1e-9 x extent + 64 eps |centroid|``, for noise-free calibrations, where extent is
        the RMS distance of the rays from the centroid of their origins. Give the noise level
        (or a little above it) for measured rays.
    tol_angle : float, optional
        Largest RMS angle (radians) for the angular residuals (primitives at infinity, ray
        directions of the 1-D classes). Angles count as angle x lever with
        ``lever = tol / tol_angle``; default lever ``max(extent, 100 tol)``, so that up to a
        tolerance of 1e-2 x extent lengths and angles are held to the same relative
        tolerance (``tol / extent`` radians), and angles never to more than 1e-2 rad.
    seed : int
        Seed of the subsample (:data:`FIT_SAMPLE` rays) used by the iterative fits.
    full_residuals : bool
        For N > FIT_SAMPLE, every candidate's residuals are computed on all rays only if it
        could decide (within 10 x tol on the subsample); the others keep their subsample
        residuals, marked ``"n_rays"``. True computes all of them on all rays (slower).

    Returns
    -------
    Classification

    Raises
    ------
    InputError
        Fewer than 2 rays, a NaN or infinite coordinate, a zero direction, a bad tolerance.
    """
    if tol is not None:
        tol = float(tol)
        if not (np.isfinite(tol) and tol >= 0):
            raise InputError(f"tolerance must be a finite number >= 0, got {tol}")
    fr = _frame(rays)
    tol_default = tol is None
    if tol is None:
        tol = _default_tol(fr)
    if tol_angle is not None:
        tol_angle = float(tol_angle)
        if not (np.isfinite(tol_angle) and tol_angle > 0):
            raise InputError(f"angle tolerance must be a finite number > 0, got {tol_angle}")
    # Angles count as angle x lever: the length at which tol_angle matches tol. By default
    # the extent, but at least _LEVER_MIN tol, so that rays that all pass within tol of one
    # point (a central camera whose origins are its centre, plus noise) do not make every
    # angle negligible. The lever must not outgrow the extent at the tolerances noisy rays
    # are classified at (estimate's ladder: up to 1e-2 x extent): there, angle x lever would
    # grow with the tolerance itself, capping the angle tolerance below the relative one and
    # refusing every class with a primitive at infinity (x_slit_infinite, axial_infinite) or
    # a plane (the 1-D rows) to rays whose angular noise is 1e-3 rad.
    lever = tol / tol_angle if tol_angle is not None else max(fr.s, _LEVER_MIN * tol)
    if not lever > 0:
        lever = fr.s
    ctx, sample = _context(fr, seed, tol / fr.s, lever / fr.s)
    q = ctx["pencil"][1]
    ctx["pencil_type"] = _pencil_type(q, max(tol / fr.s, 1e-12))
    counts = {**CANDIDATES, LINEAR_COMPLEX: (7, *_COMPLEX_COUNTS[1:])}
    tested = {name: not params or fr.n * per_ray > params
              for name, (_, per_ray, params) in counts.items()}
    level_of = {name: lv for name, (lv, _, _) in counts.items()}
    lever_n = lever / fr.s
    # Once a level has decided, the less constrained candidates are only reported: fitted on
    # the coarse subsample, their residuals on the subsample (marked with its size).
    quick_ctx, quick_fit = {**ctx, "coarse": None}, ctx["coarse"] or sample

    # Level by level, most constrained first: fit, take the residuals on the subsample, then
    # on all rays for the candidates that could decide (within _SAMPLE_MARGIN x tol on the
    # subsample; the others are far outside tol), until a level accepts on all rays.
    cands, summaries, n_of = {}, {}, {}
    sv, chosen = None, None

    def accepted(name):
        c = cands[name]
        return (c.reason is None and tested[name] and n_of[name] == fr.n
                and summaries[name]["rms_equiv"] <= tol
                and (c.separation is None or c.separation > _SEPARATION_MARGIN * tol))

    for level in sorted(set(level_of.values())):
        names = [n for n in counts if level_of[n] == level]
        quick = chosen is not None and not full_residuals and not (
            chosen == "non_central" and LINEAR_COMPLEX in names)
        for n in names:
            cands[n] = (_FITTERS[n](fr, quick_fit, quick_ctx) if quick
                        else _FITTERS[n](fr, sample, ctx))
            if cands[n].reason is None:
                summaries[n] = _summary(_accumulate(cands[n], [sample]), sample.n, fr.s,
                                        lever_n)
                n_of[n] = sample.n
        if quick:
            continue
        todo = [n for n in names if cands[n].reason is None and n_of[n] < fr.n and (
            full_residuals or summaries[n]["rms_equiv"] <= _SAMPLE_MARGIN * tol)]
        if todo or sv is None:
            acc = {n: {} for n in todo}
            ss = np.zeros(6)
            for r in fr.chunks():
                for n in todo:
                    _accumulate(cands[n], [r], acc[n])
                if sv is None:
                    ss += _sv_squares(r, ctx["V"])
            if sv is None:
                sv = np.sort(np.sqrt(ss / fr.n))[::-1]
            for n in todo:
                summaries[n], n_of[n] = _summary(acc[n], fr.n, fr.s, lever_n), fr.n
        ok = [n for n in names if n in CANDIDATES and accepted(n)]
        if ok and chosen is None:
            chosen = min(ok, key=lambda n: summaries[n]["rms_equiv"])
    if (sample.n < fr.n and cands[chosen].lines is not None
            and summaries[chosen]["rms_equiv"] > 1e-13 * fr.s):
        # The chosen class's lines were fitted on the subsample: one more step on all rays
        # (unless they already touch every ray to rounding).
        cands[chosen], summaries[chosen] = _polished(fr, cands[chosen], summaries[chosen],
                                                     lever_n)
    null_dim = int(np.sum(sv <= tol / fr.s))
    lc = chosen == "non_central" and accepted(LINEAR_COMPLEX)
    for name, c in cands.items():
        if c.reason is not None:
            summaries[name] = {"fitted": False, "reason": c.reason}
        elif n_of[name] < fr.n:
            summaries[name] = {**summaries[name], "n_rays": n_of[name]}

    fits, residuals = {}, {}
    for name, c in cands.items():
        sm = {k: v for k, v in summaries[name].items() if k != "rms_equiv"}
        if c.separation is not None:
            sm["separation"] = c.separation
        sm["tested"] = tested[name]
        residuals[name] = sm
        fits[name] = _fit_or_dict(c, sm)
    key = LINEAR_COMPLEX if lc else chosen
    fit = fits[key] if isinstance(fits[key], ClassFit) else None
    return Classification(
        name=chosen, fit=fit, fits=fits, primitives=cands[key].primitives,
        singular_values=sv, null_dim=null_dim, linear_complex=bool(lc), tol=tol,
        tol_default=tol_default, extent=fr.s, n_rays=fr.n,
        pencil=ctx["pencil_type"] if null_dim == 2 else None,
        pencil_form=q if null_dim == 2 else None,
        untested=[n for n, t in tested.items() if not t], residuals=residuals, lever=lever)


def _polished(fr: _Frame, cand: _Candidate, summary: dict, lever_n: float):
    """The candidate with its lines polished on all rays (:func:`_polish_lines`) and its
    summary over all rays, or the given ones if polishing does not lower the residual."""
    new = cand.rebuild(_polish_lines(fr, cand.lines))
    new_summary = _summary(_accumulate(new, fr.chunks()), fr.n, fr.s, lever_n)
    if new_summary["rms_equiv"] <= summary["rms_equiv"]:
        return new, new_summary
    return cand, summary


def _fit_or_dict(cand: _Candidate, summary: dict):
    """A ClassFit with residuals for a fitted model class, else a plain dict."""
    if cand.reason is None and (cand.name in MODEL_CLASSES or cand.name == LINEAR_COMPLEX):
        try:
            res = {k: v for k, v in summary.items() if k in ("rms", "max", "units", "parts")}
            return _class_fit(cand).with_residuals(**res)
        except InputError as e:
            summary = {**summary, "canonical_frame_error": str(e)}
    return {"primitives": cand.primitives, "residuals": summary}
