"""Edge frames made independently of dynmtf: a half-plane's exact pixel coverage, averaged
over a motion's path, with Poisson noise.

A square pixel of side 1 centred at ``p`` covers the fraction ``1 - F(e - p.n)`` of the
half-plane ``{u : u.n > e}``, ``F`` the distribution function of ``u.n`` for ``u``
uniform on the square: the sum of two uniforms of widths ``|cos a|`` and ``|sin a|`` (a
trapezoid), in closed form below. This is exactly what binning an 8x (or any) canvas of
exact-area sub-pixels gives, since the sub-pixels' areas add up to the pixel's
(:func:`canvas_coverage` does it the long way, and a test checks the two agree). The
motion moves the half-plane by ``r(t)``: only ``s(t) = r(t).n`` matters, so the blurred
pixel is the mean of the coverage over ``s`` at ``samples`` instants of the exposure
(midpoints), and the true MTF along the normal is ``|mean exp(-2 pi i f s)|`` times the
pixel's ``|sinc(f cos a) sinc(f sin a)|``.

:func:`edge_frame_system` adds a smaller pixel aperture (a fill factor) and a
diffraction-limited lens: the pixel's offsets along the normal and the lens's LSF (the Airy
pattern integrated along the edge, from the Bessel function ``J1``) are convolved on a
1/64 px grid, so the lens enters through its PSF, not through an OTF formula.
"""

from __future__ import annotations

import functools
import math

import numpy as np


def trapezoid_cdf(x, a: float, b: float):
    """``P(U1 + U2 <= x)``, ``U1 ~ U(-a/2, a/2)``, ``U2 ~ U(-b/2, b/2)``, ``a, b >= 0``."""
    a, b = max(a, b), min(a, b)
    x = np.asarray(x, dtype=float)
    if b < 1e-15:
        return np.clip(x / a + 0.5, 0.0, 1.0)
    lo, mid = 0.5 * (a + b), 0.5 * (a - b)
    out = np.where(x < -mid, (x + lo) ** 2 / (2 * a * b), (x + 0.5 * a) / a)
    out = np.where(x >= mid, 1.0 - (lo - x) ** 2 / (2 * a * b), out)
    return np.where(x < -lo, 0.0, np.where(x >= lo, 1.0, out))


def path(te, samples, *, drift=0.0, drift_angle=0.0, vibrations=()):
    """``r(t)`` at the midpoints of ``samples`` equal slices of ``[0, te]``: a drift of
    ``drift`` px over the exposure along ``drift_angle``, plus vibrations ``(D, nu, phi,
    angle)`` as ``D cos(2 pi nu t + phi)`` along ``angle`` (dynmtf's conventions)."""
    t = (np.arange(samples) + 0.5) / samples * te
    x = drift * t / te * math.cos(drift_angle)
    y = drift * t / te * math.sin(drift_angle)
    for D, nu, phi, ang in vibrations:
        s = D * np.cos(2 * math.pi * nu * t + phi)
        x = x + s * math.cos(ang)
        y = y + s * math.sin(ang)
    return x, y


def edge_frame(shape, normal, rx, ry, *, centre=None, dark=0.2, bright=0.8):
    """The blurred edge, noise-free, ``dark`` to ``bright`` (bright where ``u.n > e``);
    ``centre`` a point of the edge at ``t = 0`` (default the frame's middle)."""
    h, w = shape
    cy, cx = ((h - 1) / 2, (w - 1) / 2) if centre is None else centre
    c, s = math.cos(normal), math.sin(normal)
    y, x = np.mgrid[0:h, 0:w].astype(float)
    d = (x - cx) * c + (y - cy) * s  # the pixel centre's distance to the edge
    shift = np.asarray(rx) * c + np.asarray(ry) * s
    cover = np.zeros(shape)
    for sk in shift:  # the half-plane moved by r(t): its edge at e + s
        cover += 1.0 - trapezoid_cdf(sk - d, abs(c), abs(s))
    cover /= len(shift)
    return dark + (bright - dark) * cover


def canvas_coverage(shape, normal, factor=8, centre=None):
    """The unblurred edge's coverage the long way: a ``factor`` x canvas of exact-area
    sub-pixels (side ``1/factor``), binned to pixels."""
    h, w = shape
    cy, cx = ((h - 1) / 2, (w - 1) / 2) if centre is None else centre
    c, s = math.cos(normal), math.sin(normal)
    sub = (np.arange(factor) + 0.5) / factor - 0.5
    y, x = np.mgrid[0:h, 0:w].astype(float)
    total = np.zeros(shape)
    for dy in sub:
        for dx in sub:
            d = (x + dx - cx) * c + (y + dy - cy) * s
            total += 1.0 - trapezoid_cdf(-d * factor, abs(c), abs(s))
    return total / factor**2


def true_mtf(f, normal, rx, ry):
    """``|mean exp(-2 pi i f s)| |sinc(f cos a) sinc(f sin a)|`` (see the module doc)."""
    shift = np.asarray(rx) * math.cos(normal) + np.asarray(ry) * math.sin(normal)
    f = np.asarray(f, dtype=float)
    motion = np.abs(np.exp(-2j * math.pi * np.outer(f, shift)).mean(axis=1))
    return motion * np.abs(np.sinc(f * math.cos(normal)) * np.sinc(f * math.sin(normal)))


def poisson(frame, snr, seed=0, dark=0.2, bright=0.8):
    """Poisson noise with the electrons scaled so that ``(bright - dark) / sigma = snr`` at
    the mid level."""
    mid = 0.5 * (dark + bright)
    electrons = (snr / (bright - dark)) ** 2 * mid  # sigma at mid = sqrt(e mid) / e
    rng = np.random.default_rng(seed)
    return rng.poisson(frame * electrons) / electrons


def airy_lsf(u, cutoff: float, v_max: float = 200.0, dv: float = 1.0 / 32.0):
    """The line spread function of a diffraction-limited circular pupil at the distances
    ``u`` (px), unnormalised: the Airy pattern ``(2 J1(x) / x)^2``, ``x = pi fc r`` (first
    zero at ``r = 1.22 / fc``, ``fc`` the cut-off in cycles/px), integrated along the edge by
    the trapezoid rule out to ``v_max`` px (the pattern's tail beyond holds ~1e-6)."""
    from scipy.special import j1

    u = np.abs(np.asarray(u, dtype=float))
    v = np.arange(0.0, v_max + dv / 2, dv)
    out = np.empty(u.shape)
    for i0 in range(0, u.size, 256):
        uu = u.ravel()[i0 : i0 + 256, None]
        x = math.pi * cutoff * np.hypot(uu, v[None, :])
        with np.errstate(invalid="ignore", divide="ignore"):
            i = np.where(x > 1e-8, (2.0 * j1(x) / x) ** 2, 1.0)
        out.ravel()[i0 : i0 + 256] = 2.0 * np.trapezoid(i, v, axis=1)
    return out


def _convolved(cdf: np.ndarray, density: np.ndarray) -> np.ndarray:
    """A distribution function on a grid convolved with a density (odd length, summing to
    1) on the same grid, its ends held (0 and 1) beyond the grid."""
    k = density.size // 2
    return np.convolve(np.pad(cdf, k, mode="edge"), density[::-1], mode="valid")


@functools.cache
def _airy_lsf_grid(cutoff: float, reach: float, step: float) -> np.ndarray:
    """The Airy LSF on ``-reach .. reach`` at ``step``, summing to 1."""
    lsf = airy_lsf(np.arange(-reach, reach + step / 2, step), cutoff)
    return lsf / lsf.sum()


def edge_frame_system(
    shape,
    normal,
    rx,
    ry,
    *,
    aperture=1.0,
    cutoff=None,
    sigma=None,
    dark=0.2,
    bright=0.8,
    reach=64.0,
):
    """:func:`edge_frame` through a square pixel aperture of side ``aperture`` px (the fill
    factor ``aperture^2``) and, with ``cutoff``, a diffraction-limited lens of that cut-off
    (cycles/px), its PSF the Airy pattern out to ``reach`` px, or with ``sigma`` a Gaussian
    lens (its LSF the normal density of that deviation, px).

    Along the normal a pixel integrates the edge's profile over the aperture's offsets
    ``U`` (the trapezoid of widths ``a |cos|``, ``a |sin|``) and the lens adds ``O``, of
    density the Airy pattern's LSF; the pixel is ``1 - P(U + O <= s - d)`` averaged over the
    path's shifts ``s``. ``P`` is the trapezoid's distribution convolved with the LSF on a
    1/64 px grid."""
    h, w = shape
    cy, cx = (h - 1) / 2, (w - 1) / 2
    c, s = math.cos(normal), math.sin(normal)
    step = 1.0 / 64.0
    x = np.arange(-reach - 4.0, reach + 4.0 + step / 2, step)
    cdf = trapezoid_cdf(x, aperture * abs(c), aperture * abs(s))
    if cutoff is not None:
        cdf = _convolved(cdf, _airy_lsf_grid(float(cutoff), float(reach), step))
    if sigma is not None:
        half = math.ceil(8.0 * sigma / step)
        o = np.arange(-half, half + 1) * step
        lsf = np.exp(-0.5 * (o / sigma) ** 2)
        cdf = _convolved(cdf, lsf / lsf.sum())
    y, xx = np.mgrid[0:h, 0:w].astype(float)
    d = (xx - cx) * c + (y - cy) * s
    shift = np.asarray(rx) * c + np.asarray(ry) * s
    cover = np.zeros(shape)
    for sk in shift:
        cover += 1.0 - np.interp(sk - d, x, cdf, left=0.0, right=1.0)
    cover /= len(shift)
    return dark + (bright - dark) * cover
