"""The primitives that touch every ray, fitted in the normalised frame (:mod:`.frame`).

Distances of rays to points, lines, planes and directions; closed-form fits of points, planes
and directions from the moments; lines from 6-vectors of the null space of
``L_i^T OMEGA X = 0``, refined by least squares on the rays' distances to them; the pencil of
the two smallest singular vectors (two slits, Table 1).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .. import plucker
from .canonical import _closest_to_origin, _unit
from .frame import _eigh, _Frame, _Rays

# -- distances in the normalised frame (|a| = 1) ------------------------------------------------

def _point_distance(r: _Rays, p):
    """Distance of each ray from the point p: ``|p x a + b|``."""
    return plucker.norm(plucker.cross(p, r.a) + r.b)


def _line_signed(r: _Rays, p, u):
    """Signed distance of each ray from the line (point p, unit direction u): the reciprocal
    product over the sine (eq. 2); rays within 1e-10 of parallel go to ``plucker.distance``."""
    m = plucker.cross(u, p)
    rec = r.a @ m + r.b @ u
    sine = _sine(r.a, u, r.a @ u)
    par = sine <= plucker._PARALLEL_SINE
    out = rec / np.where(par, 1.0, sine)
    if par.any():
        line = np.concatenate([u, m])[None]
        out[par] = plucker.distance(np.concatenate([r.a[par], r.b[par]], axis=1), line)
    return out


def _sine(a, u, cos):
    """Sine of the angle between unit ray directions a (K, 3) and the unit direction u (3,),
    from their cosines ``cos = a @ u`` (K,): ``sqrt(1 - cos^2)``, one matrix-vector product,
    except below 1e-4, where that has lost its digits and ``|u x a|`` is used."""
    sine = np.sqrt(np.maximum(1.0 - cos * cos, 0.0))
    near = sine < 1e-4
    if near.any():
        sine[near] = plucker.norm(plucker.cross(u, a[near]))
    return sine


def _angle_to_direction(r: _Rays, u):
    """Angle (radians) between each ray and the direction ±u."""
    return np.arctan2(plucker.norm(plucker.cross(u, r.a)), np.abs(r.a @ u))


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
    d = plucker.cross(r.feet, u) + plucker.cross(u, p)
    e = plucker.cross(u, r.a)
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


def _normal_plane_basis(u):
    """An orthonormal basis (3, 2) of the plane orthogonal to the unit vector u."""
    return _eigh(np.eye(3) - np.outer(u, u))[1][:, 1:]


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
    return plucker.cross(xb / na, u), u   # b = u x p with p . u = 0  =>  p = b x u


def _line_chart(u):
    """The chart of :func:`_refine_line` at a line of unit direction u: ``e1, e2``,
    orthonormal and orthogonal to u (any such pair: the fits do not depend on it)."""
    helper = np.array([1.0, 0.0, 0.0]) if abs(u[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = _unit(plucker.cross(u, helper))
    return e1, plucker.cross(u, e1)


def _line_rows(a, b, p, u, e1, e2):
    """Signed distances of the rays (a, b) (|a| = 1) from the line (p, u) and their exact
    Jacobian (N, 4) in the chart ``(x, y, alpha, beta)``: the line through
    ``p + x e1 + y e2`` with direction ``unit(u + alpha e1 + beta e2)``. Rays within
    1e3 x ``plucker._PARALLEL_SINE`` of parallel to the line are left out (their distance
    is not the reciprocal product over the sine); returns (mask of the rows kept, r, J)."""
    # Every term is a product of a or b with a fixed vector: two matrix products. The five
    # fixed cross products u x p, u x e1, u x e2, e1 x p, e2 x p in one call (its overhead,
    # not its arithmetic, is what a 3-vector costs).
    C = plucker.cross(np.array([u, u, u, e1, e2]), np.array([p, e1, e2, p, p]))
    A = a @ np.column_stack([u, e1, e2, *C])
    B = b @ np.column_stack([u, e1, e2])
    cos = A[:, 0]
    sine = _sine(a, u, cos)
    ok = sine > 1e3 * plucker._PARALLEL_SINE
    A, B, sine, cos = A[ok], B[ok], sine[ok], cos[ok]
    rec = A[:, 3] + B[:, 0]
    # d sine / d alpha = (a x u) . (a x e1) / sine = -(a . e1)(a . u) / sine (e1 _|_ u).
    ds1 = -A[:, 1] * cos / sine
    ds2 = -A[:, 2] * cos / sine
    J = np.column_stack([A[:, 4], A[:, 5], A[:, 6] + B[:, 1] - rec * ds1 / sine,
                         A[:, 7] + B[:, 2] - rec * ds2 / sine]) / sine[:, None]
    return ok, rec / sine, J


def _refine_line(r: _Rays, p0, u0, max_passes: int = 400):
    """Least squares on the distance of rays r to a line: Levenberg-Marquardt
    (:func:`lm.minimize`, at most ``max_passes`` passes over r, the start's included) with
    the exact Jacobian of :func:`_line_rows`, re-centred on the current line after each
    step. Returns (point, unit direction): the best line met, never worse than the start."""
    from .. import lm

    charts = {}

    def chart(u):
        # Each step is retracted in the chart its line was evaluated in: made once per line.
        key = np.asarray(u, dtype=float).tobytes()
        if key not in charts:
            charts[key] = _line_chart(u)
        return charts[key]

    def evaluate(line):
        p, u = line
        ok, r_ok, J = _line_rows(r.a, r.b, p, u, *chart(u))
        r_all = np.empty(r.n)
        r_all[ok] = r_ok
        if not ok.all():   # nearly parallel to the line: plucker.distance (_line_signed)
            r_all[~ok] = _line_signed(r.subset(~ok), p, u)
        factor = lm.fold(lm.empty_factor(4), J, r_ok)
        return lm.Factor(line, factor, 0.5 * float(r_all @ r_all),
                         finite=bool(np.all(np.isfinite(r_all))))

    def retract(line, dx):
        p, u = line
        return _chart_step(p, u, *chart(u), dx)

    start = evaluate((p0, u0))
    # Nothing to refine at rounding level (noise-free rays and an exact null vector), nor
    # with fewer residuals than parameters.
    if r.n < 4 or not np.sqrt(2.0 * start.cost / r.n) > 1e-14:
        return _closest_to_origin(p0, u0), u0
    end, _, _ = lm.minimize(start, evaluate, retract, max_passes=max_passes, dof=r.n - 4,
                            ftol=1e-12)
    p, u = end.state if end.cost < start.cost else (p0, u0)
    return _closest_to_origin(p, u), u


def _chart_step(p, u, e1, e2, dx):
    """The line at ``dx = (x, y, alpha, beta)`` in the chart of :func:`_line_rows` at the line
    (p, u) (normalised frame): through ``p + x e1 + y e2`` along ``unit(u + alpha e1 +
    beta e2)``, as (its point closest to the origin, its unit direction)."""
    u_new = _unit(u + dx[2] * e1 + dx[3] * e2)
    return _closest_to_origin(p + dx[0] * e1 + dx[1] * e2, u_new), u_new


#: A line fit stops after this many passes (the start's included) when no line can come
#: within the tolerance (:func:`_line_floor`): the class is rejected whatever the fit, and
#: its reported residual is that of the line reached, an upper bound on the least-squares
#: optimum (Levenberg-Marquardt's first steps take the most of the decrease: within ~15 % of
#: the optimum on a 4-pinhole rig, where the full fit takes ~40 passes; far above it where
#: the full fit travels far, e.g. an x_slit of noisy axial rays collapsing onto the axis).
_FLOOR_PASSES = 6
#: Passes on the whole subsample after the coarse stage of a fit without a tolerance
#: (``fit_class``: a forced or given class, the sub-classes a forced model is checked
#: against). From the coarse optimum, a line the rays touch converges in 3-4 passes. A line
#: they touch along a family (central rays: any line through the centre) or do not touch (a
#: rig's rays fitted with an axis) crawls for ~80 passes of 20,000 rays, 0.1 s a fit; these
#: passes end within 0.25 % of that optimum's RMS for the family (5 seeds of each class),
#: within 10 % where no line comes near the rays (RMS 0.18 of the extent against noise of
#: 0.001: a class rejected either way). The fit is an upper bound of the optimum.
_POLISH_PASSES = 8
#: Rejected by the floor only when it exceeds the tolerance by this factor (the floor is a
#: true lower bound; the factor keeps the decision clear of the rounding of both sides).
_FLOOR_MARGIN = 2.0
#: The floor's eigenvalues are lowered by this share of ``trace(M)`` (~2N) before the square
#: root: they come from the squared system, whose rounding (~1e-16 of the largest, times the
#: conditioning of the Schur complement, at most _FLOOR_COND) must never raise the bound.
_FLOOR_ROUNDING = 1e-9
#: The Schur complement is used only while ``sum a a^T`` is conditioned better than this.
_FLOOR_COND = 1e3


def _line_floor(M, n: int) -> float:
    """A lower bound (normalised units) on the RMS distance of the n rays of moment matrix M
    (normalised frame, ``sum L L^T``) to any line: no line fit can do better.

    A ray (a, b) (|a| = 1) is at distance ``|a . m + b . u| / sine`` from the line of unit
    direction u and moment part m (the reciprocal product over the sine of their angle, eq.
    2): at least the reciprocal product, whose sum of squares is the quadratic form of M in
    (u, m). Its minimum over m for each u is the Schur complement
    ``S = M_bb - M_ba M_aa^-1 M_ab`` (3, 3), and over unit u its smallest eigenvalue (at
    least M's smallest: |(u, m)| >= 1). The Plücker constraint ``u . m = 0`` is dropped, so
    the bound can only be lower. Eigenvalues are lowered by :data:`_FLOOR_ROUNDING` x
    ``trace(M)``, which makes the floor 0 for rays that touch a line to rounding."""
    lam = _eigh(M)[0][0]
    w, V = _eigh(M[:3, :3])
    if w[0] > w[2] / _FLOOR_COND:
        Bv = M[3:, :3] @ V
        lam = max(lam, _eigh(M[3:, 3:] - (Bv / w) @ Bv.T)[0][0])
    return float(np.sqrt(max(lam - _FLOOR_ROUNDING * np.trace(M), 0.0) / n))


#: Rays of the first, coarse stage of a line fit; the fit continues on the whole subsample
#: only if this stage's RMS is within _SAMPLE_MARGIN x tol (a class that fits all rays within
#: tol fits any sample of them about as well).
_COARSE_SAMPLE = 2000
#: A candidate whose RMS on a subsample exceeds this many tolerances is rejected without a
#: pass over all rays: the RMS of a random subsample of thousands of rays estimates the whole
#: set's to a few per cent (and a single wild ray in the subsample inflates it by at most
#: sqrt(N / n_subsample)).
_SAMPLE_MARGIN = 10.0


@dataclass(frozen=True, eq=False)
class _Context:
    """What the fitters of one classification (or one :func:`fit_class`) share, in the
    normalised frame.

    Attributes
    ----------
    V : ndarray, shape (6, 6)
        Eigenvectors (columns, ascending eigenvalues) of the moment matrix ``sum L L^T``.
    pencil : tuple
        :func:`_pencil` of V: (X (6, 2), eigenvalues (2,), eigenvectors (2, 2)).
    pencil_type : str
        :func:`_pencil_type` of the pencil at the tolerance.
    tol_n, lever_n : float
        The tolerance and the lever over the extent (``tol_n`` inf: no tolerance).
    line_floor : float
        :func:`_line_floor` of all the rays (normalised units): no line comes closer.
    fits : dict
        The candidates that do not depend on the tolerance, made once per ray set
        (:func:`.candidates._once`).
    coarse : _Rays or None
        The coarse subsample of the line fits (:data:`_COARSE_SAMPLE` rays), or None.
    line_fits : dict
        :func:`_refined`'s fits, so that each distinct one runs once (shared by every
        classification of the same rays: :class:`.candidates._Draws`).
    """

    V: np.ndarray
    pencil: tuple
    pencil_type: str
    tol_n: float
    lever_n: float
    coarse: _Rays | None
    line_fits: dict = field(default_factory=dict)
    line_floor: float = 0.0
    fits: dict = field(default_factory=dict)

    @property
    def lines_ruled_out(self) -> bool:
        """No line can come within the tolerance of all the rays (:func:`_line_floor`)."""
        return self.line_floor > _FLOOR_MARGIN * self.tol_n


def _fit_line(sample: _Rays, ctx: _Context, p0, u0):
    """A line touching the rays: least squares on a coarse sample, then on the whole sample
    unless the coarse fit is already far outside the tolerance (without a tolerance, at most
    :data:`_POLISH_PASSES` passes there). When no line can come within the tolerance
    (``ctx.lines_ruled_out``), only :data:`_FLOOR_PASSES` passes on the coarse sample (the
    sample without one). Returns (point closest to the origin, unit direction), normalised
    frame."""
    coarse = ctx.coarse
    if ctx.lines_ruled_out:
        return _refined(coarse or sample, ctx, p0, u0, _FLOOR_PASSES)
    if coarse is not None:
        p0, u0 = _refined(coarse, ctx, p0, u0)
        rc = _line_signed(coarse, p0, u0)
        if np.sqrt(np.mean(rc * rc)) > _SAMPLE_MARGIN * ctx.tol_n:
            return p0, u0
        if not np.isfinite(ctx.tol_n):
            return _refined(sample, ctx, p0, u0, _POLISH_PASSES)
    return _refined(sample, ctx, p0, u0)


def _refined(rays: _Rays, ctx: _Context, p0, u0, max_passes: int | None = None):
    """:func:`_refine_line` of ``rays`` from ``(p0, u0)`` (with at most ``max_passes``
    passes when given), once: several classes start from the same line of the same null
    space (axial, x_slit and x_slit_infinite), and the same rays are classified at several
    tolerances (``ctx.line_fits`` is shared by them; a short fit is kept apart from the full
    one, so that every answer is the same whichever tolerance came first)."""
    key = (id(rays), np.asarray(p0, float).tobytes(), np.asarray(u0, float).tobytes(),
           max_passes)
    fits = ctx.line_fits
    if key not in fits:   # the rays are kept with their fit, so that their id stays their own
        fit = (_refine_line(rays, p0, u0) if max_passes is None
               else _refine_line(rays, p0, u0, max_passes=max_passes))
        fits[key] = (rays, fit)
    return fits[key][1]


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
            dx = -np.linalg.solve(JTJ[k], JTr[k])
        except np.linalg.LinAlgError:
            out.append((p, u))
            continue
        out.append(_chart_step(p, u, e1, e2, dx))
    return out
