"""BLAS on one thread while dynmtf fits a model.

dynmtf's fits (the Wiener prior's likelihood, the blind estimate, the motion fitted to
edges, the edge's own fit) run scipy's L-BFGS-B and least squares, or Fisher scoring, on a
handful of parameters. Their BLAS calls are tiny, but OpenBLAS hands them to its thread pool, whose
threads then spin for a while on the cores. On this 2-core machine that took the cores
from the FFTs and numba kernels that ran next, and from any other process: a fitted
one-shot Wiener filter of a 512 x 512 frame took 72 ms against 29 ms with one BLAS thread,
and two blind estimates of a drift run at once took 3.1 s each against 0.66 s
(``benchmarks/bench_blas.py``, ``docs/bench_blas.txt``). The fits gain nothing from BLAS
threads (the same estimate alone: 0.66-0.68 s either way).

:func:`single_threaded` limits every loaded BLAS to one thread (threadpoolctl, which knows
each vendor's C API; numpy and scipy each ship their own OpenBLAS) for the length of a fit,
then restores the setting it found. OpenBLAS's pthreads build has one pool for the process,
whose size threadpoolctl lets one thread set at a time, so the limit applies to fits called
from the main thread (a library call, ``dynmtf restore --jobs 1``); fits in worker threads
(``--jobs`` above 1, dask's threads) run as before. The larger products that do gain from
threads (the OTF grid's, :mod:`dynmtf.mtf.grid`) run outside it. ``DYNMTF_BLAS_THREADS=all``
in the environment turns it off (for a comparison, as the benchmark does).
"""

from __future__ import annotations

import contextlib
import os
import threading
from collections.abc import Iterator

__all__ = ["single_threaded"]

_LOCK = threading.Lock()
_CONTROLLER: list = []


def _enabled() -> bool:
    return os.environ.get("DYNMTF_BLAS_THREADS", "").strip().lower() != "all"


def _controller():
    with _LOCK:
        if not _CONTROLLER:
            # made at the first fit, once numpy's and scipy's BLAS are both loaded (importing
            # scipy.optimize loads scipy's); listing the libraries costs ~6 ms, a limit 0.02
            import scipy.optimize  # noqa: F401
            from threadpoolctl import ThreadpoolController

            _CONTROLLER.append(ThreadpoolController())
        return _CONTROLLER[0]


@contextlib.contextmanager
def single_threaded() -> Iterator[None]:
    """Within the block, BLAS runs on one thread (when called from the main thread).

    Returns
    -------
    context manager

    Examples
    --------
    >>> import numpy as np
    >>> from threadpoolctl import threadpool_info
    >>> with single_threaded():
    ...     {i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"}
    {1}

    References
    ----------
    .. [1] threadpoolctl, "Python helpers to limit the number of threads used in native
       libraries that handle their own internal threadpool (BLAS and OpenMP
       implementations)", https://github.com/joblib/threadpoolctl
    """
    if not _enabled() or threading.current_thread() is not threading.main_thread():
        yield
        return
    with _controller().limit(limits=1, user_api="blas"):
        yield
