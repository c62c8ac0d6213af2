"""What every benchmark shares: timing with peak memory, and rich tables on stdout."""

from __future__ import annotations

import functools
import time
import tracemalloc

from rich.console import Console
from rich.table import Table

console = Console(width=140)


def measure(fn, *args, repeat: int = 3, **kwargs):
    """Run ``fn`` ``repeat`` times; return (result, best seconds, peak traced MiB of one run).

    Peak memory is numpy's and Python's allocations seen by tracemalloc during the first run.
    """
    tracemalloc.start()
    result = fn(*args, **kwargs)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    best = float("inf")
    for _ in range(repeat):
        start = time.perf_counter()
        result = fn(*args, **kwargs)
        best = min(best, time.perf_counter() - start)
    return result, best, peak / 2**20


def print_table(title: str, columns: list[str], rows: list[list]) -> None:
    table = Table(title=title, title_justify="left")
    for c in columns:
        table.add_column(c, justify="right")
    for r in rows:
        table.add_row(*[x if isinstance(x, str) else f"{x:.4g}" for x in r])
    console.print(table)


def run_process(args: list[str]) -> tuple[float, float, float, str]:
    """Run a command to its end: (wall seconds, CPU seconds (user + system), peak RSS MiB,
    standard output). The whole process: start-up, imports, reading, writing; the
    package's bytecode compiled beforehand (:func:`compile_bytecode`)."""
    import os
    import subprocess

    compile_bytecode()
    start = time.perf_counter()
    proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    out = proc.stdout.read()
    _, status, usage = os.wait4(proc.pid, 0)
    proc.returncode = os.waitstatus_to_exitcode(status)
    wall = time.perf_counter() - start
    return wall, usage.ru_utime + usage.ru_stime, usage.ru_maxrss / 1024.0, out


@functools.cache
def compile_bytecode() -> None:
    """Write the bytecode (.pyc) of gencam_cli and of bench (the PoseLib script), as
    installing a package does: an editable install writes none, and where
    PYTHONDONTWRITEBYTECODE is set (this workplace's machines) no run writes it either, so
    every whole-process time would hold compiling the sources again (0.15 s of an
    estimate). Imports neither package (the bench processes' peak RSS stays their own)."""
    import compileall
    import importlib.util

    for package in ("gencam_cli", "bench"):
        for folder in importlib.util.find_spec(package).submodule_search_locations:
            compileall.compile_dir(folder, quiet=1)


def min_median(values) -> str:
    """``min / median`` of a few runs (a shared machine: one slow run must not decide)."""
    values = sorted(values)
    return f"{values[0]:.3g} / {values[len(values) // 2]:.3g}"
