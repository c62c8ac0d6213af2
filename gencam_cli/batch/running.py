"""Many pairs: the calls of a batch, run in this process or in a pool of worker processes
(:mod:`.pool`) or on a Dask cluster (:mod:`.cluster`), their records yielded in input order
with at most ``window`` in flight."""

from __future__ import annotations

import itertools
import os
from collections import deque
from typing import Callable, Iterable, Iterator

from ..errors import GencamError, InputError
from .pair import _one_line, process_pair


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


#: What every worker needs: imported once in the server that forks the workers. The package
#: ``gencam_cli.batch`` imports all its modules, among them those whose functions a worker
#: unpickles (``pair.process_pair``, ``pool._exit_with``, ``running._error_record``).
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
    import multiprocessing     # here, with the pool: a single pair's run never needs it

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


def iter_records(task: Callable[..., dict], names: Iterable[str], options=None, *,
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
        from .cluster import _iter_dask  # imports running: imported here, on the Dask path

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
    from .pool import _pool_records   # concurrent.futures and multiprocessing: ~25 ms

    yield from _pool_records(_calls(task, names, options, None, read), jobs,
                             window or 16 * jobs, _pool_context(task))
