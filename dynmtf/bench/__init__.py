"""The benchmark suites behind ``dynmtf bench``: speed against error, side by side with peers.

:mod:`dynmtf.bench.otf` (the OTF series against a vectorised Gauss–Legendre and the
``scipy.special.jv`` series, against an mpmath reference), :mod:`dynmtf.bench.restore`
(Wiener and Richardson–Lucy against scikit-image) and :mod:`dynmtf.bench.boundary`
(Wiener's boundary treatments: FFT pairs against the PSNR loss). Each has
``run(quick) -> rows`` and a ``main(argv)``; ``benchmarks/bench_*.py`` in the repository
run them as scripts. Figures are ratios and medians of repeated runs, since the machines
they run on are shared.
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable
from typing import Any

__all__ = ["SUITES", "median_time"]

SUITES = ("otf", "restore", "boundary")


def median_time(fn: Callable[[], Any], repeats: int) -> tuple[float, Any]:
    """The median wall time of ``repeats`` calls of ``fn`` (seconds) and its last result.

    Parameters
    ----------
    fn : callable
    repeats : int

    Returns
    -------
    (float, object)

    Examples
    --------
    >>> t, out = median_time(lambda: sum(range(1000)), 3)
    >>> out, t >= 0
    (499500, True)
    """
    times = []
    out = None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), out
