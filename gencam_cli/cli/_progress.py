"""A batch run on the command line: the rich progress bar on stderr, one line per failed pair,
the summary table at the end, exit 1 if any pair failed. Imported only when a batch runs
(rich is not needed for ``--help`` nor for a single pair)."""

from __future__ import annotations

import sys

from rich.console import Console
from rich.progress import (BarColumn, MofNCompleteColumn, Progress, ProgressColumn, TextColumn,
                           TimeElapsedColumn, TimeRemainingColumn)
from rich.table import Table
from rich.text import Text

from .. import batch
from ._batch import BatchOptions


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
    from .. import residuals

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


def run_many(task, names, options, output: str | None, many: BatchOptions) -> None:
    """Run ``task`` over every pair of ``names`` as a batch (:func:`gencam_cli.batch.run_batch`)
    with ``options`` (a dict, or a per-pair function) and the command's ``many``; exit 1 if
    any pair failed (its record carries ``"error"``, or ``"pass": false``)."""
    console = Console(stderr=True)
    show = sys.stderr.isatty() if many.progress is None else many.progress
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

        summary = batch.run_batch(task, names, options, output or "-", jobs=many.jobs,
                                  scheduler=many.scheduler, resume=many.resume,
                                  on_start=on_start, on_record=on_record)
    _print_summary(console, summary, len(names))
    if summary.failed:
        sys.exit(1)
