"""What every command shares: option types, error handling, exit codes, atomic JSON output.

Exit status (CONVENTIONS.md): 0 success; 1 the work ran but its answer fails what was asked;
2 bad usage or bad input, with one line on stderr naming the file and what is wrong; 130
interrupted (SIGINT, Ctrl-C), as shells report a command killed by SIGINT.

Options are validated by click types at the boundary (:data:`DISTANCE`, :data:`ANGLE_DEG`,
...), so a value out of range is click's usage error (exit 2) before any work is done.
"""

from __future__ import annotations

import functools
import math
import sys

import click

from ..errors import DegenerateError, GencamError, InputError
from ..serialize import dumps

# io (numpy, h5py) is imported inside the functions that read or write, so that `gencam
# COMMAND --help` loads no numpy (tests/test_cli_help.py).

#: io.MAX_ABS, the largest coordinate a file may hold (written here so that the option types
#: need not import io; tests/test_cli_help.py checks that they agree).
_MAX_ABS = 1e30

#: Exit status of a command interrupted by SIGINT (128 + 2, what shells report).
EXIT_INTERRUPTED = 130


class FiniteFloat(click.FloatRange):
    """A float in a range, NaN refused (click's FloatRange lets NaN through: every comparison
    with it is false); infinities fall outside every finite range."""

    name = "number"

    def convert(self, value, param, ctx):
        number = super().convert(value, param, ctx)
        if math.isnan(number):
            self.fail(f"{value!r} is not a number", param, ctx)
        return number


#: A length in file units (tolerances, thresholds, limits, noise): 0 to :data:`io.MAX_ABS`,
#: the largest coordinate a file may hold.
DISTANCE = FiniteFloat(0.0, _MAX_ABS)
#: An angle in degrees (thresholds, limits, noise): 0 to 180.
ANGLE_DEG = FiniteFloat(0.0, 180.0)
#: An angle in radians (tolerances): 0 to pi.
ANGLE_RAD = FiniteFloat(0.0, math.pi)
#: A share of the correspondences: (0, 1].
SHARE = FiniteFloat(0.0, 1.0, min_open=True)
#: A probability strictly between 0 and 1 (RANSAC's confidence).
PROBABILITY = FiniteFloat(0.0, 1.0, min_open=True, max_open=True)
#: A random seed: any non-negative integer (numpy's SeedSequence takes any size).
SEED = click.IntRange(min=0)

#: ``-o/--output`` of the commands that print one JSON object (classify, estimate, check).
json_output_option = click.option("-o", "--output", default="-", show_default=True,
                                  metavar="OUT", help="Where the JSON goes (- for stdout).")


def side_csv_option(flag: str, metavar: str, help: str):
    """``flag FILE.csv``: a CSV that a command writes beside (or instead of) its JSON, for a
    single input; ``-`` is stdout, which the JSON must then leave (:func:`check_side_csv`)."""
    return click.option(flag, default=None, metavar=metavar, help=help)


def check_side_csv(flag: str, path: str | None, output: str) -> None:
    """A side CSV on stdout needs the JSON elsewhere: else a usage error (exit 2)."""
    if path == "-" and output == "-":
        raise InputError(f"{flag} - needs -o FILE: standard output carries the JSON")

class OneLineUsageError(click.UsageError):
    """Click's usage error (exit 2) shown as the contract's one line, with where to read more,
    instead of click's usage block."""

    def show(self, file=None) -> None:
        where = f" (see '{self.ctx.command_path} --help')" if self.ctx is not None else ""
        click.echo(f"gencam: error: {self.message}{where}", err=True)


class Command(click.Command):
    """A gencam command: its usage errors (an option out of range, a missing argument) are
    one line on stderr, exit 2."""

    def parse_args(self, ctx, args):
        try:
            return super().parse_args(ctx, args)
        except OneLineUsageError:
            raise
        except click.UsageError as e:
            raise OneLineUsageError(e.format_message(), ctx) from None


# The options naming files a command writes (parameter -> its flag in messages): checked
# before the work starts, so that a result is never computed only to be lost (and a read-only
# file never overwritten), nor written over another output or over an input.
_OUTPUT_OPTIONS = {"output": "-o", "per_ray": "--per-ray", "inliers_out": "--inliers-out",
                   "json_out": "--json"}
# The parameters naming files a command reads, and those of them whose CSV files bring the
# NAME.truth.json beside them (io.truth_path), read too.
_INPUT_OPTIONS = {"correspondences": "CORR", "rays": "RAYS", "classify1": "--classify1",
                  "classify2": "--classify2", "pose_path": "--pose",
                  "calibration": "CALIBRATION", "matches": "PIXELS", "rig_file": "--rig"}
_TRUTH_BESIDE = ("correspondences", "matches")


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


def _check_paths(io, kwargs: dict) -> None:
    """The InputError that a command's outputs would meet (:func:`gencam_cli.io.check_output`),
    or that two of them, or one and an input, are the same file
    (:func:`gencam_cli.io.check_distinct`), before any work is done."""
    outputs = [(flag, kwargs[key]) for key, flag in _OUTPUT_OPTIONS.items()
               if kwargs.get(key) is not None]
    for _, path in outputs:
        io.check_output(io.split_path(path)[0])
    inputs = []
    for key, label in _INPUT_OPTIONS.items():
        paths = kwargs.get(key)
        for path in (paths,) if isinstance(paths, str) else paths or ():
            if key == "pose_path" and path == "truth":
                continue
            inputs.append((f"{label} {path}", path))
            file = io.split_path(path)[0]
            if key in _TRUTH_BESIDE and path != "-" and not io.is_hdf5(file):
                inputs.append((f"the truth of {label} {path}", io.truth_path(file)))
    io.check_distinct(outputs, inputs)


def handle_errors(func):
    """Turn the library's errors into the contract's one-line messages and exit codes.

    A ``DegenerateError`` that carries a result still prints that result (to ``-o`` if the
    command has one) before exiting 1, so a pipeline sees the evidence.
    """

    @functools.wraps(func)
    def wrapper(*args, **kwargs):
        from .. import io

        try:
            _check_paths(io, kwargs)
            return func(*args, **kwargs)
        except KeyboardInterrupt:
            fail("interrupted", EXIT_INTERRUPTED)
        except OneLineUsageError:
            raise
        except click.UsageError as e:                   # raised by the command's own checks
            raise OneLineUsageError(e.format_message(), e.ctx) from None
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
