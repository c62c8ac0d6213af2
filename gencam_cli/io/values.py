"""The values a ray file carries, checked wherever they come from (CSV, HDF5, JSON): finite,
within :data:`MAX_ABS`, directions that can be normalised, Plücker rows that are lines, camera
numbers that are integers, rotations that are rotations. The first bad row is located only
when there is one (the all-good case is one flat pass over the arrays)."""

from __future__ import annotations

import numpy as np

from .. import plucker
from ..errors import InputError
from ..rays import Pose, RaySet

#: Largest accepted ``|a . b| / (|a| |b|)`` (the cosine between a and b) of a Plücker row.
#: Valid lines give 0 up to rounding: ~1e-16 for float64, ~1e-7 for float32, and at most
#: ~10^(1-p) for values printed with p significant digits, so 1e-5 accepts the 6 digits of
#: C's "%g" and C++ streams' default precision. Columns that are not a line at all (swapped,
#: mislabelled, another convention's moment mixed with directions) give values near 0.1-1.
#: An accepted row keeps its bits; its origin is the closest point of the line with direction
#: a and the part of b orthogonal to a (a relative change of the moment of at most 1e-5).
PLUCKER_TOL = 1e-5

#: Largest accepted ``max |R^T R - I|`` of a rotation read from a file: float64 output is at
#: ~1e-15; 1e-6 still accepts rotations typed or exported with about 7 significant digits.
ROTATION_TOL = 1e-6

#: Largest magnitude of any value read (coordinates, Plücker entries, a pose's t, and the
#: origins derived from Plücker lines), in file units. The estimators square and multiply
#: coordinates (moments, normal equations, fourth powers in the fits), which overflows float64
#: (1.8e308) from about 1e77 on; 1e30 leaves that headroom and is still ~1e4 times the size of
#: the observable universe in nanometres. Beyond it a file is rejected at read, with its row.
MAX_ABS = 1e30

#: Smallest accepted largest component of a ray's direction (a, or d): shorter directions
#: cannot be normalised without underflow (|d|^2 < 1e-60 is still exact in float64).
MIN_DIRECTION = 1e-30

# The two forms of a ray in files: CSV columns (suffix 1 or 2 per view in correspondences).
_FORM_COLUMNS = {
    "origins": ("ox", "oy", "oz", "dx", "dy", "dz"),
    "plucker": ("ax", "ay", "az", "bx", "by", "bz"),
}
_FORMS = tuple(_FORM_COLUMNS)


def _first(bad: np.ndarray) -> int | None:
    """Index of the first True entry of a 1-D mask, or None."""
    idx = np.flatnonzero(bad)
    return int(idx[0]) if len(idx) else None


def _first_not_finite(blocks: list[np.ndarray]) -> tuple[int, int] | None:
    """(row, column) of the first NaN or infinity in blocks of columns side by side, or None.

    The common all-finite case is one flat pass; rows are located only when one is bad.
    """
    if all(np.isfinite(b).all() for b in blocks):
        return None
    bad = ~np.isfinite(np.concatenate(blocks, axis=1))
    row = _first(bad.any(axis=1))
    return row, int(np.flatnonzero(bad[row])[0])


def _first_beyond(blocks: list[np.ndarray]) -> tuple[int, int] | None:
    """(row, column) of the first value of magnitude above :data:`MAX_ABS`, or None."""
    if all(np.abs(b).max(initial=0.0) <= MAX_ABS for b in blocks):
        return None
    big = np.abs(np.concatenate(blocks, axis=1)) > MAX_ABS
    row = _first(big.any(axis=1))
    return row, int(np.flatnonzero(big[row])[0])


def _first_short(v: np.ndarray) -> int | None:
    """The first row of an (N, 3) direction array whose largest |component| is below
    :data:`MIN_DIRECTION` but not all 0 (those have their own message), or None."""
    return _first((np.abs(v).max(axis=1) < MIN_DIRECTION) & ~_all_zero(v))


def _all_zero(v: np.ndarray) -> np.ndarray:
    """Rows of an (N, 3) array whose three entries are all 0 (column tests: no squaring, so
    tiny vectors are not mistaken for zero)."""
    return (v[:, 0] == 0) & (v[:, 1] == 0) & (v[:, 2] == 0)


def _rays_from_values(blocks: list[np.ndarray], form: str, camera, at) -> RaySet:
    """A RaySet from the arrays of one form, checked.

    Parameters
    ----------
    blocks : list of ndarray
        ``[origins (N, 3), directions (N, 3)]`` for form "origins", ``[lines (N, 6)]`` (the
        paper's (a, b)) for form "plucker"; kept bit for bit.
    form : {"origins", "plucker"}
    camera : ndarray, shape (N,), or None
        Camera numbers as read (any numeric dtype); must be integral.
    at : callable (row, column) -> str
        The location prefix of a message: ``column`` is 0..5 (ox..dz or ax..bz), 6 for the
        camera column, or None for the whole row.
    """
    _check_entries(blocks, at)
    direction = blocks[1] if form == "origins" else blocks[0][:, :3]
    # Every direction long enough (|d|^2 >= 3 MIN_DIRECTION^2: then its largest component is
    # not below MIN_DIRECTION, and it is not all 0): one flat pass; else the row checks.
    long_enough = bool(np.einsum("ij,ij->i", direction, direction).min(initial=np.inf)
                       >= 3.0 * MIN_DIRECTION ** 2)
    i = None if long_enough else _first_short(direction)
    if i is not None:
        raise InputError(f"{at(i, None)}: direction too short to normalise (largest component "
                         f"below {MIN_DIRECTION:g})")
    if form == "origins":
        rays = _rays_from_origins(*blocks, at, zero_checked=long_enough)
        derived, what = rays.plucker, "its Plücker coordinates d x o"
    else:
        rays = _rays_from_lines(*blocks, at, zero_checked=long_enough)
        derived, what = rays.origins, "its origin (b x a)/|a|^2"
    if not _within(derived):
        with np.errstate(invalid="ignore"):
            beyond = ~(np.abs(derived) <= MAX_ABS)
        i = _first(beyond.any(axis=1))
        if i is not None:
            raise InputError(f"{at(i, None)}: values out of range: {what} exceeds "
                             f"{MAX_ABS:g} in magnitude")
    return rays if camera is None else rays.with_camera(_camera_numbers(camera, at))


def _within(a: np.ndarray) -> bool:
    """Every entry of ``a`` finite and within :data:`MAX_ABS` in magnitude: two flat
    reductions without temporaries (a NaN makes both comparisons false)."""
    return a.size == 0 or bool(a.max() <= MAX_ABS and a.min() >= -MAX_ABS)


def _check_entries(blocks: list[np.ndarray], at) -> None:
    """InputError at the first NaN or infinity, else at the first value beyond :data:`MAX_ABS`,
    of ``blocks`` (arrays of shape (N, k), side by side)."""
    if all(_within(b) for b in blocks):
        return
    bad = _first_not_finite(blocks)
    if bad is not None:
        raise InputError(f"{at(*bad)}: NaN or infinite value")
    bad = _first_beyond(blocks)
    if bad is not None:
        value = float(np.concatenate(blocks, axis=1)[bad])
        raise InputError(f"{at(*bad)}: value {value:.3g} out of range (|value| > {MAX_ABS:g} "
                         f"file units)")


def _rays_from_origins(origins: np.ndarray, directions: np.ndarray, at,
                       zero_checked: bool = False) -> RaySet:
    """Rays ``o + lambda d`` from origins and directions (N, 3) each, file units; the Plücker
    lines ``(d, d x o)`` are derived (an overflow there is reported by the caller).
    ``zero_checked``: the caller knows no direction is all 0."""
    i = None if zero_checked else _first(_all_zero(directions))
    if i is not None:
        raise InputError(f"{at(i, None)}: zero-length direction (dx, dy, dz all 0)")
    with np.errstate(over="ignore", invalid="ignore"):   # overflow is reported by the caller
        return RaySet.from_origins(origins, directions, None)


def _rays_from_lines(lines: np.ndarray, at, zero_checked: bool = False) -> RaySet:
    """Rays from the paper's Plücker lines ``(a, b)`` (N, 6), checked to be lines (``a . b``
    = 0 within :data:`PLUCKER_TOL` of ``|a||b|``); the origins ``(b x a)/|a|^2`` are derived.
    ``zero_checked``: the caller knows no direction a is all 0."""
    i = None if zero_checked else _first(_all_zero(lines[:, :3]))
    if i is not None:
        raise InputError(f"{at(i, None)}: zero direction a (ax, ay, az all 0): a line at "
                         f"infinity is not a ray")
    with np.errstate(over="ignore", invalid="ignore"):
        cosine = np.abs(plucker.plucker_residual(lines))
    i = _first(~(cosine <= PLUCKER_TOL))
    if i is not None:
        raise InputError(
            f"{at(i, None)}: not a line: |a.b|/(|a||b|) = {cosine[i]:.3g} exceeds "
            f"{PLUCKER_TOL:g} (Plücker columns must hold the paper's (a, b) = (d, d x o))")
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        return RaySet.from_plucker(lines, None)


def _camera_numbers(camera, at) -> np.ndarray:
    """Camera numbers (N,) as int64; floats must be integers below 2**53 in magnitude, the
    largest that float64 (every CSV value) holds exactly, and unsigned integers must fit in
    int64 (InputError at the first that does not, in column 6 of ``at``)."""
    camera = np.asarray(camera)
    if camera.dtype.kind == "f":
        integral = np.isfinite(camera) & (camera == np.round(camera))
        i = _first(~(integral & (np.abs(camera) < 2.0**53)))
        if i is not None and integral[i]:
            raise InputError(f"{at(i, 6)}: camera number {float(camera[i]):.3g} is out of "
                             f"range: camera numbers must be below 2**53 = {2**53} in "
                             f"magnitude, the integers a float64 holds exactly")
        if i is not None:
            raise InputError(f"{at(i, 6)}: camera number {float(camera[i])!r} is not an integer")
    if camera.dtype.kind == "u":
        i = _first(camera > np.iinfo(np.int64).max)
        if i is not None:
            raise InputError(f"{at(i, 6)}: camera number {int(camera[i])} is out of range of "
                             f"a 64-bit signed integer")
    return camera.astype(np.int64)


def _checked_pose(R, t, where: str) -> Pose:
    """A Pose from numeric arrays, after checking shapes, finiteness and that R is a rotation."""
    R = np.asarray(R, dtype=float)
    t = np.asarray(t, dtype=float)
    if R.shape != (3, 3):
        raise InputError(f"{where}: R must have shape (3, 3), got {R.shape}")
    if t.shape != (3,):
        raise InputError(f"{where}: t must have shape (3,), got {t.shape}")
    for key, arr in (("R", R), ("t", t)):
        if not np.isfinite(arr).all():
            raise InputError(f"{where}: {key} has NaN or infinite entries")
    if np.abs(t).max() > MAX_ABS:
        raise InputError(f"{where}: t = {t.tolist()} is out of range (|t_i| > {MAX_ABS:g} "
                         f"file units)")
    if np.abs(R).max() > 2:                              # far off, and R^T R could overflow
        raise InputError(f"{where}: R is not a rotation: an entry of magnitude "
                         f"{np.abs(R).max():.3g} exceeds 1")
    orth = float(np.max(np.abs(R.T @ R - np.eye(3))))
    if orth > ROTATION_TOL:
        raise InputError(f"{where}: R is not a rotation: max|R^T R - I| = {orth:.3g} exceeds "
                         f"{ROTATION_TOL:g}")
    if np.linalg.det(R) < 0:
        raise InputError(f"{where}: R is a reflection (det R = -1), not a rotation")
    return Pose(R, t)
