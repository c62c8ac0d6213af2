"""Output paths: what writing a path would meet (:func:`check_output`), outputs that would
overwrite each other or an input (:func:`check_distinct`), and atomic replacement of a file
(:func:`atomic_path`); devices and FIFOs are written as streams."""

from __future__ import annotations

import contextlib
import os
import shutil
import stat
import tempfile

from ..errors import InputError
from .paths import split_path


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


def _file_key(path: str) -> tuple:
    """What identifies the file at ``path``: its device and inode when it exists (hard links,
    symlinks and other spellings of one file agree), else its normalised real path."""
    try:
        st = os.stat(path)
    except OSError:
        return ("path", os.path.normcase(os.path.realpath(path)))
    return ("inode", st.st_dev, st.st_ino)


def check_distinct(outputs: list[tuple[str, str]], inputs: list[tuple[str, str]]) -> None:
    """Raise an InputError, before any work is done, when two outputs are one file or an
    output is one of the inputs: the later write would silently replace the earlier, or the
    result the data it came from.

    Parameters
    ----------
    outputs, inputs : list of (label, path)
        ``label`` names the option or argument in the message (``-o``, ``CORR``, ...);
        ``path`` is a file, ``file.h5:/group`` or ``-`` (standard input or output, never a
        file here). Devices and FIFOs (``/dev/null``) are streams and may be given many
        times; inputs that do not exist are left to their readers. An output naming an HDF5
        group replaces that group only: it meets another path of the same file only when
        that one names the same group, or (an output) the whole file.
    """
    seen = []                                            # (file key, group, label, path)
    for label, path in outputs:
        file, group = split_path(path)
        if path == "-" or _output_kind(file)[1] == "stream":
            continue
        key = _file_key(file)
        for other_key, other_group, other, _ in seen:
            if other_key == key and (None in (group, other_group) or group == other_group):
                raise InputError(f"{path}: {other} and {label} name the same file; give each "
                                 f"output its own")
        seen.append((key, group, label, path))
    for in_label, in_path in inputs:
        file, group = split_path(in_path)
        if in_path == "-" or not os.path.isfile(file):
            continue
        key = _file_key(file)
        for out_key, out_group, label, path in seen:
            if out_key == key and out_group in (None, group):
                raise InputError(f"{path}: {label} would overwrite an input ({in_label}); "
                                 f"give the output another name")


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
