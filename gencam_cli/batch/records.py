"""The JSON Lines output of a batch: writing it one flushed line per pair, resuming into it
(:class:`Previous`), reading it back (:func:`iter_jsonl`), and the running totals
(:class:`Summary`)."""

from __future__ import annotations

import json
import math
import os
from array import array
from collections import Counter
from dataclasses import dataclass, field
from typing import Callable, Iterator, Sequence

from ..errors import InputError
from ..serialize import dumps_record
from .pair import is_failure
from .running import iter_records


@dataclass
class Previous:
    """What an earlier run already wrote to a JSON Lines output."""

    names: set = field(default_factory=set)
    failed: set = field(default_factory=set)  # the names whose records failed
    dropped_partial_line: bool = False


def read_previous(path: str) -> Previous:
    """The pairs already in the JSON Lines file ``path``; cut off a half-written last line.

    A run killed while writing leaves at most one incomplete line, the last (every record is
    written as one line ending in a newline, then flushed): it is truncated away so that the
    pair is computed again and the file stays valid JSON Lines.

    Raises
    ------
    InputError
        A complete line that is not a JSON object with ``"input"`` (the file is not a gencam
        batch output, or was edited).
    """
    previous = Previous()
    if not os.path.exists(path):
        return previous
    with open(path, "rb+") as f:
        good_end = 0
        for lineno, line in enumerate(f, start=1):
            if not line.endswith(b"\n"):
                previous.dropped_partial_line = True
                break
            if line.strip():
                try:
                    record = _parse_record(line, path, lineno)
                except InputError as e:
                    raise InputError(f"{e}; cannot resume into it") from None
                previous.names.add(record["input"])
                if is_failure(record):
                    previous.failed.add(record["input"])
            good_end += len(line)
        f.truncate(good_end)
    return previous


class Summary:
    """Running totals over the records of a batch (no record is kept; one float per pair
    and residual kind for the medians)."""

    def __init__(self):
        self.done = 0
        self.errors = 0
        self.passed = 0
        self.not_passed = 0
        self.warned = 0
        self.skipped = 0
        self.previous_failed = 0
        self.classes = Counter()
        self.first_errors: list[tuple[str, str]] = []
        self._medians = {"distance": array("d"), "angle_deg": array("d")}

    @property
    def failed(self) -> int:
        """Failed records of this run plus those of this batch's pairs already in a resumed
        output."""
        return self.errors + self.not_passed + self.previous_failed

    def add(self, record: dict) -> None:
        self.done += 1
        if "error" in record:
            self.errors += 1
            if len(self.first_errors) < 5:
                self.first_errors.append((record["input"], record["error"]))
        elif record.get("pass") is False:
            self.not_passed += 1
        elif record.get("pass") is True:
            self.passed += 1
        if record.get("warnings"):
            self.warned += 1
        model = record.get("model")
        if isinstance(model, dict):
            self.classes[f"{model.get('view1')} / {model.get('view2')}"] += 1
        for kind, values in self._medians.items():
            median = _median_residual(record, kind)
            if median is not None:
                values.append(median)

    def median_of_medians(self, kind: str = "distance") -> float | None:
        """Median over pairs of each pair's median residual (``"distance"``, file units, or
        ``"angle_deg"``); None if no record had one."""
        values = self._medians[kind]
        if not values:
            return None
        import numpy as np

        return float(np.median(np.frombuffer(values, dtype=float)))


def _median_residual(record: dict, kind: str):
    """The pair's median residual of this kind, wherever its result keeps one (``check``
    at the top level, ``estimate`` under ``"residuals"``)."""
    for holder in (record, record.get("residuals")):
        if isinstance(holder, dict) and isinstance(holder.get(kind), dict):
            value = holder[kind].get("median")
            if isinstance(value, (int, float)) and math.isfinite(value):
                return float(value)
    return None


def run_batch(task: Callable[..., dict], names: Sequence[str], options=None,
              output: str = "-", *, jobs: int | None = None, scheduler: str | None = None,
              resume: bool = False, window: int | None = None, read: Callable | None = None,
              on_start: Callable[["Summary"], None] | None = None,
              on_record: Callable[[dict], None] | None = None, stream=None) -> Summary:
    """Run a batch and write its records as JSON Lines, one flushed line per pair.

    Parameters
    ----------
    task, names, options, jobs, scheduler, window, read
        As in :func:`iter_records`.
    output : str
        JSON Lines file, or ``-`` for ``stream`` (standard output by default).
    resume : bool
        Skip the pairs already in ``output`` (which must be a file) and append the others;
        a half-written last line left by a killed run is cut off first.
    on_start : callable, optional
        Called with the :class:`Summary` once the pairs to skip are known (progress display).
    on_record : callable, optional
        Called with each record after it is written (progress display).
    stream : text file, optional
        Where ``output="-"`` writes; default standard output.

    Returns
    -------
    Summary
        Counts of done, skipped and failed pairs (with those already in a resumed output),
        classes seen and residuals.
    """
    import sys

    summary = Summary()
    if resume:
        if output == "-":
            raise InputError("--resume needs -o OUT.jsonl (a file to resume into)")
        previous = read_previous(output)
        summary.skipped = sum(1 for n in names if n in previous.names)
        summary.previous_failed = sum(1 for n in names if n in previous.failed)
        names = [n for n in names if n not in previous.names]
    if on_start is not None:
        on_start(summary)
    if output == "-":
        out, close = (stream or sys.stdout), False
    else:
        out, close = open(output, "a" if resume else "w", encoding="utf-8"), True
    try:
        for record in iter_records(task, names, options, jobs=jobs, scheduler=scheduler,
                                   window=window, read=read):
            out.write(dumps_record(record) + "\n")
            out.flush()
            summary.add(record)
            if on_record is not None:
                on_record(record)
    finally:
        if close:
            out.close()
    return summary


def _parse_record(line, path: str, lineno: int) -> dict:
    try:
        record = json.loads(line)
    except ValueError:
        record = None
    if not isinstance(record, dict) or "input" not in record:
        raise InputError(f"{path}: line {lineno} is not a batch record (a JSON object with "
                         f"\"input\")")
    return record


def iter_jsonl(path: str, text: str | None = None) -> Iterator[dict]:
    """The records of a JSON Lines batch output (``text``, if given, instead of the file).

    Raises
    ------
    InputError
        A line that is not a JSON object with ``"input"`` (named by its line number).
    """
    if text is None:
        with open(path, encoding="utf-8") as f:  # line by line: outputs can be gigabytes
            yield from _records(path, f)
    else:
        yield from _records(path, text.splitlines())


def _records(path, lines):
    for lineno, line in enumerate(lines, start=1):
        if line.strip():
            yield _parse_record(line, path, lineno)
