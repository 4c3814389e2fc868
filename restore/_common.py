"""Shared helpers of :mod:`dynmtf.restore`: input validation, masks, working domain, OTFs.

Conventions
-----------
* A frame is ``(H, W)`` or ``(H, W, C)`` (channels last), rows = y, columns = x.
* The blur is ``g = f * psf`` (convolution) so ``G = F . H`` with ``H`` the
  model's OTF on the ``scipy.fft.rfft2`` grid of the *working domain*: the frame
  extended (bottom/right, wrapping round to top/left) by at least the PSF
  extent and rounded up to fast FFT lengths. The frame sits at ``[0:H, 0:W]``
  of the working domain only conceptually; the padding helpers place it at an
  offset ``(top, left)`` and crop it back.
"""

from __future__ import annotations

import math
import os
import threading
import weakref
from typing import NamedTuple

import numba
import numpy as np
from scipy import fft as sfft

__all__ = [
    "Frame",
    "Transfer",
    "as_frame",
    "model_transfer",
    "working_shape",
]

WORKERS = -1  # scipy.fft workers: all cores
_MARGIN = 4  # pixels added on each side to the PSF's half span (see pad_for)


class Frame(NamedTuple):
    """A validated frame: ``data`` float32 ``(C, H, W)``, ``valid`` bool ``(C, H, W)``.

    ``data`` may be a view of the caller's float32 array: never write to it.
    """

    data: np.ndarray
    valid: np.ndarray
    channels_last: bool  # the input was (H, W, C)
    dtype: np.dtype


def as_frame(image, *, saturation: float | None = None, name: str = "image") -> Frame:
    """Validate ``image`` and split it into float32 data and a mask of valid pixels.

    Parameters
    ----------
    image : array_like, (H, W) or (H, W, C), any integer, bool or float dtype
        Non-finite pixels (NaN, inf) are missing data.
    saturation : float or None
        Pixels ``>= saturation`` are missing data (clipped by the detector).
        ``None``: the dtype's maximum for integer inputs, no limit for floats.

    Raises
    ------
    ValueError
        Empty array, wrong number of dimensions, a non-numeric dtype, or a
        frame with no valid pixel at all.
    """
    arr = np.asarray(image)
    if arr.dtype == object or not (np.issubdtype(arr.dtype, np.number) or arr.dtype == np.bool_):
        raise ValueError(f"{name} must be a numeric array, got dtype {arr.dtype}")
    if np.issubdtype(arr.dtype, np.complexfloating):
        raise ValueError(f"{name} must be real, got dtype {arr.dtype}")
    if arr.ndim not in (2, 3):
        raise ValueError(f"{name} must be (H, W) or (H, W, C), got shape {arr.shape}")
    if arr.size == 0:
        raise ValueError(f"{name} is empty (shape {arr.shape})")
    channels_last = arr.ndim == 3
    if saturation is None and np.issubdtype(arr.dtype, np.integer):
        saturation = float(np.iinfo(arr.dtype).max)
    if saturation is not None:
        saturation = float(saturation)
        if math.isnan(saturation):
            raise ValueError(f"saturation must be a number or None, got {saturation!r}")
    # float32 input is used as is (never written to): no copy of a big frame
    with np.errstate(over="ignore"):  # beyond float32's range: inf, i.e. missing
        data = arr if arr.dtype == np.float32 else arr.astype(np.float32)
    if channels_last:
        data = np.moveaxis(data, -1, 0)
    else:
        data = data[None]
    data = np.ascontiguousarray(data)
    valid = np.empty(data.shape, dtype=bool)
    flat = data.reshape(-1, data.shape[-1])
    with np.errstate(over="ignore"):
        sat = np.float32(math.inf if saturation is None else saturation)
    n_bad = _k_valid(flat, flat.view(np.uint32), sat, valid.reshape(flat.shape))
    if n_bad:
        if n_bad == valid.size:
            raise ValueError(f"{name} has no valid pixel (all NaN, inf or saturated)")
        if np.shares_memory(data, arr):
            data = data.copy()
        data[~valid] = 0.0
    return Frame(data, valid, channels_last, arr.dtype)


@numba.njit(parallel=True, cache=True)
def _k_valid(v, b, sat, out):  # pragma: no cover - compiled
    """``out <- isfinite(v) & !(v >= sat)`` (finiteness from the exponent bits, so ``sat``
    may be inf); returns the number of invalid pixels. One parallel pass over a float32
    ``v`` (``b`` its bits)."""
    m, n = v.shape
    ex = np.uint32(0x7F800000)
    bad = np.zeros(m, np.int64)
    for i in numba.prange(m):
        c = 0
        for j in range(n):
            ok = (b[i, j] & ex) != ex
            if ok and v[i, j] >= sat:
                ok = False
            out[i, j] = ok
            c += not ok
        bad[i] = c
    return bad.sum()


_NBINS = 4096


@numba.njit(inline="always")
def _bin(x, scale):  # pragma: no cover - compiled
    """The histogram bin of ``x``: ``int(x * scale)`` clamped to ``[0, _NBINS - 1]`` (monotone
    in ``x``, so the median's rank lies in a known bin; values below 0 share bin 0)."""
    return min(max(int(x * scale), 0), _NBINS - 1)


@numba.njit(parallel=True, cache=True)
def _k_hist(v, scale, nchunks):  # pragma: no cover - compiled
    """Counts per bin (:func:`_bin`) of a 1-D ``v``, summed over chunks done in parallel."""
    n = v.size
    hist = np.zeros((nchunks, _NBINS), np.int64)
    step = (n + nchunks - 1) // nchunks
    for c in numba.prange(nchunks):
        for i in range(c * step, min(n, (c + 1) * step)):
            hist[c, _bin(v[i], scale)] += 1
    return hist.sum(axis=0)


@numba.njit(parallel=True, cache=True)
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
    middle rank instead of a partition of the whole array (NaN in, NaN out)."""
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
    return 0.5 * (sel[k0 - below] + sel[k1 - below])


def rfft2(x: np.ndarray) -> np.ndarray:
    """``scipy.fft.rfft2(x)`` on all cores, as a real transform of the rows then an in-place
    complex transform of the columns (measured faster than the 2-D call at 4096^2)."""
    if x.ndim != 2 or min(x.shape) < 2:
        return sfft.rfft2(x, workers=WORKERS)
    return sfft.fft(
        sfft.rfft(x, axis=1, workers=WORKERS), axis=0, workers=WORKERS, overwrite_x=True
    )


def irfft2(spec: np.ndarray, s: tuple[int, int]) -> np.ndarray:
    """``scipy.fft.irfft2(spec, s)`` that consumes ``spec`` (overwritten): the column transform
    in place, then the real inverse transform of the rows (no temporary copy of the spectrum,
    measured ~2x faster than the 2-D call at 4096^2)."""
    if spec.ndim != 2 or spec.shape[0] != s[0] or min(spec.shape) < 2:
        return sfft.irfft2(spec, s=s, workers=WORKERS, overwrite_x=True)
    t = sfft.ifft(spec, axis=0, workers=WORKERS, overwrite_x=True)
    return sfft.irfft(t, n=s[1], axis=1, workers=WORKERS, overwrite_x=True)


@numba.njit(parallel=True, cache=True)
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
    """
    if h.ndim != 2 or h.shape[0] < 2 or h.dtype != np.complex64 or not h.flags.c_contiguous:
        return None
    if not _rows_equal_bits(h.view(np.uint64)):
        return None
    row = h[0].copy()
    row.flags.writeable = False
    return row


@numba.njit(parallel=True, fastmath=True, cache=True)
def _k_cmul_row(y, h, conj):  # pragma: no cover - compiled
    """``y *= h[None, :]`` (or ``conj(h)``) in place."""
    m, n = y.shape
    for i in numba.prange(m):
        for j in range(n):
            y[i, j] *= np.conj(h[j]) if conj else h[j]


def conv_rows(x: np.ndarray, h_row: np.ndarray, conj: bool = False) -> np.ndarray:
    """Periodic convolution of every row of ``x`` (float32 ``(Hp, Wp)``) with the kernel whose
    rfft is ``h_row`` (its adjoint with ``conj``): one real transform pair along the rows."""
    spec = sfft.rfft(x, axis=1, workers=WORKERS)
    _k_cmul_row(spec, h_row, conj)
    return sfft.irfft(spec, n=x.shape[1], axis=1, workers=WORKERS, overwrite_x=True)


def fast_len(n: int) -> int:
    return int(sfft.next_fast_len(int(n), real=True))


def psf_span(model) -> tuple[float, float]:
    """Rows and columns ``(sy, sx)`` in pixels spanned by the PSF together with displacement 0.

    The path's extent (``model.extent()``) joined with 0, plus 4 sigma of Gaussian jitter
    on each side; ``(0, 0)`` for a model without an extent (an explicit OTF).
    """
    try:
        x0, x1, y0, y1 = model.extent()
    except (AttributeError, TypeError):
        return 0.0, 0.0
    jitter = getattr(model, "jitter", None)
    jp = 4.0 * jitter.sigma if jitter is not None else 0.0
    sy = max(y1, 0.0) - min(y0, 0.0)
    sx = max(x1, 0.0) - min(x0, 0.0)
    return (sy + 2 * jp if sy or jp else 0.0), (sx + 2 * jp if sx or jp else 0.0)


def working_shape(shape: tuple[int, int], pad: tuple[int, int]) -> tuple[int, int]:
    """Smallest fast FFT shape ``>= shape + 2 * pad`` (per axis); the width is even.

    The rows are a complex transform of the rfft2 (fast lengths with factors up to 11),
    the columns the real one (5-smooth). An even width makes an rfft2 half grid
    ``(Hp, Wp//2+1)`` unambiguous (``Wp = 2 n - 2``), so a precomputed OTF
    (:func:`otf_for`) maps back to its domain.
    """
    wp = fast_len(shape[1] + 2 * pad[1])
    while wp % 2:
        wp = fast_len(wp + 1)
    return int(sfft.next_fast_len(int(shape[0] + 2 * pad[0]), real=False)), wp


class Transfer(NamedTuple):
    """Transfer function on an rfft2 grid: ``mean`` (complex64) and ``power`` (float32 or None).

    ``power`` is ``E|H|^2`` for a vibration of unknown phase (then ``mean = E[H]``) and
    ``None`` for a known motion, where it is ``|mean|^2`` (computed where needed, never
    stored). Both ``(Hp, Wp//2+1)``; ``shape = (Hp, Wp)``.
    """

    mean: np.ndarray
    power: np.ndarray | None
    shape: tuple[int, int]


@numba.njit(parallel=True, fastmath=True, cache=True)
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


@numba.njit(parallel=True, fastmath=True, cache=True)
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
    """``np.isfinite(a).all()`` for float32 without a temporary (one parallel pass)."""
    if a.dtype != np.float32 or a.ndim != 2 or a.size == 0 or a.strides[1] != 4:
        return bool(np.isfinite(a).all())
    return bool(_all_finite_bits(a.view(np.uint32)))


def power_of(tr: Transfer) -> np.ndarray:
    """``P`` on the whole grid (float32): ``tr.power`` or ``|tr.mean|^2``."""
    if tr.power is not None:
        return tr.power
    h = tr.mean
    return h.real * h.real + h.imag * h.imag


# OTFs made (and checked) by otf_for: read-only arrays, recognised by identity, not re-checked;
# each with the quantities derived from it so far (see derived)
_CHECKED: dict[int, tuple[weakref.ref, dict]] = {}


def _mark_checked(arr: np.ndarray, work: tuple[int, int]) -> np.ndarray:
    arr.flags.writeable = False
    key = id(arr)
    entry = {"work_shape": tuple(work)}
    _CHECKED[key] = (weakref.ref(arr, lambda _r, key=key: _CHECKED.pop(key, None)), entry)
    return arr


def _checked_entry(arr) -> dict | None:
    entry = _CHECKED.get(id(arr))
    if entry is None or entry[0]() is not arr or arr.flags.writeable:
        return None
    return entry[1]


def _is_checked(arr: np.ndarray) -> bool:
    return _checked_entry(arr) is not None


def derived(arr: np.ndarray, name: str, fn):
    """``fn(arr)``, computed once per OTF made by :func:`otf_for` (read-only, so the value
    cannot go stale) and every time for any other array."""
    cache = _checked_entry(arr)
    if cache is None:
        return fn(arr)
    if name not in cache:
        cache[name] = fn(arr)
    return cache[name]


_SCRATCH = threading.local()


def scratch(shape: tuple[int, int], dtype=np.float32) -> np.ndarray:
    """A per-thread working buffer of ``shape`` (reused from call to call: no fresh pages
    to fault in). Its contents are undefined; it must not escape the caller."""
    buf = getattr(_SCRATCH, "buf", None)
    if buf is None or buf.shape != tuple(shape) or buf.dtype != dtype:
        buf = np.empty(shape, dtype)
        _SCRATCH.buf = buf
    return buf


def _check_otf_values(arr: np.ndarray, name: str) -> None:
    if isinstance(arr, np.ndarray) and _is_checked(arr):
        return
    arr = np.asarray(arr)
    if not np.iscomplexobj(arr):
        arr = arr.astype(np.complex64)
    top, finite = _otf_stats(arr)
    if not finite:
        raise ValueError(f"{name}: the model's OTF has non-finite values")
    if top > (1.0 + 1e-3) ** 2:
        raise ValueError(
            f"{name}: |OTF| must be <= 1 (a normalised blur), got max {math.sqrt(top):.4g}"
        )


KERNELS = ("band-limited", "pixel")


def model_transfer(
    model,
    work: tuple[int, int],
    *,
    unknown_phase: bool = False,
    tol: float = 1e-6,
    kernel: str = "band-limited",
) -> Transfer:
    """Transfer function of ``model`` on the rfft2 grid of the working shape ``work``
    (complex64 / float32).

    ``kernel="band-limited"`` (Wiener): the model's exact OTF, ``model.otf_grid``;
    ``unknown_phase=True`` then uses ``model.expected_otf`` and
    ``model.otf_second_moment`` (vibrations of unknown phase: the Wiener filter for the
    phase-averaged blur). ``kernel="pixel"`` (Richardson–Lucy): the DFT of the model's
    non-negative pixel kernel (:func:`dynmtf.mtf.kernel.pixel_kernel`, phase-averaged with
    ``unknown_phase``), so that ``H x >= 0`` for every ``x >= 0``.
    """
    hp, wp = work
    check_choice("kernel", kernel, KERNELS)
    if kernel == "pixel":
        return pixel_transfer(model, work, unknown_phase=unknown_phase)
    if unknown_phase:
        if not (hasattr(model, "expected_otf") and hasattr(model, "otf_second_moment")):
            raise ValueError(
                f"unknown_phase=True needs a model with expected_otf and otf_second_moment, "
                f"got {type(model).__name__}"
            )
        fy = sfft.fftfreq(hp)[:, None]
        fx = sfft.rfftfreq(wp)[None, :]
        fxb, fyb = np.broadcast_arrays(fx, fy)
        mean = np.asarray(model.expected_otf(fxb, fyb), dtype=complex)
        power = np.asarray(model.otf_second_moment(fxb, fyb, tol=tol), dtype=float)
        _check_otf_values(mean, "model")
        if not np.all(np.isfinite(power)):
            raise ValueError("model: E|H|^2 has non-finite values")
        power = np.maximum(power, np.abs(mean) ** 2)
        mean = hermitian(mean.astype(np.complex64), wp)
        return Transfer(mean, hermitian(power.astype(np.float32), wp), (hp, wp))
    mean = np.asarray(model.otf_grid((hp, wp), tol=tol))
    if mean.shape != (hp, wp // 2 + 1):
        raise ValueError(
            f"model.otf_grid({(hp, wp)}) returned shape {mean.shape}, expected {(hp, wp // 2 + 1)}"
        )
    mean = hermitian(mean.astype(np.complex64), wp)
    _check_otf_values(mean, "model")
    return Transfer(mean, None, (hp, wp))


def hermitian(h: np.ndarray, wp: int) -> np.ndarray:
    """``h`` (an rfft2 half grid of width ``wp``) made the DFT of a real kernel, in place.

    Samples of an OTF at the DFT frequencies are not quite that: in the column ``fx = 0``
    and, for an even ``wp``, the Nyquist column ``fx = 1/2`` (which stands for both
    ``+1/2`` and ``-1/2``), a real kernel's DFT satisfies ``H[-q] = conj(H[q])``, but a
    sub-pixel displacement's phase does not. Used as they are, the blur and its adjoint
    (``conj(H)``) would not be the transposes of one real operator, and the masked solver
    would converge to a different solution (2 % of the range on a 20 x 22 frame, tested).
    Each of those columns is replaced by its Hermitian part, ``(H[q] + conj(H[-q])) / 2``:
    exactly what ``irfft2`` keeps of it.
    """
    cols = [0] + ([wp // 2] if wp % 2 == 0 and h.shape[1] > 1 else [])
    for c in cols:
        col = h[:, c]
        flip = np.conj(np.roll(col[::-1], 1))  # conj(H[-q])
        h[:, c] = 0.5 * (col + flip)
    return h


def pixel_transfer(model, work: tuple[int, int], *, unknown_phase: bool = False) -> Transfer:
    """The DFT, on the rfft2 grid of ``work``, of the model's pixel kernel wrapped round the
    periodic working domain (:func:`dynmtf.mtf.kernel.wrapped`): non-negative in space by
    construction. A kernel along the rows only gives bit-identical rows (the row fast path
    of :func:`row_otf`)."""
    from ..mtf.kernel import pixel_kernel, wrapped

    try:
        k = pixel_kernel(model, unknown_phase=unknown_phase)
    except AttributeError:
        raise ValueError(
            f"model must be an mtf.Motion, mtf.Trajectory or mtf.System (a path to integrate "
            f"over the pixel), got {type(model).__name__}"
        ) from None
    hp, wp = work
    if k.weights.shape[0] == 1 and k.origin[0] == 0:
        row = sfft.rfft(wrapped(k, (1, wp))[0]).astype(np.complex64)
        mean = np.empty((hp, wp // 2 + 1), np.complex64)
        mean[:] = row
    else:
        mean = rfft2(wrapped(k, work).astype(np.float32)).astype(np.complex64, copy=False)
    return Transfer(mean, None, (hp, wp))


def check_nonnegative_kernel(tr: Transfer, name: str = "otf") -> None:
    """Raise unless the kernel of ``tr.mean`` is non-negative (to float32 rounding): the
    condition of Richardson–Lucy's multiplicative update. One inverse transform, done once
    for an OTF made by :func:`otf_for`."""

    def neg(h):
        k = irfft2(np.array(h, dtype=np.complex64), tr.shape)
        return float(k.min()), float(k.max()), float(np.minimum(k, 0).sum())

    lo, hi, mass = derived(tr.mean, ("kernel_range", tr.shape), neg)
    if lo < -1e-4 * max(hi, 1e-30):
        raise ValueError(
            f"{name}: the kernel of this OTF has negative weights (min {lo:.3g} against a "
            f"peak of {hi:.3g}, negative mass {mass:.3g}); Richardson-Lucy needs a "
            "non-negative blur. Pass the model itself, or otf_for(model, shape, method='rl') "
            "(the non-negative pixel kernel)"
        )


def _is_full_grid(h: np.ndarray) -> bool:
    """Whether ``h`` is a full fft2 grid of a real kernel (``H[-q, -r] = conj H[q, r]``);
    an rfft2 half grid is not, except by accident."""
    flip = np.roll(np.roll(h[::-1, ::-1], 1, axis=0), 1, axis=1)
    return bool(np.max(np.abs(h - np.conj(flip))) <= 1e-5 * max(float(np.max(np.abs(h))), 1e-30))


def array_transfer(otf, frame_shape: tuple[int, int]) -> Transfer:
    """An explicit OTF array (or a pair ``(E[H], E|H|^2)``) as a :class:`Transfer`.

    Accepted layouts: the full ``fft2`` grid ``(Hp, Wp)`` or the ``rfft2`` half
    grid ``(Hp, Wp//2+1)`` of a working domain with ``Hp >= H``, ``Wp >= W``.
    An array of ``n >= W`` columns is read as a full grid when it has a full grid's
    Hermitian symmetry. For the half grid ``Wp`` is ambiguous (``2n-2`` or ``2n-1``): the
    recorded domain for an array made by :func:`otf_for`, else ``W`` itself when it fits,
    else ``2n-2``. The extension ``(Hp - H, Wp - W)`` is the room
    for the boundary treatment (none: periodic). A complex64 C-contiguous half
    grid made by :func:`otf_for` is used as is, without a copy; any other array is
    copied and made the DFT of a real kernel (:func:`hermitian`).
    """
    if isinstance(otf, tuple):
        if len(otf) != 2:
            raise ValueError("an OTF pair must be (E[H], E|H|^2)")
        mean = np.asarray(otf[0])
        power = np.asarray(otf[1])
    else:
        mean = np.asarray(otf)
        power = None
    if mean.ndim != 2 or mean.size == 0:
        raise ValueError(f"an explicit OTF must be a 2-D array, got shape {mean.shape}")
    if not np.issubdtype(mean.dtype, np.number):
        raise ValueError(f"an explicit OTF must be numeric, got dtype {mean.dtype}")
    h, w = frame_shape
    hp, n = mean.shape
    if hp < h:
        raise ValueError(f"OTF has {hp} rows, fewer than the frame's {h}")
    known = _checked_entry(mean)
    if known is not None:  # made by otf_for: its working shape is recorded
        wp = known["work_shape"][1]
        if wp < w:
            raise ValueError(f"OTF made for a domain {wp} columns wide, frame is {w} wide")
    elif n >= w and _is_full_grid(mean):  # full fft2 grid
        wp = n
        mean = mean[:, : wp // 2 + 1]
        if power is not None:
            power = np.asarray(power)[:, : wp // 2 + 1]
    else:
        cands = (2 * n - 2, 2 * n - 1)
        if w in cands:
            wp = w
        elif cands[0] >= w:
            wp = cands[0]
        else:
            raise ValueError(
                f"OTF of shape {mean.shape} is too narrow for a frame of width {w} "
                f"(rfft2 half grid of width {n} means {cands[0]} or {cands[1]} columns)"
            )
    if not _is_checked(mean):  # a copy, symmetrised (never the caller's array)
        mean = hermitian(np.array(mean, dtype=np.complex64), wp)
    _check_otf_values(mean, "otf")
    if power is None:
        return Transfer(mean, None, (hp, wp))
    if power.shape != mean.shape:
        raise ValueError(f"E|H|^2 shape {power.shape} differs from E[H] shape {mean.shape}")
    if not np.all(np.isfinite(power)):
        raise ValueError("otf: E|H|^2 has non-finite values")
    mpow = mean.real * mean.real + mean.imag * mean.imag
    power = np.maximum(hermitian(power.real.astype(np.float32), wp), mpow)
    return Transfer(mean, power, (hp, wp))


def get_transfer(
    model,
    frame_shape: tuple[int, int],
    *,
    boundary: str,
    unknown_phase: bool = False,
    pad: int | tuple[int, int] | None = None,
    kernel: str = "band-limited",
) -> Transfer:
    """The transfer function on the working domain used by the solvers (see
    :func:`model_transfer` for ``kernel``)."""
    if isinstance(model, np.ndarray | tuple | list):
        return array_transfer(model if not isinstance(model, list) else tuple(model), frame_shape)
    if not hasattr(model, "otf_grid"):
        raise ValueError(
            f"model must be an mtf.Motion (or any object with otf_grid) or an OTF array, "
            f"got {type(model).__name__}"
        )
    work = work_shape_for(model, frame_shape, boundary=boundary, pad=pad)
    return model_transfer(model, work, unknown_phase=unknown_phase, kernel=kernel)


def pad_for(model, boundary: str, pad) -> tuple[int, int]:
    if pad is not None:
        if np.isscalar(pad):
            pad = (pad, pad)
        try:
            py, px = (int(p) for p in pad)
        except (TypeError, ValueError):
            raise ValueError(f"pad must be an int or (rows, cols), got {pad!r}") from None
        if py < 0 or px < 0:
            raise ValueError(f"pad must be >= 0, got {pad!r}")
        return py, px
    if boundary == "periodic":
        return 0, 0
    # The working domain is periodic: an extension of E >= the PSF's span (with 0) per axis
    # keeps every valid pixel's blur window off the far side of the frame and the blur
    # spilling over the two opposite edges apart. Split over both sides, plus _MARGIN for
    # the tails of the sampled (band-limited) kernel and the smooth transition. An axis
    # without blur still gets the margin: with none the prior couples the frame's opposite
    # edges across the seam (measured: -0.15 dB masked, -0.07 dB reflect at 2048^2).
    return tuple(math.ceil(sp / 2) + _MARGIN for sp in psf_span(model))


def work_shape_for(model, frame_shape, *, boundary: str, pad=None) -> tuple[int, int]:
    """The working shape for a frame: the frame plus the pad, at fast FFT lengths. The blur
    is checked against the frame and the domain against the memory first."""
    check_blur_fits(model, frame_shape)
    py, px = pad_for(model, boundary, pad)
    if boundary == "periodic" and pad is None:
        work = tuple(frame_shape)
    else:
        work = working_shape(frame_shape, (py, px))
    check_memory(work, frame_shape, pad=pad)
    return work


#: Bytes per working-domain pixel a solver holds at once (float32 frames, complex64 half
#: spectra: about a dozen buffers), per channel in flight.
BYTES_PER_WORK_PIXEL = 56


def available_memory() -> int:
    """Bytes of memory available to a new allocation (``MemAvailable``; 1 TiB if unknown)."""
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return int(os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
    except (ValueError, OSError, AttributeError):
        return 1 << 40


def check_memory(work: tuple[int, int], frame_shape: tuple[int, int], *, pad=None) -> None:
    """Raise before allocating when the working domain cannot fit in the available memory."""
    need = BYTES_PER_WORK_PIXEL * work[0] * work[1]
    avail = available_memory()
    if need > avail:
        why = f" (pad={pad!r})" if pad is not None else " (the frame plus the blur's span)"
        raise ValueError(
            f"the working domain of {work[0]} x {work[1]} pixels{why} for a "
            f"{frame_shape[0]} x {frame_shape[1]} frame needs about {need / 2**30:.1f} GiB, "
            f"more than the {avail / 2**30:.1f} GiB available: restore in tiles or give a "
            "smaller pad"
        )


def check_blur_fits(model, frame_shape: tuple[int, int]) -> None:
    """Raise when the blur spans more pixels than the frame along an axis: nothing in the
    frame then constrains the deconvolution along it (the result would be meaningless)."""
    sy, sx = psf_span(model)
    h, w = frame_shape
    for span, size, axis in ((sx, w, "columns (x)"), (sy, h, "rows (y)")):
        if span > size:
            raise ValueError(
                f"the blur spans {span:.4g} px along the {axis}, more than the frame's "
                f"{size} px ({h} x {w} frame): it cannot be restored from this frame; check "
                "the motion's units (pixels, pixels/s, seconds)"
            )


_KERNEL_OF = {"wiener": "band-limited", "rl": "pixel"}


def otf_for(
    model,
    image_shape,
    *,
    method: str = "wiener",
    boundary: str = "reflect",
    unknown_phase: bool = False,
    pad=None,
) -> np.ndarray:
    """The OTF (complex64, rfft2 half grid) that :func:`dynmtf.restore.deconvolve` uses for a frame.

    Precompute it once to restore many frames of the same shape and motion: pass the result
    as ``model``. ``image_shape`` is ``(H, W)`` or ``(H, W, C)``. ``method="wiener"``: the
    model's exact (band-limited) OTF, with ``unknown_phase=True`` the pair
    ``(E[H], E|H|^2)``; ``method="rl"``: the DFT of the non-negative pixel kernel
    (:func:`dynmtf.mtf.kernel.pixel_kernel`), phase-averaged with ``unknown_phase``.
    """
    check_choice("method", method, tuple(_KERNEL_OF))
    shape = tuple(int(s) for s in image_shape[:2])
    kernel = _KERNEL_OF[method]
    t = get_transfer(
        model, shape, boundary=boundary, unknown_phase=unknown_phase, pad=pad, kernel=kernel
    )
    mean = _mark_checked(t.mean if t.mean.flags.owndata else t.mean.copy(), t.shape)
    if unknown_phase and kernel == "band-limited":
        return mean, t.power
    # checked here: a solver given this (read-only) array back skips the check pass
    return mean


def finish(chans: list[np.ndarray], frame: Frame, *, finite: bool = False) -> np.ndarray:
    """Per-channel ``(H, W)`` float32 results -> the caller's layout, finite.

    The result is a compact array of its own: a channel that is a view into a solver's
    working buffer is copied out, so the buffer is freed. ``finite``: the caller has checked
    every channel (no second pass).
    """
    if frame.channels_last:
        out = np.stack(chans, axis=-1).astype(np.float32, copy=False)
    else:
        out = np.asarray(chans[0], dtype=np.float32)
        base = out.base
        if not out.flags.c_contiguous or (base is not None and base.nbytes > out.nbytes):
            out = out.copy()
    if not finite and not all_finite(out):  # never hand back NaN/inf
        out = np.nan_to_num(out, nan=0.0, posinf=0.0, neginf=0.0)
    return out


def check_choice(name: str, value, choices) -> str:
    if value not in choices:
        raise ValueError(f"{name} must be one of {', '.join(map(repr, choices))}, got {value!r}")
    return value


def check_positive(name: str, value, *, allow_none: bool = True, strict: bool = True):
    if value is None and allow_none:
        return None
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a positive number, got {value!r}") from None
    if not math.isfinite(x) or (x <= 0 if strict else x < 0):
        raise ValueError(
            f"{name} must be a {'positive' if strict else 'non-negative'} "
            f"finite number, got {value!r}"
        )
    return x
