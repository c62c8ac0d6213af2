r"""Reduced essential matrices of every camera class (paper sections 5-6, Table 3) and their
linear estimation.

For views of classes with bases ``B1`` (6 x k1) and ``B2`` (6 x k2) in their canonical frames
(``classes.ClassFit``), eq. 5 ``L2^T E_n L1 = 0`` becomes ``l2^T E l1 = 0`` for the reduced
coordinates ``l`` (``L_c = B l``), with the *reduced essential matrix*::

    E = B2^T E_n(R_c, t_c) B1,        E_n = [[-[t]x R, R], [R, 0]]          (k2 x k1)

where ``(R_c, t_c)`` is the pose between the canonical frames. The entries of E are linear in
the 18-vector of the pose::

    v = (vec(-[t]x R), vec(R))          (row-major vec: v[3 i + j] = (-[t]x R)[i, j])

``vec(E) = M v`` (:func:`essential_map`). The rank r of M is the number of unknowns of the
linear estimate and r - 1 its minimal number of correspondences: Table 3 comes out of the
bases, it is not typed in (non_central 17, axial 16, axial_infinite 11, x_slit 13,
x_slit_infinite 10, central 8, central_infinite 4; mixed pairs alike, e.g. central with axial
3 x 5: 14).

Linear estimation works in M's r-dimensional range: with ``M = U_r S_r V_r^T`` and
``w = S_r V_r^T v`` (so ``vec(E) = U_r w``), each correspondence gives one row
``kron(l2, l1)^T U_r`` of the design matrix D (N x r) and ``D w = 0``. One code path serves
every class and every mixed pair.

Conditioning: each view is moved, inside its canonical frame, by a translation that keeps the
class's canonical form (the subspace of allowed translations is computed from the basis: all of
R^3 for non_central, the Z axis for axial, none for central and x_slit, ...) to the point
nearest its rays, and both views are scaled by one common length (a similarity between the two
views would not be a rigid pose). Lengths inside the bases (x_slit ``W, Y``, the linear
complex's pitch) scale with it. Lines are scaled to unit direction, so each row of D is the
algebraic residual of eq. 5 in the normalised units.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from . import plucker
from .blas import single_threaded_blas
from .classes import ClassFit

#: Names of the six Plücker coordinates, for labelling reduced matrices.
COORD_NAMES = ("a1", "a2", "a3", "b1", "b2", "b3")

# Rows per chunk when accumulating the design matrix: a chunk's kron rows (chunk x k1 k2 <= 36
# floats) and design rows (chunk x r <= 18) stay a few MB.
_CHUNK_ROWS = 32768

# Relative singular value below which a direction of the map M is taken as invisible: M's
# entries are sums of a few products of basis entries (O(1) after conditioning), so structural
# zeros come out at ~1e-16 and genuine entries at >~1e-3 even for nearly degenerate slits.
_MAP_RANK_TOL = 1e-10

#: Up to this many correspondences the design matrix is reduced by QR (full accuracy); beyond
#: through the normal matrix (see :func:`solve_linear`).
QR_MAX_ROWS = 100_000


def pose_vector(R: np.ndarray, t: np.ndarray) -> np.ndarray:
    """The 18-vector ``v = (vec(-[t]x R), vec(R))`` (row-major vec) of a pose."""
    R = np.asarray(R, dtype=float)
    return np.concatenate([(-plucker.skew(np.asarray(t, float)) @ R).ravel(), R.ravel()])


def essential_full(R: np.ndarray, t: np.ndarray) -> np.ndarray:
    """The 6 x 6 ``E_n = [[-[t]x R, R], [R, 0]]`` of eq. 6."""
    return _en_from_vector(pose_vector(R, t))


def _en_from_vector(v: np.ndarray) -> np.ndarray:
    A, R = v[:9].reshape(3, 3), v[9:].reshape(3, 3)
    return np.block([[A, R], [R, np.zeros((3, 3))]])


def reduced_essential(R_c: np.ndarray, t_c: np.ndarray, B1: np.ndarray, B2: np.ndarray):
    """``E = B2^T E_n(R_c, t_c) B1`` (k2 x k1): the reduced essential matrix of two classes,
    for the pose ``X_c2 = R_c X_c1 + t_c`` between their canonical frames."""
    return B2.T @ essential_full(R_c, t_c) @ B1


def canonical_pose(R_2_1, t_2_1, fit1: ClassFit, fit2: ClassFit):
    """The pose between the canonical frames, ``X_c2 = R_c X_c1 + t_c``, from the pose between
    the view frames: ``R_c = R2 R R1^T``, ``t_c = R2 t + t2 - R_c t1``."""
    R_c = fit2.R_c_v @ R_2_1 @ fit1.R_c_v.T
    return R_c, fit2.R_c_v @ t_2_1 + fit2.t_c_v - R_c @ fit1.t_c_v


def essential_map(B1: np.ndarray, B2: np.ndarray) -> np.ndarray:
    """M, (k2 k1) x 18, with ``vec(B2^T E_n B1) = M v`` (row-major vec of E, v as in
    :func:`pose_vector`)."""
    k1, k2 = B1.shape[1], B2.shape[1]
    M = np.empty((k2 * k1, 18))
    for j in range(18):
        M[:, j] = (B2.T @ _en_from_vector(np.eye(18)[j]) @ B1).ravel()
    return M


@dataclass(frozen=True, eq=False)
class EssentialMap:
    """The linear map from the pose vector v to a reduced essential matrix, factored.

    Attributes
    ----------
    M : ndarray, shape (k2 k1, 18)
        ``vec(E) = M v``.
    U : ndarray, shape (k2 k1, r)
        Orthonormal basis of M's range: ``vec(E) = U w``.
    Mw : ndarray, shape (r, 18)
        ``w = Mw v`` (``= S_r V_r^T``): the coordinates of E in U.
    null : ndarray, shape (18, 18 - r)
        Orthonormal basis of M's null space: the parts of v no correspondence can see.
    singular_values : ndarray, shape (min(k2 k1, 18),)
        Of M, descending.
    """

    M: np.ndarray
    U: np.ndarray
    Mw: np.ndarray
    null: np.ndarray
    singular_values: np.ndarray
    shape: tuple

    @property
    def rank(self) -> int:
        """r, the number of unknowns of the linear estimate (up to scale: r - 1 dof)."""
        return self.U.shape[1]

    @property
    def n_min(self) -> int:
        """r - 1, the minimal number of correspondences for the linear estimate."""
        return self.rank - 1

    @property
    def rotation_visible(self) -> bool:
        """Whether E sees R apart from ``-[t]x R`` (false only for two central views)."""
        return bool(np.abs(self.Mw[:, 9:]).max() > _MAP_RANK_TOL * np.abs(self.Mw).max())


def factor_map(B1: np.ndarray, B2: np.ndarray) -> EssentialMap:
    """Factor :func:`essential_map` by SVD: its rank, range and null space.

    One estimate asks for the map of the same class pair many times (each candidate class
    pair of model selection, each fit of the robust stage), and :mod:`extract` keeps its
    search grid per map: so equal bases give the same (read-only) map object."""
    B1, B2 = np.asarray(B1, dtype=float), np.asarray(B2, dtype=float)
    return _factor_map(B1.tobytes(), B1.shape, B2.tobytes(), B2.shape)


@lru_cache(maxsize=32)
def _factor_map(b1: bytes, shape1: tuple, b2: bytes, shape2: tuple) -> EssentialMap:
    B1 = np.frombuffer(b1).reshape(shape1)
    B2 = np.frombuffer(b2).reshape(shape2)
    M = essential_map(B1, B2)
    U, s, Vt = np.linalg.svd(M)
    r = int(np.count_nonzero(s > _MAP_RANK_TOL * s[0]))
    parts = (M, U[:, :r], s[:r, None] * Vt[:r], Vt[r:].T, s)
    for a in parts:
        a.flags.writeable = False
    return EssentialMap(*parts, (B2.shape[1], B1.shape[1]))


def map_rank(fit1: ClassFit, fit2: ClassFit) -> int:
    """Rank of the map v -> E for two classes: the number of unknowns (minimum + 1)."""
    return factor_map(fit1.basis, fit2.basis).rank


# --- conditioning -------------------------------------------------------------------------


def allowed_translations(basis: np.ndarray) -> np.ndarray:
    """Orthonormal basis (3 x d) of the translations that keep a class's canonical subspace.

    A translation delta moves a line ``(a, b)`` to ``(a, b - delta x a)``; it keeps
    ``span(basis)`` when ``(I - P) (0, -delta x a) = 0`` for every ``a`` of the basis (P the
    projector on the span). That is linear in delta; its null space is the answer.
    """
    Q, _ = np.linalg.qr(basis)
    perp = np.eye(6) - Q @ Q.T
    cols = []
    for k in range(3):
        moved = np.zeros((6, basis.shape[1]))
        moved[3:] = -np.cross(np.eye(3)[k], basis[:3].T).T
        cols.append((perp @ moved).ravel())
    A = np.column_stack(cols)
    _, s, Vt = np.linalg.svd(A)
    tol = 1e-12 * max(1.0, np.abs(A).max())
    rank = int(np.count_nonzero(s > tol))
    return Vt[rank:].T


def nearest_point(lines: np.ndarray, unit: bool = False) -> np.ndarray:
    """The point minimising the sum of squared distances to the lines (N, 6); the minimum-norm
    one when it is not unique (e.g. parallel rays). ``unit``: directions already unit."""
    L = lines if unit else plucker.normalize(lines)
    a = L[:, :3]
    o = plucker.cross(L[:, 3:], a)  # the point of each line nearest the origin (|a| = 1)
    # sum (I - a a^T) p = sum (I - a a^T) o = sum o (o . a = 0)
    A = len(a) * np.eye(3) - a.T @ a
    p, *_ = np.linalg.lstsq(A, o.sum(axis=0), rcond=1e-12)
    return p


@dataclass(frozen=True, eq=False)
class Conditioning:
    """A view's normalised frame: ``X_n = (R_c_v X_v + t_c_v - delta) / scale``, inside the
    class's canonical frame.

    ``basis`` is the class's basis in the normalised frame (its lengths divided by scale), with
    ``basis[coords] = I`` so the reduced coordinates stay ``l = L_n[coords]``; ``motion``
    (6 x 6) maps unit view-frame lines to normalised ones, ``L_n = motion @ L_v``.
    """

    R_c_v: np.ndarray
    t_c_v: np.ndarray
    delta: np.ndarray
    scale: float
    basis: np.ndarray
    coords: tuple
    canonical_basis: np.ndarray
    motion: np.ndarray

    def lines(self, lines_v: np.ndarray) -> np.ndarray:
        """View-frame lines (N, 6) in the normalised frame, unit directions."""
        return unit_lines(lines_v) @ self.motion.T

    def reduce(self, lines_v: np.ndarray) -> np.ndarray:
        """Reduced coordinates (N, k) of view-frame lines in the normalised frame."""
        return unit_lines(lines_v) @ self.motion[list(self.coords)].T

    def points(self, points_v: np.ndarray) -> np.ndarray:
        """View-frame points (N, 3) in the normalised frame."""
        return (points_v @ self.R_c_v.T + self.t_c_v - self.delta) / self.scale

    def reduce_map(self) -> np.ndarray:
        """T (k x k) with ``l_n = T l_c`` for canonical lines of the class (before unit
        scaling)."""
        M = plucker.line_motion(np.eye(3), -self.delta)
        M[3:] /= self.scale
        return (M @ self.canonical_basis)[list(self.coords)]


def unit_lines(lines: np.ndarray) -> np.ndarray:
    """Rays (N, 6) scaled to unit direction (rays have ``a != 0``; io checks it)."""
    return lines / plucker.norm(lines[:, :3])[:, None]


def line_moments(lines: np.ndarray, chunk_rows: int = _CHUNK_ROWS) -> np.ndarray:
    """``G = sum_i u_i u_i^T`` (6 x 6) of the unit-direction lines ``u_i``: every statistic the
    conditioning needs, in one pass (a moved line is ``M u``, so its moments are
    ``M G M^T``)."""
    G = np.zeros((6, 6))
    for start in range(0, len(lines), chunk_rows):
        U = unit_lines(lines[start:start + chunk_rows])
        G += U.T @ U
    return G


def _nearest_from_moments(G: np.ndarray, n: int) -> np.ndarray:
    """:func:`nearest_point` from the moments of unit lines: ``sum (I - a a^T) p = sum b x a``
    with ``sum b x a`` read off ``G_ba = sum b a^T``."""
    Gba = G[3:, :3]
    rhs = np.array([Gba[1, 2] - Gba[2, 1], Gba[2, 0] - Gba[0, 2], Gba[0, 1] - Gba[1, 0]])
    p, *_ = np.linalg.lstsq(n * np.eye(3) - G[:3, :3], rhs, rcond=1e-12)
    return p


def conditioning(fit1: ClassFit, fit2: ClassFit, lines1_v: np.ndarray, lines2_v: np.ndarray):
    """The normalised frames of both views, from the rays in the view frames.

    Each view is translated, within the translations that keep its class's canonical form
    (:func:`allowed_translations`), to the point nearest its rays; both are scaled by one
    length, the RMS distance of the rays from those points (a similarity between the two
    views would not be a rigid pose). All from the 6 x 6 moments of the rays (one pass).

    Returns
    -------
    cond1, cond2 : Conditioning
    """
    deltas, sq, motions = [], [], []
    for fit, L in ((fit1, lines1_v), (fit2, lines2_v)):
        n = len(L)
        G = line_moments(L)
        T = allowed_translations(fit.basis)  # in the canonical frame
        # The point nearest the rays is covariant: find it in the view frame, then move it.
        p_c = fit.R_c_v @ _nearest_from_moments(G, n) + fit.t_c_v
        delta = T @ (T.T @ p_c) if T.shape[1] else np.zeros(3)
        M = plucker.line_motion(fit.R_c_v, fit.t_c_v - delta)
        sq.append(_spread(fit, L, G, M, p_c))
        deltas.append(delta)
        motions.append(M)
    nonzero = [q for q in sq if q > 0]
    scale = float(np.sqrt(np.mean(nonzero))) if nonzero else 1.0
    if not (np.isfinite(scale) and scale > 0):
        scale = 1.0
    out = []
    S = np.concatenate([np.ones(3), np.full(3, 1.0 / scale)])
    for fit, delta, M in zip((fit1, fit2), deltas, motions):
        SB = S[:, None] * fit.basis
        basis = SB / SB[list(fit.coords)].diagonal()[None, :]
        out.append(Conditioning(fit.R_c_v, fit.t_c_v, delta, scale, basis, tuple(fit.coords),
                                fit.basis, S[:, None] * M))
    return out[0], out[1]


#: Below this share of its reference the spread read off the moved moments is rounding: the
#: moments of rays far from the frame origin cancel to ~1e-16 of it (:func:`_spread`).
_MOMENT_ROUNDING = 1e-10


def _spread(fit: ClassFit, lines_v: np.ndarray, G: np.ndarray, M: np.ndarray, p_c) -> float:
    """The mean squared distance of a view's rays from its normalised frame's origin, or 0
    where the rays give no length to scale by: a central view (its rays pass through the
    centre; what is left is noise), and rays through one point under a more general model
    (their distances from it at the rounding level of the coordinates).

    Read off the moved moments ``M G M^T`` (``G`` of the unit lines, view frame); where that
    is near its rounding, which grows with the distance of the rays from the frame origin
    (1e15 file units away, the moments cancel to 1e-16 of 1e30), the lines are moved
    themselves (one pass, exact to the rounding of the coordinates)."""
    if fit.name == "central":
        return 0.0
    n = len(lines_v)
    q = np.trace((M @ G @ M.T)[3:, 3:]) / n
    ref = np.trace(G[3:, 3:]) / n + p_c @ p_c
    if q <= _MOMENT_ROUNDING * ref:
        moved = unit_lines(lines_v) @ M[3:].T
        q = float(np.einsum("ij,ij->", moved, moved)) / n
    return q if q > 1e-20 * ref else 0.0


def similarity_pose(R_n, t_n, fit1: ClassFit, cond1: Conditioning, fit2: ClassFit,
                    cond2: Conditioning):
    """The view-frame pose ``(R_2_1, t_2_1)`` from the pose between the normalised frames.

    With ``X_n = (R_c_v X_v + t_c_v - delta) / s`` in both views and ``X_n2 = R_n X_n1 + t_n``:
    ``R = R2^T R_n R1``, ``t = R2^T (R_n (t1 - delta1) + s t_n - t2 + delta2)``.
    """
    R1, t1, R2, t2 = fit1.R_c_v, fit1.t_c_v, fit2.R_c_v, fit2.t_c_v
    R = R2.T @ R_n @ R1
    t = R2.T @ (R_n @ (t1 - cond1.delta) + cond1.scale * t_n - t2 + cond2.delta)
    return R, t


def normalised_pose(R_2_1, t_2_1, fit1, cond1, fit2, cond2):
    """Inverse of :func:`similarity_pose`: the pose between the normalised frames."""
    R_c, t_c = canonical_pose(R_2_1, t_2_1, fit1, fit2)
    return R_c, (t_c - cond2.delta + R_c @ cond1.delta) / cond1.scale


# --- the linear solve ---------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class LinearSolution:
    """The linear system ``D w = 0`` solved: singular values and right singular vectors of D.

    Attributes
    ----------
    singular_values : ndarray, shape (r,)
        Of the design matrix D (N x r), descending, in the normalised units.
    vectors : ndarray, shape (r, r)
        Columns are the right singular vectors, in the order of ``singular_values`` (the last
        is the least-squares solution ``w``).
    n : int
        Number of rows (correspondences).
    R_factor : ndarray, shape (r, r)
        Any F with ``F^T F = D^T D`` (for residuals ``|D w| = |F w|``).
    floor : float
        Relative resolution of the smallest singular values (0: full accuracy; sqrt(eps) when
        solved through the normal matrix).
    """

    singular_values: np.ndarray
    vectors: np.ndarray
    n: int
    R_factor: np.ndarray
    floor: float = 0.0

    def residual(self, w: np.ndarray) -> float:
        """``|D w| / |w|``: the algebraic residual of eq. 5 over all rows for the range
        coordinates w of a reduced matrix; infinite for w = 0 (a pose whose reduced matrix
        vanishes constrains nothing: never the best fit)."""
        norm = np.linalg.norm(w)
        return float(np.linalg.norm(self.R_factor @ w) / norm) if norm > 0 else float("inf")


def design_rows(l1: np.ndarray, l2: np.ndarray, U: np.ndarray) -> np.ndarray:
    """Rows ``kron(l2, l1)^T U`` of the design matrix, (N, r)."""
    K = (l2[:, :, None] * l1[:, None, :]).reshape(len(l1), -1)
    return K @ U


def _ray_rows(lines1, lines2, reduce1, reduce2, M):
    """Chunks of design rows in pose-vector coordinates, ``kron(l2, l1)^T M`` (m x 18), made
    from the view-frame rays: unit directions, moved and reduced (``reduce`` is k x 6).

    M is sparse (each entry of E is one or two entries of v: 27 of its 36 x 18 entries are
    non-zero for two non-central views), so each row is a few products ``l2_p l1_q`` summed
    into its v-columns, about 8x fewer operations than the dense ``kron @ U``.
    """
    k1 = reduce1.shape[0]
    nz = np.abs(M) > _MAP_RANK_TOL * np.abs(M).max()
    terms = [(j, [(pq // k1, pq % k1, M[pq, j]) for pq in np.flatnonzero(nz[:, j])])
             for j in range(M.shape[1])]

    def gen(chunk_rows):
        Dt = np.empty((M.shape[1], chunk_rows))
        tmp = np.empty(chunk_rows)
        for start in range(0, len(lines1), chunk_rows):
            l1 = reduce1 @ unit_lines(lines1[start:start + chunk_rows]).T  # (k1, m)
            l2 = reduce2 @ unit_lines(lines2[start:start + chunk_rows]).T
            m = l1.shape[1]
            for j, pqs in terms:
                row = Dt[j, :m]
                row[:] = 0.0
                for p, q, value in pqs:
                    np.multiply(l2[p], l1[q], out=tmp[:m])
                    if value != 1.0:
                        tmp[:m] *= value
                    row += tmp[:m]
            yield Dt[:, :m].T
    return gen


def _reduced_rows(l1, l2, U):
    def gen(chunk_rows):
        for start in range(0, len(l1), chunk_rows):
            yield design_rows(l1[start:start + chunk_rows], l2[start:start + chunk_rows], U)
    return gen


def solve_linear(l1: np.ndarray, l2: np.ndarray, emap: EssentialMap,
                 chunk_rows: int = _CHUNK_ROWS, qr_max_rows: int | None = None) -> LinearSolution:
    """Least-squares null vectors of ``D w = 0`` for reduced coordinates l1 (N, k1), l2 (N, k2)
    (normalised frames). :func:`solve_rays` makes them chunk by chunk from the rays instead."""
    return _solve(_reduced_rows(l1, l2, emap.U), len(l1), emap.rank, chunk_rows, qr_max_rows)


def solve_rays(lines1_v: np.ndarray, lines2_v: np.ndarray, cond1: Conditioning,
               cond2: Conditioning, emap: EssentialMap, chunk_rows: int = _CHUNK_ROWS,
               qr_max_rows: int | None = None) -> LinearSolution:
    """The linear system of the rays (view frames, (N, 6) each) in the normalised frames:
    each chunk of rays is scaled to unit direction, moved, reduced and folded into the solve,
    so no N x 6 copy of the rays is made."""
    gen = _ray_rows(lines1_v, lines2_v, cond1.motion[list(cond1.coords)],
                    cond2.motion[list(cond2.coords)], emap.M)
    # Rows in v-coordinates are rows in w-coordinates times pinv(Mw) = V_r S_r^-1.
    return _solve(gen, len(lines1_v), emap.rank, chunk_rows, qr_max_rows,
                  to_w=np.linalg.pinv(emap.Mw))


@single_threaded_blas
def _solve(gen, n: int, r: int, chunk_rows: int, qr_max_rows: int | None,
           to_w: np.ndarray | None = None) -> LinearSolution:
    """Fold the chunks of design rows D into an r x r matrix and decompose it.

    Up to ``qr_max_rows`` rows (default :data:`QR_MAX_ROWS`) they are folded into the
    triangular factor of a QR decomposition (``R^T R = D^T D``), whose SVD gives D's singular
    values and right singular vectors to full accuracy: this is what makes the minimal and
    small noise-free cases exact to ~1e-12. Beyond, into the normal matrix ``D^T D`` (about 15x
    faster per row than a QR update), solved by its eigen-decomposition. That squares the
    condition number, and is still accurate enough because (i) after conditioning the columns
    of D are O(1) and the second-smallest singular value of a non-degenerate system is
    >~1e-3 of the largest, so the null vector's error is ~eps / 1e-6 ~ 1e-10, and (ii) with
    that many rows noise, not rounding, dominates. What it loses is the resolution of the
    smallest singular values below ~sqrt(eps) ~ 1.5e-8 of the largest: the reported values
    have that floor (``floor`` in the result) and exact null directions are judged against it.

    ``to_w`` (width x r) maps rows given in other coordinates (the pose vector's) to M's
    range coordinates; the fold is done in theirs and mapped once.
    """
    qr_max_rows = QR_MAX_ROWS if qr_max_rows is None else qr_max_rows
    width = r if to_w is None else to_w.shape[0]
    if n <= qr_max_rows:
        Rf = np.zeros((0, width))
        for D in gen(chunk_rows):
            Rf = np.linalg.qr(np.vstack([Rf, D]), mode="r")
        if to_w is not None:
            Rf = Rf @ to_w
        if Rf.shape[0] < r:  # fewer rows than unknowns: the missing singular values are 0
            Rf = np.vstack([Rf, np.zeros((r - Rf.shape[0], r))])
        _, s, Vt = np.linalg.svd(Rf)
        return LinearSolution(s, Vt.T, n, Rf, 0.0)
    N = np.zeros((width, width))
    for D in gen(chunk_rows):
        N += D.T @ D
    if to_w is not None:
        N = to_w.T @ N @ to_w
    lam, V = np.linalg.eigh(N)
    lam, V = np.maximum(lam[::-1], 0.0), V[:, ::-1]
    s = np.sqrt(lam)
    return LinearSolution(s, V, n, s[:, None] * V.T, float(np.sqrt(np.finfo(float).eps)))
