"""Many correspondence sets per run: inputs, workers, JSON Lines, resume, Dask.

A *pair* is one correspondence set (the two views of one frame pair). Its *name* says where it
lives, as :func:`gencam_cli.io.read_correspondences` reads it: ``file.csv``, ``file.h5`` (a
file holding one set) or ``file.h5:/seq3/pair0042`` (one group of a file holding many).

The pieces, each usable alone:

- :func:`expand_inputs` turns what a user typed (paths, quoted globs, directories, HDF5 files
  with many groups) into the ordered list of pair names.
- :func:`process_pair` is the whole per-pair job, run inside a worker: read the pair, call the
  per-pair library function (``task(corr, **options) -> dict``), return its *record*
  ``{"input": name, **result}``. A failure becomes ``{"input": name, "error": "one line"}``,
  so a bad pair never stops the batch.
- :func:`iter_records` runs :func:`process_pair` over all names, in this process
  (``jobs=1``), in a pool of worker processes, or on a Dask cluster, and yields the records in
  input order. Tasks carry only ``(task, name, options)``; at most ``window`` pairs are in
  flight or waiting to be written, so memory stays flat however long the batch.
- :func:`run_batch` writes the records as JSON Lines, one flushed line per pair, and with
  ``resume=True`` skips the pairs already in the output (:func:`read_previous` cuts a line a
  killed run left half-written).

A record *failed* when it carries ``"error"`` or when its result says ``"pass": false`` (a
``check`` over its limit); a batch with any failed record exits with status 1.
"""

from __future__ import annotations

import glob
import itertools
import json
import math
import multiprocessing
import os
import re
from array import array
from collections import Counter, deque
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from typing import Callable, Iterable, Iterator, Sequence

from .errors import DegenerateError, GencamError, InputError

#: What a directory given as input contributes: its files with these endings.
CORRESPONDENCE_SUFFIXES = (".csv", ".h5", ".hdf5")


# ---------------------------------------------------------------------------------------------
# Inputs


def _natural_key(path: str):
    """Sort key that orders ``pair2`` before ``pair10`` (digit runs compare as numbers)."""
    return [int(part) if part.isdigit() else part for part in re.split(r"(\d+)", path)]


def _files_under(directory: str) -> list[str]:
    """The correspondence files below ``directory`` (recursively), in natural order."""
    files = []
    for root, dirs, names in os.walk(directory):
        dirs[:] = [d for d in dirs if not d.startswith(".")]
        files += [os.path.normpath(os.path.join(root, n)) for n in names
                  if n.lower().endswith(CORRESPONDENCE_SUFFIXES) and not n.startswith(".")]
    return sorted(files, key=_natural_key)


def _expand_path(path: str) -> list[str]:
    """The files (or ``file.h5:/group`` names) that one typed input stands for."""
    from .io import split_path

    if path == "-":
        return [path]
    if os.path.isdir(path):
        files = _files_under(path)
        if not files:
            raise InputError(f"{path}: directory holds no correspondence file "
                             f"({', '.join(CORRESPONDENCE_SUFFIXES)})")
        return files
    if os.path.exists(path):
        return [path]
    file, group = split_path(path)
    if group is not None:
        if not os.path.isfile(file):
            raise InputError(f"{file}: no such file")
        return [path]
    if glob.has_magic(path):
        files = []
        for match in sorted(glob.glob(path, recursive=True), key=_natural_key):
            if os.path.isdir(match):
                files += _files_under(match)
            elif match.lower().endswith(CORRESPONDENCE_SUFFIXES):
                files.append(match)
        if not files:
            raise InputError(f"{path}: no correspondence file "
                             f"({', '.join(CORRESPONDENCE_SUFFIXES)}) matches this pattern")
        return files
    raise InputError(f"{path}: no such file or directory")


def _pairs_in(path: str) -> list[str]:
    """The pair names in one file: every correspondence group of an HDF5 file, else the file.

    A file whose groups cannot be listed (corrupt, not HDF5 despite its name, no
    correspondence set) stands for itself: reading it in its worker then gives the pair's
    error record, and the batch goes on. Whatever the HDF5 library raises on a corrupt file
    (``RuntimeError`` from a failed group visit, ``KeyError``, ``UnicodeDecodeError`` of a
    damaged name, ...) counts as such a failure here: listing the inputs never ends a batch.
    """
    from . import io

    try:
        if path == "-" or io.split_path(path)[1] is not None or not io.is_hdf5(path):
            return [path]
        groups = io.correspondence_groups(path)
    except Exception:  # noqa: BLE001 - any failure to list is this file's error record
        return [path]
    if not groups:
        return [path]
    return [path if g == "/" else f"{path}:{g}" for g in groups]


def expand_inputs(paths: Sequence[str]) -> list[str]:
    """The pair names, in order, that a list of typed inputs stands for.

    Parameters
    ----------
    paths : sequence of str
        Each one a correspondence file (CSV or HDF5), ``file.h5:/group``, a directory (its
        ``.csv``/``.h5``/``.hdf5`` files, recursively), or a glob pattern (``*``, ``?``,
        ``[...]``, ``**``; expanded here too, so a quoted pattern works; like a directory it
        contributes its ``.csv``/``.h5``/``.hdf5`` files), or ``-`` (standard input, only
        alone). The ``NAME.truth.json`` beside a CSV input is its truth, not an input, and is
        dropped (an unquoted pattern passes it too).

    Returns
    -------
    list of str
        Pair names in the order given; within a directory or pattern in natural order
        (``pair2`` before ``pair10``); within an HDF5 file every group holding ``view1`` and
        ``view2`` (:func:`gencam_cli.io.correspondence_groups`), named ``file.h5:/group``.
        A name met twice is kept once, at its first place.

    Raises
    ------
    InputError
        A path that does not exist, a pattern that matches nothing, a directory without
        correspondence files, or ``-`` among other inputs.
    """
    paths = list(paths)
    if not paths:
        raise InputError("no input given")
    if "-" in paths and len(paths) > 1:
        raise InputError("-: standard input cannot be combined with other inputs")
    from .io import truth_path

    names, seen = [], set()
    for path in paths:
        for file in _expand_path(path):
            for name in _pairs_in(file):
                if name not in seen:
                    seen.add(name)
                    names.append(name)
    # A shell-expanded pattern also lists the truth files beside CSV inputs: not inputs.
    companions = {truth_path(n) for n in names if n.lower().endswith(".csv")}
    return [n for n in names if n not in companions]


# ---------------------------------------------------------------------------------------------
# One pair


def _one_line(message: str) -> str:
    return " ".join(str(message).split())


def process_pair(task: Callable[..., dict], name: str, options: dict | None = None,
                 root: str | None = None, read: Callable | None = None) -> dict:
    """Read one pair and run ``task`` on it; never raises for a bad pair.

    Parameters
    ----------
    task : callable
        ``task(corr, **options) -> dict``, a JSON-ready result (a module-level function, so
        that it travels to worker processes by reference).
    name : str
        The pair's name (:func:`expand_inputs`).
    options : dict, optional
        Keyword arguments for ``task``.
    root : str, optional
        Directory that a relative ``name`` is relative to (the submitting machine's working
        directory, for workers that run elsewhere); the record keeps ``name`` as given.
    read : callable, optional
        ``read(path) -> CorrespondenceSet``; default :func:`gencam_cli.io.read_correspondences`.

    Returns
    -------
    dict
        ``{"input": name, **result}``; on failure ``{"input": name, "error": message}`` (one
        line), plus the result computed anyway and ``"evidence"`` for a ``DegenerateError``.
    """
    if read is None:
        from .io import read_correspondences as read
    path = name if root is None or os.path.isabs(name) or name == "-" else os.path.join(root, name)

    def error(message) -> str:  # name the pair as the user wrote it, wherever it was read
        return _one_line(str(message).replace(path, name) if path != name else message)

    try:
        result = task(read(path), **(options or {}))
        return {"input": name, **result}
    except DegenerateError as e:
        return {"input": name, **(e.result or {}), "error": error(e), "evidence": e.evidence}
    except GencamError as e:
        return {"input": name, "error": error(e)}
    except OSError as e:
        where = e.filename if e.filename is not None else path
        return {"input": name, "error": error(f"{where}: {e.strerror or e}")}
    except Exception as e:  # a bug met on one pair must not stop the batch: report it there
        return {"input": name, "error": error(f"{type(e).__name__}: {e}")}


def is_failure(record: dict) -> bool:
    """True when a record carries an error or a failed check (``"pass": false``)."""
    return "error" in record or record.get("pass") is False


# ---------------------------------------------------------------------------------------------
# Many pairs


def default_jobs() -> int:
    """The cores this process may use."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


def _in_order(submit, calls: Iterator[tuple], window: int) -> Iterator:
    """Submit ``calls`` keeping at most ``window`` futures pending; yield results in order.

    Waiting on the oldest future keeps the output in input order with a buffer of at most
    ``window`` results (plus the one being yielded); the next call is submitted before
    yielding, so workers stay busy while the caller writes.
    """
    pending = deque(submit(*args) for args in itertools.islice(calls, window))
    while pending:
        future = pending.popleft()
        result = future.result()
        args = next(calls, None)
        if args is not None:
            pending.append(submit(*args))
        yield result


#: What every worker needs: imported once in the server that forks the workers.
_WORKER_MODULES = ("gencam_cli.batch", "gencam_cli.io", "gencam_cli.estimate",
                   "gencam_cli.residuals")


def _pool_context(task):
    """Worker processes forked from a clean server that has imported gencam and the task's
    module once, so that no worker pays those imports again.

    ``forkserver`` rather than plain ``fork``: the parent may be running threads (the progress
    bar's refresh thread, a Dask client), and forking a threaded process can deadlock. As with
    every start method but ``fork``, a script that runs a batch needs the
    ``if __name__ == "__main__":`` guard.
    """
    if "forkserver" not in multiprocessing.get_all_start_methods():
        return multiprocessing.get_context("spawn")
    context = multiprocessing.get_context("forkserver")
    # Takes effect when this process starts its server, i.e. for its first pool; a module
    # that cannot be imported there is skipped (its workers then import it themselves).
    context.set_forkserver_preload(list(_WORKER_MODULES)
                                   + [getattr(task, "__module__", "gencam_cli.batch")])
    return context


def _error_record(task, name: str, message: str) -> dict:
    return {"input": name, "error": message}


def _calls(task, names, options, root, read) -> Iterator[tuple]:
    """One ``(function, task, name, ...)`` call per pair; a pair whose per-pair options
    cannot be made (e.g. no pose for it) gets its error record through the same queue."""
    for name in names:
        try:
            opts = options(name) if callable(options) else (options or {})
        except GencamError as e:
            yield (_error_record, task, name, _one_line(e))
            continue
        yield (process_pair, task, name, opts, root, read)


def iter_records(task: Callable[..., dict], names: Iterable[str], options=None,
                 jobs: int | None = 1, scheduler: str | None = None, window: int | None = None,
                 read: Callable | None = None) -> Iterator[dict]:
    """Run :func:`process_pair` over ``names``; yield the records in input order.

    Parameters
    ----------
    task, read
        As in :func:`process_pair`.
    options : dict or callable, optional
        Keyword arguments for ``task``: one dict for every pair, or ``options(name) -> dict``
        called here (in this process) for each pair, e.g. to give each pair its own pose; a
        ``GencamError`` it raises becomes that pair's error record.
    names : iterable of str
        Pair names (:func:`expand_inputs`).
    jobs : int or None
        Worker processes; 1 runs in this process; None uses every core
        (:func:`default_jobs`). Ignored with ``scheduler``.
    scheduler : str, optional
        Address of a Dask distributed scheduler (``tcp://host:8786``): the same per-pair tasks
        go to its workers, which need gencam installed and the files at the same paths
        (relative names are resolved against this process's working directory).
    window : int, optional
        Pairs in flight or waiting to be written at once; default 16 per worker process
        (4 per Dask thread, at least 16). A worker process that dies (killed, out of
        memory) costs only the pair it was computing: that pair's record says so.

    Raises
    ------
    InputError
        The Dask scheduler cannot be reached.
    """
    if scheduler is not None:
        yield from _iter_dask(task, names, options, scheduler, window, read)
        return
    jobs = default_jobs() if jobs is None else jobs
    if jobs < 1:
        raise InputError(f"--jobs must be at least 1, got {jobs}")
    if hasattr(names, "__len__"):
        jobs = min(jobs, max(len(names), 1))
    if jobs == 1:
        for func, *args in _calls(task, names, options, None, read):
            yield func(*args)
        return
    yield from _pool_records(_calls(task, names, options, None, read), jobs,
                             window or 16 * jobs, _pool_context(task))


#: How often a worker checks that its batch is still there (seconds).
_WATCH_PERIOD = 0.25


def _process_gone(pid: int) -> bool:
    """True when process ``pid`` has ended, including as a zombie not yet reaped.

    ``os.kill(pid, 0)`` alone succeeds on a zombie (a batch killed with ``kill -9`` whose
    parent shell has not reaped it yet), so on Linux the state in ``/proc/PID/stat`` decides.
    """
    try:
        os.kill(pid, 0)
    except (ProcessLookupError, PermissionError):  # gone, or the pid reused by someone else
        return True
    try:
        with open(f"/proc/{pid}/stat", "rb") as f:
            stat = f.read()
    except FileNotFoundError:
        return True
    except OSError:  # no /proc (not Linux): os.kill said it is there
        return False
    state = stat[stat.rindex(b")") + 2:][:1]  # the field after "(command name)"
    return state in (b"Z", b"X")


def _exit_with(batch_pid: int) -> None:
    """Worker initializer: end this worker as soon as its batch is gone.

    A batch killed hard (``kill -9``, the OOM killer) cannot tell its workers; they would
    wait for work forever, holding the pipes. A daemon thread checks every
    :data:`_WATCH_PERIOD` seconds that this worker's parent is still the one that started it
    (the fork server, which exits when the batch does, or the batch itself) and that the
    batch process is neither gone nor a zombie.
    """
    import threading
    import time

    import signal

    parent = os.getppid()
    # Ctrl-C reaches the whole process group: the batch process handles it (it stops its
    # workers itself), a worker must not turn it into an error record of its pair.
    signal.signal(signal.SIGINT, signal.SIG_IGN)

    def watch():
        while True:
            if os.getppid() != parent or _process_gone(batch_pid):
                os._exit(1)
            time.sleep(_WATCH_PERIOD)

    threading.Thread(target=watch, name="gencam-exit-with-batch", daemon=True).start()


def _terminate_workers(pool: ProcessPoolExecutor) -> None:
    """End a pool's workers without waiting for the pairs they are computing (an interrupted
    batch must not wait for them, nor leave them running); records already written stay."""
    for process in list((getattr(pool, "_processes", None) or {}).values()):
        try:
            process.terminate()
        except (OSError, ValueError):  # already gone, or already closed
            pass


def _new_pool(jobs: int, context) -> ProcessPoolExecutor:
    return ProcessPoolExecutor(jobs, mp_context=context, initializer=_exit_with,
                               initargs=(os.getpid(),))


def _pool_records(calls: Iterator[tuple], jobs: int, window: int, context) -> Iterator[dict]:
    """:func:`_in_order` on a process pool that survives the death of a worker.

    A worker killed on one pair (out of memory, a crash in native code) breaks the whole
    pool, and every pending pair with it: those are then run one by one, each in a pool of
    its own, so that only the pair that kills its worker gets an error record; the batch
    then goes on in a new pool.
    """
    while True:
        pool = _new_pool(jobs, context)
        pending = deque()  # [call, future]: the calls not yet yielded, in order
        try:
            for args in itertools.islice(calls, window):
                pending.append([args, None])
                pending[-1][1] = pool.submit(*args)
            while pending:
                try:
                    result = pending[0][1].result()
                except BrokenProcessPool:
                    raise
                except Exception as e:  # e.g. a result that cannot travel back (pickling)
                    result = {"input": pending[0][0][2],
                              "error": _one_line(f"{type(e).__name__}: {e}")}
                pending.popleft()
                yield result
                args = next(calls, None)
                if args is not None:
                    pending.append([args, None])
                    pending[-1][1] = pool.submit(*args)
            return
        except BrokenProcessPool:
            stranded = [args for args, _ in pending]
        except BaseException:  # interrupted (Ctrl-C, the consumer gone): stop now
            _terminate_workers(pool)
            raise
        finally:
            pool.shutdown(wait=True, cancel_futures=True)
        for args in stranded:
            yield _run_alone(args, context)


def _run_alone(args: tuple, context) -> dict:
    """One call in a pool of its own; the pair's error record if its worker dies."""
    with _new_pool(1, context) as pool:
        try:
            return pool.submit(*args).result()
        except BrokenProcessPool:
            return {"input": args[2], "error": "the worker process died on this pair "
                    "(killed, out of memory, or a crash in native code)"}


class _DaskSubmitter:
    """``submit(process_pair, task, name, ...)`` on a Dask client. Its futures' ``result()``
    turn a task the cluster gave up on (``KilledWorker``: it took down workers again and
    again, e.g. out of memory) into that pair's error record; any other failure of the
    cluster itself (scheduler lost, cancelled) stops the batch, whose records written so far
    stay complete for ``--resume``, rather than marking every remaining pair as failed."""

    def __init__(self, client):
        from dask.distributed import KilledWorker

        self.client, self.killed = client, KilledWorker

    def __call__(self, func, task, name, *args):
        return _DaskResult(self.client.submit(func, task, name, *args, pure=False), name,
                           self.killed)


@dataclass
class _DaskResult:
    future: object
    name: str
    killed: type

    def result(self):
        try:
            return self.future.result()
        except self.killed as e:
            return {"input": self.name, "error": _one_line(
                f"the Dask cluster gave up on this pair (its workers died computing it): {e}")}
        except Exception as e:
            raise GencamError(_one_line(
                f"--scheduler: the cluster failed while computing {self.name}: "
                f"{type(e).__name__}: {e}; every record written so far is complete: rerun "
                f"with --resume to go on")) from None


def _iter_dask(task, names, options, scheduler: str, window: int | None, read):
    try:
        from dask.distributed import Client  # the optional extra: imported only on this path
    except ImportError:
        raise InputError("--scheduler needs Dask distributed: pip install 'gencam[dask]'") \
            from None

    try:
        client = Client(scheduler)
    except (OSError, TimeoutError, ValueError) as e:
        raise InputError(f"--scheduler {scheduler}: cannot connect: {_one_line(e)}") from None
    with client:
        threads = sum(client.nthreads().values()) or 1
        calls = _calls(task, names, options, os.getcwd(), read)
        yield from _in_order(_DaskSubmitter(client), calls, window or max(4 * threads, 16))


# ---------------------------------------------------------------------------------------------
# JSON Lines output and resume


def dumps_record(record: dict) -> str:
    """One record as one line of JSON (NaN and inf as null, numpy as lists)."""
    from .cli._common import to_jsonable

    return json.dumps(to_jsonable(record), allow_nan=False, separators=(",", ":"))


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
              output: str = "-", jobs: int | None = None, scheduler: str | None = None,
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
        for record in iter_records(task, names, options, jobs, scheduler, window, read):
            out.write(dumps_record(record) + "\n")
            out.flush()
            summary.add(record)
            if on_record is not None:
                on_record(record)
    finally:
        if close:
            out.close()
    return summary


# ---------------------------------------------------------------------------------------------
# The per-pair tasks of the commands


def estimate_pair(corr, shared_from=None, **options) -> dict:
    """The per-pair task of ``gencam estimate``: :func:`gencam_cli.estimate.estimate` as JSON.

    ``options`` go to ``estimate`` (``model``, ``fits``, ``strict``, ``tol``, ...).
    ``shared_from`` lists the pairs whose rays classified the cameras for the whole batch
    (:func:`shared_fits`); the record says so as ``"model_shared_from"``.
    """
    from .estimate import estimate

    result = estimate(corr, **options).to_json()
    if shared_from is not None:
        result["model_shared_from"] = list(shared_from)
    return result


def shared_fits(names: Sequence[str], tol: float | None = None, n_pairs: int = 3,
                read: Callable | None = None):
    """Classify each camera of a one-rig batch once, from its first pairs.

    Each of the first ``n_pairs`` readable pairs chooses its views' classes as a single
    ``estimate`` does (classifying its rays, with the model selection of noisy rays); the
    classes most of them chose are then fitted to the rays of those pairs together. Every
    pair of a batch recorded by one rig has view 1's rays in that rig's frame, and view 2's
    too (the rig, moved), so the pooled rays fix each primitive better than any one pair, and
    the batch need not classify again.

    Returns
    -------
    fits : (ClassFit, ClassFit)
        The classes of views 1 and 2, for ``estimate(..., fits=fits)``.
    used : list of str
        The pairs whose rays were fitted.

    Raises
    ------
    GencamError
        No pair among the first could be read and estimated (the first error is given).
    """
    import numpy as np

    from . import classes
    from .estimate import estimate
    from .rays import RaySet

    if read is None:
        from .io import read_correspondences as read
    chosen, first_error = [], None  # (name, corr, (class1, class2))
    for name in names:
        try:
            corr = read(name)
            lin = estimate(corr, tol=tol).linear
        except GencamError as e:
            first_error = first_error or e
            continue
        chosen.append((name, corr, (lin.fit1.name, lin.fit2.name)))
        if len(chosen) == n_pairs:
            break
    if not chosen:
        raise GencamError(f"cannot classify the rig from its first pairs: {first_error}")
    votes = Counter(c[2] for c in chosen)
    best = max(votes, key=lambda k: (votes[k], -[c[2] for c in chosen].index(k)))
    used = [c for c in chosen if c[2] == best]
    fits = []
    for view, class_name in enumerate(best):
        if class_name == "non_central":
            fits.append(classes.non_central())
            continue
        lines = np.concatenate([(c[1].view1 if view == 0 else c[1].view2).plucker
                                for c in used])
        fits.append(classes.fit_class(RaySet.from_plucker(lines), class_name))
    return tuple(fits), [c[0] for c in used]


def check_pair(corr, pose="truth", pose_source=None, **limits) -> dict:
    """The per-pair task of ``gencam check``: :func:`gencam_cli.residuals.check` of one pair.

    Parameters
    ----------
    corr : CorrespondenceSet
    pose : "truth" or dict
        The pair's own truth, or a POSE.json object (``"R"``, ``"t"``, optional
        ``"determined"``), validated by :func:`gencam_cli.io.pose_from_json`.
    pose_source : str, optional
        Where the pose came from, echoed as ``"pose_source"``.
    **limits
        ``max_rms``, ``max_distance``, ``max_angle_deg``, ``max_rms_angle_deg``.
    """
    from . import io, residuals

    determined = None
    if not isinstance(pose, str):
        determined = pose.get("determined")
        pose = io.pose_from_json(pose, f"{pose_source}: pose of {corr.name}")
    result = residuals.check(corr, pose, determined=determined, **limits)
    return {"pose_source": pose_source, **result}


class PoseTable:
    """The poses of a batch ``estimate`` output (JSON Lines), by input name, kept compactly
    (12 floats and the ``"determined"`` flags per pair) so that a million fit in memory.

    ``table(name)`` is the per-pair options function for :func:`check_pair`.
    """

    def __init__(self, path: str, records: Iterable[dict], **limits):
        import numpy as np

        self.path, self.limits = path, limits
        self.index, self.failed, rows, self.determined = {}, {}, [], []
        for record in records:
            name = record["input"]
            if "error" in record:
                self.failed[name] = record["error"]
                continue
            try:
                row = np.concatenate([np.asarray(record["R"], dtype=float).ravel(),
                                      np.asarray(record["t"], dtype=float).ravel()])
            except (KeyError, TypeError, ValueError):
                row = None
            if row is None or row.shape != (12,):
                raise InputError(f"{path}: the record of {name} has no pose (\"R\" 3 x 3 and "
                                 f"\"t\" 3)")
            self.index[name] = len(rows)
            rows.append(row)
            self.determined.append(record.get("determined"))
        self.poses = np.array(rows, dtype=float).reshape(-1, 12)

    def __call__(self, name: str) -> dict:
        if name not in self.index:
            if name in self.failed:
                raise InputError(f"{self.path}: no pose for {name}: its estimate failed "
                                 f"({self.failed[name]})")
            raise InputError(f"{self.path}: no pose for {name}")
        row = self.poses[self.index[name]]
        pose = {"R": row[:9].reshape(3, 3).tolist(), "t": row[9:].tolist()}
        if self.determined[self.index[name]] is not None:
            pose["determined"] = self.determined[self.index[name]]
        return {"pose": pose, "pose_source": self.path, **self.limits}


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
