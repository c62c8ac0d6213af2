"""CSV reading: the header, the two layouts (one ray set; correspondences with suffixes 1 and 2),
the two forms of a view (origins and directions; Plücker lines), and line-exact messages.

:class:`CsvFile` is the one CSV parser of gencam (``pixels.py`` reads pixel tables with it).
"""

from __future__ import annotations

import io
import os
import types
import warnings

import numpy as np

from ..errors import InputError
from ..rays import CorrespondenceSet, RaySet
from .json_reader import read_pose
from .paths import _display, _one_line, _set_name, _stdin_bytes, truth_path
from .values import _FORM_COLUMNS, _rays_from_values

# Bytes per block when counting the fields of every line (CsvFile._check_field_counts).
_COUNT_BLOCK = 1 << 23


class CsvFile:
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
    """Whether numpy's reader (:meth:`CsvFile.load`) takes ``cell`` as a float: what Python's
    float() takes, less the digit separators ('1_000') and non-ASCII digits ('١٢') that only
    Python accepts (surrounding whitespace, of any kind, both accept)."""
    text = cell.strip()
    if "_" in text or not text.isascii():
        return False
    try:
        float(text)
    except ValueError:
        return False
    return True


def _csv_view_form(csv: CsvFile, suffix: str, label: str) -> str:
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


def _csv_layout(csv: CsvFile) -> str:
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


def _csv_rays(csv: CsvFile, suffix: str, camera_column: str, label: str):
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
    csv = CsvFile(file)
    if _csv_layout(csv) == "rays":
        if view == 2:
            raise InputError(f"{csv.name}: holds one ray set, not correspondences; there is "
                             f"no view 2")
        columns, build = _csv_rays(csv, "", "camera", "the ray set")
        return build(csv.load(columns))
    # Both views are read and checked: a file whose other view is broken is a broken file.
    views = _csv_views(csv)
    return views[0] if view in (None, 1) else views[1]


def _csv_views(csv: CsvFile) -> tuple[RaySet, RaySet]:
    """Both views of a correspondence CSV, each checked."""
    columns1, build1 = _csv_rays(csv, "1", "cam1", "view 1")
    columns2, build2 = _csv_rays(csv, "2", "cam2", "view 2")
    values = csv.load(columns1 + columns2)
    return build1(values[:, :len(columns1)]), build2(values[:, len(columns1):])


def _read_csv_correspondences(file: str) -> CorrespondenceSet:
    csv = CsvFile(file)
    if _csv_layout(csv) == "rays":
        raise InputError(f"{csv.name}: holds one ray set (columns ox.. or ax..), not "
                         f"correspondences (columns ox1..dz2 or ax1..bz2)")
    view1, view2 = _csv_views(csv)
    truth = None
    if file != "-" and os.path.isfile(truth_path(file)):
        truth = read_pose(truth_path(file))
    return CorrespondenceSet(view1, view2, truth, _set_name(file, None))
