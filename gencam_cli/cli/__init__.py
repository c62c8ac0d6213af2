"""The ``gencam`` command: a thin skin that parses, calls the library and writes JSON."""

from __future__ import annotations

import contextlib
import importlib

import click

from .. import __version__
from ._common import OneLineUsageError

# Each command lives in its own module, imported only when that command runs (so `gencam
# check` does not pay for scipy.spatial, which only the simulator and the estimator need).
COMMANDS = {
    "simulate": ("simulate", "simulate_command"),
    "classify": ("classify", "classify_command"),
    "estimate": ("estimate", "estimate_command"),
    "check": ("check", "check_command"),
    "rays": ("rays", "rays_command"),
}


class _LazyGroup(click.Group):
    """The ``gencam`` group: commands imported when they run, and usage errors of its own (an
    unknown command or option) one line, as the commands' are (:class:`~._common.Command`);
    no arguments at all still shows the help."""

    def parse_args(self, ctx, args):
        with _one_line_usage(ctx):
            return super().parse_args(ctx, args)

    def resolve_command(self, ctx, args):
        with _one_line_usage(ctx):
            return super().resolve_command(ctx, args)

    def list_commands(self, ctx):
        return list(COMMANDS)

    def get_command(self, ctx, name):
        if name not in COMMANDS:
            return None
        module, attr = COMMANDS[name]
        return getattr(importlib.import_module(f"{__name__}.{module}"), attr)


@contextlib.contextmanager
def _one_line_usage(ctx):
    """Click's usage errors inside the block raised as :class:`OneLineUsageError`."""
    try:
        yield
    except (OneLineUsageError, click.exceptions.NoArgsIsHelpError):
        raise
    except click.UsageError as e:
        raise OneLineUsageError(e.format_message(), ctx) from None


@click.group(cls=_LazyGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="gencam")
def main():
    """Relative pose of two views of a general camera from ray correspondences.

    Results are JSON on standard output (or -o FILE); messages go to standard error.
    Exit status: 0 success, 1 the answer fails what was asked, 2 bad usage or input.

    \b
      gencam simulate --class1 axial --n 300 --noise-deg 0.05 -o pair.h5
      gencam classify pair.h5
      gencam estimate pair.h5 -o pose.json
      gencam check pair.h5 --pose pose.json --max-rms-angle 0.1
    """
