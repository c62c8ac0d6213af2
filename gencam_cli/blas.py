"""One BLAS thread for the thin matrix products of the estimators (threadpoolctl).

Measured on this project's 2-core machine, shared with other jobs (issue 13): the linear
estimate of 100,000 non-central correspondences (its design matrix is N x 18) took 0.45 s of
CPU and 4.1 s of wall time with one OpenBLAS thread, 0.83 s and 6.4 s with two; classify and
check did not change. Products that thin are bound by memory, not arithmetic: a second
thread only adds synchronisation, and under ``--jobs`` workers it oversubscribes the cores.
"""

from __future__ import annotations

import contextlib
import functools

_BLAS = {"controller": None, "depth": 0}


def single_threaded_blas(func):
    """Run ``func`` with one BLAS thread (threadpoolctl, when installed).

    Every matrix product here is small (9 or 6 wide): BLAS threads only add synchronisation,
    and on a loaded machine or under ``--jobs`` workers they oversubscribe the cores (2.5
    times the wall time measured on 2 busy cores). Nested calls enter the limit once.
    """

    @functools.wraps(func)
    def wrapper(*args, **kwargs):
        if _BLAS["depth"]:
            return func(*args, **kwargs)
        if _BLAS["controller"] is None:
            try:
                from threadpoolctl import ThreadpoolController
                _BLAS["controller"] = ThreadpoolController()
            except ImportError:
                _BLAS["controller"] = False
        limit = (_BLAS["controller"].limit(limits=1, user_api="blas") if _BLAS["controller"]
                 else contextlib.nullcontext())
        _BLAS["depth"] += 1
        try:
            with limit:
                return func(*args, **kwargs)
        finally:
            _BLAS["depth"] -= 1

    return wrapper
