"""Boundary treatment: real frames are not periodic.

An FFT filter treats a frame as one period of a periodic image; the jump
between opposite edges then rings across the restored frame. The solvers
therefore work on an *extended domain* (the frame padded by at least the PSF
extent, rounded up to fast FFT lengths):

``"reflect"`` (the one-shot Wiener filter)
    mirror extension of the frame matched to the blur (below), then the
    periodic-plus-smooth decomposition (Moisan 2011) of the extended frame:
    ``u = p + s`` with ``s`` smooth and ``p`` free of wrap-around jumps; the
    filter is applied to ``p`` and ``s`` is added back. Costs no extra FFT (the
    spectrum of ``s`` comes from 1-D FFTs of the boundary jumps).
``"masked"`` (the default of both solvers)
    the extension (and any missing pixel) is unknown data: Richardson–Lucy
    simply leaves it out of the likelihood; Wiener solves the masked least-squares
    problem by preconditioned conjugate gradients (one FFT pair per iteration).
``"periodic"``
    no treatment (the frame taken as periodic); for comparison only.

Missing pixels (NaN, saturated) are first filled by normalised convolution
(:func:`fill_missing`) so that no hole enters a filter as a value.

The mirror matched to the blur
------------------------------
A plain mirror across a vertical edge turns a blur ``k(x, y)`` into ``k(-x, y)``: for a
drift at 30 degrees the extension looks blurred by a drift at 150 degrees, the filter
restores it with the wrong PSF, and the error spreads into the frame (-4.4 dB against the
masked solution on a 20 px drift at 30 degrees, 1024^2). :func:`extend` therefore reflects
across each edge with a *skew* reflection that fixes the edge line and maps the blur's
covariance ``S`` (its second moments, in pixels^2) onto itself: across a vertical edge
``x0``, ``(x, y) -> (2 x0 - x, y + c (x - x0))`` with ``c = -2 S_xy / S_xx``; across a
horizontal edge ``(x, y) -> (x + c (y - y0), 2 y0 - y)`` with ``c = -2 S_xy / S_yy``. It is
the plain mirror when ``S_xy = 0`` (a blur along a row or a column, or isotropic), and exact
for a linear drift, whose segment it maps onto itself (the extension is then the blur of a
skew-mirrored scene, consistent with the model away from the seam); for other blurs it
matches the OTF to second order. Pixels are taken at the nearest source (no interpolation,
which would add a blur of its own); reflections repeat at the corners and the last source
is clamped into the frame. Measured against the masked solution (1024^2 mosaic, 4000
photons): 20 px at 30 degrees + a 3 px vibration across, -4.4 -> -0.7 dB; a 60 px drift at
35 degrees, -13.8 -> -7.8 dB (there the seam itself, a blur-length wide, still needs the
masked solution).
"""

from __future__ import annotations

import math

import numba
import numpy as np

from ..jit import kernel
from ..mtf.periodic import smooth_component_spectrum

__all__ = [
    "BOUNDARIES",
    "blur_covariance",
    "blur_skews",
    "extend",
    "fill_missing",
    "smooth_component_spectrum",
]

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
    from scipy import ndimage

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
    skews: tuple[float, float] = (0.0, 0.0),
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
    skews : (float, float)
        ``(c_v, c_h)``, the skews of the reflections across the vertical and the horizontal
        edges (see the module doc and :func:`blur_skews`); ``(0, 0)``, the plain mirror.

    Returns
    -------
    u : (Hp, Wp) float32
        The hole-filled frame extended by (skew) mirror reflection (``"reflect"``,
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
    cv, ch = (float(c) for c in skews)
    if pads == ((0, 0), (0, 0)):
        u = filled
    elif boundary == "periodic":
        u = np.pad(filled, pads, mode="wrap").astype(np.float32, copy=False)
    else:
        # written once, in parallel (np.pad: several passes, one thread)
        src = np.ascontiguousarray(filled, dtype=np.float32)
        narrow = top <= h and work[0] - h - top <= h and left <= w and work[1] - w - left <= w
        if cv == 0.0 and ch == 0.0 and not narrow:  # pads wider than the frame
            u = np.pad(src, pads, mode="symmetric")
        else:
            u = np.empty(work, dtype=np.float32) if out is None else out
            if cv == 0.0 and ch == 0.0:
                _k_mirror(src, top, left, u)
            else:
                _k_mirror_skew(src, top, left, cv, ch, u)
    mask = None
    if need_mask:
        mask = np.empty(work, dtype=bool)
        _k_place_mask(np.ascontiguousarray(valid), top, left, mask)
    return u, mask, (top, left)


def _place_mask_small(valid, top, left, out):
    """:func:`_k_place_mask` in numpy (small calls, :mod:`dynmtf.jit`)."""
    h, w = valid.shape
    m, n = out.shape
    out[...] = False
    i0, i1, j0, j1 = max(top, 0), min(top + h, m), max(left, 0), min(left + w, n)
    if i0 < i1 and j0 < j1:
        out[i0:i1, j0:j1] = valid[i0 - top : i1 - top, j0 - left : j1 - left]


@kernel(small=_place_mask_small)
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


def _mirror_small(src, top, left, out):
    """:func:`_k_mirror` in numpy (small calls)."""
    (h, w), (m, n) = src.shape, out.shape
    out[...] = np.pad(src, ((top, m - h - top), (left, n - w - left)), mode="symmetric")


@kernel(small=_mirror_small)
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


#: Reflections a pixel of the extension may need (corners, pads wider than the frame).
_MAX_REFLECTIONS = 8
#: Largest skew used (``|c| = 2 |tan|`` of the drift's angle to the edge's normal): a drift
#: within ~27 degrees of an edge's direction needs a steeper one across that edge, which
#: would fetch the extension from far along it (and out of the frame, clamped).
_MAX_SKEW = 4.0


@kernel()
def _k_mirror_skew(src, top, left, cv, ch, out):  # pragma: no cover - compiled
    """``out`` <- ``src`` at ``(top, left)``, extended by the skew reflections of the module
    doc (the plain mirror for ``cv = ch = 0``), the nearest source pixel, clamped."""
    h, w = src.shape
    m, n = out.shape
    for i in numba.prange(m):
        k = i - top
        for j in range(n):
            q = j - left
            if 0 <= k < h and 0 <= q < w:
                out[i, j] = src[k, q]
                continue
            y = float(k)
            x = float(q)
            for _ in range(_MAX_REFLECTIONS):
                if x < -0.5 or x > w - 0.5:
                    x0 = -0.5 if x < -0.5 else w - 0.5
                    y += cv * (x - x0)
                    x = 2.0 * x0 - x
                if y < -0.5 or y > h - 0.5:
                    y0 = -0.5 if y < -0.5 else h - 0.5
                    x += ch * (y - y0)
                    y = 2.0 * y0 - y
                if -0.5 <= x <= w - 0.5 and -0.5 <= y <= h - 0.5:
                    break
            yi = min(max(int(np.floor(y + 0.5)), 0), h - 1)
            xi = min(max(int(np.floor(x + 0.5)), 0), w - 1)
            out[i, j] = src[yi, xi]


def blur_covariance(h: np.ndarray, work: tuple[int, int]) -> tuple[float, float, float] | None:
    """The blur's covariance ``(S_xx, S_yy, S_xy)`` (pixels^2; x = columns, y = rows) from its
    OTF: ``log |H|`` at the three lowest frequencies of the grid (``|H| ~ exp(-2 pi^2 f^T S
    f)`` near 0, exact for a Gaussian, second order for any blur); None when the OTF gives no
    usable moments there (a zero or a non-finite value).

    Parameters
    ----------
    h : (Hp, Wp // 2 + 1) complex
        The OTF on the rfft2 grid of the working domain (rows: vertical frequency).
    work : (Hp, Wp)

    Returns
    -------
    (float, float, float) or None

    Examples
    --------
    A linear drift of 12 px along x has the variance ``12^2 / 12 = 12`` along it:

    >>> import numpy as np
    >>> fy, fx = np.fft.fftfreq(256)[:, None], np.fft.rfftfreq(256)[None, :]
    >>> sxx, syy, sxy = blur_covariance(np.sinc(12 * fx) + 0 * fy, (256, 256))
    >>> round(sxx, 1), abs(round(syy, 6)), abs(round(sxy, 6))
    (12.0, 0.0, 0.0)
    """
    hp, wp = work
    if h.shape[0] < 3 or h.shape[1] < 2:
        return None
    with np.errstate(divide="ignore", invalid="ignore"):
        lh = np.log(np.abs(np.array([h[0, 1], h[1, 0], h[1, 1], h[-1, 1]], dtype=np.complex128)))
    if not np.all(np.isfinite(lh)):
        return None
    fx, fy = 1.0 / wp, 1.0 / hp
    two_pi2 = 2.0 * math.pi**2
    sxx = -lh[0] / (two_pi2 * fx * fx)
    syy = -lh[1] / (two_pi2 * fy * fy)
    sxy = (lh[3] - lh[2]) / (4.0 * two_pi2 * fx * fy)
    return float(sxx), float(syy), float(sxy)


def blur_skews(h: np.ndarray, work: tuple[int, int]) -> tuple[float, float]:
    """The skews ``(c_v, c_h)`` of the mirror matched to a blur, from its OTF.

    ``c_v = -2 S_xy / S_xx``, ``c_h = -2 S_xy / S_yy`` from :func:`blur_covariance` (see the
    module doc), clipped to ``[-4, 4]``; 0 on an axis whose variance is below 1e-3 px^2, and
    ``(0, 0)`` when the OTF gives no usable moments.

    Parameters
    ----------
    h : (Hp, Wp // 2 + 1) complex
        The OTF on the rfft2 grid of the working domain (rows: vertical frequency).
    work : (Hp, Wp)

    Returns
    -------
    (float, float)

    Examples
    --------
    A Gaussian blur with covariance ``[[4, 2], [2, 3]]`` (x = columns, y = rows):

    >>> import numpy as np
    >>> fy, fx = np.fft.fftfreq(64)[:, None], np.fft.rfftfreq(64)[None, :]
    >>> h = np.exp(-2 * np.pi**2 * (4 * fx**2 + 2 * 2 * fx * fy + 3 * fy**2))
    >>> [round(c, 3) for c in blur_skews(h, (64, 64))]
    [-1.0, -1.333]
    """
    cov = blur_covariance(h, work)
    if cov is None:
        return 0.0, 0.0
    sxx, syy, sxy = cov
    tiny = 1e-3  # pixels^2: below this the moments are rounding

    def skew(num, den):
        if den <= tiny or not math.isfinite(num / den):
            return 0.0
        return float(np.clip(-2.0 * num / den, -_MAX_SKEW, _MAX_SKEW))

    return skew(sxy, sxx), skew(sxy, syy)
