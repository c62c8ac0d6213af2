"""What every command shares: error handling, exit codes, atomic JSON output.

Exit status (CONVENTIONS.md): 0 success; 1 the work ran but its answer fails what was asked;
2 bad usage or bad input, with one line on stderr naming the file and what is wrong.
"""

from __future__ import annotations

import functools
import sys

import click

from ..errors import DegenerateError, GencamError
from ..serialize import dumps, to_jsonable  # noqa: F401  (re-exported for the commands)


def write_text_atomic(text: str, path: str) -> None:
    """Write ``text`` to ``path`` ('-' = stdout) so that a reader never sees half a file
    (:func:`gencam_cli.io.atomic_path`: a temporary file beside it, renamed over it)."""
    if path == "-":
        sys.stdout.write(text)
        sys.stdout.flush()
        return
    from .. import io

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
