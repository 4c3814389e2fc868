"""dynmtf — the exact dynamic MTF of image motion, and restoration of frames blurred by it.

The subpackages:

* :mod:`dynmtf.mtf` — the motion models (:class:`~dynmtf.mtf.Motion`,
  :class:`~dynmtf.mtf.Trajectory`, :class:`~dynmtf.mtf.System`), their exact OTF, kernels
  and the paper's baselines;
* :mod:`dynmtf.restore` — Wiener and Richardson–Lucy restoration, simulation, metrics;
* :mod:`dynmtf.io` — reading and writing frames (OpenImageIO, rawpy, GeoTIFF tags);
* :mod:`dynmtf.cli` — the ``dynmtf`` command.

The names most users need are importable from here; each loads its subpackage on first use,
so ``import dynmtf`` itself is instant.

Examples
--------
A drift of 12 px in the exposure: the MTF is ``|sinc(12 f)|``.

>>> import numpy as np, dynmtf
>>> h = dynmtf.Motion(1.0, dynmtf.Linear(12.0)).otf(0.05)
>>> bool(np.isclose(abs(h), abs(np.sinc(12.0 * 0.05)), rtol=0, atol=1e-12))
True

References
----------
.. [1] Xu, Y., et al., "Analysis of Dynamic Modulation Transfer Function for Complex
   Image Motion", Sensors 19 (2019) 5142, doi:10.3390/s19235142.
"""

from __future__ import annotations

import importlib
import os

# numba's OpenMP threads (its default threading layer without TBB) spin after each parallel
# kernel under GNU OpenMP's default wait policy, taking the cores from the scipy.fft threads
# that run next: on 2 cores a 2058 x 2160 masked operator after a kernel took 42.6 ms
# spinning and 26.6 ms passive, and one alone 32.4 against 25.3 ms (the threads of the
# kernel before); the kernels themselves were no slower. OpenMP reads it when numba
# starts its threads (the first parallel kernel), so it is set here, at the package's
# import, before any kernel; a user's own setting stands.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

__all__ = [
    "Jitter",
    "Linear",
    "Motion",
    "System",
    "Trajectory",
    "Vibration",
    "__version__",
    "deconvolve",
    "io",
    "mtf",
    "restore",
    "simulate",
]


def _package_version() -> str:
    try:
        from importlib.metadata import version

        return version("dynmtf")
    except Exception:  # pragma: no cover - a source tree that is not installed
        return "0.1.0"


# In a source checkout the subpackages are the sibling folders mtf/, restore/, cli/, which
# setuptools' package-dir maps into dynmtf when it installs them: let a checkout on
# sys.path (the tests, PYTHONPATH) find them the same way.
_root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if os.path.isfile(os.path.join(_root, "pyproject.toml")) and os.path.isfile(
    os.path.join(_root, "mtf", "__init__.py")
):
    __path__.append(_root)

_NAMES = {
    "Jitter": "mtf",
    "Linear": "mtf",
    "Motion": "mtf",
    "System": "mtf",
    "Trajectory": "mtf",
    "Vibration": "mtf",
    "deconvolve": "restore",
    "simulate": "restore",
}


def __getattr__(name: str):
    if name == "__version__":  # importlib.metadata loads when asked (~50 ms of start-up)
        return _package_version()
    if name in ("io", "mtf", "restore", "cli"):
        return importlib.import_module(f"{__name__}.{name}")
    if name in _NAMES:
        return getattr(importlib.import_module(f"{__name__}.{_NAMES[name]}"), name)
    raise AttributeError(f"module 'dynmtf' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(__all__)
