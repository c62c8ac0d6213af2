"""What a user typed -> the ordered list of pair names (paths, quoted globs, directories,
HDF5 files holding many correspondence groups)."""

from __future__ import annotations

import glob
import os
import re
from typing import Sequence

from ..errors import InputError


#: What a directory given as input contributes: its files with these endings.
CORRESPONDENCE_SUFFIXES = (".csv", ".h5", ".hdf5")


# ---------------------------------------------------------------------------------------------
# Inputs


def _natural_key(path: str):
    """Sort key that orders ``pair2`` before ``pair10`` (digit runs compare as numbers)."""
    return [int(part) if part.isdigit() else part for part in re.split(r"(\d+)", path)]


def _files_under(directory: str) -> list[str]:
    """The correspondence files below ``directory`` (recursively), in natural order."""
    files = []
    for root, dirs, names in os.walk(directory):
        dirs[:] = [d for d in dirs if not d.startswith(".")]
        files += [os.path.normpath(os.path.join(root, n)) for n in names
                  if n.lower().endswith(CORRESPONDENCE_SUFFIXES) and not n.startswith(".")]
    return sorted(files, key=_natural_key)


def _expand_path(path: str) -> list[str]:
    """The files (or ``file.h5:/group`` names) that one typed input stands for."""
    from ..io import split_path

    if path == "-":
        return [path]
    if os.path.isdir(path):
        files = _files_under(path)
        if not files:
            raise InputError(f"{path}: directory holds no correspondence file "
                             f"({', '.join(CORRESPONDENCE_SUFFIXES)})")
        return files
    if os.path.exists(path):
        return [path]
    file, group = split_path(path)
    if group is not None:
        if not os.path.isfile(file):
            raise InputError(f"{file}: no such file")
        return [path]
    if glob.has_magic(path):
        files = []
        for match in sorted(glob.glob(path, recursive=True), key=_natural_key):
            if os.path.isdir(match):
                files += _files_under(match)
            elif match.lower().endswith(CORRESPONDENCE_SUFFIXES):
                files.append(match)
        if not files:
            raise InputError(f"{path}: no correspondence file "
                             f"({', '.join(CORRESPONDENCE_SUFFIXES)}) matches this pattern")
        return files
    raise InputError(f"{path}: no such file or directory")


def _pairs_in(path: str) -> list[str]:
    """The pair names in one file: every correspondence group of an HDF5 file, else the file.

    A file whose groups cannot be listed (corrupt, not HDF5 despite its name, no
    correspondence set) stands for itself: reading it in its worker then gives the pair's
    error record, and the batch goes on. Whatever the HDF5 library raises on a corrupt file
    (``RuntimeError`` from a failed group visit, ``KeyError``, ``UnicodeDecodeError`` of a
    damaged name, ...) counts as such a failure here: listing the inputs never ends a batch.
    """
    from .. import io

    try:
        if path == "-" or io.split_path(path)[1] is not None or not io.is_hdf5(path):
            return [path]
        groups = io.correspondence_groups(path)
    except Exception:  # noqa: BLE001 - any failure to list is this file's error record
        return [path]
    if not groups:
        return [path]
    return [path if g == "/" else f"{path}:{g}" for g in groups]


def expand_inputs(paths: Sequence[str]) -> list[str]:
    """The pair names, in order, that a list of typed inputs stands for.

    Parameters
    ----------
    paths : sequence of str
        Each one a correspondence file (CSV or HDF5), ``file.h5:/group``, a directory (its
        ``.csv``/``.h5``/``.hdf5`` files, recursively), or a glob pattern (``*``, ``?``,
        ``[...]``, ``**``; expanded here too, so a quoted pattern works; like a directory it
        contributes its ``.csv``/``.h5``/``.hdf5`` files), or ``-`` (standard input, only
        alone). The ``NAME.truth.json`` beside a CSV input is its truth, not an input, and is
        dropped (an unquoted pattern passes it too).

    Returns
    -------
    list of str
        Pair names in the order given; within a directory or pattern in natural order
        (``pair2`` before ``pair10``); within an HDF5 file every group holding ``view1`` and
        ``view2`` (:func:`gencam_cli.io.correspondence_groups`), named ``file.h5:/group``.
        A name met twice is kept once, at its first place.

    Raises
    ------
    InputError
        A path that does not exist, a pattern that matches nothing, a directory without
        correspondence files, or ``-`` among other inputs.
    """
    paths = list(paths)
    if not paths:
        raise InputError("no input given")
    if "-" in paths and len(paths) > 1:
        raise InputError("-: standard input cannot be combined with other inputs")
    from ..io import truth_path

    names, seen = [], set()
    for path in paths:
        for file in _expand_path(path):
            for name in _pairs_in(file):
                if name not in seen:
                    seen.add(name)
                    names.append(name)
    # A shell-expanded pattern also lists the truth files beside CSV inputs: not inputs.
    companions = {truth_path(n) for n in names if n.lower().endswith(".csv")}
    return [n for n in names if n not in companions]
