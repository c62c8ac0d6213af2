"""The same per-pair calls on a Dask distributed cluster (the optional ``gencam[dask]`` extra,
imported only on this path)."""

from __future__ import annotations

import os
from dataclasses import dataclass

from ..errors import GencamError, InputError
from .pair import _one_line
from .running import _calls, _in_order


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
