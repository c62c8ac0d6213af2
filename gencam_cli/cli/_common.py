"""What every command shares: error handling, exit codes, atomic JSON output.

Exit status (CONVENTIONS.md): 0 success; 1 the work ran but its answer fails what was asked;
2 bad usage or bad input, with one line on stderr naming the file and what is wrong.
"""

from __future__ import annotations

import functools
import json
import math
import sys

import click
import numpy as np

from .. import io
from ..errors import DegenerateError, GencamError


def to_jsonable(obj):
    """Numpy arrays and scalars to lists and floats; NaN and inf to None (JSON has neither)."""
    if isinstance(obj, dict):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return to_jsonable(obj.tolist())
    if isinstance(obj, (np.bool_, bool)):
        return bool(obj)
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        x = float(obj)
        return x if math.isfinite(x) else None
    return obj


def dumps(obj) -> str:
    """Indented JSON whose innermost lists (a row of R, t, a mask) stay on one line, so a 3x3
    matrix reads as three rows."""
    return _format(to_jsonable(obj), "")


def _format(obj, pad: str) -> str:
    inner = pad + "  "
    if isinstance(obj, dict) and obj:
        items = [f"{inner}{json.dumps(k)}: {_format(v, inner)}" for k, v in obj.items()]
        return "{\n" + ",\n".join(items) + "\n" + pad + "}"
    if isinstance(obj, list) and any(isinstance(v, (dict, list)) for v in obj):
        return "[\n" + ",\n".join(inner + _format(v, inner) for v in obj) + "\n" + pad + "]"
    return json.dumps(obj, allow_nan=False)


def write_text_atomic(text: str, path: str) -> None:
    """Write ``text`` to ``path`` ('-' = stdout) so that a reader never sees half a file
    (:func:`gencam_cli.io.atomic_path`: a temporary file beside it, renamed over it)."""
    if path == "-":
        sys.stdout.write(text)
        sys.stdout.flush()
        return
    with io.atomic_path(path) as tmp:
        with open(tmp, "w") as f:
            f.write(text)


def write_json(obj, path: str = "-") -> None:
    """One JSON object, to stdout or atomically to a file."""
    write_text_atomic(dumps(obj) + "\n", path)


def fail(message: str, code: int = 2):
    """One line on stderr, then exit with ``code``."""
    click.echo(f"gencam: error: {message}", err=True)
    sys.exit(code)


def warn(message: str) -> None:
    click.echo(f"gencam: warning: {message}", err=True)


def handle_errors(func):
    """Turn the library's errors into the contract's one-line messages and exit codes.

    A ``DegenerateError`` that carries a result still prints that result (to ``-o`` if the
    command has one) before exiting 1, so a pipeline sees the evidence.
    """

    @functools.wraps(func)
    def wrapper(*args, **kwargs):
        try:
            return func(*args, **kwargs)
        except DegenerateError as e:
            if e.result is not None:
                write_json(e.result, kwargs.get("output") or "-")
            fail(str(e), e.exit_code)
        except GencamError as e:
            fail(str(e), e.exit_code)
        except OSError as e:
            name = e.filename if e.filename is not None else ""
            fail(f"{name}: {e.strerror or e}" if name else str(e), 2)

    return wrapper
