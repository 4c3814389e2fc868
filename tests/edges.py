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
"""

from __future__ import annotations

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
