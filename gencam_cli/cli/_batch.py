"""What `estimate` and `check` share to take many inputs: the options, and the per-pair tasks
they hand to a batch.

A command reads its inputs with :func:`gencam_cli.batch.expand_inputs`; when
:meth:`BatchOptions.wanted` says so it hands the per-pair library function to
:func:`~gencam_cli.cli._progress.run_many` (through :func:`estimate_many`, :func:`check_many`),
which writes JSON Lines (one record per pair, in input order) to ``-o`` or stdout, draws a rich
progress bar on stderr (when stderr is a terminal, or with ``--progress``), prints a summary
table on stderr at the end, and exits 1 if any pair failed. rich is imported only then, so
that ``--help`` does not load it.
"""

from __future__ import annotations

import functools
import sys
from dataclasses import dataclass

import click

from .. import batch
from ._common import json_output_option

_OPTIONS = [
    click.option("--jobs", "-j", type=click.IntRange(min=1), default=None, metavar="N",
                 help="Worker processes for many inputs (default: every core; ignored with "
                      "--scheduler)."),
    click.option("--scheduler", metavar="ADDRESS", default=None,
                 help="Send the pairs to a Dask cluster (tcp://host:8786; needs gencam[dask])."),
    click.option("--resume", is_flag=True,
                 help="Skip the pairs already in -o OUT.jsonl and append the others."),
    click.option("--progress/--no-progress", default=None,
                 help="Progress bar on stderr (default: when stderr is a terminal)."),
    click.option("--jsonl", is_flag=True,
                 help="JSON Lines output even for a single input (implied by --resume and by "
                      "an -o ending in .jsonl)."),
]


@dataclass(frozen=True)
class BatchOptions:
    """The many-inputs options of a command, as given on the command line.

    Attributes
    ----------
    jobs : int or None
        Worker processes (None: every core).
    scheduler : str or None
        Address of a Dask scheduler.
    resume : bool
        Skip the pairs already in ``-o OUT.jsonl``.
    progress : bool or None
        Draw the progress bar (None: when stderr is a terminal).
    jsonl : bool
        JSON Lines even for a single input.
    """

    jobs: int | None = None
    scheduler: str | None = None
    resume: bool = False
    progress: bool | None = None
    jsonl: bool = False

    def wanted(self, names, output: str | None) -> bool:
        """JSON Lines for more than one pair, or when asked (``--jsonl``, ``--resume``, an
        ``-o`` ending in ``.jsonl``); a single pair otherwise keeps the single JSON object."""
        return (len(names) != 1 or self.jsonl or self.resume
                or str(output or "").endswith(".jsonl"))


def batch_options(command):
    """Add ``-o/--output`` and the many-inputs options to a click command, which receives
    the latter together as ``many``, a :class:`BatchOptions`."""

    @functools.wraps(command)
    def gathered(*args, jobs, scheduler, resume, progress, jsonl, **kwargs):
        return command(*args, many=BatchOptions(jobs, scheduler, resume, progress, jsonl),
                       **kwargs)

    for option in reversed([json_output_option, *_OPTIONS]):
        gathered = option(gathered)
    return gathered


same_rig_option = click.option(
    "--same-rig", is_flag=True,
    help="Every input comes from one rig: classify each camera once, from the rays of the "
         "first pairs, and reuse it for all (the records say which pairs).")


def estimate_many(names, output, many: BatchOptions, same_rig: bool = False,
                  **options) -> None:
    """``gencam estimate`` over many pairs; ``options`` go to ``estimate`` for every pair.

    With ``same_rig`` (and no classes given) both views are classified once from the first
    pairs (:func:`gencam_cli.batch.shared_fits`) instead of once per pair.
    """
    if same_rig:
        if options.get("fits") is not None or any(
                options.get(k) for k in ("model", "model1", "model2")):
            raise click.UsageError("--same-rig classifies the rig itself: give it without "
                                   "--model/--model1/--model2/--classify1/--classify2")
        fits, used = batch.shared_fits(names, options.get("tol"),
                                       refine=options.get("refine", True))
        click.echo(f"gencam: classes shared by the batch: view 1 {fits[0].name}, view 2 "
                   f"{fits[1].name} (from {', '.join(used)})", err=True)
        options = {**options, "fits": fits, "shared_from": used}
    from ._progress import run_many

    run_many(batch.estimate_pair, names, options, output, many)


def check_many(names, pose_path: str, output, many: BatchOptions, **limits) -> None:
    """``gencam check`` over many pairs, each against ``pose_path``: ``truth`` (its own),
    one POSE.json for all, or a batch estimate's JSON Lines (``.jsonl``, or JSON Lines on
    stdin): each pair against the pose estimated for it."""
    from .. import io
    from ._progress import run_many

    if pose_path == "truth":
        options = {"pose": "truth", "pose_source": "truth", **limits}
    elif pose_path == "-" or pose_path.endswith(".jsonl"):
        text = sys.stdin.read() if pose_path == "-" else None
        single = _single_json(text) if text is not None else None
        if single is not None:
            io.pose_from_json(single, "<stdin>")  # a bad pose is bad usage: exit 2 now
            options = {"pose": single, "pose_source": "-", **limits}
        else:
            where = "<stdin>" if pose_path == "-" else pose_path
            options = batch.PoseTable(where, batch.iter_jsonl(where, text), **limits)
    else:
        obj = io.read_json(pose_path)
        io.pose_from_json(obj, pose_path)
        options = {"pose": obj, "pose_source": pose_path, **limits}
    run_many(batch.check_pair, names, options, output, many)


def _single_json(text: str):
    """The object if ``text`` is one JSON object (a POSE.json), else None (JSON Lines)."""
    import json

    try:
        obj = json.loads(text)
    except ValueError:
        return None
    return obj if isinstance(obj, dict) else None
