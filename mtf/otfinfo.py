"""What an OTF evaluation reports per frequency (a module of its own: both the model and
the evaluation use it, and neither imports the other at import time)."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np


class OTFInfo(NamedTuple):
    """How an OTF was computed, per frequency (arrays of the broadcast shape).

    method : ``"closed"``, ``"series"`` or ``"quadrature"``.
    orders : truncation order per vibration, shape ``(K, ...)`` (0 where unused).
    error_bound : rigorous bound of the absolute truncation / quadrature error
        (rounding excluded), always <= the requested tol.

    Examples
    --------
    With ``method="auto"`` which method runs depends on the input's cost, and, for small
    inputs, on whether the process has already loaded the series (a fresh one integrates
    them rather than load it); both meet the tolerance:

    >>> from dynmtf.mtf import Linear, Motion, Vibration
    >>> m = Motion(1.0, Linear(12.0), [Vibration(8.0, 1.0)])
    >>> h, info = m.otf(0.1, info=True, method="quadrature")
    >>> str(info.method), bool(info.error_bound <= 1e-12)
    ('quadrature', True)
    >>> str(m.otf(0.1, info=True)[1].method) in ("series", "quadrature")
    True
    """

    method: np.ndarray
    orders: np.ndarray
    error_bound: np.ndarray
