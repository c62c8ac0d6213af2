"""One pair's job, as a worker runs it: read the pair, run the task, turn any failure into the
pair's error record."""

from __future__ import annotations

import os
from typing import Callable

from ..errors import DegenerateError, GencamError


def _one_line(message: str) -> str:
    return " ".join(str(message).split())


def process_pair(task: Callable[..., dict], name: str, options: dict | None = None,
                 root: str | None = None, read: Callable | None = None) -> dict:
    """Read one pair and run ``task`` on it; never raises for a bad pair.

    Parameters
    ----------
    task : callable
        ``task(corr, **options) -> dict``, a JSON-ready result (a module-level function, so
        that it travels to worker processes by reference).
    name : str
        The pair's name (:func:`expand_inputs`).
    options : dict, optional
        Keyword arguments for ``task``.
    root : str, optional
        Directory that a relative ``name`` is relative to (the submitting machine's working
        directory, for workers that run elsewhere); the record keeps ``name`` as given.
    read : callable, optional
        ``read(path) -> CorrespondenceSet``; default :func:`gencam_cli.io.read_correspondences`.

    Returns
    -------
    dict
        ``{"input": name, **result}``; on failure ``{"input": name, "error": message}`` (one
        line), plus the result computed anyway and ``"evidence"`` for a ``DegenerateError``.
    """
    if read is None:
        from ..io import read_correspondences as read
    path = name if root is None or os.path.isabs(name) or name == "-" else os.path.join(root, name)

    def error(message) -> str:  # name the pair as the user wrote it, wherever it was read
        return _one_line(str(message).replace(path, name) if path != name else message)

    try:
        result = task(read(path), **(options or {}))
        return {"input": name, **result}
    except DegenerateError as e:
        return {"input": name, **(e.result or {}), "error": error(e), "evidence": e.evidence}
    except GencamError as e:
        return {"input": name, "error": error(e)}
    except OSError as e:
        where = e.filename if e.filename is not None else path
        return {"input": name, "error": error(f"{where}: {e.strerror or e}")}
    except Exception as e:  # a bug met on one pair must not stop the batch: report it there
        return {"input": name, "error": error(f"{type(e).__name__}: {e}")}


def is_failure(record: dict) -> bool:
    """True when a record carries an error or a failed check (``"pass": false``)."""
    return "error" in record or record.get("pass") is False
