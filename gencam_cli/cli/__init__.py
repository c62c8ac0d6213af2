"""The ``gencam`` command: a thin skin that parses, calls the library and writes JSON."""

from __future__ import annotations

import click

from .. import __version__


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="gencam")
def main():
    """Relative pose of two views of a general camera from ray correspondences.

    Results are JSON on standard output (or -o FILE); messages go to standard error.
    Exit status: 0 success, 1 the answer fails what was asked, 2 bad usage or input.
    """


# Each command lives in its own module; register it here.
from .simulate import simulate_command  # noqa: E402

main.add_command(simulate_command)
from .check import check_command  # noqa: E402

main.add_command(check_command)
from .estimate import estimate_command  # noqa: E402

main.add_command(estimate_command)
from .classify import classify_command  # noqa: E402

main.add_command(classify_command)
