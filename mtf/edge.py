"""The MTF measured from a straight edge in a frame: the slanted-edge method (ISO 12233).

A straight edge between two flat regions, seen through a blur ``k``, has an edge spread
function (ESF) along its normal ``n`` that is the cumulative distribution of ``u . n``
under ``k``; its derivative, the line spread function (LSF), is the blur projected onto
the normal, and the LSF's Fourier transform is the system's OTF along the normal,
``H(f n)``: motion, optics and the pixel's aperture together. :func:`measure_edge`
follows ISO 12233's slanted-edge method:

1. *The edge.* Its angle and position come from a least-squares fit of an edge model
   (two levels, a tilted background plane and an error-function step of free width) to
   every valid pixel of the region. The fit only places the edge: the ESF's shape is not
   assumed, and a wrong shape does not tilt the fitted line (the misfit depends on the
   distance to the edge alone). The background plane is removed from the pixels.
2. *The ESF.* Each pixel's signed distance to the edge, along the normal from the dark
   side to the bright side, puts it in a bin ``1/oversample`` px wide; a slanted edge
   spreads the pixels over every phase, so the bin means sample the ESF 4x finer than
   the pixels (edges within about a degree of the pixel grid do not, and are refused).
3. *The LSF*, by central differences of the ESF, then a window sized to the LSF's real
   support: where the LSF stands above its own noise (estimated from the pixels'
   scatter about the ESF), plus a margin of a fifth of that width (at least 2 px),
   with cosine tapers outside it. It never cuts a wide or asymmetric LSF at a fixed
   width.
4. *The MTF and PTF*: the LSF's discrete Fourier transform at the frequencies asked
   for, divided by the transfer of the two steps that are not the system's: the central
   difference over two bins, ``sinc(2 f d)``, and the bins' box average, ``sinc(f d)``
   (``d`` the bin width; numpy's normalised sinc). The phase (PTF) is referred to the
   LSF's centroid, so a shift of the edge does not enter it and a symmetric LSF has a
   PTF of 0 or pi; an asymmetric blur (a vibration's turning points, a drift's start and
   stop under other blur) shows as a phase that varies with frequency.

Units and conventions: pixels, cycles per pixel along the normal; ``x`` is the column
and ``y`` the row (pixel centres at integers); the normal's angle is in radians in
:class:`~dynmtf.mtf.Motion`'s convention (0 = +x, pi/2 = +y, rows downwards) and points
from the dark side to the bright side. A blur ``k`` seen with the normal ``n`` gives
``mtf(f) = |H(f n)|`` and, with the OTF's convention ``H(f) = int k(u)
exp(-2 pi i f.u) du``, ``ptf(f) = arg H(f n) + 2 pi f c`` with ``c`` the LSF's centroid.

Accuracy (measured by ``tests/test_edge.py`` on edges made independently of the code: a
half-plane's exact pixel coverage averaged over the motion's path, Poisson noise): within
0.0023 of the true MTF to Nyquist without noise, 0.0067 at SNR 300, 0.023 at SNR 60 (160 px
edges); the normal's angle within 0.02 degrees; edges 2-20 degrees off either axis.

References
----------
.. [1] ISO 12233:2017, "Photography -- Electronic still picture imaging -- Resolution
   and spatial frequency responses", Annex D (the slanted-edge SFR).
.. [2] Burns, P. D. "Slanted-edge MTF for digital camera and scanner analysis." Proc.
   IS&T PICS Conference (2000): 135-138.
.. [3] Kohm, K. "Modulation transfer function measurement method and results for the
   OrbView-3 high resolution imaging satellite." ISPRS Congress XXXV-B1 (2004): 7-12.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import asdict, dataclass

import numpy as np

from ..blas import single_threaded

__all__ = ["EdgeCandidate", "EdgeMeasurement", "find_edges", "measure_edge"]

#: Largest distance of the ESF from the edge kept, px (beyond it only the region's
#: corners contribute).
_MAX_REACH = 200.0
#: An LSF bin belongs to the support where the 1 px running mean of the LSF stands this
#: many of its own noise standard deviations from 0.
_SUPPORT_SIGMAS = 4.5
#: Fewest valid pixels a region may have.
_MIN_PIXELS = 200
#: The edge model is fitted to at most this many pixels (drawn at random, reproducibly):
#: the angle's error grows as one over the root of their number (measured 0.006 degrees on
#: a 512 px edge at SNR 60), the time of the fit with the number (3.7 -> 0.64 s there).
_FIT_PIXELS = 20_000


@dataclass(frozen=True)
class EdgeMeasurement:
    """What :func:`measure_edge` measured on one edge.

    Attributes
    ----------
    frequency : ndarray
        Cycles per pixel along the normal, from 0.
    mtf : ndarray
        The MTF at ``frequency`` (1 at 0), corrected for the central difference and the
        bins' width.
    mtf_sigma : ndarray
        The MTF's standard error from the pixels' noise (propagated from the ESF's bins
        through the difference, the window and the DFT; also the standard error of the
        complex spectrum's component along and across its phasor).
    ptf : ndarray
        The phase in radians, referred to the LSF's centroid, wrapped to ``(-pi, pi]``.
    distance : ndarray
        The ESF's and LSF's bin centres, px along the normal (0 = the fitted edge).
    esf : ndarray
        The ESF, normalised: 0 on the dark plateau, 1 on the bright one.
    lsf : ndarray
        The windowed LSF per px of ``distance``, integrating to 1.
    window : ndarray
        The window applied to the LSF (1 on its support, cosine tapers, 0 beyond).
    normal : float
        The angle of the edge's normal (dark to bright), radians, ``(-pi, pi]``.
    normal_sigma : float
        Its standard error from the fit, radians.
    point : tuple of float
        ``(x, y)`` of the point of the edge nearest the region's centre, frame pixels.
    support : tuple of float
        The LSF's support found (px along the normal), inside the window's flat part.
    mtf_nyquist : float
        The MTF at 0.5 cycles per pixel.
    rer : float
        Relative edge response: the normalised ESF at +0.5 px minus at -0.5 px from its
        50 % point.
    overshoot, undershoot : float
        How far the normalised ESF rises above 1 on the bright side and falls below 0 on
        the dark side (0 when it does not).
    fwhm : float
        The LSF's full width at half maximum, px.
    noise : float
        The pixels' noise standard deviation, frame units (from their scatter about the
        ESF on its flat parts; the root mean square of the dark and the bright side's).
    contrast : float
        The bright plateau minus the dark one, frame units.
    snr : float
        ``contrast / noise``. (In :meth:`figures` and :meth:`as_dict`, a figure that is
        not finite, such as the FWHM of an LSF without a half-maximum crossing, is None.)
    roi : tuple of int
        ``(x0, y0, x1, y1)``: the region measured (half-open, frame pixels).
    oversample : int
        ESF bins per pixel.
    pixels : int
        Valid pixels used.
    truncated : bool
        The LSF's support and margin reach the region's side: a wider region would
        measure more of the LSF's tails.

    Examples
    --------
    >>> import numpy as np
    >>> y, x = np.mgrid[0:64, 0:64]
    >>> m = measure_edge(np.clip(x - 31.5 + 0.1 * (y - 31.5), -1, 1))  # a 2 px ramp
    >>> round(m.fwhm, 1), round(float(np.degrees(m.normal)), 1)
    (2.0, 5.7)
    """

    frequency: np.ndarray
    mtf: np.ndarray
    mtf_sigma: np.ndarray
    ptf: np.ndarray
    distance: np.ndarray
    esf: np.ndarray
    lsf: np.ndarray
    window: np.ndarray
    normal: float
    normal_sigma: float
    point: tuple[float, float]
    support: tuple[float, float]
    mtf_nyquist: float
    rer: float
    overshoot: float
    undershoot: float
    fwhm: float
    noise: float
    contrast: float
    snr: float
    roi: tuple[int, int, int, int]
    oversample: int
    pixels: int
    truncated: bool

    def figures(self) -> dict:
        """The scalar figures, JSON-ready (angles also in degrees).

        Returns
        -------
        dict

        Examples
        --------
        >>> import numpy as np
        >>> y, x = np.mgrid[0:64, 0:64]
        >>> m = measure_edge(np.clip(x - 31.5 + 0.1 * (y - 31.5), -1, 1))
        >>> sorted(m.figures())[:4]
        ['contrast', 'fwhm', 'mtf_nyquist', 'noise']
        """
        keys = ("mtf_nyquist", "rer", "overshoot", "undershoot", "fwhm", "noise")
        out = {k: _finite(getattr(self, k)) for k in keys}
        out.update(
            contrast=float(self.contrast),
            snr=_finite(self.snr),
            normal_rad=float(self.normal),
            normal_deg=math.degrees(self.normal),
            normal_sigma_deg=_finite(math.degrees(self.normal_sigma)),
            point_x=float(self.point[0]),
            point_y=float(self.point[1]),
            support_px=[float(s) for s in self.support],
            roi=list(self.roi),
            oversample=int(self.oversample),
            pixels=int(self.pixels),
            truncated=bool(self.truncated),
        )
        return out

    def as_dict(self) -> dict:
        """Every field, arrays as lists (for JSON).

        Returns
        -------
        dict

        Examples
        --------
        >>> import numpy as np
        >>> y, x = np.mgrid[0:64, 0:64]
        >>> m = measure_edge(np.clip(x - 31.5 + 0.1 * (y - 31.5), -1, 1))
        >>> d = m.as_dict(); len(d["frequency"]) == len(d["mtf"])
        True
        """
        d = asdict(self)
        return {
            k: v.tolist()
            if isinstance(v, np.ndarray)
            else _finite(v)
            if isinstance(v, float)
            else v
            for k, v in d.items()
        }


def _finite(x) -> float | None:
    """A float for JSON: None where it is not finite (JSON has no NaN)."""
    x = float(x)
    return x if math.isfinite(x) else None


@dataclass(frozen=True)
class EdgeCandidate:
    """A region that :func:`find_edges` found to hold one straight edge.

    Attributes
    ----------
    roi : tuple of int
        ``(x0, y0, x1, y1)``, half-open, frame pixels.
    normal : float
        Its rough normal (radians, dark to bright).
    coherence : float
        How much of the gradients' energy lies along that normal (1: a perfect edge).
    contrast : float
        The step's rough height, frame units.
    score : float
        What the candidates are ranked by (coherence squared times contrast over noise).

    Examples
    --------
    >>> import numpy as np
    >>> y, x = np.mgrid[0:64, 0:64]
    >>> c = find_edges(np.clip(x - 31.5 + 0.1 * (y - 31.5), -1, 1))[0]
    >>> c.roi
    (0, 0, 64, 64)
    """

    roi: tuple[int, int, int, int]
    normal: float
    coherence: float
    contrast: float
    score: float


# ----------------------------------------------------------------------------- inputs
def _as_plane(image, name: str = "image") -> np.ndarray:
    a = np.asarray(image)
    if a.dtype == object or not (np.issubdtype(a.dtype, np.number) or a.dtype == np.bool_):
        raise ValueError(f"{name} must be a numeric array, got dtype {a.dtype}")
    if np.issubdtype(a.dtype, np.complexfloating):
        raise ValueError(f"{name} must be real, got dtype {a.dtype}")
    if a.ndim == 3 and a.shape[-1] == 1:
        a = a[..., 0]
    if a.ndim != 2:
        raise ValueError(
            f"{name} must be one plane (H, W), got shape {a.shape}: measure one channel "
            "(e.g. image[..., 0]) or a luminance"
        )
    return a


def _check_roi(roi, shape: tuple[int, int]) -> tuple[int, int, int, int]:
    try:
        vals = tuple(roi)
        # True is 1 to int(): a flag where a coordinate belongs is a mistake, not a pixel
        if len(vals) != 4 or any(isinstance(v, bool | np.bool_) for v in vals):
            raise TypeError
        x0, y0, x1, y1 = (int(v) for v in vals)
        if any(int(v) != v for v in vals):
            raise TypeError
    except (TypeError, ValueError, OverflowError):  # OverflowError: int(inf)
        raise ValueError(f"roi must be four integers (x0, y0, x1, y1), got {roi!r}") from None
    h, w = shape
    if not (0 <= x0 < x1 <= w and 0 <= y0 < y1 <= h):
        raise ValueError(
            f"roi {(x0, y0, x1, y1)} is not inside the {w} x {h} frame "
            "(x0 < x1 <= width, y0 < y1 <= height, half-open)"
        )
    if (x1 - x0) < 15 or (y1 - y0) < 15:
        raise ValueError(f"roi {(x0, y0, x1, y1)} is too small: at least 15 x 15 px")
    return x0, y0, x1, y1


def _saturation_of(a: np.ndarray, saturation) -> float:
    if saturation is None:
        return float(np.iinfo(a.dtype).max) if np.issubdtype(a.dtype, np.integer) else math.inf
    if isinstance(saturation, bool | np.bool_):  # True would be a level of 1
        raise ValueError(f"saturation must be a number or None, got {saturation!r}")
    try:
        s = float(saturation)
    except (TypeError, ValueError):
        raise ValueError(f"saturation must be a number or None, got {saturation!r}") from None
    if math.isnan(s):
        raise ValueError(f"saturation must be a number or None, got {saturation!r}")
    return s


# ------------------------------------------------------------------------- the edge fit
def _structure_normal(v: np.ndarray, ok: np.ndarray) -> tuple[float, float, np.ndarray]:
    """The dominant gradient direction (radians, dark to bright), its coherence and the
    squared gradient per pixel (0 where a neighbour is missing)."""
    gy, gx = np.gradient(np.where(ok, v, np.nan))
    good = np.isfinite(gx) & np.isfinite(gy)
    g2 = np.where(good, gx * gx + gy * gy, 0.0)
    gx, gy = gx[good], gy[good]
    jxx, jyy, jxy = np.sum(gx * gx), np.sum(gy * gy), np.sum(gx * gy)
    theta = 0.5 * math.atan2(2.0 * jxy, jxx - jyy)
    tr = jxx + jyy
    coherence = math.sqrt((jxx - jyy) ** 2 + 4.0 * jxy**2) / tr if tr > 0 else 0.0
    # the sign: gradients point from dark to bright
    if np.sum(gx * math.cos(theta) + gy * math.sin(theta)) < 0:
        theta += math.pi
    return theta, coherence, g2


def _erf_step(d, s):
    from scipy.special import erf

    return 0.5 * (1.0 + erf(d / (math.sqrt(2.0) * s)))


def _fit_edge(xr, yr, v, theta0, weight):
    """Least squares of ``a + gx xr + gy yr + b step((xr cos t + yr sin t - c) / s)``,
    started from the structure tensor's normal ``theta0`` and the edge's offset where the
    squared gradients ``weight`` lie on average."""
    from scipy.optimize import least_squares

    if v.size > _FIT_PIXELS:  # the fit only places the edge: a sample of the pixels does
        pick = np.random.default_rng(0).choice(v.size, _FIT_PIXELS, replace=False)
        xr, yr, v, weight = xr[pick], yr[pick], v[pick], weight[pick]
    d0 = xr * math.cos(theta0) + yr * math.sin(theta0)
    lo, hi = np.percentile(v, [5, 95])
    c0 = float(np.sum(weight * d0) / np.sum(weight)) if np.sum(weight) > 0 else 0.0
    span = float(np.ptp(d0))

    def resid(p):
        a, b, gx, gy, c, t, s = p
        d = xr * math.cos(t) + yr * math.sin(t) - c
        return a + gx * xr + gy * yr + b * _erf_step(d, s) - v

    def jac(p):  # analytic: the numerical one was 93 % of a measurement
        b, c, t, s = p[1], p[4], p[5], p[6]
        ct, st = math.cos(t), math.sin(t)
        d = xr * ct + yr * st - c
        g = b * np.exp(-0.5 * (d / s) ** 2) / (math.sqrt(2.0 * math.pi) * s)  # b dstep/dd
        return np.column_stack(
            [np.ones_like(d), _erf_step(d, s), xr, yr, -g, g * (yr * ct - xr * st), -g * d / s]
        )

    p0 = [lo, hi - lo, 0.0, 0.0, c0, theta0, 1.5]
    bounds = (
        [-np.inf, -np.inf, -np.inf, -np.inf, -span, theta0 - 0.5, 0.05],
        [np.inf, np.inf, np.inf, np.inf, span, theta0 + 0.5, max(span, 1.0)],
    )
    fit = least_squares(resid, p0, jac=jac, bounds=bounds, x_scale="jac", method="trf")
    a, b, gx, gy, c, t, s = fit.x
    # the angle's standard error from the Gauss-Newton covariance
    dof = max(v.size - 7, 1)
    s2 = float(fit.fun @ fit.fun) / dof
    try:
        cov = np.linalg.inv(fit.jac.T @ fit.jac) * s2
        t_sigma = math.sqrt(max(cov[5, 5], 0.0))
    except np.linalg.LinAlgError:
        t_sigma = math.nan
    return dict(a=a, b=b, gx=gx, gy=gy, c=c, theta=t, s=s, theta_sigma=t_sigma)


# --------------------------------------------------------------------- ESF, LSF, window
def _background(d, xr, yr, v, reach):
    """The background's tilt ``gx x + gy y``, fitted by least squares to the two
    plateaus only (the pixels with ``d`` outside ``reach = (lo, hi)``, each side with its
    own level), so that the edge's own shape cannot leak into it; 0 when a side has too
    few pixels (the tilt is then left in: fit a wider region)."""
    dark, bright = d < reach[0], d > reach[1]
    if dark.sum() < 50 or bright.sum() < 50:
        return 0.0
    side = dark | bright
    a = np.column_stack([dark[side], bright[side], xr[side], yr[side]]).astype(np.float64)
    coef, *_ = np.linalg.lstsq(a, v[side], rcond=None)
    return coef[2] * xr + coef[3] * yr


def _bin_esf(d, v, step):
    """Bin means of ``v`` by ``d`` (bins ``step`` wide, centred on multiples of ``step``);
    the contiguous well-filled run of bins around 0, empty bins interpolated."""
    k = np.floor(d / step + 0.5).astype(np.int64)
    k0 = int(k.min())
    counts = np.bincount(k - k0)
    sums = np.bincount(k - k0, weights=v)
    # the offset of each bin's pixels from its centre: a few tens of pixels per bin do
    # not spread evenly over it, and on a steep ESF their mean offset biases the mean by
    # slope x offset (0.02 of the step on a sharp edge in a 64 px region, 0.07 of the MTF
    # near 1 cycle/px); removed with the slope of the first pass's ESF
    offsets = np.bincount(k - k0, weights=d)
    centres = (np.arange(counts.size) + k0) * step
    with np.errstate(invalid="ignore", divide="ignore"):
        mean_v, mean_off = sums / counts, offsets / counts - centres
    filled0 = counts > 0
    if filled0.sum() >= 3:
        first = np.interp(centres, centres[filled0], mean_v[filled0])
        slope = np.gradient(first, step)
        sums = np.where(filled0, sums - slope * mean_off * counts, 0.0)
    # far from the edge only the region's corners contribute: keep the span where the
    # pixels per 1 px (summed over the bins of a pixel, so that a near-diagonal edge's
    # gaps do not break it) hold at least a fifth of the typical count
    per_px = np.convolve(counts, np.ones(round(1.0 / step)), mode="same")
    full = per_px >= max(4.0, 0.2 * float(np.median(per_px[per_px > 0])))
    full &= np.abs(centres) < _MAX_REACH
    i0 = int(np.argmin(np.abs(centres)))
    if not full[i0]:
        return centres[i0 : i0 + 1], mean_v[i0 : i0 + 1], counts[i0 : i0 + 1], 1.0
    lo, hi = i0, i0
    while lo > 0 and full[lo - 1]:
        lo -= 1
    while hi < counts.size - 1 and full[hi + 1]:
        hi += 1
    sel = slice(lo, hi + 1)
    counts, sums, centres = counts[sel], sums[sel], centres[sel]
    filled = counts > 0
    esf = np.empty(counts.size)
    esf[filled] = sums[filled] / counts[filled]
    empty = float(np.mean(~filled))
    if 0 < filled.sum() < filled.size:
        esf[~filled] = np.interp(centres[~filled], centres[filled], esf[filled])
    return centres, esf, counts, empty


def _noise(d, flat, centres, esf, lsf):
    """The pixels' noise on the dark and on the bright side, ``(sigma_dark, sigma_bright)``:
    the robust spread of their scatter about the ESF where it is flat (the ESF's slope
    under 5 % of its largest). Photon noise differs between the sides."""
    slope = np.interp(d, centres, np.abs(lsf))
    resid = flat - np.interp(d, centres, esf)
    calm = slope <= 0.05 * np.abs(lsf).max()
    if calm.sum() < 50:
        calm = np.ones_like(calm)

    def spread(r):
        return 1.4826 * float(np.median(np.abs(r - np.median(r))))

    both = spread(resid[calm])
    sides = []
    for side in (calm & (d < 0), calm & (d > 0)):
        sides.append(spread(resid[side]) if side.sum() >= 50 else both)
    return sides[0], sides[1]


def _running_mean(a: np.ndarray, n: int) -> np.ndarray:
    if n <= 1:
        return a.copy()
    ker = np.ones(n) / n
    return np.convolve(a, ker, mode="same")


def _window(centres, lsf, sigma_lsf, oversample):
    """The LSF's support (where its 1 px running mean stands out of its noise) and a
    window: 1 there, cosine tapers over a margin of a fifth of its width (>= 2 px)."""
    smooth = _running_mean(lsf, oversample)
    noise = _running_mean(sigma_lsf**2, oversample) / oversample  # variance of the mean
    above = np.abs(smooth) > _SUPPORT_SIGMAS * np.sqrt(noise)
    if not above.any():
        return None
    # the run around the peak, across gaps of up to 2 px (between a restored edge's
    # ringing lobes); a lone noise spike farther out is not support
    idx = np.flatnonzero(above)
    peak = int(np.argmax(np.abs(smooth)))
    gap = 2 * oversample
    k = int(np.searchsorted(idx, peak))
    k = min(k, idx.size - 1)
    lo_i = hi_i = k
    while lo_i > 0 and idx[lo_i] - idx[lo_i - 1] <= gap:
        lo_i -= 1
    while hi_i < idx.size - 1 and idx[hi_i + 1] - idx[hi_i] <= gap:
        hi_i += 1
    lo, hi = centres[idx[lo_i]], centres[idx[hi_i]]
    margin = max(2.0, 0.2 * (hi - lo))
    w = np.zeros_like(centres)
    w[(centres >= lo) & (centres <= hi)] = 1.0
    left = (centres < lo) & (centres > lo - margin)
    right = (centres > hi) & (centres < hi + margin)
    w[left] = 0.5 * (1.0 + np.cos(math.pi * (lo - centres[left]) / margin))
    w[right] = 0.5 * (1.0 + np.cos(math.pi * (centres[right] - hi) / margin))
    truncated = bool(lo - margin < centres[0] or hi + margin > centres[-1])
    return w, (float(lo), float(hi)), truncated


def _crossing(x, y, level, around):
    """The ``x`` where ``y`` crosses ``level``, the crossing nearest ``around``."""
    s = np.sign(y - level)
    idx = np.flatnonzero(s[:-1] * s[1:] <= 0)
    if idx.size == 0:
        return math.nan
    i = idx[np.argmin(np.abs(x[idx] - around))]
    y0, y1 = y[i], y[i + 1]
    t = 0.0 if y1 == y0 else (level - y0) / (y1 - y0)
    return float(x[i] + t * (x[i + 1] - x[i]))


def _fwhm(x, lsf):
    i = int(np.argmax(lsf))
    half = 0.5 * lsf[i]
    left = np.flatnonzero(lsf[:i] < half)
    right = np.flatnonzero(lsf[i:] < half)
    if left.size == 0 or right.size == 0:
        return math.nan
    a, b = left[-1], i + right[0]
    xl = x[a] + (half - lsf[a]) / (lsf[a + 1] - lsf[a]) * (x[a + 1] - x[a])
    xr = x[b - 1] + (half - lsf[b - 1]) / (lsf[b] - lsf[b - 1]) * (x[b] - x[b - 1])
    return float(xr - xl)


# ------------------------------------------------------------------------------- public
def measure_edge(
    image: np.ndarray,
    roi: tuple[int, int, int, int] | None = None,
    *,
    oversample: int = 4,
    frequency: np.ndarray | None = None,
    saturation: float | None = None,
) -> EdgeMeasurement:
    """The MTF and PTF along the normal of a straight edge (slanted-edge method).

    Parameters
    ----------
    image : array_like, (H, W)
        One plane of a frame, linear in the scene's radiance. NaN and inf pixels and
        pixels at or above ``saturation`` are left out.
    roi : (x0, y0, x1, y1), optional
        The region holding the edge, half-open frame pixels (``x`` the column). Default:
        the best region :func:`find_edges` finds.
    oversample : int
        ESF bins per pixel (ISO 12233: 4).
    frequency : array_like, optional
        Cycles per pixel to report, ``0 <= f < oversample / 2``; default 0 to 1 in steps
        of 0.01 (Nyquist and past it).
    saturation : float, optional
        Pixels at or above it are left out; default the integer type's maximum, none for
        floats.

    Returns
    -------
    EdgeMeasurement
        ``frequency``, ``mtf``, ``ptf``, ``esf``, ``lsf``, ``normal``, ``mtf_nyquist``,
        ``rer``, ``overshoot``, ``fwhm``, ``noise`` and more (see the class).

    Raises
    ------
    ValueError
        When the region holds no usable edge (named with the figure that fails: too few
        valid pixels, no step above the noise, an edge within a degree of the pixel grid,
        a region that holds too little on one side), or for bad arguments.

    Notes
    -----
    The method and its two corrections are in the module's doc. The MTF is that of the
    whole system along the normal: a motion's ``|H(f n)|`` times the optics' and the
    pixel aperture's, ``sinc(f cos a) sinc(f sin a)`` for a square pixel and a normal at
    angle ``a``. Accuracy: the module's doc.

    Examples
    --------
    A sharp half-plane, slanted by atan(0.1) = 5.7 degrees and sampled by square pixels:
    the MTF is the pixel's aperture along the normal.

    >>> import numpy as np
    >>> from scipy.special import erf
    >>> y, x = np.mgrid[0:96, 0:96].astype(float)
    >>> a = np.arctan(0.1)
    >>> d = (x - 47.5) * np.cos(a) + (y - 47.5) * np.sin(a)
    >>> edge = 0.5 * (1 + erf(d / (np.sqrt(2) * 0.8)))  # a Gaussian blur of 0.8 px
    >>> m = measure_edge(edge)
    >>> round(float(np.degrees(m.normal)), 2)
    5.71
    >>> truth = np.exp(-2 * (np.pi * 0.8 * 0.5) ** 2)  # the Gaussian's MTF at Nyquist
    >>> bool(abs(m.mtf_nyquist - truth) < 0.01)
    True

    References
    ----------
    .. [1] ISO 12233:2017, Annex D.
    .. [2] Burns, P. D. "Slanted-edge MTF for digital camera and scanner analysis." Proc.
       IS&T PICS Conference (2000): 135-138.
    """
    with single_threaded():
        return _measure_edge(image, roi, oversample, frequency, saturation)


def _measure_edge(image, roi, oversample, frequency, saturation) -> EdgeMeasurement:
    a = _as_plane(image)
    if isinstance(oversample, bool) or not isinstance(oversample, numbers.Integral):
        raise ValueError(f"oversample must be an integer in [2, 16], got {oversample!r}")
    oversample = int(oversample)
    if not 2 <= oversample <= 16:
        raise ValueError(f"oversample must be an integer in [2, 16], got {oversample}")
    step = 1.0 / oversample
    if frequency is None:
        freq = np.linspace(0.0, 1.0, 101)
    else:
        try:
            freq = np.atleast_1d(np.asarray(frequency, dtype=float))
        except (TypeError, ValueError):
            raise ValueError(f"frequency must be numbers (cycles/px), got {frequency!r}") from None
        if freq.ndim != 1 or not np.all(np.isfinite(freq)):
            raise ValueError("frequency must be a 1-D array of finite numbers")
        if freq.size and (freq.min() < 0 or freq.max() >= 0.5 / step):
            raise ValueError(
                f"frequency must lie in [0, {0.5 / step:g}) cycles/px for oversample "
                f"{oversample}, got [{freq.min():g}, {freq.max():g}]"
            )
    sat = _saturation_of(a, saturation)
    if roi is None:
        found, info = _search_edges(a, 64, 5, sat)
        if not found:
            why = _none_found(info, "the frame (find_edges)")
            raise ValueError(why if info["near_axis"] else f"{why}: give the region with roi")
        errors = []
        for cand in found:
            try:
                return measure_edge(
                    a, cand.roi, oversample=oversample, frequency=frequency, saturation=sat
                )
            except ValueError as exc:
                errors.append(f"{cand.roi}: {exc}")
        raise ValueError("no usable edge among the regions found: " + "; ".join(errors))
    x0, y0, x1, y1 = _check_roi(roi, a.shape)
    where = f"roi {(x0, y0, x1, y1)}"
    v = a[y0:y1, x0:x1].astype(np.float64)
    with np.errstate(invalid="ignore"):
        ok = np.isfinite(v) & ~(v >= sat)
    n_ok = int(ok.sum())
    if n_ok < _MIN_PIXELS:
        raise ValueError(
            f"{where} has {n_ok} valid pixels (need {_MIN_PIXELS}): NaN, inf or saturated"
        )
    # the edge is placed on the values scaled to about 1 (frames in any units, up to
    # float64's range, without overflow in the squares)
    offset = float(np.median(v[ok]))
    scale = float(np.ptp(v[ok])) or 1.0
    vs = (v - offset) / scale
    theta0, coherence, g2 = _structure_normal(vs, ok)
    if coherence < 0.3:
        raise ValueError(
            f"{where} holds no straight edge: the gradients' orientation coherence is "
            f"{coherence:.2f} (a straight edge gives ~1, noise ~0; need >= 0.3)"
        )
    yy, xx = np.nonzero(ok)
    xm, ym = 0.5 * (x1 - x0 - 1), 0.5 * (y1 - y0 - 1)
    xr, yr, vals = xx - xm, yy - ym, vs[ok]  # the scaled values throughout
    fit = _fit_edge(xr, yr, vs[ok], theta0, g2[ok])
    theta, c, b = fit["theta"], fit["c"], fit["b"]
    if b < 0:  # the fitted step falls along the normal: turn the normal round
        theta, c, b = theta + math.pi, -c, -b
    theta = math.atan2(math.sin(theta), math.cos(theta))
    d = xr * math.cos(theta) + yr * math.sin(theta) - c
    # a slanted edge puts its pixels at every phase of the pixel grid only if it crosses
    # one pixel or more of the grid along its length
    near = np.abs(d) < 2.0
    length = float(np.ptp(-xr[near] * math.sin(theta) + yr[near] * math.cos(theta)))
    off_axis = min(abs(math.remainder(theta, math.pi / 2)), math.pi / 4)
    if length * math.tan(off_axis) < 1.0:
        raise ValueError(
            f"{where}: the edge is {math.degrees(off_axis):.2f} degrees from the pixel grid, "
            f"so along its {length:.0f} px it crosses {length * math.tan(off_axis):.2f} px "
            "of the grid (need 1 or more for the ESF's bins); slant the edge by 2 degrees "
            "or more, or use a longer edge"
        )
    # two passes: the background's tilt from the pixels beyond 3 widths of the fitted
    # step, then again from beyond the LSF's window (an LSF with wide ringing or tails
    # would otherwise leak into the tilt and slope the plateaus)
    reach = (-3.0 * fit["s"] - 2.0, 3.0 * fit["s"] + 2.0)
    for _ in range(2):
        flat = vals - _background(d, xr, yr, vals, reach)
        centres, esf, counts, empty = _bin_esf(d, flat, step)
        if empty > 0.1:
            deg = math.degrees(theta) % 90.0
            off = min(deg, 90.0 - deg)
            raise ValueError(
                f"{where}: the edge is {off:.2f} degrees from the pixel grid and "
                f"{abs(45.0 - deg):.2f} from its diagonal, so its pixels fall in too few "
                f"phases for {oversample}x bins ({empty:.0%} of them empty); slant the "
                "edge by 2 degrees or more from both, or use a longer edge"
            )
        if centres[0] > -3.0 or centres[-1] < 3.0:
            left_out = v.size - n_ok
            raise ValueError(
                f"{where}: the edge lies too near the region's side (the ESF spans "
                f"{centres[0]:.1f} to {centres[-1]:.1f} px; need 3 px or more each side)"
                + (
                    f"; {left_out} of its {v.size} pixels were left out as saturated or "
                    "not finite (a clipped side has no plateau to measure)"
                    if left_out
                    else ""
                )
            )
        lsf = np.zeros_like(esf)
        lsf[1:-1] = (esf[2:] - esf[:-2]) / (2.0 * step)
        s_dark, s_bright = _noise(d, flat, centres, esf, lsf)
        floor = 1e-5 * abs(b)  # noise-free data: the support is then where the LSF is
        s_dark, s_bright = max(s_dark, floor), max(s_bright, floor)
        noise = math.sqrt(0.5 * (s_dark**2 + s_bright**2))
        # each bin's noise: the variance between the sides' as the ESF rises (photon
        # noise's variance is linear in the level)
        level = np.clip((esf - esf[0]) / (esf[-1] - esf[0] or 1.0), 0.0, 1.0)
        sigma_e = np.sqrt(s_dark**2 + (s_bright**2 - s_dark**2) * level)
        sigma_e = sigma_e / np.sqrt(np.maximum(counts, 1))
        sigma_l = np.zeros_like(esf)
        sigma_l[1:-1] = np.sqrt(sigma_e[2:] ** 2 + sigma_e[:-2] ** 2) / (2.0 * step)
        sigma_l[0], sigma_l[-1] = sigma_l[1], sigma_l[-2]
        win = _window(centres, lsf, np.maximum(sigma_l, 1e-300), oversample)
        if win is None:
            raise ValueError(
                f"{where} holds no edge above the noise (step {b * scale:.3g}, noise "
                f"{noise * scale:.3g} per pixel)"
            )
        w, support, truncated = win
        nz = np.flatnonzero(w > 0)
        reach = (float(centres[nz[0]]) - step, float(centres[nz[-1]]) + step)
    # the plateaus: the ESF outside the window, each side
    dark_sel, bright_sel = (centres < support[0]) & (w == 0), (centres > support[1]) & (w == 0)
    if not dark_sel.any():
        dark_sel = centres <= centres[0] + 1.0
    if not bright_sel.any():
        bright_sel = centres >= centres[-1] - 1.0
    dark, bright = float(esf[dark_sel].mean()), float(esf[bright_sel].mean())
    contrast = bright - dark
    if not contrast > 0:
        raise ValueError(
            f"{where}: no step between the plateaus ({dark * scale + offset:.3g}, "
            f"{bright * scale + offset:.3g})"
        )
    if contrast < 5.0 * noise:
        raise ValueError(
            f"{where}: the step ({contrast * scale:.3g}) is under 5x the noise "
            f"({noise * scale:.3g} per "
            "pixel): no usable edge"
        )
    resid = flat - np.interp(d, centres, esf)
    inside = (d >= support[0]) & (d <= support[1])
    scatter = float(np.sqrt(np.mean(resid[inside] ** 2))) if inside.any() else 0.0
    if scatter > 3.0 * noise and scatter > 0.02 * contrast:
        raise ValueError(
            f"{where}: near the edge the pixels scatter about the ESF {scatter / noise:.1f}x "
            "the noise: the region holds more than one edge, a curved edge or texture, or "
            "an edge sharper than the ESF's bins (choose a region with one straight edge)"
        )
    lw = lsf * w
    area = float(lw.sum() * step)
    lsf_n = lw / area
    centroid = float(np.sum(lsf_n * centres) * step)
    # the DFT at the frequencies asked for, the phase referred to the centroid
    phase = np.exp(-2j * math.pi * np.outer(freq, centres - centroid))
    spec = phase @ lsf_n * step
    corr = np.sinc(2.0 * freq * step) * np.sinc(freq * step)
    spec = spec / corr
    # its standard error: each ESF bin's noise e_j reaches the unnormalised DFT N(f)
    # through the two LSF bins around it, dN = e_j a_j(f) / 2 with
    # a_j = w[j-1] E[j-1] - w[j+1] E[j+1] (E the phase factors), and the spectrum
    # N / N(0) through N(0) too: b_j = (a_j(f) - spec(f) a_j(0)) / (2 N(0)). The MTF's
    # share is the part along the spectrum's phasor u (0 at f = 0, where the MTF is 1).
    wp = np.zeros(w.size + 2)
    wp[1:-1] = w
    d_lo = np.r_[centres[:1] - step, centres[:-1]] - centroid
    d_hi = np.r_[centres[1:], centres[-1:] + step] - centroid
    a = wp[None, :-2] * np.exp(-2j * math.pi * np.outer(freq, d_lo))
    a -= wp[None, 2:] * np.exp(-2j * math.pi * np.outer(freq, d_hi))
    a0 = wp[:-2] - wp[2:]
    raw = spec * corr  # the spectrum before the corrections
    b_j = (a - raw[:, None] * a0[None, :]) / (2.0 * area)
    u = np.exp(-1j * np.angle(raw))
    var = ((u[:, None] * b_j).real ** 2) @ sigma_e**2
    mtf_sigma = np.sqrt(var) / corr
    mtf = np.abs(spec)
    ptf = np.angle(spec)
    esf_n = (esf - dark) / contrast
    peak = float(centres[np.argmax(_running_mean(lw, oversample))])
    d50 = _crossing(centres, esf_n, 0.5, peak)
    rer = float(np.interp(d50 + 0.5, centres, esf_n) - np.interp(d50 - 0.5, centres, esf_n))
    inside = (centres >= support[0] - 2.0) & (centres <= support[1] + 2.0)
    overshoot = max(0.0, float(esf_n[inside & (centres > d50)].max(initial=1.0)) - 1.0)
    undershoot = max(0.0, -float(esf_n[inside & (centres < d50)].min(initial=0.0)))
    nyq = float(np.abs(np.exp(-1j * math.pi * (centres - centroid)) @ lsf_n * step))
    nyq /= float(np.sinc(2 * 0.5 * step) * np.sinc(0.5 * step))
    px, py = c * math.cos(theta) + xm + x0, c * math.sin(theta) + ym + y0
    return EdgeMeasurement(
        frequency=freq,
        mtf=mtf,
        mtf_sigma=mtf_sigma,
        ptf=ptf,
        distance=centres,
        esf=esf_n,
        lsf=lsf_n,
        window=w,
        normal=theta,
        normal_sigma=float(fit["theta_sigma"]),
        point=(float(px), float(py)),
        support=support,
        mtf_nyquist=nyq,
        rer=rer,
        overshoot=overshoot,
        undershoot=undershoot,
        fwhm=_fwhm(centres, _running_mean(lsf_n, max(1, oversample // 2))),
        noise=noise * scale,
        contrast=contrast * scale,
        snr=contrast / noise if noise > 0 else math.inf,
        roi=(x0, y0, x1, y1),
        oversample=oversample,
        pixels=n_ok,
        truncated=truncated,
    )


def _filled_rows(a: np.ndarray, r0: int, r1: int, sat: float) -> tuple[np.ndarray, np.ndarray]:
    """Rows ``r0:r1`` of the frame in float64, missing pixels (not finite, or at or above
    ``sat``) given the mean of their valid neighbours in 5 x 5 (read with two rows of
    margin, so the values are those of the whole frame filled at once, to rounding), and
    the mask of the missing ones."""
    from scipy.ndimage import uniform_filter

    h = a.shape[0]
    m0, m1 = max(r0 - 2, 0), min(r1 + 2, h)
    v = a[m0:m1].astype(np.float64)
    with np.errstate(invalid="ignore"):
        bad = ~np.isfinite(v) | (v >= sat)
    if bad.any():
        good = (~bad).astype(np.float64)
        v = np.where(bad, 0.0, v)
        mean = uniform_filter(v, 5) / np.maximum(uniform_filter(good, 5), 1e-12)
        v = np.where(bad, mean, v)
    return v[r0 - m0 : r1 - m0], bad[r0 - m0 : r1 - m0]


#: The noise estimate's most detail coefficients (a 4096^2 frame's all; larger frames a
#: regular subsample of whole rows).
_NOISE_COEFFICIENTS = 1 << 22


def _detail_noise(a: np.ndarray, sat: float) -> float:
    """The frame's noise: the median absolute diagonal Haar detail over 2 (Donoho's
    estimator), read in bands of rows (past :data:`_NOISE_COEFFICIENTS` coefficients,
    from every k-th pair of rows); at least ``1e-12`` of the filled frame's range, over all
    its rows (a noise-free frame's details are 0)."""
    h, w = a.shape
    hh, ww = (h // 2) * 2, (w // 2) * 2
    pairs = hh // 2
    every = max(1, math.ceil(pairs * (ww // 2) / _NOISE_COEFFICIENTS))
    band = max(1, (1 << 18) // max(w, 1))  # pairs of rows read at once (~4 MiB of float64)
    details, lo, hi = [], math.inf, -math.inf
    for p in range(0, pairs, band if every == 1 else every):
        n = min(band, pairs - p) if every == 1 else 1
        v, _ = _filled_rows(a, 2 * p, 2 * (p + n), sat)
        det = v[0::2, 0:ww:2] - v[0::2, 1:ww:2] - v[1::2, 0:ww:2] + v[1::2, 1:ww:2]
        details.append(np.abs(det).ravel())
        if every == 1:  # every pair of rows is read here: their range with them
            lo, hi = min(lo, float(v.min())), max(hi, float(v.max()))
    # the range over the rows not read above: an odd height's last row, or all the rows
    # of a subsampled frame
    for r0 in range(hh if every == 1 else 0, h, 2 * band):
        v, _ = _filled_rows(a, r0, min(h, r0 + 2 * band), sat)
        lo, hi = min(lo, float(v.min())), max(hi, float(v.max()))
    med = float(np.median(np.concatenate(details))) if details else 0.0
    return max(med / 2.0 / 0.6745, 1e-12 * ((hi - lo) + 1e-300))


def find_edges(
    image: np.ndarray,
    *,
    size: int = 64,
    count: int = 10,
    saturation: float | None = None,
) -> list[EdgeCandidate]:
    """Regions of a frame that hold one straight, slanted, high-contrast edge.

    Square regions of ``size`` px on a grid of half that step are scored by the
    structure tensor of their gradients: its coherence (1 for one straight edge, lower
    for corners, texture and noise) squared, times the step's height over the frame's
    noise. Regions whose edge is within 1.5 degrees of the pixel grid (too few phases
    for the ESF's bins) or of its diagonal, off the region's centre, or with over 10 %
    invalid pixels are skipped; overlapping regions keep the best. The gradients are
    taken in units of the frame's noise, so the search is the same for a frame in any
    units (``1e-300`` to ``1e300``).

    Parameters
    ----------
    image : array_like, (H, W)
    size : int
        The regions' side, px (>= 16). A frame narrower than that (but 16 px or more)
        is searched with regions of its smaller side.
    count : int
        At most this many regions, best first.
    saturation : float, optional
        As for :func:`measure_edge`.

    Returns
    -------
    list of EdgeCandidate
        Empty when no region qualifies (:func:`measure_edge` without a ``roi`` then says
        why, e.g. an edge found within 1.5 degrees of the grid).

    Examples
    --------
    >>> import numpy as np
    >>> from scipy.special import erf
    >>> y, x = np.mgrid[0:128, 0:128]
    >>> frame = 0.5 * (1 + erf((x - 64 + 0.1 * (y - 64)) / 2.0))
    >>> best = find_edges(frame)[0]
    >>> round(float(np.degrees(best.normal)), 0), best.coherence > 0.9
    (6.0, True)
    """
    return _find_edges_info(image, size, count, saturation)[0]


def _find_edges_info(image, size, count, saturation) -> tuple[list[EdgeCandidate], dict]:
    """:func:`find_edges`, and the ``info`` that :func:`_none_found` words when it finds
    nothing (for ``dynmtf measure``)."""
    a = _as_plane(image)
    return _search_edges(a, size, count, _saturation_of(a, saturation))


#: :func:`find_edges` skips regions whose edge lies within this many degrees of the pixel
#: grid or of its diagonal.
_AXIS_DEG = 1.5


def _search_edges(a: np.ndarray, size, count, sat: float) -> tuple[list[EdgeCandidate], dict]:
    """:func:`find_edges` on the plane ``a``: ``(candidates, info)``, ``info`` holding the
    region side searched (``"size"``), the number of regions that were a usable edge but
    for their angle (``"near_axis"``) and the best of these one's angle from the grid and
    from its diagonal, degrees (``"grid_deg"``, ``"diagonal_deg"``), for
    :func:`_none_found`."""
    size, count = int(size), int(count)
    if size < 16:
        raise ValueError(f"size must be at least 16 px, got {size}")
    if count < 1:
        raise ValueError(f"count must be at least 1, got {count}")
    h, w = a.shape
    size = min(size, h, w)  # a small frame: regions of its smaller side
    info: dict = {"size": size, "near_axis": 0, "frame": (w, h)}
    if size < 16:
        return [], info
    # the frame is read in bands of rows, each converted and filled on its own (a 16k^2
    # frame in float64 would be 2 GiB, its nine integral images 18 GiB): every figure
    # below is the one the whole frame would give
    noise = _detail_noise(a, sat)
    half = size // 2
    out = []
    best_axis = -math.inf
    xs = np.arange(w)[None, :]
    for y0 in range(0, h - size + 1, half):
        # the strip's filled values with a row of margin each side for the gradients
        r0, r1 = max(y0 - 1, 0), min(y0 + size + 1, h)
        v, bad = _filled_rows(a, r0, r1, sat)
        gy, gx = np.gradient(v)
        inner = slice(y0 - r0, y0 - r0 + size)
        # in units of the noise before any square: at most 1e12 (the noise is at least
        # 1e-12 of the range), so that neither 1e300 overflows nor 1e-300 underflows
        gx, gy, bad = gx[inner] / noise, gy[inner] / noise, bad[inner]
        g2 = gx * gx + gy * gy  # weights for where the edge lies (noise is spread evenly)
        ys = np.arange(y0, y0 + size)[:, None]
        # per column of the strip, the sums over its rows; a region's sum is then a
        # difference of the running sums along the row
        sums = {
            key: np.concatenate([[0.0], np.cumsum(q.sum(axis=0))])
            for key, q in (
                ("xx", gx * gx),
                ("yy", gy * gy),
                ("xy", gx * gy),
                ("gx", gx),
                ("gy", gy),
                ("bad", bad.astype(np.float64)),
                ("g2", g2),
                ("sx", g2 * xs),
                ("sy", g2 * ys),
            )
        }
        for x0 in range(0, w - size + 1, half):

            def box(key, x0=x0, sums=sums):
                s = sums[key]
                return s[x0 + size] - s[x0]

            if box("bad") > 0.1 * size * size:
                continue
            jxx, jyy, jxy = box("xx"), box("yy"), box("xy")
            tr = jxx + jyy
            if tr <= 0:
                continue
            coh = math.sqrt((jxx - jyy) ** 2 + 4 * jxy**2) / tr
            theta = 0.5 * math.atan2(2 * jxy, jxx - jyy)
            if not coh >= 0.5:  # NaN (a non-finite square) fails too
                continue
            g = box("g2")
            cx, cy = box("sx") / g, box("sy") / g  # where the gradients are, on average
            if math.hypot(cx - (x0 + half - 0.5), cy - (y0 + half - 0.5)) > size / 4:
                continue
            # the step's height in noise units: the summed gradient (noise averages out)
            # over the edge's length across the region
            gsx, gsy = box("gx"), box("gy")
            contrast = math.hypot(gsx, gsy) / size
            if contrast < 5:
                continue
            score = coh * coh * contrast
            deg = math.degrees(theta) % 90.0
            grid, diagonal = min(deg, 90.0 - deg), abs(45.0 - deg)
            if min(grid, diagonal) < _AXIS_DEG:  # an edge, but too few phases for the bins
                info["near_axis"] += 1
                if score > best_axis:
                    best_axis = score
                    info.update(grid_deg=grid, diagonal_deg=diagonal, roi=(x0, y0))
                continue
            if gsx * math.cos(theta) + gsy * math.sin(theta) < 0:
                theta += math.pi
            out.append(
                EdgeCandidate(
                    roi=(x0, y0, x0 + size, y0 + size),
                    normal=math.atan2(math.sin(theta), math.cos(theta)),
                    coherence=float(coh),
                    contrast=contrast * noise,
                    score=float(score),
                )
            )
    out.sort(key=lambda c: -c.score)
    kept: list[EdgeCandidate] = []
    for cand in out:
        x0, y0, x1, y1 = cand.roi
        if all(
            min(x1, k.roi[2]) - max(x0, k.roi[0]) <= 0 or min(y1, k.roi[3]) - max(y0, k.roi[1]) <= 0
            for k in kept
        ):
            kept.append(cand)
        if len(kept) >= count:
            break
    return kept, info


def _none_found(info: dict, where: str) -> str:
    """Why :func:`_search_edges` found no region in ``where`` (e.g. "the frame" or a file
    name), from its ``info``."""
    w, h = info["frame"]
    if info["size"] < 16:
        return f"{where} is {w} x {h} px: too small to search for an edge (16 px or more each way)"
    if info["near_axis"]:
        x0, y0 = info["roi"]
        return (
            f"an edge was found in {where} ({info['near_axis']} region(s) of {info['size']} "
            f"px, the best at x0 {x0}, y0 {y0}) but it lies within {_AXIS_DEG} degrees of "
            f"the pixel grid or its diagonal ({info['grid_deg']:.2f} degrees from the grid, "
            f"{info['diagonal_deg']:.2f} from the diagonal), so its pixels fall in too few "
            "phases for the ESF's bins; slant the edge by 2 degrees or more from both"
        )
    return f"no straight edge found in {where} (regions of {info['size']} px)"
