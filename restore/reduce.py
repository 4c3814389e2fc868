"""Parallel one-pass reductions over big arrays: the median of the noise detail, finiteness
and the peak of ``|H|^2``.

Finiteness is read from the float32 exponent bits (all ones: NaN or inf), which stays
right under ``fastmath`` (where ``isfinite`` may be folded to true) and needs no temporary.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from ..jit import kernel

__all__ = ["all_finite", "median_nonneg"]


_NBINS = 4096


@numba.njit(inline="always")
def _bin(x, scale):  # pragma: no cover - compiled
    """The histogram bin of ``x``: ``int(x * scale)`` clamped to ``[0, _NBINS - 1]`` (monotone
    in ``x``, so the median's rank lies in a known bin; values below 0 share bin 0)."""
    return min(max(int(x * scale), 0), _NBINS - 1)


@kernel()
def _k_hist(v, scale, nchunks):  # pragma: no cover - compiled
    """Counts per bin (:func:`_bin`) of a 1-D ``v``, summed over chunks done in parallel."""
    n = v.size
    hist = np.zeros((nchunks, _NBINS), np.int64)
    step = (n + nchunks - 1) // nchunks
    for c in numba.prange(nchunks):
        for i in range(c * step, min(n, (c + 1) * step)):
            hist[c, _bin(v[i], scale)] += 1
    return hist.sum(axis=0)


@kernel()
def _k_gather(v, scale, b0, b1, nchunks):  # pragma: no cover - compiled
    """The values of ``v`` whose bin (see :func:`_k_hist`) is in ``[b0, b1]`` (in any order)."""
    n = v.size
    out = np.empty(n, v.dtype)
    counts = np.zeros(nchunks, np.int64)
    step = (n + nchunks - 1) // nchunks
    for c in numba.prange(nchunks):
        k = c * step
        for i in range(c * step, min(n, (c + 1) * step)):
            b = _bin(v[i], scale)
            if b0 <= b <= b1:
                out[k] = v[i]
                k += 1
        counts[c] = k - c * step
    sel = np.empty(counts.sum(), v.dtype)
    k = 0
    for c in range(nchunks):
        sel[k : k + counts[c]] = out[c * step : c * step + counts[c]]
        k += counts[c]
    return sel


def median_nonneg(d: np.ndarray) -> float:
    """``np.median(d)`` (exact, float64) of finite values, mostly non-negative (the noise
    detail ``|d|``), in two parallel passes and a selection within the histogram bin of the
    middle rank instead of a partition of the whole array (NaN in, NaN out).

    Parameters
    ----------
    d : ndarray

    Returns
    -------
    float

    Examples
    --------
    >>> import numpy as np
    >>> v = np.abs(np.random.default_rng(0).standard_normal(1 << 17)).astype(np.float32)
    >>> median_nonneg(v) == float(np.median(v.astype(np.float64)))
    True
    """
    v = np.ascontiguousarray(d).ravel()
    n = v.size
    if n == 0:
        return math.nan
    top = float(v.max())
    if n < 1 << 16 or top <= 0.0 or not math.isfinite(top):
        return float(np.median(v.astype(np.float64)))
    scale = _NBINS / top
    chunks = 4 * max(numba.get_num_threads(), 1)
    cum = np.cumsum(_k_hist(v, scale, chunks))
    k0, k1 = (n - 1) // 2, n // 2  # the middle ranks (equal for odd n)
    b0 = int(np.searchsorted(cum, k0, side="right"))
    b1 = int(np.searchsorted(cum, k1, side="right"))
    below = int(cum[b0 - 1]) if b0 else 0
    sel = _k_gather(v, scale, b0, b1, chunks).astype(np.float64)
    sel.partition((k0 - below, k1 - below))
    return float(0.5 * (sel[k0 - below] + sel[k1 - below]))


_EXPONENT = np.uint32(0x7F800000)  # a float32 is inf or NaN when all its exponent bits are set


def _otf_stats_small(v, b):
    """:func:`_otf_stats_bits` in numpy (small calls, :mod:`dynmtf.jit`)."""
    with np.errstate(over="ignore", invalid="ignore"):
        top = (v[:, 0::2] * v[:, 0::2] + v[:, 1::2] * v[:, 1::2]).max(initial=0.0)
    return np.float32(top), bool(((b & _EXPONENT) != _EXPONENT).all())


@kernel(fastmath=True, small=_otf_stats_small)
def _otf_stats_bits(v, b):  # pragma: no cover - compiled
    """``(max |h|^2, all finite)`` of a complex64 ``h`` seen as float32 ``v`` and uint32 ``b``
    (``(m, 2n)``): finiteness from the exponent bits (fastmath-proof), one parallel pass."""
    m, n = v.shape
    tops = np.zeros(m, np.float32)
    bad = np.zeros(m, np.uint32)
    ex = np.uint32(0x7F800000)
    for i in numba.prange(m):
        t = np.float32(0.0)
        e = np.uint32(0)
        for j in range(n // 2):
            re = v[i, 2 * j]
            im = v[i, 2 * j + 1]
            t = max(t, re * re + im * im)
            e = max(e, max(b[i, 2 * j] & ex, b[i, 2 * j + 1] & ex))
        tops[i] = t
        bad[i] = e
    return tops.max(), bad.max() != ex


def _otf_stats(h):
    """``(max |h|^2, all finite)`` in one parallel pass."""
    h = np.ascontiguousarray(h, dtype=np.complex64)
    if h.ndim != 2 or h.size == 0:
        h = h.reshape(1, -1)
    v = h.view(np.float32)
    top, finite = _otf_stats_bits(v, v.view(np.uint32))
    return float(top), bool(finite)


def _all_finite_small(b):
    """:func:`_all_finite_bits` in numpy (small calls)."""
    return bool(((b & _EXPONENT) != _EXPONENT).all())


@kernel(fastmath=True, small=_all_finite_small)
def _all_finite_bits(b):  # pragma: no cover - compiled
    m, n = b.shape
    bad = np.zeros(m, np.uint32)
    ex = np.uint32(0x7F800000)
    for i in numba.prange(m):
        e = np.uint32(0)
        for j in range(n):
            e = max(e, b[i, j] & ex)
        bad[i] = e
    return bad.max() != ex


def all_finite(a: np.ndarray) -> bool:
    """``np.isfinite(a).all()`` for float32 without a temporary (one parallel pass).

    Parameters
    ----------
    a : ndarray

    Returns
    -------
    bool

    Examples
    --------
    >>> import numpy as np
    >>> a = np.ones((3, 3), np.float32); ok = all_finite(a); a[1, 1] = np.inf
    >>> ok, all_finite(a)
    (True, False)
    """
    if a.dtype != np.float32 or a.ndim != 2 or a.size == 0 or a.strides[1] != 4:
        return bool(np.isfinite(a).all())
    return bool(_all_finite_bits(a.view(np.uint32)))
