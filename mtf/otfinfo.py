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
    >>> from dynmtf.mtf import Linear, Motion, Vibration
    >>> h, info = Motion(1.0, Linear(12.0), [Vibration(8.0, 1.0)]).otf(0.1, info=True)
    >>> str(info.method), bool(info.error_bound <= 1e-12)
    ('quadrature', True)
    """

    method: np.ndarray
    orders: np.ndarray
    error_bound: np.ndarray
