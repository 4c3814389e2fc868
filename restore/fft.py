"""FFTs of the solvers: scipy.fft on all cores, split into 1-D passes that reuse buffers.

The 2-D real transforms are done as a real transform of the rows and a complex transform
of the columns in place, so that the inverse consumes the spectrum without a temporary copy
(the peak memory of a big frame); ``benchmarks/bench_kernels.py`` times them against
scipy's 2-D calls. A blur along the rows only is applied with 1-D transforms of the rows
(:func:`row_otf`, :func:`conv_rows`).
"""

from __future__ import annotations

import contextlib
import os
import threading
import time

import numba
import numpy as np
from scipy import fft as sfft

from ..jit import kernel

__all__ = [
    "WORKERS",
    "conv_rows",
    "cores",
    "fast_len",
    "fft_seconds",
    "irfft2",
    "irfft2_box",
    "rfft2",
    "row_otf",
    "scratch",
    "spatial_rows",
    "thread_budget",
    "workers",
]


WORKERS = -1  # scipy.fft workers: all cores, unless a thread_budget says otherwise

_BUDGET = threading.local()
_CLOCK = threading.local()


def fft_seconds() -> float:
    """Seconds this thread has spent in the solvers' transforms (:func:`rfft2`,
    :func:`irfft2`, :func:`conv_rows`) since it started: the "transforms" part of a
    tiled run's time split (read it before and after a piece of work).

    Returns
    -------
    float

    Examples
    --------
    >>> import numpy as np
    >>> t = fft_seconds(); _ = rfft2(np.ones((64, 64), np.float32))
    >>> fft_seconds() > t
    True
    """
    return getattr(_CLOCK, "seconds", 0.0)


@contextlib.contextmanager
def _clocked():
    t0 = time.perf_counter()
    try:
        yield
    finally:
        _CLOCK.seconds = fft_seconds() + (time.perf_counter() - t0)


def workers() -> int:
    """The ``scipy.fft`` workers of this thread's transforms: :data:`WORKERS` (all cores) or
    the budget of the enclosing :func:`thread_budget`.

    Returns
    -------
    int

    Examples
    --------
    >>> with thread_budget(1):
    ...     workers()
    1
    """
    return getattr(_BUDGET, "workers", WORKERS)


def cores() -> int:
    """The cores this thread may use: its :func:`thread_budget`, else all of the machine's.

    Returns
    -------
    int

    Examples
    --------
    >>> with thread_budget(1):
    ...     cores()
    1
    """
    n = getattr(_BUDGET, "workers", None)
    return int(n) if n is not None else max(1, os.cpu_count() or 1)


@contextlib.contextmanager
def thread_budget(n: int | None):
    """Within the block, this thread's FFTs use ``n`` workers and its numba kernels ``n``
    threads (numba's thread count is per calling thread). ``None``: no change.

    Parallel jobs share the cores this way: ``k`` jobs on ``c`` cores get ``c // k`` each,
    never ``c`` each (the oversubscription that made two jobs slower than one).

    Parameters
    ----------
    n : int or None

    Examples
    --------
    >>> import numba
    >>> with thread_budget(1):
    ...     numba.get_num_threads(), workers()
    (1, 1)
    """
    if n is None:
        yield
        return
    n = max(1, int(n))
    before = (getattr(_BUDGET, "workers", None), numba.get_num_threads())
    _BUDGET.workers = n
    numba.set_num_threads(min(n, numba.config.NUMBA_NUM_THREADS))
    try:
        yield
    finally:
        if before[0] is None:
            del _BUDGET.workers
        else:
            _BUDGET.workers = before[0]
        numba.set_num_threads(before[1])


def rfft2(x: np.ndarray) -> np.ndarray:
    """``scipy.fft.rfft2(x)`` on all cores, as a real transform of the rows then an in-place
    complex transform of the columns (see the module doc).

    Parameters
    ----------
    x : ndarray, (H, W), real

    Returns
    -------
    ndarray, complex, (H, W // 2 + 1)

    Examples
    --------
    >>> import numpy as np
    >>> x = np.random.default_rng(0).random((8, 6)).astype(np.float32)
    >>> bool(np.allclose(rfft2(x), np.fft.rfft2(x), atol=1e-5))
    True
    """
    with _clocked():
        if x.ndim != 2 or min(x.shape) < 2:
            return sfft.rfft2(x, workers=workers())
        return sfft.fft(
            sfft.rfft(x, axis=1, workers=workers()), axis=0, workers=workers(), overwrite_x=True
        )


def irfft2(spec: np.ndarray, s: tuple[int, int]) -> np.ndarray:
    """``scipy.fft.irfft2(spec, s)`` that consumes ``spec`` (overwritten): the column transform
    in place, then the real inverse transform of the rows (no temporary copy of the
    spectrum; see the module doc).

    Parameters
    ----------
    spec : ndarray, complex, (H, W // 2 + 1)
        Overwritten.
    s : (int, int)
        The real shape ``(H, W)``.

    Returns
    -------
    ndarray, real, ``s``

    Examples
    --------
    >>> import numpy as np
    >>> x = np.random.default_rng(0).random((8, 6))
    >>> bool(np.allclose(irfft2(np.fft.rfft2(x), (8, 6)), x))
    True
    """
    with _clocked():
        if spec.ndim != 2 or spec.shape[0] != s[0] or min(spec.shape) < 2:
            return sfft.irfft2(spec, s=s, workers=workers(), overwrite_x=True)
        t = sfft.ifft(spec, axis=0, workers=workers(), overwrite_x=True)
        return sfft.irfft(t, n=s[1], axis=1, workers=workers(), overwrite_x=True)


#: Rows of a block of :func:`spatial_rows`: about this many bytes of the spectrum, so that
#: a block's inverse, its map and its forward transform stay in the cache.
_ROW_BLOCK_BYTES = 1 << 21


def spatial_rows(
    spec: np.ndarray, s: tuple[int, int], visit, rows=None, *, proceed=None
) -> np.ndarray | None:
    """``rfft2(g(irfft2(spec, s)))`` for a map ``g`` that changes each row of the real image by
    itself (a mask, a data misfit), in place on ``spec``, without the image in memory.

    The column transform is inverted in place; then, one block of rows at a time, the rows'
    real inverse, ``visit`` and their real forward transform run on data that stay in the
    cache; then the columns are transformed back. Two transforms of a frame and no frame-sized
    temporary, where :func:`irfft2`, a pass of ``g`` and :func:`rfft2` write and read the image
    three times (1.1-1.6x faster at 2048^2 and 4096^2, ``benchmarks/bench_kernels.py``).

    Parameters
    ----------
    spec : ndarray, complex, (H, W // 2 + 1)
        Overwritten (the result may be this buffer).
    s : (int, int)
        The real shape ``(H, W)``.
    visit : callable ``visit(y, i0, i1)``
        Applies ``g`` in place to ``y``, float ``(i1 - i0, W)``, the image's rows
        ``i0 .. i1 - 1``.
    rows : (int, int), optional
        ``(r0, r1)``: ``g`` makes the rows outside ``r0 .. r1 - 1`` zero; they are set so
        without transforms or a visit. Default: all rows are visited.
    proceed : callable ``proceed() -> bool``, optional
        Asked once every row has been visited, for a caller that decides from what
        ``visit`` saw whether it needs the result: False skips the forward transforms and
        returns None (``spec`` is then garbage). The visited rows wait in ``spec``'s own
        memory meanwhile (a real row fits in its half spectrum), so the forward transforms
        read them from memory rather than the cache.

    Returns
    -------
    ndarray, complex, (H, W // 2 + 1), or None (``proceed`` said False)

    Examples
    --------
    >>> import numpy as np
    >>> x = np.random.default_rng(0).random((6, 8)).astype(np.float32)
    >>> def halve(y, i0, i1):
    ...     y *= 0.5
    >>> bool(np.allclose(spatial_rows(np.fft.rfft2(x), x.shape, halve), np.fft.rfft2(x / 2)))
    True
    >>> spatial_rows(np.fft.rfft2(x), x.shape, halve, proceed=lambda: False) is None
    True
    """
    r0, r1 = (0, s[0]) if rows is None else (max(0, rows[0]), min(s[0], rows[1]))
    if spec.ndim != 2 or spec.shape[0] != s[0] or min(spec.shape) < 2:
        y = irfft2(spec, s)
        y[:r0] = 0
        y[r1:] = 0
        if r0 < r1:
            visit(y[r0:r1], r0, r1)
        if proceed is not None and not proceed():
            return None
        return rfft2(y)
    with _clocked():
        w = workers()
        t = sfft.ifft(spec, axis=0, workers=w, overwrite_x=True)
        t[:r0] = 0
        t[r1:] = 0
        step = max(8, _ROW_BLOCK_BYTES // (t.shape[1] * t.itemsize))
        if proceed is None:
            for i0 in range(r0, r1, step):
                i1 = min(i0 + step, r1)
                y = sfft.irfft(t[i0:i1], n=s[1], axis=1, workers=w)
                visit(y, i0, i1)
                t[i0:i1] = sfft.rfft(y, axis=1, workers=w)
        else:
            real = t.view(t.real.dtype)  # (H, 2 (W // 2 + 1)): a real row in each half row
            for i0 in range(r0, r1, step):
                i1 = min(i0 + step, r1)
                y = sfft.irfft(t[i0:i1], n=s[1], axis=1, workers=w)
                visit(y, i0, i1)
                real[i0:i1, : s[1]] = y
            if not proceed():
                return None
            for i0 in range(r0, r1, step):
                i1 = min(i0 + step, r1)
                t[i0:i1] = sfft.rfft(real[i0:i1, : s[1]], axis=1, workers=w)
        return sfft.fft(t, axis=0, workers=w, overwrite_x=True)


def irfft2_box(spec: np.ndarray, s: tuple[int, int], box: tuple[int, int, int, int]) -> np.ndarray:
    """``irfft2(spec, s)[r0:r1, c0:c1]`` as a compact array of its own, ``spec`` consumed: the
    column transform in place, then the real inverse of the box's rows only, one block at a
    time (no image of the whole domain, no copy of the crop).

    Parameters
    ----------
    spec : ndarray, complex, (H, W // 2 + 1)
        Overwritten.
    s : (int, int)
        The real shape ``(H, W)``.
    box : (int, int, int, int)
        ``(r0, r1, c0, c1)``.

    Returns
    -------
    ndarray, real, ``(r1 - r0, c1 - c0)``

    Examples
    --------
    >>> import numpy as np
    >>> x = np.random.default_rng(0).random((6, 8))
    >>> bool(np.allclose(irfft2_box(np.fft.rfft2(x), x.shape, (1, 4, 2, 7)), x[1:4, 2:7]))
    True
    """
    r0, r1, c0, c1 = box
    if spec.ndim != 2 or spec.shape[0] != s[0] or min(spec.shape) < 2:
        return np.ascontiguousarray(irfft2(spec, s)[r0:r1, c0:c1])
    with _clocked():
        w = workers()
        t = sfft.ifft(spec, axis=0, workers=w, overwrite_x=True)
        out = np.empty((r1 - r0, c1 - c0), t.real.dtype)
        step = max(8, _ROW_BLOCK_BYTES // (t.shape[1] * t.itemsize))
        for i0 in range(r0, r1, step):
            i1 = min(i0 + step, r1)
            out[i0 - r0 : i1 - r0] = sfft.irfft(t[i0:i1], n=s[1], axis=1, workers=w)[:, c0:c1]
        return out


def fast_len(n: int) -> int:
    """The smallest length ``>= n`` that scipy's real FFT does fast (5-smooth).

    Parameters
    ----------
    n : int

    Returns
    -------
    int

    Examples
    --------
    >>> fast_len(97)
    100
    """
    return int(sfft.next_fast_len(int(n), real=True))


def _rows_equal_small(b):
    """:func:`_rows_equal_bits` in numpy (small calls, :mod:`dynmtf.jit`)."""
    return bool((b[1:] == b[0]).all())


@kernel(small=_rows_equal_small)
def _rows_equal_bits(b):  # pragma: no cover - compiled
    m, n = b.shape
    differ = np.zeros(m, np.bool_)
    for i in numba.prange(1, m):
        for j in range(n):
            if b[i, j] != b[0, j]:
                differ[i] = True
                break
    return not differ.any()


def row_otf(h: np.ndarray) -> np.ndarray | None:
    """The one row of an rfft2-grid OTF that does not depend on the vertical frequency.

    Motion along the rows only (drift and vibrations at angle 0, no jitter or optics
    across) has ``H(fy, fx) = H(fx)``: every row of the grid is the same, bit for bit
    (``mtf`` builds it so). A convolution with it is then a 1-D convolution of each
    row, half the transforms of the 2-D one. Returns that row (complex64 ``(Wp//2+1,)``)
    or ``None`` when the rows differ (compared exactly, bits, one parallel pass).

    Parameters
    ----------
    h : ndarray of complex64, (Hp, Wp // 2 + 1)

    Returns
    -------
    ndarray of complex64 or None

    Examples
    --------
    >>> import numpy as np
    >>> h = np.tile(np.arange(5, dtype=np.complex64), (4, 1))
    >>> row_otf(h).tolist() == h[0].tolist(), row_otf(h + np.eye(4, 5, dtype=np.complex64))
    (True, None)
    """
    if h.ndim != 2 or h.shape[0] < 2 or h.dtype != np.complex64 or not h.flags.c_contiguous:
        return None
    if not _rows_equal_bits(h.view(np.uint64)):
        return None
    row = h[0].copy()
    row.flags.writeable = False
    return row


def _cmul_row_small(y, h, conj):
    """:func:`_k_cmul_row` in numpy (small calls)."""
    y *= np.conj(h) if conj else h


@kernel(fastmath=True, small=_cmul_row_small)
def _k_cmul_row(y, h, conj):  # pragma: no cover - compiled
    """``y *= h[None, :]`` (or ``conj(h)``) in place."""
    m, n = y.shape
    for i in numba.prange(m):
        for j in range(n):
            y[i, j] *= np.conj(h[j]) if conj else h[j]


def conv_rows(x: np.ndarray, h_row: np.ndarray, conj: bool = False) -> np.ndarray:
    """Periodic convolution of every row of ``x`` (float32 ``(Hp, Wp)``) with the kernel whose
    rfft is ``h_row`` (its adjoint with ``conj``): one real transform pair along the rows.

    Parameters
    ----------
    x : ndarray of float32, (Hp, Wp)
    h_row : ndarray of complex64, (Wp // 2 + 1,)
    conj : bool
        The adjoint (correlation) instead.

    Returns
    -------
    ndarray of float32, (Hp, Wp)

    Examples
    --------
    >>> import numpy as np
    >>> x = np.zeros((2, 8), np.float32); x[:, 0] = 1
    >>> shift = np.fft.rfft(np.eye(1, 8, 1)[0]).astype(np.complex64)  # a one-pixel shift
    >>> np.round(conv_rows(x, shift), 6)[0].tolist()
    [0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    """
    with _clocked():
        spec = sfft.rfft(x, axis=1, workers=workers())
        _k_cmul_row(spec, h_row, conj)
        return sfft.irfft(spec, n=x.shape[1], axis=1, workers=workers(), overwrite_x=True)


_SCRATCH = threading.local()


def scratch(shape: tuple[int, int], dtype=np.float32) -> np.ndarray:
    """A per-thread working buffer of ``shape`` (reused from call to call: no fresh pages
    to fault in). Its contents are undefined; it must not escape the caller.

    Parameters
    ----------
    shape : (int, int)
    dtype : numpy dtype

    Returns
    -------
    ndarray (uninitialised)

    Examples
    --------
    >>> scratch((4, 4)) is scratch((4, 4))
    True
    """
    buf = getattr(_SCRATCH, "buf", None)
    if buf is None or buf.shape != tuple(shape) or buf.dtype != dtype:
        buf = np.empty(shape, dtype)
        _SCRATCH.buf = buf
    return buf
