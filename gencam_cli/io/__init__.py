"""Ray files: the only package of gencam that parses or writes files (CONVENTIONS.md, "Files").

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

Modules
-------
``paths``        ``file.h5:/group`` paths, ``-`` (standard input / output), the kind of a file
``values``       the checks every value read goes through (range, direction, line, rotation)
``csv_reader``   :class:`CsvFile` (the one CSV parser), layouts and forms of ray CSVs
``hdf5_reader``  ray and correspondence groups of HDF5 files
``json_reader``  text and JSON files, poses, the range of JSON numbers
``readers``      :func:`read_rays`, :func:`read_correspondences`, :func:`correspondence_groups`
``atomic``       :func:`check_output`, :func:`check_distinct`, :func:`atomic_path`
``writers``      :func:`write_rays`, :func:`write_correspondences`,
                 :func:`write_correspondence_groups`
"""

from __future__ import annotations

from ..errors import InputError
from .atomic import atomic_path, check_distinct, check_output
from .csv_reader import CsvFile
from .json_reader import check_json_range, pose_from_json, read_json, read_pose, read_text
from .paths import HDF5_SUFFIXES, is_hdf5, is_hdf5_path, split_path, truth_path
from .readers import correspondence_groups, read_correspondences, read_rays
from .values import MAX_ABS, MIN_DIRECTION, PLUCKER_TOL, ROTATION_TOL
from .writers import CSV_FLOAT, write_correspondence_groups, write_correspondences, write_rays

__all__ = [
    "CSV_FLOAT", "HDF5_SUFFIXES", "MAX_ABS", "MIN_DIRECTION", "PLUCKER_TOL", "ROTATION_TOL",
    "CsvFile", "InputError", "atomic_path", "check_distinct", "check_json_range", "check_output",
    "correspondence_groups", "is_hdf5", "is_hdf5_path", "pose_from_json", "read_correspondences",
    "read_json", "read_pose", "read_rays", "read_text", "split_path", "truth_path",
    "write_correspondence_groups", "write_correspondences", "write_rays",
]
