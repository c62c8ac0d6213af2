"""Ray files: the only module of gencam that parses or writes files (CONVENTIONS.md, "Files").

Formats
-------
CSV
    A header row names the columns, in any order; lines starting with ``#`` are comments
    (as is anything after a ``#`` on a line); blank lines are skipped. Header names are read
    without surrounding spaces or quotes and case-insensitively; columns gencam does not know
    are ignored (so exports may carry ids or pixel coordinates beside the rays).

    - one ray set: ``ox,oy,oz,dx,dy,dz`` (origin, direction) or ``ax,ay,az,bx,by,bz`` (the
      paper's Plücker ``(a, b) = (d, d x o)``); optional ``camera`` (int).
    - correspondences: the same names with suffix ``1`` (view 1) and ``2`` (view 2), optional
      ``cam1``, ``cam2``. Each view may be in either form independently (a calibration tool
      may export one camera as origins and the other as Plücker lines); a view must not carry
      both forms.

    The ground truth of a CSV correspondence set lives beside it in ``NAME.truth.json``
    (:func:`truth_path`), a JSON object with at least ``"R"`` and ``"t"``.
HDF5
    A ray set is a group (or the file root) holding ``origins`` (N x 3) and ``directions``
    (N x 3), or ``plucker`` (N x 6); optional ``camera`` (N,). A correspondence set is a group
    holding ray sets ``view1`` and ``view2`` of equal length and optionally a group ``truth``
    with ``R`` (3 x 3) and ``t`` (3).

Paths: ``-`` reads CSV from standard input / writes CSV to standard output; ``file.h5:/group``
names an HDF5 group (a ``group=`` argument, if also given, is taken relative to it). Files are
recognised as HDF5 by their signature when read and by the suffix ``.h5`` / ``.hdf5`` when
written.

Values are kept exactly as read in the form the file gives (:meth:`RaySet.from_origins` and
:meth:`RaySet.from_plucker` keep their arrays bit for bit), and CSV floats are written with 17
significant digits, so a file written in the form it was read in round-trips exactly. Writes
to regular files are atomic: a temporary file beside the target, then ``os.replace``
(:func:`atomic_path`: a symlink's target is replaced, devices and FIFOs are written as
streams, read-only files are refused).

Values beyond :data:`MAX_ABS` in magnitude, and directions shorter than
:data:`MIN_DIRECTION`, are rejected at read: the computations would overflow.

Every reader error is an :class:`~gencam_cli.errors.InputError` with one line naming the file
and the line (CSV, counted as the user counts lines in the file, from 1) or the dataset and row
(HDF5, rows counted from 0 as h5py and numpy index them).
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import posixpath
import re
import shutil
import stat
import sys
import tempfile
import types
import warnings

import h5py
import numpy as np

from .. import plucker
from ..errors import InputError
from ..rays import CorrespondenceSet, Pose, RaySet

#: Suffixes that make :func:`write_rays` / :func:`write_correspondences` write HDF5.
HDF5_SUFFIXES = (".h5", ".hdf5")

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

#: CSV float format: 17 significant digits round-trip every float64 exactly.
CSV_FLOAT = "%.17g"

# Rows formatted per string operation when writing CSV: large enough that the per-chunk Python
# overhead vanishes, small enough that the chunk's text stays a few tens of MB.
_CSV_CHUNK_ROWS = 20_000

# Bytes per block when counting the fields of every line (_CsvFile._check_field_counts).
_COUNT_BLOCK = 1 << 23

_FORM_COLUMNS = {
    "origins": ("ox", "oy", "oz", "dx", "dy", "dz"),
    "plucker": ("ax", "ay", "az", "bx", "by", "bz"),
}
_FORMS = tuple(_FORM_COLUMNS)
_STDIN_NAME = "<stdin>"


# --------------------------------------------------------------------------------------------
# Paths


def is_hdf5_path(path: str) -> bool:
    """True when ``path`` (without any ``:/group``) names HDF5 output by its suffix."""
    return path != "-" and path.lower().endswith(HDF5_SUFFIXES)


def split_path(path: str, group: str | None = None) -> tuple[str, str | None]:
    """Split ``file.h5:/group/path`` into the file and an absolute group path.

    Parameters
    ----------
    path : str
        A file, ``-``, or ``file:/group``. A path that exists as a file is never split (file
        names may contain ``:``); otherwise it is split at the first ``:`` whose left part is an
        existing file or ends in an HDF5 suffix.
    group : str, optional
        A group, relative to the group in ``path`` (or absolute).

    Returns
    -------
    file : str
    group : str or None
        Normalised absolute group (``"/a/b"``), or None for the file root.
    """
    file, in_path = path, None
    if path != "-" and not os.path.exists(path):
        for m in re.finditer(":", path):
            left = path[:m.start()]
            if left and (os.path.isfile(left) or left.lower().endswith(HDF5_SUFFIXES)):
                file, in_path = left, path[m.end():]
                break
    parts = [g for g in (in_path, group) if g]
    if not parts:
        return file, None
    joined = posixpath.normpath(posixpath.join("/", *parts))
    return file, (None if joined in ("/", "//") else joined)


def _stdin_bytes() -> bytes:
    """All of standard input, as bytes."""
    stream = getattr(sys.stdin, "buffer", None)
    if stream is None:                                   # already text (e.g. io.StringIO)
        return sys.stdin.read().encode("utf-8")
    return stream.read()


def _read_stdin() -> str:
    """All of standard input as text (UTF-8, a byte-order mark dropped)."""
    try:
        return _stdin_bytes().decode("utf-8-sig")
    except UnicodeDecodeError:
        raise InputError(f"{_STDIN_NAME}: not text (UTF-8)") from None


def _display(file: str) -> str:
    return _STDIN_NAME if file == "-" else file


def _set_name(file: str, group: str | None) -> str:
    """``file`` or ``file:/group``: where a set came from, for messages and batch records."""
    return _display(file) if group is None else f"{_display(file)}:{group}"


def truth_path(csv_path: str) -> str:
    """Where the ground truth of a CSV correspondence file lives: ``dir/NAME.truth.json`` for
    ``dir/NAME.csv`` (the last suffix, if any, replaced)."""
    root, _ = os.path.splitext(csv_path)
    return root + ".truth.json"


def is_hdf5(path: str) -> bool:
    """True when ``path`` (``file`` or ``file:/group``) is an existing HDF5 file (by signature)."""
    file, _ = split_path(path)
    return file != "-" and os.path.isfile(file) and h5py.is_hdf5(file)


def _input_kind(file: str, group: str | None) -> str:
    """'csv' or 'hdf5' for a file to read; InputError if it cannot be read at all."""
    if file == "-":
        if group is not None:
            raise InputError(f"{_STDIN_NAME}: standard input is read as CSV, which has no "
                             f"groups (got group {group})")
        return "csv"
    if not os.path.exists(file):
        raise InputError(f"{file}: no such file")
    if os.path.isdir(file):
        raise InputError(f"{file}: is a directory, not a ray file")
    try:
        with open(file, "rb") as f:
            f.read(1)
    except OSError as e:
        raise InputError(f"{file}: cannot read: {e.strerror or e}") from None
    if h5py.is_hdf5(file):
        return "hdf5"
    if file.lower().endswith(HDF5_SUFFIXES):
        raise InputError(f"{file}: not an HDF5 file (no HDF5 signature)")
    if group is not None:
        raise InputError(f"{file}: groups apply only to HDF5 files; this one is read as CSV "
                         f"(got group {group})")
    return "csv"


# --------------------------------------------------------------------------------------------
# Validation shared by CSV and HDF5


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
    bad = _first_not_finite(blocks)
    if bad is not None:
        raise InputError(f"{at(*bad)}: NaN or infinite value")
    bad = _first_beyond(blocks)
    if bad is not None:
        value = float(np.concatenate(blocks, axis=1)[bad])
        raise InputError(f"{at(*bad)}: value {value:.3g} out of range (|value| > {MAX_ABS:g} "
                         f"file units)")
    direction = blocks[1] if form == "origins" else blocks[0][:, :3]
    i = _first_short(direction)
    if i is not None:
        raise InputError(f"{at(i, None)}: direction too short to normalise (largest component "
                         f"below {MIN_DIRECTION:g})")
    if form == "origins":
        origins, directions = blocks
        i = _first(_all_zero(directions))
        if i is not None:
            raise InputError(f"{at(i, None)}: zero-length direction (dx, dy, dz all 0)")
        with np.errstate(over="ignore", invalid="ignore"):   # overflow is reported below
            rays = RaySet.from_origins(origins, directions, None)
        derived, what = rays.plucker, "its Plücker coordinates d x o"
    else:
        (lines,) = blocks
        i = _first(_all_zero(lines[:, :3]))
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
            rays = RaySet.from_plucker(lines, None)
        derived, what = rays.origins, "its origin (b x a)/|a|^2"
    with np.errstate(invalid="ignore"):
        beyond = ~(np.abs(derived) <= MAX_ABS)
    i = _first(beyond.any(axis=1))
    if i is not None:
        raise InputError(f"{at(i, None)}: values out of range: {what} exceeds {MAX_ABS:g} in "
                         f"magnitude")
    if camera is None:
        return rays
    camera = np.asarray(camera)
    if camera.dtype.kind == "f":
        i = _first(~(np.isfinite(camera) & (camera == np.round(camera))
                     & (np.abs(camera) < 2.0**53)))
        if i is not None:
            raise InputError(f"{at(i, 6)}: camera number {float(camera[i])!r} is not an integer")
    return rays.with_camera(camera.astype(np.int64))


def _json_numbers(value, shape: tuple, key: str, where: str) -> np.ndarray:
    """A JSON value (nested lists) as a float array of ``shape``; InputError otherwise."""
    def bad(entry):
        return entry is None or isinstance(entry, bool) or not isinstance(entry, (int, float))

    if value is None:
        raise InputError(f"{where}: {key} is null")
    try:
        arr = np.array(value, dtype=object)
    except ValueError:
        arr = None
    if arr is None or arr.shape != shape:
        got = "ragged" if arr is None else (arr.shape if arr.ndim else type(value).__name__)
        raise InputError(f"{where}: {key} must have shape {shape}, got {got}")
    flat = arr.reshape(-1)
    for k, entry in enumerate(flat):
        index = list(map(int, np.unravel_index(k, shape)))
        if bad(entry):
            shown = json.dumps(entry)
            shown = shown if len(shown) <= 40 else shown[:37] + "..."
            raise InputError(f"{where}: {key}{index} is {shown}, not a number")
        # Python ints are exact and unbounded: compare before converting (10**400 would
        # raise OverflowError in float()).
        if isinstance(entry, int) and abs(entry) > MAX_ABS:
            raise InputError(f"{where}: {key}{index} is an integer of {len(str(abs(entry)))} "
                             f"digits, out of range (|value| > {MAX_ABS:g})")
    return np.array(flat.tolist(), dtype=float).reshape(shape)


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


# --------------------------------------------------------------------------------------------
# CSV reading


class _CsvFile:
    """A CSV file (or buffered standard input) whose header has been read.

    ``header`` holds the normalised column names, ``header_line`` the header's 1-based line.
    """

    def __init__(self, file: str):
        self.file = file
        self.name = _display(file)
        # Standard input is kept as bytes and decoded as it is parsed: as str (or in an
        # io.StringIO, 4 bytes a character) a large CSV would take several times its size.
        self._stdin = _stdin_bytes() if file == "-" else None
        self._line_numbers = None
        self.header_line, self.header = self._read_header()

    def lines(self):
        """The file's lines, from the first (for the header scan and error diagnosis)."""
        if self._stdin is not None:
            return io.TextIOWrapper(io.BytesIO(self._stdin), encoding="utf-8-sig")
        return open(self.file, encoding="utf-8-sig")

    def _read_header(self):
        commented = None
        try:
            with self.lines() as f:
                for number, line in enumerate(f, start=1):
                    content = line.split("#", 1)[0].strip()
                    if not content:
                        if line.lstrip().startswith("#") and "," in line and commented is None:
                            commented = number
                        continue
                    cells = [c.strip().strip("\"'").lower() for c in content.split(",")]
                    if any(_is_number(c) for c in cells):
                        raise InputError(
                            f"{self.name}: line {number}: expected a header row naming the "
                            f"columns (e.g. ox,oy,oz,dx,dy,dz), got data {content[:40]!r}")
                    return number, cells
        except UnicodeDecodeError:
            what = "not text (UTF-8)" if self._stdin is not None else \
                "not a text (UTF-8) CSV file, nor HDF5"
            raise InputError(f"{self.name}: {what}") from None
        hint = ""
        if commented is not None:
            hint = (f" (line {commented} looks like a header written as a '#' comment, as "
                    f"numpy.savetxt does; remove the '#')")
        raise InputError(f"{self.name}: empty file: no header row and no data rows{hint}")

    def index(self, column: str) -> int:
        """Position of ``column`` in the header; InputError if it appears twice."""
        where = [k for k, c in enumerate(self.header) if c == column]
        if len(where) > 1:
            raise InputError(f"{self.name}: line {self.header_line}: column {column} appears "
                             f"{len(where)} times")
        return where[0]

    def has(self, column: str) -> bool:
        return column in self.header

    def load(self, columns: list[str]) -> np.ndarray:
        """The data rows of ``columns``, shape (N, len(columns)), float64, in that order.

        Parsed by numpy's C reader without a Python loop per row; only when it fails is the
        file walked again to say which line and column is wrong.
        """
        usecols = [self.index(c) for c in columns]
        # All-known columns: read every field so that numpy also checks each row's field count;
        # otherwise the counts are checked apart (numpy's usecols reads short and long rows).
        every = sorted(usecols) == list(range(len(self.header)))
        if not every:
            self._check_field_counts()
        source = self.lines() if self._stdin is not None else self.file
        try:
            values = self._loadtxt(source, None if every else usecols)
        except UnicodeDecodeError:                       # a ValueError too: caught first
            raise InputError(f"{self.name}: line {self._first_undecodable_line()}: not text "
                             f"(UTF-8)") from None
        except ValueError as e:
            self._diagnose(usecols, every)
            # No line is malformed: numpy stops at lines of spaces only, which are blank here.
            try:
                with self.lines() as f:
                    values = self._loadtxt((line for line in f if line.strip()),
                                           None if every else usecols)
            except ValueError:
                raise InputError(f"{self.name}: {_one_line(e)}") from None
        if len(values) == 0:
            raise InputError(f"{self.name}: no data rows after the header "
                             f"(line {self.header_line})")
        if every and values.shape[1] != len(self.header):
            # numpy takes the field count from the first data row, not from the header.
            self._diagnose(usecols, every)
        if every and usecols != list(range(len(usecols))):
            values = values[:, usecols]
        return values

    def _loadtxt(self, source, usecols) -> np.ndarray:
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message=".*input contained no data")
            skip = self.header_line if not isinstance(source, types.GeneratorType) else \
                self._nonblank_header_lines()
            return np.loadtxt(source, dtype=np.float64, delimiter=",", comments="#",
                              skiprows=skip, ndmin=2, encoding="utf-8-sig", usecols=usecols)

    def _nonblank_header_lines(self) -> int:
        """Lines up to the header that are not blank (what to skip in a blank-free stream)."""
        with self.lines() as f:
            return sum(1 for number, line in zip(range(self.header_line), f) if line.strip())

    def _check_field_counts(self) -> None:
        """Raise the InputError for the first data line whose field count differs from the
        header's. Commas and newlines are counted by numpy over the raw bytes, chunk by chunk;
        only lines that look wrong (or hold a '#') are looked at in Python."""
        want = len(self.header) - 1
        binary = io.BytesIO(self._stdin) if self._stdin is not None else open(self.file, "rb")
        with binary:
            number, carry = 0, b""
            while True:
                block = binary.read(_COUNT_BLOCK)
                data = carry + block
                end = data.rfind(b"\n") + 1 if block else len(data)
                if not end:                              # no line ends yet: read on / done
                    carry = data
                    if block:
                        continue
                    return
                chunk, carry = data[:end], data[end:]
                arr = np.frombuffer(chunk, dtype=np.uint8)
                ends = np.flatnonzero(arr == 10)
                if not len(ends) or ends[-1] != len(arr) - 1:
                    ends = np.append(ends, len(arr) - 1)
                commas = np.diff(np.searchsorted(np.flatnonzero(arr == 44), ends, "right"),
                                 prepend=0)
                hashes = np.diff(np.searchsorted(np.flatnonzero(arr == 35), ends, "right"),
                                 prepend=0)
                starts = np.concatenate([[0], ends[:-1] + 1])
                for k in np.flatnonzero((commas != want) | (hashes > 0)):
                    line_number = number + int(k) + 1
                    if line_number <= self.header_line:
                        continue
                    line = chunk[starts[k]:ends[k] + 1].decode("utf-8", "replace")
                    content = line.split("#", 1)[0]
                    if content.strip() and content.count(",") != want:
                        raise InputError(f"{self.name}: line {line_number}: "
                                         f"{content.count(',') + 1} fields, the header has "
                                         f"{len(self.header)}")
                number += len(ends)

    def _diagnose(self, usecols: list[int], every: bool) -> None:
        """Raise the InputError for the first malformed data line (called only on failure)."""
        need = max(usecols) + 1
        with self.lines() as f:
            for number, line in enumerate(f, start=1):
                content = line.split("#", 1)[0]
                if number <= self.header_line or not content.strip():
                    continue
                fields = content.split(",")
                if len(fields) < need or (every and len(fields) != len(self.header)):
                    raise InputError(f"{self.name}: line {number}: {len(fields)} fields, the "
                                     f"header has {len(self.header)}")
                for k in usecols:
                    if not _is_number(fields[k]):
                        raise InputError(
                            f"{self.name}: line {number}, column {self.header[k]}: cannot "
                            f"read {fields[k].strip()!r} as a number")

    def _first_undecodable_line(self) -> int | str:
        """The 1-based number of the first line that is not UTF-8 (error path only)."""
        binary = io.BytesIO(self._stdin) if self._stdin is not None else open(self.file, "rb")
        with binary:
            for number, line in enumerate(binary, start=1):
                try:
                    line.decode("utf-8")
                except UnicodeDecodeError:
                    return number
        return "?"

    def line_of(self, row: int) -> int:
        """The 1-based file line of data row ``row`` (computed on the first error only)."""
        if self._line_numbers is None:
            numbers = []
            with self.lines() as f:
                for number, line in enumerate(f, start=1):
                    if number > self.header_line and line.split("#", 1)[0].strip():
                        numbers.append(number)
            self._line_numbers = numbers
        return self._line_numbers[row]


def _is_number(cell: str) -> bool:
    try:
        float(cell)
    except ValueError:
        return False
    return True


def _csv_view_form(csv: _CsvFile, suffix: str, label: str) -> str:
    """The form ('origins' or 'plucker') of the rays with column suffix ``suffix``."""
    present = {form: [c + suffix for c in cols if csv.has(c + suffix)]
               for form, cols in _FORM_COLUMNS.items()}
    if present["origins"] and present["plucker"]:
        raise InputError(f"{csv.name}: {label} has both origin/direction columns "
                         f"({','.join(present['origins'])}) and Plücker columns "
                         f"({','.join(present['plucker'])}); keep one form")
    for form, cols in _FORM_COLUMNS.items():
        if present[form]:
            missing = [c + suffix for c in cols if not csv.has(c + suffix)]
            if missing:
                raise InputError(f"{csv.name}: missing column{'s' * (len(missing) > 1)} "
                                 f"{','.join(missing)} ({label} has "
                                 f"{','.join(present[form])})")
            return form
    want = " or ".join(",".join(c + suffix for c in cols) for cols in _FORM_COLUMNS.values())
    raise InputError(f"{csv.name}: no columns for {label}: need {want}")


def _csv_layout(csv: _CsvFile) -> str:
    """'rays' (unsuffixed columns) or 'correspondences' (suffixes 1 and 2)."""
    names = [c for cols in _FORM_COLUMNS.values() for c in cols]
    plain = any(csv.has(c) for c in names + ["camera"])
    paired = any(csv.has(c) for c in [n + s for n in names for s in "12"] + ["cam1", "cam2"])
    if plain and paired:
        raise InputError(f"{csv.name}: mixes one-ray-set columns (ox.. or ax..) with "
                         f"correspondence columns (ox1.. or ax1..)")
    if not (plain or paired):
        hint = ""
        if len(csv.header) == 1 and any(sep in csv.header[0] for sep in ";\t "):
            hint = "; columns must be separated by commas"
        raise InputError(f"{csv.name}: line {csv.header_line}: no ray columns: need "
                         f"ox,oy,oz,dx,dy,dz or ax,ay,az,bx,by,bz (one ray set), or the same "
                         f"with suffixes 1 and 2 (correspondences){hint}")
    return "rays" if plain else "correspondences"


def _csv_rays(csv: _CsvFile, suffix: str, camera_column: str, label: str):
    """The columns to load for one view, and a function turning loaded values into a RaySet."""
    form = _csv_view_form(csv, suffix, label)
    columns = [c + suffix for c in _FORM_COLUMNS[form]]
    if csv.has(camera_column):
        columns.append(camera_column)

    def build(values: np.ndarray) -> RaySet:
        def at(row, column):
            where = f"{csv.name}: line {csv.line_of(row)}"
            return where if column is None else f"{where}, column {columns[column]}"

        camera = values[:, 6] if len(columns) == 7 else None
        blocks = [values[:, :6]] if form == "plucker" else [values[:, :3], values[:, 3:6]]
        return _rays_from_values(blocks, form, camera, at)

    return columns, build


def _read_csv_rays(file: str, view: int | None) -> RaySet:
    csv = _CsvFile(file)
    if _csv_layout(csv) == "rays":
        if view == 2:
            raise InputError(f"{csv.name}: holds one ray set, not correspondences; there is "
                             f"no view 2")
        columns, build = _csv_rays(csv, "", "camera", "the ray set")
        return build(csv.load(columns))
    # Both views are read and checked: a file whose other view is broken is a broken file.
    views = _csv_views(csv)
    return views[0] if view in (None, 1) else views[1]


def _csv_views(csv: _CsvFile) -> tuple[RaySet, RaySet]:
    """Both views of a correspondence CSV, each checked."""
    columns1, build1 = _csv_rays(csv, "1", "cam1", "view 1")
    columns2, build2 = _csv_rays(csv, "2", "cam2", "view 2")
    values = csv.load(columns1 + columns2)
    return build1(values[:, :len(columns1)]), build2(values[:, len(columns1):])


def _read_csv_correspondences(file: str) -> CorrespondenceSet:
    csv = _CsvFile(file)
    if _csv_layout(csv) == "rays":
        raise InputError(f"{csv.name}: holds one ray set (columns ox.. or ax..), not "
                         f"correspondences (columns ox1..dz2 or ax1..bz2)")
    view1, view2 = _csv_views(csv)
    truth = None
    if file != "-" and os.path.isfile(truth_path(file)):
        truth = read_pose(truth_path(file))
    return CorrespondenceSet(view1, view2, truth, _set_name(file, None))


# --------------------------------------------------------------------------------------------
# HDF5 reading


#: What h5py raises for a corrupt or unreadable file: HDF5 library errors are mapped to
#: OSError, KeyError (a bad object header), RuntimeError (a failed group visit), ValueError
#: and TypeError (a datatype it cannot convert).
_H5_ERRORS = (OSError, KeyError, RuntimeError, ValueError, TypeError)

#: A dataset declaring more than this many bytes must store at least 1/_H5_MAX_RATIO of them:
#: measured rays compress 1-3 times, so a dataset whose data are almost all missing (never
#: written, or a dimension bit-flipped to 1e10 rows) is corrupt, not worth a 200 GB read.
_H5_SMALL = 1 << 20
_H5_MAX_RATIO = 1000


@contextlib.contextmanager
def _open_h5(file: str):
    try:
        f = h5py.File(file, "r")
    except _H5_ERRORS as e:
        raise InputError(f"{file}: cannot open as HDF5: {_one_line(e)}") from None
    try:
        yield f
    except InputError:
        raise
    except _H5_ERRORS as e:                              # a corrupt dataset, a broken link
        raise InputError(f"{file}: cannot read HDF5 data: {_one_line(e)}") from None
    finally:
        try:
            f.close()
        except _H5_ERRORS:
            pass


def _one_line(error: Exception) -> str:
    """The first line of a library's error message (messages here are one line), shortened
    to 200 characters."""
    lines = str(error).strip().strip("'\"").splitlines()
    line = lines[0] if lines else type(error).__name__
    return line if len(line) <= 200 else line[:197] + "..."


def _h5_group(f: h5py.File, file: str, group: str | None) -> h5py.Group:
    if group is None:
        return f
    obj = f.get(group)
    if obj is None:
        raise InputError(f"{file}: no group {group}")
    if not isinstance(obj, h5py.Group):
        raise InputError(f"{file}:{group}: is a dataset, not a group")
    return obj


def _h5_numbers(g: h5py.Group, key: str, where: str) -> h5py.Dataset:
    """Dataset ``key`` of ``g`` (not yet read), checked to hold numbers."""
    obj = g.get(key)
    if obj is None:
        raise InputError(f"{where}: no dataset {key}")
    if not isinstance(obj, h5py.Dataset):
        raise InputError(f"{where}/{key}: is a group, not a dataset")
    if obj.dtype.kind not in "fiu":
        raise InputError(f"{where}/{key}: holds {obj.dtype}, not numbers")
    return obj


def _h5_dataset(g: h5py.Group, key: str, ncols: int | None, where: str) -> np.ndarray:
    """Dataset ``key`` of ``g``, checked to be numeric with shape (N, ncols) or (N,)."""
    obj = _h5_numbers(g, key, where)
    want = "(N,)" if ncols is None else f"(N, {ncols})"
    if obj.ndim != (1 if ncols is None else 2) or (ncols is not None and obj.shape[1] != ncols):
        raise InputError(f"{where}/{key}: expected shape {want}, got {obj.shape}")
    declared = obj.size * obj.dtype.itemsize
    stored = obj.id.get_storage_size()
    if declared > _H5_SMALL and declared > _H5_MAX_RATIO * stored:
        raise InputError(f"{where}/{key}: declares {obj.shape[0]} rows ({declared:.3g} bytes) "
                         f"but stores {stored} bytes: never written, truncated or corrupt")
    try:
        return obj[()]
    except MemoryError:
        raise InputError(f"{where}/{key}: {obj.shape[0]} rows ({declared:.3g} bytes) do not "
                         f"fit in memory") from None


def _h5_location(group: h5py.Group, file: str) -> str:
    return file if group.name == "/" else f"{file}:{group.name}"


def _h5_rays(g: h5py.Group, file: str) -> RaySet:
    """The ray set held by group ``g``, checked."""
    where = _h5_location(g, file)
    has = {key: key in g for key in ("origins", "directions", "plucker", "camera")}
    if has["plucker"] and (has["origins"] or has["directions"]):
        raise InputError(f"{where}: holds both plucker and origins/directions; keep one form")
    if has["plucker"]:
        form = "plucker"
        blocks = [_h5_dataset(g, "plucker", 6, where)]
        datasets = ["plucker"] * 6
        columns = list(range(6))
    elif has["origins"] and has["directions"]:
        form = "origins"
        blocks = [_h5_dataset(g, "origins", 3, where), _h5_dataset(g, "directions", 3, where)]
        if len(blocks[0]) != len(blocks[1]):
            raise InputError(f"{where}: origins has {len(blocks[0])} rows, directions has "
                             f"{len(blocks[1])}")
        datasets = ["origins"] * 3 + ["directions"] * 3
        columns = [0, 1, 2, 0, 1, 2]
    else:
        lone = [k for k in ("origins", "directions") if has[k]]
        if lone:
            other = "directions" if lone[0] == "origins" else "origins"
            raise InputError(f"{where}: has {lone[0]} but no {other}")
        raise InputError(f"{where}: no ray datasets (need origins and directions, or plucker)")
    blocks = [b.astype(np.float64, copy=False) for b in blocks]
    n = len(blocks[0])
    if n == 0:
        raise InputError(f"{where}/{datasets[0]}: no rays (0 rows)")
    camera = None
    if has["camera"]:
        camera = _h5_dataset(g, "camera", None, where)
        if len(camera) != n:
            raise InputError(f"{where}/camera: {len(camera)} rows, the rays have {n}")

    def at(row, column):
        if column is None:
            return f"{where}: row {row}"
        if column == 6:
            return f"{where}/camera: row {row}"
        return f"{where}/{datasets[column]}: row {row}, column {columns[column]}"

    return _rays_from_values(blocks, form, camera, at)


def _is_correspondence_group(obj) -> bool:
    return (isinstance(obj, h5py.Group) and isinstance(obj.get("view1"), h5py.Group)
            and isinstance(obj.get("view2"), h5py.Group))


def _h5_views(g: h5py.Group, file: str) -> tuple[RaySet, RaySet]:
    """Both views of a correspondence group, each checked, of equal length."""
    where = _h5_location(g, file)
    missing = [v for v in ("view1", "view2") if not isinstance(g.get(v), h5py.Group)]
    if missing:
        raise InputError(f"{where}: not a correspondence set: no group "
                         f"{' or '.join(missing)}{_h5_hint(g.file)}")
    view1 = _h5_rays(g["view1"], file)
    view2 = _h5_rays(g["view2"], file)
    if len(view1) != len(view2):
        raise InputError(f"{where}: views of unequal length: view1 has {len(view1)} rays, "
                         f"view2 has {len(view2)}")
    return view1, view2


def _h5_correspondences(g: h5py.Group, file: str) -> CorrespondenceSet:
    where = _h5_location(g, file)
    view1, view2 = _h5_views(g, file)
    truth = None
    if "truth" in g:
        t = g["truth"]
        if not isinstance(t, h5py.Group):
            raise InputError(f"{where}/truth: is a dataset, not a group holding R and t")
        R = _h5_numbers(t, "R", f"{where}/truth")[()]
        tt = _h5_numbers(t, "t", f"{where}/truth")[()]
        truth = _checked_pose(R, tt, f"{where}/truth")
    return CorrespondenceSet(view1, view2, truth, where)


def _h5_hint(f: h5py.File) -> str:
    groups = _correspondence_groups(f)
    if not groups:
        return ""
    shown = ", ".join(groups[:3]) + (", ..." if len(groups) > 3 else "")
    return f" (this file's correspondence groups: {shown}; name one as FILE:/group)"


def _natural_key(name: str):
    return [int(p) if p.isdigit() else p for p in re.split(r"(\d+)", name)]


def _correspondence_groups(f: h5py.File) -> list[str]:
    found = ["/"] if _is_correspondence_group(f) else []

    def visit(name, obj):
        if _is_correspondence_group(obj):
            found.append("/" + name)

    f.visititems(visit)
    return sorted(found, key=_natural_key)


# --------------------------------------------------------------------------------------------
# Public readers


def read_rays(path: str, group: str | None = None, view: int | None = None) -> RaySet:
    """Read one ray set (for ``classify``).

    Parameters
    ----------
    path : str
        CSV file, ``-`` (CSV on standard input), HDF5 file, or ``file.h5:/group``.
    group : str, optional
        HDF5 group holding the ray set or correspondence set (relative to any group in path).
    view : {1, 2}, optional
        Given a correspondence set, which view's rays to return (default 1). A plain ray set
        has only view 1.

    Returns
    -------
    RaySet
        The rays in their view's frame, file units; arrays bit for bit as in the file.

    Raises
    ------
    InputError
        One line naming the file and the line / dataset that is wrong.
    """
    if view not in (None, 1, 2):
        raise InputError(f"view must be 1 or 2, got {view!r}")
    file, group = split_path(path, group)
    if _input_kind(file, group) == "csv":
        return _read_csv_rays(file, view)
    with _open_h5(file) as f:
        g = _h5_group(f, file, group)
        if any(k in g for k in ("origins", "directions", "plucker")):
            if view == 2:
                raise InputError(f"{_h5_location(g, file)}: holds one ray set, not "
                                 f"correspondences; there is no view 2")
            return _h5_rays(g, file)
        if "view1" in g or "view2" in g:
            # Both views are read and checked: a set whose other view is broken is broken.
            corr = _h5_views(g, file)
            return corr[0] if view in (None, 1) else corr[1]
        raise InputError(f"{_h5_location(g, file)}: holds neither a ray set (origins and "
                         f"directions, or plucker) nor a correspondence set (view1, view2)"
                         f"{_h5_hint(f)}")


def read_correspondences(path: str, group: str | None = None) -> CorrespondenceSet:
    """Read a correspondence set (for ``estimate``, ``check``).

    Parameters
    ----------
    path : str
        CSV file, ``-`` (CSV on standard input), HDF5 file, or ``file.h5:/group``.
    group : str, optional
        HDF5 group holding ``view1`` and ``view2`` (relative to any group in path).

    Returns
    -------
    CorrespondenceSet
        ``view1[i]`` and ``view2[i]`` in their views' frames; ``truth`` from the HDF5 ``truth``
        group or the CSV's ``NAME.truth.json`` (:func:`truth_path`) when present, else None;
        ``name`` is ``file`` or ``file:/group``.

    Raises
    ------
    InputError
        One line naming the file and the line / dataset that is wrong.
    """
    file, group = split_path(path, group)
    if _input_kind(file, group) == "csv":
        return _read_csv_correspondences(file)
    with _open_h5(file) as f:
        return _h5_correspondences(_h5_group(f, file, group), file)


def correspondence_groups(path: str) -> list[str]:
    """Every group of an HDF5 file that holds groups ``view1`` and ``view2``.

    Returns
    -------
    list of str
        Absolute group paths (``"/"`` for the root), in natural order (``pair2`` before
        ``pair10``); pass each as ``f"{path}:{group}"`` or ``group=`` to the readers.

    Raises
    ------
    InputError
        If ``path`` is missing, unreadable or not HDF5.
    """
    file, group = split_path(path)
    if _input_kind(file, group) != "hdf5":
        raise InputError(f"{_display(file)}: not an HDF5 file: only HDF5 holds several "
                         f"correspondence sets")
    with _open_h5(file) as f:
        return _correspondence_groups(f)


def read_text(path: str, kind: str = "JSON file", not_text: str = "not a text (UTF-8) JSON file",
              stdin: bool = True) -> str:
    """The whole text of a UTF-8 file (or of ``-`` where ``stdin``); InputError naming the
    file, as ``FILE: is a directory, not a KIND`` or ``FILE: NOT_TEXT``, if it cannot be read."""
    name = _display(path) if stdin else path
    try:
        if path == "-" and stdin:
            return _read_stdin()
        with open(path, encoding="utf-8") as f:
            return f.read()
    except FileNotFoundError:
        raise InputError(f"{name}: no such file") from None
    except IsADirectoryError:
        raise InputError(f"{name}: is a directory, not a {kind}") from None
    except UnicodeDecodeError:
        raise InputError(f"{name}: {not_text}") from None
    except OSError as e:
        raise InputError(f"{name}: cannot read: {e.strerror or e}") from None


def read_json(path: str) -> dict:
    """A JSON object from a file or ``-``; InputError naming the file if it is not one."""
    name = _display(path)
    text = read_text(path)
    try:
        obj = json.loads(text)
    except json.JSONDecodeError as e:
        raise InputError(f"{name}: not valid JSON: line {e.lineno}, column {e.colno}: "
                         f"{e.msg}") from None
    except RecursionError:
        raise InputError(f"{name}: not usable JSON: nested too deeply") from None
    except ValueError as e:                              # an integer of over 4300 digits
        raise InputError(f"{name}: not usable JSON: {_one_line(e).split(';')[0]}") from None
    if not isinstance(obj, dict):
        raise InputError(f"{name}: expected a JSON object, got a {type(obj).__name__}")
    return obj


def check_json_range(obj, where: str, path: str = "") -> None:
    """InputError naming the key path of the first number in a JSON value (nested dicts and
    lists) beyond :data:`MAX_ABS` in magnitude: the values a classify result or pose gives
    are coordinates, and would overflow the computations as a file's would."""
    if isinstance(obj, dict):
        for key, value in obj.items():
            check_json_range(value, where, f"{path}.{key}" if path else str(key))
    elif isinstance(obj, list):
        for k, value in enumerate(obj):
            check_json_range(value, where, f"{path}[{k}]")
    elif isinstance(obj, (int, float)) and not isinstance(obj, bool) and abs(obj) > MAX_ABS:
        shown = f"{obj:.3g}" if isinstance(obj, float) else f"an integer of {len(str(obj))} digits"
        raise InputError(f"{where}: {path} is {shown}, out of range (|value| > {MAX_ABS:g})")


def read_pose(path: str) -> Pose:
    """Read a POSE.json: any JSON object with ``"R"`` (3 x 3, row-major) and ``"t"`` (3).

    An ``estimate`` result is one: when its scale is undetermined its ``t`` is a unit vector,
    which is still a definite value, so ``t`` must be present and numeric (null, which is how
    JSON output spells NaN, is rejected rather than guessed).

    Raises
    ------
    InputError
        Missing R or t, wrong shapes, non-numeric or non-finite entries, or R not a rotation
        (``max|R^T R - I|`` above :data:`ROTATION_TOL`, or a reflection).
    """
    return pose_from_json(read_json(path), _display(path))


def pose_from_json(obj: dict, where: str) -> Pose:
    """The Pose of a JSON object already read (e.g. by :func:`read_json`), checked as
    :func:`read_pose` checks it; ``where`` names its source in messages."""
    for key in ("R", "t"):
        if key not in obj:
            raise InputError(f"{where}: no key {key!r} (a pose needs \"R\" and \"t\")")
    if obj["t"] is None:
        raise InputError(f"{where}: t is null: a pose needs a translation (an estimate whose "
                         f"scale is undetermined still gives a unit t)")
    R = _json_numbers(obj["R"], (3, 3), "R", where)
    t = _json_numbers(obj["t"], (3,), "t", where)
    return _checked_pose(R, t, where)


# --------------------------------------------------------------------------------------------
# Writing


def _output_kind(path: str) -> tuple[str, str]:
    """Where a write to ``path`` goes: ``(target, kind)``, kind "file" (a regular file or a
    new one: replaced atomically) or "stream" (a device, FIFO or socket: written in place).

    A symlink is followed to its final target (which is then what is replaced or written),
    so ``-o link.json`` writes the file the link points to and keeps the link.
    """
    target = os.path.realpath(path) if os.path.islink(path) else path
    try:
        mode = os.stat(target).st_mode
    except FileNotFoundError:
        return target, "file"
    except OSError as e:
        raise InputError(f"{path}: cannot write: {e.strerror or e}") from None
    if stat.S_ISDIR(mode):
        raise InputError(f"{path}: is a directory; give a file name to write")
    return target, "file" if stat.S_ISREG(mode) else "stream"


def check_output(path: str) -> None:
    """Raise the InputError that writing ``path`` would meet, before any work is done: a
    directory, a missing or unwritable folder, an existing file without write permission
    (never overwritten). ``-`` (standard output) always passes; nothing is created."""
    if path == "-":
        return
    target, kind = _output_kind(path)
    if kind == "stream":
        if not os.access(target, os.W_OK):
            raise InputError(f"{path}: cannot write: Permission denied")
        return
    directory = os.path.dirname(os.path.abspath(target))
    if not os.path.isdir(directory):
        raise InputError(f"{path}: cannot write: No such file or directory "
                         f"({directory} does not exist)")
    # Read-only: no write permission for us, or no write bit at all (root may write anything,
    # but a file marked read-only for everyone is not one to replace).
    if os.path.exists(target) and (not os.access(target, os.W_OK)
                                   or not os.stat(target).st_mode & 0o222):
        raise InputError(f"{path}: cannot write: the file is read-only; not overwriting it")
    if not os.access(directory, os.W_OK | os.X_OK):
        raise InputError(f"{path}: cannot write: Permission denied (folder {directory})")


@contextlib.contextmanager
def atomic_path(path: str, copy_existing: bool = False):
    """Yield a path to write ``path`` through, so that a reader never sees half a file.

    A regular file (or a new one) is written as a temporary file beside it and renamed over
    it on success: the result gets the mode of the file it replaces, else the umask's; with
    ``copy_existing`` the temporary file starts as a copy of ``path`` (to modify one group of
    an HDF5 file). A symlink is followed and its target replaced (the link stays). A device,
    FIFO or socket (``/dev/null``, ``/dev/stdout``, a named pipe) is not a file to replace:
    the path itself is yielded and written as a stream. A read-only file is an InputError,
    never overwritten.
    """
    check_output(path)
    target, kind = _output_kind(path)
    if kind == "stream":
        try:
            yield target
        except OSError as e:
            raise InputError(f"{path}: cannot write: {e.strerror or e}") from None
        return
    directory = os.path.dirname(os.path.abspath(target))
    try:
        fd, tmp = tempfile.mkstemp(dir=directory, prefix=".gencam-", suffix=".tmp")
    except OSError as e:
        raise InputError(f"{path}: cannot write: {e.strerror or e}") from None
    os.close(fd)
    try:
        if os.path.exists(target):
            mode = os.stat(target).st_mode & 0o777
            if copy_existing:
                shutil.copyfile(target, tmp)
        else:
            umask = os.umask(0)
            os.umask(umask)
            mode = 0o666 & ~umask
        yield tmp
        os.chmod(tmp, mode)
        os.replace(tmp, target)
    except OSError as e:                                 # disk full, permissions, ...
        raise InputError(f"{path}: cannot write: {e.strerror or e}") from None
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def _check_form(form: str) -> None:
    if form not in _FORMS:
        raise InputError(f"form must be one of {', '.join(_FORMS)}, got {form!r}")


def _form_columns(rays: RaySet, form: str) -> list[np.ndarray]:
    """The arrays that hold ``rays`` in ``form``, as blocks of columns."""
    return [rays.plucker] if form == "plucker" else [rays.origins, rays.directions]


def _write_csv_table(out, columns: list[str], parts: list[np.ndarray], integer: list[bool]):
    """Header plus rows to the text stream ``out``: floats as %.17g, integer columns as %d.

    ``parts`` are (N, k) blocks of columns, side by side. Each chunk of rows is formatted by
    one ``%`` operation on a repeated row format (C speed, no Python loop per row), and only
    one chunk is ever assembled, so memory stays flat whatever N.
    """
    row = ",".join("%d" if k else CSV_FLOAT for k in integer) + "\n"
    out.write(",".join(columns) + "\n")
    for start in range(0, len(parts[0]), _CSV_CHUNK_ROWS):
        chunk = np.concatenate([p[start:start + _CSV_CHUNK_ROWS] for p in parts], axis=1)
        out.write((row * len(chunk)) % tuple(chunk.ravel().tolist()))


@contextlib.contextmanager
def _csv_output(path: str):
    """A text stream to write CSV into: stdout for '-', else an atomically replaced file."""
    if path == "-":
        yield sys.stdout
        sys.stdout.flush()
        return
    with atomic_path(path) as tmp:
        with open(tmp, "w", encoding="utf-8", newline="\n") as out:
            yield out


def _csv_table(views: list[tuple[RaySet, str, str]], form: str):
    """Columns, blocks of values and integer flags for the CSV of one or two views.

    ``views`` holds (rays, column suffix, camera column) per view. Column order: the rays of
    each view, then the camera columns of the views that have cameras. Camera numbers go
    through float64 (exact below 2**53) and are printed with %d.
    """
    columns, parts = [], []
    for rays, suffix, _ in views:
        columns += [c + suffix for c in _FORM_COLUMNS[form]]
        parts += _form_columns(rays, form)
    integer = [False] * len(columns)
    for rays, _, camera_column in views:
        if rays.camera is not None:
            columns.append(camera_column)
            parts.append(rays.camera[:, None])
            integer.append(True)
    return columns, parts, integer


def _h5_write_rays(g: h5py.Group, rays: RaySet, form: str) -> None:
    if form == "plucker":
        g.create_dataset("plucker", data=rays.plucker)
    else:
        g.create_dataset("origins", data=rays.origins)
        g.create_dataset("directions", data=rays.directions)
    if rays.camera is not None:
        g.create_dataset("camera", data=rays.camera.astype(np.int64))


def _h5_write_correspondences(g: h5py.Group, corr: CorrespondenceSet, form: str) -> None:
    _h5_write_rays(g.create_group("view1"), corr.view1, form)
    _h5_write_rays(g.create_group("view2"), corr.view2, form)
    if corr.truth is not None:
        t = g.create_group("truth")
        t.create_dataset("R", data=corr.truth.R_2_1)
        t.create_dataset("t", data=corr.truth.t_2_1)


@contextlib.contextmanager
def _h5_write_groups(file: str, groups: list[str | None]):
    """Empty groups of ``file`` to write into (a list, in the order given), committed
    atomically together.

    Writing the root (``None``, alone) replaces the file; writing groups keeps the file's
    other groups (the file is copied beside itself, the groups replaced, and the copy renamed
    over it).
    """
    keep = None not in groups and os.path.exists(file)
    if keep and not h5py.is_hdf5(file):
        raise InputError(f"{file}: exists and is not HDF5; not writing group "
                         f"{', '.join(groups)} into it")
    with atomic_path(file, copy_existing=keep) as tmp:
        with h5py.File(tmp, "a" if keep else "w") as f:
            if groups == [None]:
                yield [f]
                return
            for group in groups:
                if group in f:
                    del f[group]
            yield [f.create_group(group) for group in groups]


def write_rays(path: str, rays: RaySet, form: str = "origins", group: str | None = None):
    """Write one ray set, atomically.

    Parameters
    ----------
    path : str
        ``.h5`` / ``.hdf5`` (optionally ``file.h5:/group``) writes HDF5; any other path, or
        ``-`` (standard output), writes CSV.
    rays : RaySet
    form : {"origins", "plucker"}
        Columns ``ox..dz`` / datasets ``origins``, ``directions``; or ``ax..bz`` / ``plucker``.
    group : str, optional
        HDF5 group to write (replaced if present; the file's other groups are kept). Without
        a group the whole file is replaced.
    """
    _check_form(form)
    file, group = split_path(path, group)
    if is_hdf5_path(file):
        with _h5_write_groups(file, [group]) as (g,):
            _h5_write_rays(g, rays, form)
        return
    if group is not None:
        raise InputError(f"{_display(file)}: groups apply only to HDF5 output (.h5, .hdf5)")
    columns, parts, integer = _csv_table([(rays, "", "camera")], form)
    with _csv_output(file) as out:
        _write_csv_table(out, columns, parts, integer)


def write_correspondences(path: str, corr: CorrespondenceSet, form: str = "origins",
                          group: str | None = None) -> None:
    """Write a correspondence set, atomically, with its truth when ``corr.truth`` is set.

    Parameters
    ----------
    path : str
        ``.h5`` / ``.hdf5`` (optionally ``file.h5:/group``) writes HDF5 groups ``view1``,
        ``view2`` and ``truth``; any other path, or ``-``, writes CSV (columns of view 1, of
        view 2, then ``cam1``, ``cam2`` when the views carry cameras).
    corr : CorrespondenceSet
    form : {"origins", "plucker"}
        The form of both views.
    group : str, optional
        HDF5 group to write (replaced if present; the file's other groups are kept, at the
        cost of copying the file). Without a group the whole file is replaced.

    Notes
    -----
    CSV truth goes to :func:`truth_path` beside the file; a stale truth file there is removed
    when ``corr.truth`` is None, so it can never be read as the truth of other data. Standard
    output carries no truth (there is nowhere beside it to put one).
    """
    _check_form(form)
    file, group = split_path(path, group)
    if is_hdf5_path(file):
        with _h5_write_groups(file, [group]) as (g,):
            _h5_write_correspondences(g, corr, form)
        return
    if group is not None:
        raise InputError(f"{_display(file)}: groups apply only to HDF5 output (.h5, .hdf5)")
    columns, parts, integer = _csv_table([(corr.view1, "1", "cam1"),
                                          (corr.view2, "2", "cam2")], form)
    with _csv_output(file) as out:
        _write_csv_table(out, columns, parts, integer)
        if file == "-":
            return
        # Both files are complete before either is renamed into place: the truth goes in
        # first, then the CSV (on leaving the outer block).
        truth_file = truth_path(file)
        if corr.truth is not None:
            with atomic_path(truth_file) as tmp:
                with open(tmp, "w", encoding="utf-8") as truth_out:
                    json.dump(corr.truth.to_json(), truth_out, indent=2)
                    truth_out.write("\n")
        elif os.path.exists(truth_file):
            os.remove(truth_file)


def write_correspondence_groups(path: str, sets: dict, form: str = "origins") -> None:
    """Write many correspondence sets into one HDF5 file in one atomic step.

    Parameters
    ----------
    path : str
        An HDF5 file (``.h5`` / ``.hdf5``), optionally ``file.h5:/base``.
    sets : dict of str to CorrespondenceSet
        Group name (relative to ``/base``, or absolute) -> set, each written as
        :func:`write_correspondences` writes one (groups ``view1``, ``view2``, ``truth``).
    form : {"origins", "plucker"}

    Notes
    -----
    The file is copied once, however many groups are written (:func:`write_correspondences`
    with ``group=`` copies it per call); its other groups are kept, and groups of the same
    name replaced.
    """
    _check_form(form)
    file, base = split_path(path)
    if not is_hdf5_path(file):
        raise InputError(f"{_display(file)}: many correspondence sets need an HDF5 file "
                         f"(.h5, .hdf5)")
    groups = [split_path(file, posixpath.join(base or "/", name))[1] for name in sets]
    if None in groups or len(set(groups)) != len(groups):
        raise InputError(f"{file}: group names must be distinct and not the root, got "
                         f"{', '.join(map(str, sets))}")
    with _h5_write_groups(file, groups) as targets:
        for g, corr in zip(targets, sets.values()):
            _h5_write_correspondences(g, corr, form)
