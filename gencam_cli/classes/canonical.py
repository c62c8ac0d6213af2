"""The camera classes of Table 3 as subspaces of line space, each with its canonical frame
and basis (paper, section 4).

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

from .. import plucker, rotations
from ..errors import InputError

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

        if name == "non_central" and obj.get("linear_complex"):
            return from_primitive(LINEAR_COMPLEX, vec)
        return from_primitive(name, vec)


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


def _closest_to_origin(p, u) -> np.ndarray:
    """The point of the line through p (3,) with unit direction u (3,) closest to the origin
    of p's frame."""
    return p - (p @ u) * u


def _rotation_to_z(u: np.ndarray) -> np.ndarray:
    """The smallest rotation taking the unit vector u onto +Z."""
    return rotations.aligning(u, np.array([0.0, 0.0, 1.0]))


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
    p = _closest_to_origin(np.asarray(point, dtype=float), u)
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
    R = rotations.aligning(n, np.array([1.0, 0.0, 0.0]))
    return _fit("axial_infinite", {"plane_normal": n}, R, np.zeros(3), {},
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
    Rz = rotations.about_z(np.pi / 2 - np.arctan2(perp[1], perp[0]))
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
    Rz = rotations.about_z(phi)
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
    # The same subspace written a3 = V a2, well conditioned near T = 90 deg.
    V = float(-cos_t / sin_t)
    return _fit("x_slit_infinite", prims, R, t, {"theta": theta, "V": V, "form": "a3=V*a2"},
                [_E[0], _E[1] + V * _E[2], _E[3], _E[4]], (0, 1, 3, 4))


def non_central() -> ClassFit:
    """No constraint: the canonical frame is the view frame and the basis is the identity."""
    return _fit("non_central", {}, np.eye(3), np.zeros(3), {}, list(_E), tuple(range(6)))


def from_primitive(name: str, get) -> ClassFit:
    """The ClassFit of a class of :data:`MODEL_CLASSES` or :data:`LINEAR_COMPLEX` from its
    primitive in the view frame, through its canonical constructor.

    Parameters
    ----------
    name : str
        The class.
    get : callable
        ``get(*keys)`` is the vector, shape (3,) or (6,), at that path of the primitive, the
        keys of :attr:`ClassFit.primitives`: ``get("axis", "point")``,
        ``get("slits", 1, "plane_normal")``. :meth:`ClassFit.from_json` passes one that
        checks a JSON object; a fitted candidate one that reads its primitives.
    """
    if name == "central":
        return central(get("center"))
    if name == "central_infinite":
        return central_infinite(get("direction"))
    if name == "axial":
        return axial(get("axis", "point"), get("axis", "direction"))
    if name == "axial_infinite":
        return axial_infinite(get("plane_normal"))
    if name == "x_slit":
        return x_slit((get("slits", 0, "point"), get("slits", 0, "direction")),
                      (get("slits", 1, "point"), get("slits", 1, "direction")))
    if name == "x_slit_infinite":
        return x_slit_infinite((get("slits", 0, "point"), get("slits", 0, "direction")),
                               get("slits", 1, "plane_normal"))
    if name == LINEAR_COMPLEX:
        return linear_complex(get("complex"))
    if name == "non_central":
        return non_central()
    raise ValueError(f"{name} has no canonical frame")
