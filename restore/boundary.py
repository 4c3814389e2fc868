"""Boundary treatment: real frames are not periodic.

An FFT filter treats a frame as one period of a periodic image; the jump
between opposite edges then rings across the restored frame. The solvers
therefore work on an *extended domain* (the frame padded by at least the PSF
extent, rounded up to fast FFT lengths):

``"reflect"`` (the one-shot Wiener filter)
    symmetric (mirror) extension of the frame, then the periodic-plus-smooth
    decomposition (Moisan 2011) of the extended frame: ``u = p + s`` with
    ``s`` smooth and ``p`` free of wrap-around jumps; the filter is applied to
    ``p`` and ``s`` is added back. Costs no extra FFT (the spectrum of ``s``
    comes from 1-D FFTs of the boundary jumps).
``"masked"`` (the default of both solvers)
    the extension (and any missing pixel) is unknown data: Richardson–Lucy
    simply leaves it out of the likelihood; Wiener solves the masked least-squares
    problem by preconditioned conjugate gradients (one FFT pair per iteration).
``"periodic"``
    no treatment (the frame taken as periodic); for comparison only.

Missing pixels (NaN, saturated) are first filled by normalised convolution
(:func:`fill_missing`) so that no hole enters a filter as a value.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from scipy import ndimage

__all__ = ["BOUNDARIES", "extend", "fill_missing", "smooth_component_spectrum"]

BOUNDARIES = ("reflect", "masked", "periodic")


def fill_missing(data: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """Fill pixels where ``valid`` is False by normalised Gaussian convolution.

    Parameters
    ----------
    data : (H, W) float array (values at invalid pixels are ignored)
    valid : (H, W) bool array

    Returns
    -------
    (H, W) float32 array equal to ``data`` on valid pixels; holes get a local
    weighted mean of the valid neighbours, with a growing radius until every
    hole is reached.

    Examples
    --------
    >>> import numpy as np
    >>> d = np.ones((8, 8)); v = np.ones((8, 8), bool); v[3, 3] = False; d[3, 3] = 0
    >>> float(fill_missing(d, v)[3, 3])
    1.0
    """
    if valid.all():
        return data.astype(np.float32, copy=False)
    out = np.where(valid, data, 0.0).astype(np.float32)
    w = valid.astype(np.float32)
    todo = ~valid
    sigma = 1.5
    big = max(data.shape)
    while todo.any():
        num = ndimage.gaussian_filter(out * w, sigma, mode="mirror")
        den = ndimage.gaussian_filter(w, sigma, mode="mirror")
        ok = todo & (den > 1e-3)
        out[ok] = num[ok] / den[ok]
        if sigma > 4 * big:  # nothing valid within reach: the global mean
            out[todo & ~ok] = float(out[valid].mean())
            break
        todo &= ~ok
        sigma *= 3.0
    return out


def placement(shape: tuple[int, int], work: tuple[int, int]) -> tuple[int, int]:
    """Offset ``(top, left)`` of the frame inside the working domain (centred)."""
    return (work[0] - shape[0]) // 2, (work[1] - shape[1]) // 2


def extend(
    data: np.ndarray,
    valid: np.ndarray,
    work: tuple[int, int],
    boundary: str,
    *,
    need_mask: bool = True,
    out: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray | None, tuple[int, int]]:
    """Place a frame on the working domain.

    Parameters
    ----------
    data, valid : (H, W) float32 frame and its mask of valid pixels
    work : (Hp, Wp) working shape, ``>=`` the frame's
    boundary : one of :data:`BOUNDARIES`
    need_mask : bool
        Build ``mask`` (else it is returned as None: the one-shot filters need none).
    out : (Hp, Wp) float32, optional
        Buffer for the mirrored extension (written once, in parallel).

    Returns
    -------
    u : (Hp, Wp) float32
        The hole-filled frame extended by mirror reflection (``"reflect"``,
        ``"masked"``) or by repeating it periodically (``"periodic"``). Without any
        extension and hole this is ``data`` itself (not a copy: read it only).
    mask : (Hp, Wp) bool or None
        True on the valid pixels of the frame, False on holes and extension.
    offset : (top, left) of the frame in the working domain.

    Examples
    --------
    >>> import numpy as np
    >>> u, mask, (top, left) = extend(np.ones((4, 5), np.float32), np.ones((4, 5), bool),
    ...                               (8, 10), "reflect")
    >>> u.shape, bool(mask[top : top + 4, left : left + 5].all()), int(mask.sum())
    ((8, 10), True, 20)
    """
    h, w = data.shape
    top, left = placement((h, w), work)
    pads = ((top, work[0] - h - top), (left, work[1] - w - left))
    filled = fill_missing(data, valid)
    if pads == ((0, 0), (0, 0)):
        u = filled
    elif (
        boundary != "periodic"
        and top <= h
        and work[0] - h - top <= h
        and left <= w
        and (work[1] - w - left <= w)
    ):
        # mirror extension written once, in parallel (np.pad: several passes, one thread)
        u = np.empty(work, dtype=np.float32) if out is None else out
        _k_mirror(np.ascontiguousarray(filled, dtype=np.float32), top, left, u)
    else:
        mode = "wrap" if boundary == "periodic" else "symmetric"
        u = np.pad(filled, pads, mode=mode).astype(np.float32, copy=False)
    mask = None
    if need_mask:
        mask = np.empty(work, dtype=bool)
        _k_place_mask(np.ascontiguousarray(valid), top, left, mask)
    return u, mask, (top, left)


@numba.njit(parallel=True, cache=True)
def _k_place_mask(valid, top, left, out):  # pragma: no cover - compiled
    """``out <- False`` with ``valid`` at ``(top, left)``, every element written once."""
    h, w = valid.shape
    m, n = out.shape
    for i in numba.prange(m):
        k = i - top
        inside = 0 <= k < h
        for j in range(n):
            q = j - left
            out[i, j] = valid[k, q] if inside and 0 <= q < w else False


@numba.njit(parallel=True, cache=True)
def _k_mirror(src, top, left, out):  # pragma: no cover - compiled
    """``out`` <- ``src`` at ``(top, left)``, mirrored (``np.pad`` mode "symmetric") around it;
    every pad no wider than the frame."""
    h, w = src.shape
    m, n = out.shape
    right = n - w - left
    for i in numba.prange(m):
        k = i - top
        if k < 0:
            k = -1 - k
        elif k >= h:
            k = 2 * h - 1 - k
        row = src[k]
        o = out[i]
        for j in range(left):
            o[j] = row[left - 1 - j]
        for j in range(w):
            o[left + j] = row[j]
        for j in range(right):
            o[left + w + j] = row[w - 1 - j]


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
    f = smooth_factors(u)
    s = smooth_at(f, np.arange(u.shape[0])[:, None], np.arange(u.shape[1] // 2 + 1)[None, :])
    return s.astype(np.complex64)


def smooth_factors(u: np.ndarray):
    """1-D factors of the smooth-component spectrum: ``S[q, r] = (dr[r] aq[q] + dc[q] br[r])
    / (cq[q] + cr[r])`` (``S[0, 0] = 0``); see :func:`smooth_component_spectrum`."""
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
    """The smooth-component spectrum at index arrays ``q, r`` from :func:`smooth_factors`."""
    aq, dr, dc, br, cq, cr = f
    den = cq[q] + cr[r]
    dc0 = den == 0
    s = (dr[r] * aq[q] + dc[q] * br[r]) / np.where(dc0, 1.0, den)
    return np.where(dc0, 0.0, s)
