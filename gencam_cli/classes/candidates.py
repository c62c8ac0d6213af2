"""One candidate a class of Table 1 (section 3): its fit to the rays and its residuals.

Each fitter takes the normalised frame of all rays (:class:`.frame._Frame`), the subsample
the iterative fits use and the shared context (:func:`_context`), and returns a
:class:`_Candidate`: the primitive in the input frame and a function of the per-ray residuals
(normalised units or radians), or why the class cannot be fitted. :func:`_accumulate` and
:func:`_summary` turn residuals over chunks of rays into rms and max in file units or radians.
"""

from __future__ import annotations

import dataclasses
import functools
import operator
import weakref
from dataclasses import dataclass, field

import numpy as np

from .. import plucker
from .canonical import LINEAR_COMPLEX, ClassFit, from_primitive, _unit
from .frame import _eigh, _Frame, _Rays
from .primitives import (_COARSE_SAMPLE, _along, _angle_to_direction, _angle_to_plane,
                         _as_line, _central_point, _Context, _direction_axes, _fit_line,
                         _line_distance_both_ends, _line_floor, _line_signed,
                         _normal_plane_basis, _pencil, _pencil_roots, _pencil_type,
                         _plane_distance, _plane_through, _point_distance, _sign_fixed)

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


_UNITS_LENGTH = "file units"
_UNITS_ANGLE = "radians"
_UNITS_MIXED = "file units (angles x lever)"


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
    #: Residual sums already taken (:func:`_accumulate`), by the id of the rays they are of
    #: (``"all"``: over all rays of its ray set).
    sums: dict = field(default_factory=dict, repr=False, compare=False)
    #: The candidate with its lines polished on all rays, once made (a memoized candidate
    #: is chosen again at every tolerance).
    polished: "_Candidate | None" = field(default=None, repr=False, compare=False)

    def sample_sums(self, sample: _Rays) -> dict:
        """:func:`_accumulate` over ``sample``, once (a memoized candidate is summarised again
        at every tolerance)."""
        if id(sample) not in self.sums:
            self.sums[id(sample)] = _accumulate(self, [sample])
        return self.sums[id(sample)]

    def class_fit(self) -> ClassFit:
        """The canonical-frame ClassFit of a fitted model-class candidate (ValueError for a
        degenerate row of Table 1, InputError when its primitive has no canonical frame)."""
        return _class_fit(self.name, self.primitives)


def _class_fit(name: str, primitives: dict) -> ClassFit:
    """The canonical-frame ClassFit of class ``name`` with ``primitives`` (input frame, as
    :attr:`_Candidate.primitives`), through :func:`.canonical.from_primitive`."""
    # Copies: a memoized candidate (:func:`_once`) serves every classification of its
    # rays, and what one caller does with its fit must not reach the next.
    return from_primitive(name, lambda *keys: np.array(functools.reduce(
        operator.getitem, keys, primitives), dtype=float))


def _fail(name, reason):
    return _Candidate(name, reason=reason)


def _fit_central(fr, sample, ctx):
    """The point nearest all rays, in closed form from the moments (:func:`_central_point`);
    residual: each ray's distance from it (length)."""
    p = _central_point(fr.M, fr.n)
    if p is None:
        return _fail("central", "the rays are parallel: the centre is at infinity")
    return _Candidate("central", {"center": fr.point(p)},
                      lambda r: [("center", _point_distance(r, p), "length")])


def _fit_central_infinite(fr, sample, ctx):
    """The mean ray direction (largest eigenvector of ``sum a a^T``), pointing the way most
    rays do; residual: each ray's angle to it (radians)."""
    u = _along(_direction_axes(fr.M)[0], fr.a_sum)
    return _Candidate("central_infinite", {"direction": u},
                      lambda r: [("direction", _angle_to_direction(r, u), "angle")])


def _fit_axial_infinite(fr, sample, ctx):
    """The normal of the plane the ray directions are closest to (smallest eigenvector of
    ``sum a a^T``); residual: each ray's angle to that plane (radians)."""
    n = _sign_fixed(_direction_axes(fr.M)[1])
    return _Candidate("axial_infinite", {"plane_normal": n},
                      lambda r: [("plane_normal", _angle_to_plane(r, n), "angle")])


def _fit_axial(fr, sample, ctx):
    """The axis: a line touching every ray, started from the null space of the moment
    matrix and refined on the subsample (:func:`_fit_line`); residual: signed distance
    (length)."""
    probe = ctx.coarse or sample
    line = _memo(ctx, ("axial start", id(probe)), probe, lambda: _axial_start(ctx, probe))
    if line is None:
        return _fail("axial", "the line touching the rays best is at infinity "
                              "(see axial_infinite)")
    return _line_candidate(ctx, fr, [_fit_line(sample, ctx, *line)], _axial_candidate)


def _axial_start(ctx, probe):
    """The starting line (p, u) of the axis, or None when every candidate line is at
    infinity: of the smallest singular vector (a 1-D null space) and the lines of the pencil
    of the two smallest (a 2-D null space: two slits, or the double line of a parabolic
    congruence, which the smallest vector alone need not be), the closest to ``probe``'s
    rays."""
    X, q, E = ctx.pencil
    starts = [plucker.OMEGA @ ctx.V[:, 0], X @ E[:, np.argmin(np.abs(q))]]
    starts += list(_pencil_roots(X, q, E) or ())
    lines = [line for line in map(_as_line, starts) if line is not None]
    if not lines:
        return None
    return min(lines, key=lambda pu: float(np.mean(_line_signed(probe, *pu) ** 2)))


def _memo(ctx, key, rays, make):
    """``make()``, once per ray set (``ctx.fits``) and key, for what depends only on the ray
    set and ``rays`` (a subsample of it, kept with the value so that its id in ``key``
    stays its own): estimate's noise ladder classifies each view at 4 tolerances."""
    if key not in ctx.fits:
        ctx.fits[key] = (rays, make())
    return ctx.fits[key][1]


def _line_candidate(ctx, fr: _Frame, lines: list, make, *args):
    """``make(fr, lines, *args)``, the candidate with these fitted lines [(p, u)] (normalised
    frame), made once per ray set and lines (:func:`_memo`): the same line fits
    (:func:`.primitives._fit_line`) come back at every tolerance, and the candidate keeps
    its residual sums (:meth:`_Candidate.sample_sums`, ``sums["all"]``). It is given ``fr``
    without its kept chunks, which the memo must not hold beyond the classification."""
    key = (make.__name__, *(np.concatenate([p, u]).tobytes() for p, u in lines))
    light = fr if fr.cache is None else dataclasses.replace(fr, cache=None)
    return _memo(ctx, key, None, lambda: make(light, lines, *args))


def _axial_candidate(fr, lines):
    """The axial candidate of the axis ``lines = [(p, u)]`` (normalised frame)."""
    (p, u), = lines
    return _Candidate("axial", {"axis": fr.line(p, u)},
                      lambda r: [("axis", _line_signed(r, p, u), "length")],
                      lines=lines, rebuild=lambda new: _axial_candidate(fr, new))


def _fit_x_slit(fr, sample, ctx):
    """The two slits: the two real lines of the pencil of the two smallest singular vectors
    (:func:`_pencil_roots`), each refined (:func:`_fit_line`); residuals: signed distance to
    each (length)."""
    lines = _memo(ctx, ("x_slit start",), None, lambda: _x_slit_starts(ctx))
    if lines is None:
        return _fail("x_slit", f"the pencil of the two smallest singular vectors has no two "
                               f"real lines ({ctx.pencil_type})")
    if isinstance(lines, str):
        return _fail("x_slit", lines)
    return _line_candidate(ctx, fr, [_fit_line(sample, ctx, *line) for line in lines],
                           _x_slit_candidate)


def _x_slit_starts(ctx):
    """The starting slits [(p, u), (p, u)]: the pencil's two real lines; None when it has
    none, or why a slit is missing (a str)."""
    roots = _pencil_roots(*ctx.pencil)
    if roots is None:
        return None
    lines = [_as_line(X) for X in roots]
    if any(line is None for line in lines):
        return "one slit is at infinity (see x_slit_infinite)"
    return lines


def _x_slit_candidate(fr, lines):
    """The x_slit candidate of the slits ``lines = [(p1, u1), (p2, u2)]`` (normalised frame),
    with their separation (file units)."""
    (p1, u1), (p2, u2) = lines
    # Skew slits: apart (intersecting slits are central_plus_1d) and not parallel (parallel
    # ones meet at infinity); the lesser of their distance and their sine x extent.
    sep = min(plucker.distance(plucker.from_origins(p1[None], u1[None]),
                               plucker.from_origins(p2[None], u2[None]))[0],
              np.linalg.norm(plucker.cross(u1, u2)))
    return _Candidate("x_slit", {"slits": [fr.line(p1, u1), fr.line(p2, u2)]},
                      lambda r: [("slit1", _line_signed(r, p1, u1), "length"),
                                 ("slit2", _line_signed(r, p2, u2), "length")],
                      separation=fr.s * float(sep), lines=lines,
                      rebuild=lambda new: _x_slit_candidate(fr, new))


def _fit_x_slit_infinite(fr, sample, ctx):
    """The finite slit (the pencil's root with the larger direction part, refined) and the
    slit at infinity (the plane normal of :func:`_fit_axial_infinite`); residuals: distance
    to the slit (length), angle to the plane (radians)."""
    start = _memo(ctx, ("x_slit_infinite start",), None,
                  lambda: _x_slit_infinite_start(fr, ctx))
    if start is None:
        return _fail("x_slit_infinite", f"the pencil of the two smallest singular vectors has "
                                        f"no two real lines ({ctx.pencil_type})")
    if isinstance(start, str):
        return _fail("x_slit_infinite", start)
    line, n = start
    return _line_candidate(ctx, fr, [_fit_line(sample, ctx, *line)],
                           _x_slit_infinite_candidate, n)


def _x_slit_infinite_start(fr, ctx):
    """The starting finite slit (p, u) and the unit normal n of the slit at infinity; None
    when the pencil has no real lines, or why there is no finite slit (a str)."""
    n = _sign_fixed(_direction_axes(fr.M)[1])
    roots = _pencil_roots(*ctx.pencil)
    if roots is None:
        return None
    finite = max(roots, key=lambda X: np.linalg.norm(X[:3]) / np.linalg.norm(X))
    line = _as_line(finite)
    if line is None:
        return "both slits are at infinity"
    return line, n


def _x_slit_infinite_candidate(fr, lines, n):
    """The x_slit_infinite candidate of the slit ``lines = [(p, u)]`` and the unit normal n."""
    (p, u), = lines
    return _Candidate("x_slit_infinite", {"slits": [fr.line(p, u), {"plane_normal": n}]},
                      lambda r: [("slit", _line_signed(r, p, u), "length"),
                                 ("slit_at_infinity", _angle_to_plane(r, n), "angle")],
                      separation=fr.s * float(abs(u @ n)), lines=lines,
                      rebuild=lambda new: _x_slit_infinite_candidate(fr, new, n))

def _fit_single_ray(fr, sample, ctx):
    """The dominant line (largest eigenvector of the moments); residual: distance of both
    ends ``q +- lever a`` of each ray from it (length)."""
    line = _as_line(ctx.V[:, -1])
    if line is None:
        return _fail("single_ray", "the dominant line is at infinity")
    p, u = line
    u = _along(u, fr.a_sum)
    return _Candidate("single_ray", {"ray": fr.line(p, u)},
                      lambda r: [("ray", _line_distance_both_ends(r, p, u, ctx.lever_n),
                                  "length")])


def _fit_central_1d(fr, sample, ctx):
    """Rays through a point and in a plane (Table 1): the centre of :func:`_fit_central` and
    the plane of the directions, or, when the centre is at infinity, the direction and the
    plane along it the feet scatter least from; the better of the two on the subsample."""
    u, n = _direction_axes(fr.M)
    n, u = _sign_fixed(n), _along(u, fr.a_sum)
    p = _central_point(fr.M, fr.n)
    # Centre at infinity (parallel rays in one plane): the direction u, and the plane along
    # u that the feet of the rays scatter least from.
    mean = fr.feet_sum / fr.n
    B = _normal_plane_basis(u)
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
        cand.sample_sums(sample), sample.n, fr.s, ctx.lever_n)["rms_equiv"])


def _fit_non_central_1d(fr, sample, ctx):
    """Rays in one plane (Table 1): the plane the feet and both ends of the rays scatter least
    from; residual: distance of both ends ``q +- lever a`` from it (length)."""
    mean = fr.feet_sum / fr.n
    S = fr.feet_scatter - fr.n * np.outer(mean, mean) + fr.M[:3, :3]
    n = _sign_fixed(_eigh(S)[1][:, 0])
    delta = float(n @ mean)
    return _Candidate("non_central_1d", {"plane": fr.plane(n, delta)},
                      lambda r: [("plane", _plane_distance(r, n, delta, ctx.lever_n),
                                  "length")])


def _once(fitter):
    """The fitter, its candidate made once per subsample and lever (``ctx.fits``): for the
    fits that depend on nothing else of the tolerance (all but the line fits), which
    estimate's noise ladder would repeat at every rung (the alternations of central_plus_1d,
    the residuals on the subsample)."""

    @functools.wraps(fitter)
    def fit(fr, sample, ctx):
        key = (fitter.__name__, id(sample), ctx.lever_n)
        if key not in ctx.fits:   # the sample is kept with its fit, so its id stays its own
            ctx.fits[key] = (sample, fitter(fr, sample, ctx))
        return ctx.fits[key][1]

    return fit


def _fit_central_plus_1d(fr, sample, ctx):
    """Rays through a point P or in a plane through it: the pencil of lines through P in the
    plane touches them all (section 3, Table 1's two coplanar lines). P may be at infinity
    (rays parallel to u, or in a plane along u)."""
    X, _, _ = ctx.pencil
    lever = ctx.lever_n
    _, sa, Vt = np.linalg.svd(X[:3, :])
    if not sa[0] > 0:
        return _fail("central_plus_1d", "the pencil is at infinity")
    if sa[1] < 1e-6 * sa[0]:
        return _central_plus_1d_at_infinity(fr, sample, X @ Vt[0], X @ Vt[1], lever)
    lines = [_as_line(X @ Vt[0]), _as_line(X @ Vt[1])]
    if any(line is None for line in lines):
        return _fail("central_plus_1d", "a line of the pencil is at infinity")
    (p1, u1), (p2, u2) = lines
    c1, c2 = plucker.closest_points(plucker.from_origins(p1[None], u1[None]),
                                     plucker.from_origins(p2[None], u2[None]))
    P, n = (c1[0] + c2[0]) / 2, _unit(plucker.cross(u1, u2))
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
            B = _normal_plane_basis(u)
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
    """Every ray set is non-central: no primitive, no residual."""
    return _Candidate("non_central", {}, lambda r: [])


def _fit_linear_complex(fr, sample, ctx):
    """The linear complex ``C``: the smallest singular vector, ``OMEGA V[:, 0]``, mapped back
    to the input frame; residual: ``(a . c_b + b . c_a) / |c_a|`` (length)."""
    C_n = plucker.OMEGA @ ctx.V[:, 0]
    na = np.linalg.norm(C_n[:3])
    if not na > 1e-8:
        return _fail(LINEAR_COMPLEX, "the complex has c_a = 0 (see axial_infinite)")
    # Back to the input frame: a complex maps like a line (its b scales with lengths).
    C = plucker.transform(np.concatenate([C_n[:3], fr.s * C_n[3:]]), np.eye(3), fr.c)
    return _Candidate(LINEAR_COMPLEX, {"complex": C / np.linalg.norm(C)},
                      lambda r: [("complex", (r.a @ C_n[3:] + r.b @ C_n[:3]) / na, "length")])


#: The fitter of each class; those without a line fit (which depends on the tolerance:
#: :func:`.primitives._fit_line`) are made once per ray set (:func:`_once`).
_FITTERS = {
    "single_ray": _once(_fit_single_ray), "central_1d": _once(_fit_central_1d),
    "central": _once(_fit_central), "central_infinite": _once(_fit_central_infinite),
    "non_central_1d": _once(_fit_non_central_1d),
    "central_plus_1d": _once(_fit_central_plus_1d), "x_slit": _fit_x_slit,
    "x_slit_infinite": _fit_x_slit_infinite, "axial": _fit_axial,
    "axial_infinite": _once(_fit_axial_infinite), "non_central": _once(_fit_non_central),
    LINEAR_COMPLEX: _once(_fit_linear_complex),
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

@dataclass(frozen=True, eq=False)
class _Draws:
    """What classifying one ray set shares at every tolerance (none of it depends on the
    tolerance): the moment matrix's eigenvectors ``V`` and their pencil, the seeded subsample
    of :data:`FIT_SAMPLE` rays for the iterative fits, the coarse subsample of
    :data:`_COARSE_SAMPLE` rays within it (None when the subsample is small), the line
    fits made on them (:func:`.primitives._fit_line`) and the floor no line fit can beat
    (:func:`.primitives._line_floor`), and the candidates that do not depend on the
    tolerance (:func:`_once`), all in the normalised frame."""

    V: np.ndarray
    pencil: tuple
    sample: _Rays
    coarse: _Rays | None
    line_fits: dict
    line_floor: float = 0.0
    fits: dict = field(default_factory=dict)


# The draws of each ray set (a RaySet is immutable) per (seed, FIT_SAMPLE), for as long as the
# ray set lives: estimate classifies each view at the default tolerance and again at each
# rung of its noise ladder, and the line fits, by far the costliest part, are the same.
_DRAWS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def _draws(fr: _Frame, seed: int, rays=None) -> _Draws:
    """The :class:`_Draws` of ``fr`` (the normalised frame of ``rays``), drawn once per ray
    set and seed when ``rays`` is given (and can be weakly referenced)."""
    key = (seed, FIT_SAMPLE)
    try:
        memo = _DRAWS.setdefault(rays, {}) if rays is not None else None
    except TypeError:
        memo = None
    if memo is not None and key in memo:
        return memo[key]
    _, V = _eigh(fr.M)
    rng = np.random.default_rng(seed)
    if fr.n > FIT_SAMPLE:
        sample = fr.rays(np.sort(rng.choice(fr.n, FIT_SAMPLE, replace=False)))
    else:
        sample = fr.rays()
    coarse = None
    if sample.n > 2 * _COARSE_SAMPLE:
        coarse = sample.subset(np.sort(rng.choice(sample.n, _COARSE_SAMPLE, replace=False)))
    draws = _Draws(V, _pencil(V), sample, coarse, {}, _line_floor(fr.M, fr.n))
    if memo is not None:
        memo[key] = draws
    return draws


def _context(fr: _Frame, seed: int, tol_n: float = np.inf, lever_n: float = 1.0,
             pencil_thresh: float = 1e-12, rays=None):
    """What several fitters share (:class:`.primitives._Context`: the moment matrix's
    eigenvectors, its pencil and the pencil's type at ``pencil_thresh``, the tolerance and
    the lever in normalised units, the coarse subsample, the line fits) and the seeded
    subsample of :data:`FIT_SAMPLE` rays for the iterative fits, from :func:`_draws` (of
    ``rays``, once per ray set). Returns (context, sample)."""
    d = _draws(fr, seed, rays)
    return _Context(d.V, d.pencil, _pencil_type(d.pencil[1], pencil_thresh), tol_n, lever_n,
                    d.coarse, d.line_fits, d.line_floor, d.fits), d.sample


def _singular_values(V, chunks, n):
    """Singular values of the N x 6 system ``L_i^T OMEGA X = 0`` over sqrt(N), descending,
    measured on the data along the moment matrix's eigenvectors V: the square roots of its
    eigenvalues cannot resolve below ~1e-8 of the largest (squaring loses half the digits)."""
    ss = np.zeros(6)
    for r in chunks:
        ss += _sv_squares(r, V)
    return np.sort(np.sqrt(ss / n))[::-1]


def _sv_squares(r: _Rays, V):
    """``sum_i (L_i . V[:, k])^2`` for each column k: one product with the rays' (K, 6)
    lines when they have them (classify runs with one BLAS thread), else matrix-vector
    products."""
    if r.lines is not None:
        Y = r.lines @ V
        return np.einsum("ij,ij->j", Y, Y)
    out = np.empty(V.shape[1])
    for k in range(V.shape[1]):
        y = r.a @ V[:3, k] + r.b @ V[3:, k]
        out[k] = np.einsum("i,i->", y, y)
    return out
