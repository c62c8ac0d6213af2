"""Output paths: what writing a path would meet (:func:`check_output`) and atomic replacement
of a file (:func:`atomic_path`); devices and FIFOs are written as streams."""

from __future__ import annotations

import contextlib
import os
import shutil
import stat
import tempfile

from ..errors import InputError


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
