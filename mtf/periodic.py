"""The periodic-plus-smooth decomposition of a frame (Moisan 2011).

A frame ``u`` is the sum of a periodic component ``p`` and a smooth one ``s``: ``s`` solves
``Laplacian(s) = v`` (the periodic discrete Laplacian), ``v`` the jumps of ``u`` across its
opposite edges, so that ``p = u - s`` has ``u``'s interior Laplacian and no jump across the
periodic boundary. A periodogram of ``p`` has no cross of leakage along the frequency axes;
a filter applied to ``p`` periodically rings at no border. Only the four edges enter: the
spectrum of ``s`` is built from 1-D FFTs of the boundary rows and columns, in float64.

Used by the motion's estimate (:mod:`dynmtf.mtf.estimate`, the frame's periodogram) and by
the restoration's boundaries (:mod:`dynmtf.restore.boundary`).

References
----------
.. [1] Moisan, L. "Periodic plus smooth image decomposition." J. Math. Imaging Vis. 39
   (2011): 161-179.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["periodic_component", "smooth_at", "smooth_component_spectrum", "smooth_factors"]


def periodic_component(u: np.ndarray) -> np.ndarray:
    """The periodic component ``p = u - s`` of ``u`` (float64).

    Parameters
    ----------
    u : (M, N) float array

    Returns
    -------
    (M, N) float64

    Examples
    --------
    A ramp's jump across its left and right edges is taken out; the result joins up:

    >>> import numpy as np
    >>> ramp = np.add.outer(np.zeros(8), np.arange(8.0))
    >>> p = periodic_component(ramp)
    >>> bool(abs(p[:, -1] - p[:, 0]).max() < abs(ramp[:, -1] - ramp[:, 0]).max() / 4)
    True

    References
    ----------
    .. [1] Moisan, L. "Periodic plus smooth image decomposition." J. Math. Imaging Vis. 39
       (2011): 161-179.
    """
    from scipy import fft as sfft

    u = np.asarray(u, dtype=np.float64)
    return u - sfft.irfft2(_smooth_spectrum(u), s=u.shape)


def _smooth_spectrum(u: np.ndarray) -> np.ndarray:
    """The smooth component's rfft2 spectrum on the whole half grid, complex128."""
    rows, cols = np.arange(u.shape[0])[:, None], np.arange(u.shape[1] // 2 + 1)[None, :]
    return smooth_at(smooth_factors(u), rows, cols)


def smooth_component_spectrum(u: np.ndarray) -> np.ndarray:
    """rfft2 spectrum of the smooth component ``s`` of ``u = p + s`` (Moisan 2011).

    ``s`` solves ``Laplacian(s) = v`` (periodic discrete Laplacian) where ``v``
    holds the jumps of ``u`` across the periodic boundary; ``p = u - s`` has
    the same interior Laplacian as ``u`` and no wrap-around jump. Built from
    1-D FFTs of the boundary rows and columns only.

    Parameters
    ----------
    u : (M, N) float array

    Returns
    -------
    (M, N//2 + 1) complex64, ``S[0, 0] = 0`` (s has zero mean).

    Examples
    --------
    A frame without jumps across its opposite edges has no smooth component; a ramp has:

    >>> import numpy as np
    >>> bool(np.abs(smooth_component_spectrum(np.full((16, 16), 3.0))).max() < 1e-9)
    True
    >>> ramp = np.add.outer(np.zeros(16), np.arange(16.0))
    >>> bool(np.abs(smooth_component_spectrum(ramp)).max() > 1.0)
    True
    """
    return _smooth_spectrum(u).astype(np.complex64)


def smooth_factors(u: np.ndarray):
    """1-D factors of the smooth-component spectrum: ``S[q, r] = (dr[r] aq[q] + dc[q] br[r])
    / (cq[q] + cr[r])`` (``S[0, 0] = 0``); see :func:`smooth_component_spectrum`.

    Parameters
    ----------
    u : (M, N) float array
        Only its four edges are read.

    Returns
    -------
    tuple of six 1-D complex or float arrays
        ``(aq, dr, dc, br, cq, cr)``, of lengths ``M, N//2+1, M, N//2+1, M, N//2+1``:
        the spectrum at any ``(q, r)`` without the whole grid (:func:`smooth_at`).

    Examples
    --------
    >>> import numpy as np
    >>> f = smooth_factors(np.add.outer(np.zeros(8), np.arange(8.0)))
    >>> [a.shape for a in f]
    [(8,), (5,), (8,), (5,), (8,), (5,)]
    """
    from scipy import fft as sfft

    m, n = u.shape
    # only the four edges enter (in float64; never a copy of the whole frame)
    d_row = u[-1, :].astype(np.float64) - u[0, :]  # jump across the top/bottom seam, per column
    d_col = u[:, -1].astype(np.float64) - u[:, 0]  # jump across the left/right seam, per row
    q = np.arange(m)
    r = np.arange(n // 2 + 1)
    dr = sfft.rfft(d_row)
    dc = sfft.fft(d_col)
    aq = 1.0 - np.exp(2j * math.pi * q / m)
    br = 1.0 - np.exp(2j * math.pi * r / n)
    cq = 2.0 * np.cos(2 * math.pi * q / m) - 2.0
    cr = 2.0 * np.cos(2 * math.pi * r / n) - 2.0
    return aq, dr, dc, br, cq, cr


def smooth_at(f, q, r) -> np.ndarray:
    """The smooth-component spectrum at index arrays ``q, r`` from :func:`smooth_factors`.

    Parameters
    ----------
    f : tuple
        From :func:`smooth_factors`.
    q, r : int arrays
        Row and (half-plane) column frequency indices, broadcast together.

    Returns
    -------
    complex128 array, the broadcast shape of ``q`` and ``r``

    Examples
    --------
    >>> import numpy as np
    >>> u = np.add.outer(np.zeros(8), np.arange(8.0))
    >>> full = smooth_component_spectrum(u)
    >>> bool(np.allclose(smooth_at(smooth_factors(u), 0, 1), full[0, 1], rtol=1e-6))
    True
    """
    aq, dr, dc, br, cq, cr = f
    den = cq[q] + cr[r]
    dc0 = den == 0
    s = (dr[r] * aq[q] + dc[q] * br[r]) / np.where(dc0, 1.0, den)
    return np.where(dc0, 0.0, s)
