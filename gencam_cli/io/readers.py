"""The public readers: a ray set, a correspondence set, the correspondence groups of an HDF5
file, from CSV (a file or ``-``) or HDF5, whichever the file is. The HDF5 reader (and h5py,
47 ms to import) is imported only to read HDF5."""

from __future__ import annotations

from ..errors import InputError
from ..rays import CorrespondenceSet, RaySet
from .csv_reader import _read_csv_correspondences, _read_csv_rays
from .paths import _display, _input_kind, split_path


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
    from .hdf5_reader import _read_h5_rays
    return _read_h5_rays(file, group, view)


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
    from .hdf5_reader import _read_h5_correspondences
    return _read_h5_correspondences(file, group)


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
    from .hdf5_reader import _read_h5_groups
    return _read_h5_groups(file)
