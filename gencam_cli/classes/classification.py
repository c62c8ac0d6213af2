"""Which class a ray set is (section 3, Table 1): :func:`classify`, :func:`fit_class`.

The candidates of :data:`.candidates.CANDIDATES` are tried level by level, most constrained
(smallest span in line space) first; a level accepts a class whose residual over all rays is
within the tolerance for each of its primitives. Tolerances are lengths (file units); angles
count as angle x lever.
"""

from __future__ import annotations

import copy
import dataclasses
import functools
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from ..blas import single_threaded_blas
from ..errors import DegenerateError, InputError
from .canonical import (DEGENERATE_CLASSES, LINEAR_COMPLEX, MODEL_CLASSES, ClassFit,
                        _jsonable)
from .candidates import (_COMPLEX_COUNTS, _FITTERS, CANDIDATES, _accumulate, _Candidate,
                         _class_fit, _context, _singular_values, _summary, _sv_squares)
from .frame import _frame, _Frame, _Rays
from .primitives import _SAMPLE_MARGIN, _Context, _polish_lines

#: Default tolerance, relative to the ray set's extent (see :func:`classify`).
DEFAULT_REL_TOL = 1e-9


@single_threaded_blas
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
    ctx, sample = _context(fr, seed, rays=rays)
    cand = _FITTERS[name](fr, sample, ctx)

    def evidence():
        return {"n_rays": fr.n, "extent": fr.s,
                "singular_values": _singular_values(ctx.V, fr.chunks(), fr.n).tolist()}

    if cand.reason is not None:
        raise DegenerateError(f"cannot fit {name}: {cand.reason}", evidence=evidence())
    summary = _summary(_accumulate(cand, fr.chunks()), fr.n, fr.s, 1.0)
    cand, summary = _polished(fr, sample, cand, summary, 1.0)
    try:
        fit = cand.class_fit()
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
    fits : Mapping
        Every candidate: name -> ClassFit (model classes) or a dict ``{"primitives",
        "residuals"}`` (degenerate rows, and candidates that could not be fitted, whose
        residuals say why); a read-only mapping that builds each on first access.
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
    fits: Mapping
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


@single_threaded_blas
def classify(rays, tol: float | None = None, seed: int = 0, full_residuals: bool = False,
             tol_angle: float | None = None) -> Classification:
    """The most constrained camera class (section 3, Table 1) that fits a ray set.

    Every candidate of :data:`CANDIDATES` is fitted by least squares on the distance of the
    rays to its primitive (closed forms for points, planes and directions; lines refined by
    Levenberg-Marquardt, :func:`.lm.minimize`, from the null space of the moment matrix of
    the system ``L_i^T OMEGA X = 0``); the class chosen is the most constrained one (smallest
    span in line space) that N rays can test and whose RMS residual over all rays is at most
    ``tol`` for each of its primitives (two slits must moreover be skew by more than 10 tol);
    ties go to the smaller residual. Non-central rays are checked for a linear complex.

    For N > :data:`FIT_SAMPLE`, lines are fitted on a seeded subsample and the chosen class's
    lines get one Gauss-Newton step on all rays; candidates more general than the chosen
    class are then only reported (fitted on a small subsample, residuals on the subsample,
    marked ``"n_rays"``), unless ``full_residuals``.

    When no line at all comes within ``tol`` of the rays (a lower bound on every line's RMS
    distance, :func:`.primitives._line_floor`, exceeds 2 tol), the line classes (axial,
    x_slit, x_slit_infinite) cannot be accepted whatever their fit: their least squares then
    stop after a few passes (:data:`.primitives._FLOOR_PASSES`), and their residuals are
    those of the lines reported, true residuals of that primitive and an upper bound on the
    least-squares optimum (within ~15 % of it on a 4-pinhole rig; far above it where the
    full fit would have travelled far from its start, e.g. an x_slit of noisy axial rays,
    whose slits would have merged into the axis).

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
    fr, tols = _tolerances(rays, tol, tol_angle)
    search = _Search.start(fr, tols, seed, full_residuals, rays)
    for names in _levels():
        search.fit_level(names)
    search.polish_chosen()
    return search.result()


@dataclass(frozen=True)
class _Tolerances:
    """The tolerances one classification decides with (file units).

    ``tol`` bounds the RMS distance of the rays to each primitive; angles count as
    angle x ``lever``, so the angle tolerance is ``tol / lever`` radians; ``default`` says
    whether ``tol`` is :func:`default_tol`'s."""

    tol: float
    default: bool
    lever: float


def _tolerances(rays, tol, tol_angle):
    """Check the tolerances, build the rays' normalised frame (:func:`.frame._frame`) and
    choose the defaults that depend on it. Returns (``_Frame``, :class:`_Tolerances`)."""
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
    return fr, _Tolerances(tol, tol_default, lever)


def _levels():
    """The names of the candidates level by level, most constrained (smallest span in line
    space, :data:`CANDIDATES`) first; the linear complex is a last level of its own, after
    non_central, of which it is a property."""
    level_of = {name: lv for name, (lv, _, _) in _CANDIDATE_COUNTS.items()}
    return [[n for n in _CANDIDATE_COUNTS if level_of[n] == level]
            for level in sorted(set(level_of.values()))]


#: :data:`CANDIDATES` and the linear complex, at level 7 (its own, after non_central).
_CANDIDATE_COUNTS = {**CANDIDATES, LINEAR_COMPLEX: (7, *_COMPLEX_COUNTS[1:])}


@dataclass(eq=False)
class _Search:
    """The state of :func:`classify`'s level-by-level search.

    ``fr`` all rays (normalised frame), ``sample`` the subsample of the iterative fits,
    ``ctx`` what the fitters share (:func:`.candidates._context`), ``quick_ctx`` the same for
    the candidates only reported (no coarse stage, a cache of its own); per candidate name:
    ``cands`` the fitted :class:`_Candidate`, ``summaries`` its residual summary
    (:func:`_summary`) and ``n_of`` the number of rays it was taken on (the subsample's, or
    N); ``sv`` the singular values, measured in the first pass over all rays; ``chosen`` the
    class accepted by the first level that accepts one."""

    fr: _Frame
    tols: _Tolerances
    ctx: _Context
    sample: _Rays
    full_residuals: bool
    tested: dict
    quick_ctx: _Context
    cands: dict = field(default_factory=dict)
    summaries: dict = field(default_factory=dict)
    n_of: dict = field(default_factory=dict)
    sv: np.ndarray | None = None
    chosen: str | None = None

    @classmethod
    def start(cls, fr: _Frame, tols: _Tolerances, seed: int, full_residuals: bool, rays=None):
        """The context and subsamples (in normalised units: tol / extent, lever / extent),
        the pencil's type at the tolerance, and which candidates N rays can test: a class
        only when ``N * per_ray > params`` (:data:`CANDIDATES`)."""
        ctx, sample = _context(fr, seed, tols.tol / fr.s, tols.lever / fr.s,
                               max(tols.tol / fr.s, 1e-12), rays)
        tested = {name: not params or fr.n * per_ray > params
                  for name, (_, per_ray, params) in _CANDIDATE_COUNTS.items()}
        # The fits that are only reported have no coarse stage.
        quick_ctx = dataclasses.replace(ctx, coarse=None)
        return cls(fr, tols, ctx, sample, full_residuals, tested, quick_ctx)

    @property
    def lever_n(self) -> float:
        return self.tols.lever / self.fr.s

    def accepted(self, name: str) -> bool:
        """Fitted, testable by N rays, within tol on all rays, and (two slits) distinguishable
        at the tolerance."""
        c, tol = self.cands[name], self.tols.tol
        return (c.reason is None and self.tested[name] and self.n_of[name] == self.fr.n
                and self.summaries[name]["rms_equiv"] <= tol
                and (c.separation is None or c.separation > _SEPARATION_MARGIN * tol))

    def fit_level(self, names: list):
        """Fit the candidates of one level and take their residuals on the subsample; until
        a level has decided, also on all rays for those that could decide, and choose.

        Once a level has decided, the less constrained candidates are only reported (unless
        ``full_residuals``, or for the linear complex of non-central rays): fitted on the
        coarse subsample, their residuals on the subsample (marked with its size)."""
        quick = self.chosen is not None and not self.full_residuals and not (
            self.chosen == "non_central" and LINEAR_COMPLEX in names)
        if quick:
            ctx, fit_on = self.quick_ctx, self.ctx.coarse or self.sample
        else:
            ctx, fit_on = self.ctx, self.sample
        for n in names:
            self.cands[n] = _FITTERS[n](self.fr, fit_on, ctx)
            if self.cands[n].reason is None:
                self.summaries[n] = _summary(self.cands[n].sample_sums(self.sample),
                                             self.sample.n, self.fr.s, self.lever_n)
                self.n_of[n] = self.sample.n
        if quick:
            return
        self._on_all_rays(names)
        ok = [n for n in names if n in CANDIDATES and self.accepted(n)]
        if ok and self.chosen is None:
            self.chosen = min(ok, key=lambda n: self.summaries[n]["rms_equiv"])

    def _on_all_rays(self, names: list):
        """One pass over all rays: the residuals of the level's candidates that could decide
        (within _SAMPLE_MARGIN x tol on the subsample; the others are far outside tol), and
        in the first pass the singular values (:func:`.candidates._singular_values`)."""
        todo = [n for n in names if self.cands[n].reason is None and self.n_of[n] < self.fr.n
                and (self.full_residuals
                     or self.summaries[n]["rms_equiv"] <= _SAMPLE_MARGIN * self.tols.tol)]
        if self.sv is None:   # measured once per ray set, whatever the tolerance
            self.sv = self.ctx.fits.get("singular_values")
        # A memoized candidate keeps its sums over all rays (``sums["all"]``) for the next
        # tolerance its ray set is classified at.
        new = [n for n in todo if "all" not in self.cands[n].sums]
        if new or self.sv is None:
            self._pass_over_all_rays(new)
        for n in todo:
            self.summaries[n] = _summary(self.cands[n].sums["all"], self.fr.n, self.fr.s,
                                         self.lever_n)
            self.n_of[n] = self.fr.n

    def _pass_over_all_rays(self, names: list):
        """The residual sums over all rays of the candidates ``names`` (kept as their
        ``sums["all"]``) and, if not yet measured, the singular values, in one pass."""
        acc = {n: {} for n in names}
        ss = np.zeros(6)
        for r in self.fr.chunks():
            for n in names:
                _accumulate(self.cands[n], [r], acc[n])
            if self.sv is None:
                ss += _sv_squares(r, self.ctx.V)
        if self.sv is None:
            self.sv = np.sort(np.sqrt(ss / self.fr.n))[::-1]
            self.ctx.fits["singular_values"] = self.sv
        for n in names:
            self.cands[n].sums["all"] = acc[n]

    def polish_chosen(self):
        """The chosen class's lines on all rays (:func:`_polished`)."""
        c = self.chosen
        self.cands[c], self.summaries[c] = _polished(self.fr, self.sample, self.cands[c],
                                                     self.summaries[c], self.lever_n)

    def result(self) -> Classification:
        """The :class:`Classification`: the chosen class, the linear complex, the null space
        at the tolerance, and every candidate's fit and residuals."""
        fr, tol, chosen = self.fr, self.tols.tol, self.chosen
        null_dim = int(np.sum(self.sv <= tol / fr.s))
        lc = chosen == "non_central" and self.accepted(LINEAR_COMPLEX)
        fits, residuals = self._reports()
        key = LINEAR_COMPLEX if lc else chosen
        fit = fits[key] if isinstance(fits[key], ClassFit) else None
        # Copies of what memoized candidates and the ray set's singular values share.
        return Classification(
            name=chosen, fit=fit, fits=fits,
            primitives=copy.deepcopy(self.cands[key].primitives),
            singular_values=self.sv.copy(), null_dim=null_dim, linear_complex=bool(lc), tol=tol,
            tol_default=self.tols.default, extent=fr.s, n_rays=fr.n,
            pencil=self.ctx.pencil_type if null_dim == 2 else None,
            pencil_form=self.ctx.pencil[1] if null_dim == 2 else None,
            untested=[n for n, t in self.tested.items() if not t], residuals=residuals,
            lever=self.tols.lever)

    def _reports(self):
        """Every candidate's report as :class:`Classification` gives it: the residuals (why it
        could not be fitted, or on how many rays when not all), and a :class:`_LazyFits` of
        its ClassFit (or dict), each canonical frame built only when asked for."""
        for name, c in self.cands.items():
            if c.reason is not None:
                self.summaries[name] = {"fitted": False, "reason": c.reason}
            elif self.n_of[name] < self.fr.n:
                self.summaries[name] = {**self.summaries[name], "n_rays": self.n_of[name]}
        makers, residuals = {}, {}
        for name, c in self.cands.items():
            sm = {k: v for k, v in self.summaries[name].items() if k != "rms_equiv"}
            if c.separation is not None:
                sm["separation"] = c.separation
            sm["tested"] = self.tested[name]
            residuals[name] = sm
            makers[name] = functools.partial(_fit_or_dict, c.name, c.primitives,
                                             c.reason is None, sm)
        return _LazyFits(makers), residuals


class _LazyFits(Mapping):
    """Candidate name -> ClassFit (or dict) of :attr:`Classification.fits`, each made on first
    access and kept: a canonical frame (:func:`.canonical.from_primitive`) costs about as
    much as a candidate's fit, and callers use the chosen class's alone (estimate's noise
    ladder classifies each view 4 times a pair). Read-only; pickles as a plain dict."""

    def __init__(self, makers: dict):
        self._makers = makers
        self._made = {}

    def __getitem__(self, name):
        if name not in self._made:
            self._made[name] = self._makers[name]()
        return self._made[name]

    def __iter__(self):
        return iter(self._makers)

    def __len__(self) -> int:
        return len(self._makers)

    def __repr__(self) -> str:
        return repr(dict(self.items()))

    def __reduce__(self):
        return (dict, (dict(self.items()),))


def _polished(fr: _Frame, sample: _Rays, cand: _Candidate, summary: dict, lever_n: float):
    """The candidate with its lines polished on all rays (:func:`_polish_lines`) and its
    summary over all rays, or the given ones if polishing does not lower the residual.

    Only lines fitted on a subsample smaller than the N rays are polished, and only when
    they do not already touch every ray to rounding (rms over 1e-13 x extent)."""
    if not (sample.n < fr.n and cand.lines is not None
            and summary["rms_equiv"] > 1e-13 * fr.s):
        return cand, summary
    new = cand.polished
    if new is None:   # kept with the candidate, with its sums over all rays
        new = cand.rebuild(_polish_lines(fr, cand.lines))
        new.sums["all"] = _accumulate(new, fr.chunks())
        cand.polished = new
    new_summary = _summary(new.sums["all"], fr.n, fr.s, lever_n)
    if new_summary["rms_equiv"] <= summary["rms_equiv"]:
        return new, new_summary
    return cand, summary


def _fit_or_dict(name: str, primitives: dict, fitted: bool, summary: dict):
    """A ClassFit with residuals for a fitted (``fitted``) model class ``name`` of primitive
    ``primitives`` (input frame), else a plain dict ``{"primitives", "residuals"}``; both
    with copies of what a memoized candidate shares."""
    if fitted and (name in MODEL_CLASSES or name == LINEAR_COMPLEX):
        try:
            res = {k: v for k, v in summary.items() if k in ("rms", "max", "units", "parts")}
            return _class_fit(name, primitives).with_residuals(**res)
        except InputError as e:
            summary = {**summary, "canonical_frame_error": str(e)}
    return {"primitives": copy.deepcopy(primitives), "residuals": summary}
