"""Where data comes from and goes to: ``file.h5:/group`` paths, ``-`` (standard input and
output), the kind of a file to read, and how messages name a source."""

from __future__ import annotations

import os
import posixpath
import re
import sys

from ..errors import InputError

#: Suffixes that make :func:`~gencam_cli.io.write_rays` /
#: :func:`~gencam_cli.io.write_correspondences` write HDF5.
HDF5_SUFFIXES = (".h5", ".hdf5")

_STDIN_NAME = "<stdin>"

#: The format signature of HDF5 and where it may start: at 0, or after a user block of 512,
#: 1024, 2048, ... bytes (the HDF5 File Format Specification, section 2.1, "Format Signature
#: and Version Number"; what H5Fis_accessible searches).
_HDF5_SIGNATURE = b"\x89HDF\r\n\x1a\n"
_HDF5_FIRST_USER_BLOCK = 512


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
    if file == "-" or not os.path.isfile(file):
        return False
    try:
        with open(file, "rb") as f:
            return _has_hdf5_signature(f)
    except OSError:      # unreadable: not HDF5 as far as anyone can tell (the reader says why)
        return False


def _has_hdf5_signature(f) -> bool:
    """Whether the open binary file ``f`` holds the HDF5 signature where the format puts it
    (:data:`_HDF5_SIGNATURE`): what ``h5py.is_hdf5`` answers, without importing h5py
    (47 ms of every process) to tell a CSV file from an HDF5 one."""
    size = os.fstat(f.fileno()).st_size
    offset = 0
    while offset + len(_HDF5_SIGNATURE) <= size:
        f.seek(offset)
        if f.read(len(_HDF5_SIGNATURE)) == _HDF5_SIGNATURE:
            return True
        offset = max(2 * offset, _HDF5_FIRST_USER_BLOCK)
    return False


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
            hdf5 = _has_hdf5_signature(f)
    except OSError as e:
        raise InputError(f"{file}: cannot read: {e.strerror or e}") from None
    if hdf5:
        return "hdf5"
    if file.lower().endswith(HDF5_SUFFIXES):
        raise InputError(f"{file}: not an HDF5 file (no HDF5 signature)")
    if group is not None:
        raise InputError(f"{file}: groups apply only to HDF5 files; this one is read as CSV "
                         f"(got group {group})")
    return "csv"


def _one_line(error: Exception) -> str:
    """The first line of a library's error message (messages here are one line), shortened
    to 200 characters."""
    lines = str(error).strip().strip("'\"").splitlines()
    line = lines[0] if lines else type(error).__name__
    return line if len(line) <= 200 else line[:197] + "..."
