"""The process pool of a batch: workers that end with their batch, a pool that survives the
death of a worker (only the pair that killed it gets an error record)."""

from __future__ import annotations

import itertools
import os
from collections import deque
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from typing import Iterator

from .pair import _one_line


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
