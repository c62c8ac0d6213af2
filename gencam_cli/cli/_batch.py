"""What `estimate` and `check` share to take many inputs: options, progress bar, summary table.

A command reads its inputs with :func:`gencam_cli.batch.expand_inputs`; when
:func:`wants_batch` says so it hands the per-pair library function to :func:`run_many`, which
writes JSON Lines (one record per pair, in input order) to ``-o`` or stdout, draws a rich
progress bar on stderr (when stderr is a terminal, or with ``--progress``), prints a summary
table on stderr at the end, and exits 1 if any pair failed.
"""

from __future__ import annotations

import sys

import click
from rich.console import Console
from rich.progress import (BarColumn, MofNCompleteColumn, Progress, ProgressColumn, TextColumn,
                           TimeElapsedColumn, TimeRemainingColumn)
from rich.table import Table
from rich.text import Text

from .. import batch, residuals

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


def batch_options(command):
    """Add the many-inputs options (``jobs``, ``scheduler``, ``resume``, ``progress``,
    ``jsonl``) to a click command."""
    for option in reversed(_OPTIONS):
        command = option(command)
    return command


def wants_batch(names, output: str | None, jsonl: bool = False, resume: bool = False) -> bool:
    """JSON Lines for more than one pair, or when asked (``--jsonl``, ``--resume``, an
    ``-o`` ending in ``.jsonl``); a single pair otherwise keeps the single JSON object."""
    return len(names) != 1 or jsonl or resume or str(output or "").endswith(".jsonl")


class _RateColumn(ProgressColumn):
    def render(self, task) -> Text:
        speed = task.finished_speed or task.speed
        return Text("" if speed is None else f"{speed:.1f} pairs/s")


class _FailedColumn(ProgressColumn):
    def render(self, task) -> Text:
        failed = task.fields.get("failed", 0)
        return Text(f"{failed} failed", style="red" if failed else "dim")


def _error_line(record: dict) -> str:
    message, name = record["error"], record["input"]
    return f"gencam: error: {message if message.startswith(name) else f'{name}: {message}'}"


def _check_failed_line(record: dict) -> str:
    """What a pair's failed check exceeded, as ``gencam check`` says it for one pair."""
    over = residuals.failed_limits(record.get("limits") or {},
                                   record.get("n_correspondences", 0))
    return f"gencam: check failed: {record['input']}" + (f": {'; '.join(over)}" if over else "")


def _print_summary(console: Console, summary: batch.Summary, total: int) -> None:
    table = Table(title="gencam batch", title_justify="left")
    table.add_column("")
    table.add_column("value", justify="right")
    table.add_row("inputs", str(total))
    if summary.skipped:
        table.add_row("already in output (resumed)", str(summary.skipped))
    table.add_row("done in this run", str(summary.done))
    for name, count in sorted(summary.classes.items()):
        table.add_row(f"model {name}", str(count))
    table.add_row("errors", str(summary.errors), style="red" if summary.errors else None)
    if summary.warned:
        table.add_row("with warnings (see their records)", str(summary.warned),
                      style="yellow")
    if summary.passed or summary.not_passed:
        table.add_row("within the limits", str(summary.passed))
        table.add_row("over the limits", str(summary.not_passed),
                      style="red" if summary.not_passed else None)
    if summary.previous_failed:
        table.add_row("failed in the resumed output", str(summary.previous_failed), style="red")
    for kind, label in (("distance", "median distance (file units)"),
                        ("angle_deg", "median angle (deg)")):
        median = summary.median_of_medians(kind)
        if median is not None:
            table.add_row(f"{label}, median over pairs", f"{median:.4g}")
    console.print(table)


def run_many(task, names, options: dict, output: str | None, jobs: int | None,
             scheduler: str | None, resume: bool, progress: bool | None) -> None:
    """Run ``task`` over every pair of ``names`` as a batch (:func:`gencam_cli.batch.run_batch`);
    exit 1 if any pair failed (its record carries ``"error"``, or ``"pass": false``)."""
    console = Console(stderr=True)
    show = sys.stderr.isatty() if progress is None else progress
    bar = Progress(TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(),
                   _RateColumn(), TimeElapsedColumn(), TextColumn("eta"),
                   TimeRemainingColumn(), _FailedColumn(), console=console, disable=not show,
                   transient=False,
                   # rich would otherwise send what is written to stdout (the records) to
                   # its console, i.e. to stderr, whenever stderr is a terminal
                   redirect_stdout=False, redirect_stderr=False)
    with bar:
        bar_task = bar.add_task("pairs", total=len(names), failed=0)
        failed = 0

        def on_record(record):
            nonlocal failed
            if batch.is_failure(record):
                failed += 1
                line = _error_line(record) if "error" in record else _check_failed_line(record)
                bar.console.print(line, markup=False, highlight=False, soft_wrap=True)
            bar.update(bar_task, advance=1, failed=failed)

        def on_start(summary):
            bar.update(bar_task, total=len(names) - summary.skipped)

        summary = batch.run_batch(task, names, options, output or "-", jobs=jobs,
                                  scheduler=scheduler, resume=resume, on_start=on_start,
                                  on_record=on_record)
    _print_summary(console, summary, len(names))
    if summary.failed:
        sys.exit(1)


same_rig_option = click.option(
    "--same-rig", is_flag=True,
    help="Every input comes from one rig: classify each camera once, from the rays of the "
         "first pairs, and reuse it for all (the records say which pairs).")


def estimate_many(names, output, batch_args: dict, same_rig: bool = False, **options) -> None:
    """``gencam estimate`` over many pairs; ``options`` go to ``estimate`` for every pair.

    With ``same_rig`` (and no classes given) both views are classified once from the first
    pairs (:func:`gencam_cli.batch.shared_fits`) instead of once per pair.
    """
    if same_rig:
        if options.get("fits") is not None or any(
                options.get(k) for k in ("model", "model1", "model2")):
            raise click.UsageError("--same-rig classifies the rig itself: give it without "
                                   "--model/--model1/--model2/--classify1/--classify2")
        fits, used = batch.shared_fits(names, options.get("tol"))
        click.echo(f"gencam: classes shared by the batch: view 1 {fits[0].name}, view 2 "
                   f"{fits[1].name} (from {', '.join(used)})", err=True)
        options = {**options, "fits": fits, "shared_from": used}
    run_many(batch.estimate_pair, names, options, output, **batch_args)


def check_many(names, pose_path: str, output, batch_args: dict, **limits) -> None:
    """``gencam check`` over many pairs, each against ``pose_path``: ``truth`` (its own),
    one POSE.json for all, or a batch estimate's JSON Lines (``.jsonl``, or JSON Lines on
    stdin): each pair against the pose estimated for it."""
    from .. import io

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
    run_many(batch.check_pair, names, options, output, **batch_args)


def _single_json(text: str):
    """The object if ``text`` is one JSON object (a POSE.json), else None (JSON Lines)."""
    import json

    try:
        obj = json.loads(text)
    except ValueError:
        return None
    return obj if isinstance(obj, dict) else None
