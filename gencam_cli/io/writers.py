"""Writing ray sets and correspondence sets: CSV (17 significant digits, a truth file beside
it) and HDF5 (groups replaced, the file's other groups kept), always atomically."""

from __future__ import annotations

import contextlib
import json
import os
import posixpath
import sys

import numpy as np

from ..errors import InputError
from ..rays import CorrespondenceSet, RaySet
from .atomic import atomic_path
from .paths import _display, is_hdf5, is_hdf5_path, split_path, truth_path
from .values import _FORM_COLUMNS, _FORMS

#: CSV float format: 17 significant digits round-trip every float64 exactly.
CSV_FLOAT = "%.17g"

# Rows formatted per string operation when writing CSV: large enough that the per-chunk Python
# overhead vanishes, small enough that the chunk's text stays a few tens of MB.
_CSV_CHUNK_ROWS = 20_000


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
    import h5py   # here, not at the top: a CSV run does not import it (47 ms)

    keep = None not in groups and os.path.exists(file)
    if keep and not is_hdf5(file):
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


@contextlib.contextmanager
def _writing(path: str, group: str | None, form: str, write_h5, views: list):
    """Write one set to ``path``, atomically, and yield where the CSV went.

    Parameters
    ----------
    path, group : str, str or None
        As :func:`write_rays` takes them: HDF5 by suffix, else CSV (a file or ``-``).
    form : {"origins", "plucker"}
    write_h5 : callable (h5py.Group) -> None
        Writes the set into its (empty) HDF5 group.
    views : list of (RaySet, str, str)
        The CSV's views: (rays, column suffix, camera column) each (:func:`_csv_table`).

    Yields
    ------
    file : str or None
        The CSV file (``-`` for standard output), or None once the HDF5 group is committed.
        The body runs before the CSV is renamed into place, so that a file written beside it
        (the truth) is complete first.
    """
    _check_form(form)
    file, group = split_path(path, group)
    if is_hdf5_path(file):
        with _h5_write_groups(file, [group]) as (g,):
            write_h5(g)
        yield None
        return
    if group is not None:
        raise InputError(f"{_display(file)}: groups apply only to HDF5 output (.h5, .hdf5)")
    columns, parts, integer = _csv_table(views, form)
    with _csv_output(file) as out:
        _write_csv_table(out, columns, parts, integer)
        yield file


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
    with _writing(path, group, form, lambda g: _h5_write_rays(g, rays, form),
                  [(rays, "", "camera")]):
        pass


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
    with _writing(path, group, form, lambda g: _h5_write_correspondences(g, corr, form),
                  [(corr.view1, "1", "cam1"), (corr.view2, "2", "cam2")]) as file:
        if file is None or file == "-":                  # HDF5 holds its truth; stdout none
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
