"""Whether numba's cache already holds the compiled kernels (to tell a user why a first run
is slow: compiling them once per install takes tens of seconds). The probes are the serial
versions (:mod:`dynmtf.restore.jit`), the ones a first run on a small frame compiles."""

from __future__ import annotations

import importlib
import os

#: A kernel of each module a restoration compiles (the Wiener filter, the boundary, the series).
_PROBES = (
    ("dynmtf.restore.wiener", "_k_filter"),
    ("dynmtf.restore.boundary", "_k_mirror_skew"),
    ("dynmtf.mtf.series", "_series1"),
)

FIRST_RUN = (
    "compiling numerical kernels, first run only (cached for later runs): ~15 s for "
    "small frames; the parallel kernels of frames over 512 x 512 take ~40 s more, once"
)


def kernels_cached() -> bool | None:
    """True when every probe kernel has an index file in numba's cache, False when one has
    none (a fresh install or cache), None when it cannot be told (numba's internals moved).

    Returns
    -------
    bool or None

    Examples
    --------
    >>> kernels_cached() in (True, False, None)
    True
    """
    try:
        for module, name in _PROBES:
            fn = getattr(importlib.import_module(module), name)
            fn = getattr(fn, "serial", fn)  # a restore.jit.Kernel: a first run's version
            if not os.path.exists(fn._cache._cache_file._index_path):
                return False
    except (AttributeError, ImportError):
        return None
    return True
