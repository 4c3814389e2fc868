"""Whether numba's cache already holds the compiled kernels (to tell a user why a first run
is slow: compiling them once per install takes seconds on small frames, tens of seconds on
large ones). The probes are serial compilations (:mod:`dynmtf.jit`) that a first run on a
small frame may need: the OTF series of a vibration and the boundary of an oblique drift
(the Wiener filter itself runs in numpy there)."""

from __future__ import annotations

import importlib
import os

#: Kernels a first run on a small frame may compile (the series, the skewed boundary).
_PROBES = (
    ("dynmtf.restore.boundary", "_k_mirror_skew"),
    ("dynmtf.mtf.series", "_series1"),
)

FIRST_RUN = (
    "compiling numerical kernels as they are needed, first run only (cached for later "
    "runs): up to ~7 s for small frames (Richardson-Lucy ~12 s more); frames over "
    "512 x 512 take ~40 s more, once"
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
            fn = getattr(fn, "serial", fn)  # a dynmtf.jit.Kernel: a first run's version
            if not os.path.exists(fn._cache._cache_file._index_path):
                return False
    except (AttributeError, ImportError):
        return None
    return True
