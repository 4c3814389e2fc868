r"""The blur as a kernel on the pixel grid: the pixel kernel and the band-limited kernel.

A motion blurs a frame by its continuous path density ``p`` (:mod:`dynmtf.mtf.model`). On a
pixel grid two discrete kernels describe it, and they differ in how the sharp frame is
taken between pixel centres:

**the pixel kernel** (:func:`pixel_kernel`, the default of :func:`psf`)
    the sharp frame interpolated *bilinearly* between pixel centres, shifted along the
    path and averaged over the exposure (shift-and-add with bilinear interpolation),
    sampled at the pixel centres. Its weights are

    .. math::  k(n) = \frac{1}{t_e}\int_0^{t_e}
               \Lambda\big(n_x - x(t)\big)\,\Lambda\big(n_y - y(t)\big)\,dt,
               \qquad \Lambda(u) = \max(0, 1 - |u|),

    the path integrated over the footprint of a tent-shaped pixel. It is
    **non-negative**, sums to 1, its centroid is the path's mean displacement *exactly*
    (``sum_n n Lambda(n - x) = x``), and it is compact: the path's box plus one pixel.
    Richardson–Lucy needs exactly these properties (its multiplicative update assumes
    ``H x >= 0`` for ``x >= 0``). Its transfer function is
    ``K(f) = sum_k H(f + k) sinc^2(fx + kx) sinc^2(fy + ky)``: ``H`` seen through linear
    interpolation, equal to 1 for no motion.
**the band-limited kernel** (``psf(..., kind="band-limited")``)
    samples of ``p`` convolved with the ideal low-pass (sinc) kernel: the kernel whose
    DFT is the OTF sampled on the grid, i.e. what an FFT filter built from
    :meth:`dynmtf.mtf.Motion.otf_grid` applies. It is *not* compact: its tails decay like
    1/distance and alternate in sign, and a sharp path (a long oblique drift) gives it
    large negative lobes (-0.49 of negative mass for a 30 px drift at 30 degrees plus a
    3 px vibration). It is exact only as the periodic kernel of a given FFT grid.

Computation of the pixel kernel
-------------------------------
The path is taken as piecewise linear between samples: exact for a
:class:`dynmtf.mtf.Trajectory`; for a :class:`dynmtf.mtf.Motion` the drift is exact and
vibrations are
sampled so that the interpolant is within ``tol`` pixels of the path
(``max|r''| dt^2 / 8 <= tol``). Along each linear piece the integral is exact: the piece
is split where ``x`` or ``y`` crosses an integer; on each sub-piece the four tent weights
are products of two linear functions of time, integrated exactly by Simpson's rule. A
kernel value changes by at most ``2 tol`` times the local mass when the path moves by
``tol``, so the kernel is accurate to ``~1e-4`` of its peak at the default ``tol = 1e-5``.

Jitter, random-phase vibrations and the static parts of a :class:`dynmtf.mtf.System` (optics,
detector aperture) are further displacements independent of the path's time: their
densities (Gaussian, the arcsine law of ``D cos(phase)`` for a vibration of unknown phase,
the Airy pattern truncated at :meth:`dynmtf.mtf.DiffractionOptics.radius` and renormalised, the
aperture square) are convolved with the path on a grid ``_FINE`` times finer (the path
splatted there exactly with the fine tent), and the sum is sampled with the pixel tent.
Each density and the path are splatted there with the fine tent, which adds a variance of
``1 / (6 q^2)`` px^2 per axis (``q = 32``: 1.6e-4; the densities' own shapes are exact).

References
----------
.. [1] Xu, Y. et al. "Analysis of Dynamic Modulation Transfer Function for Complex Image
   Motion." Sensors 19 (2019): 5142. doi:10.3390/s19235142.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba as nb
import numpy as np

from .protocol import check_model
from .system import DiffractionOptics, GaussianOptics
from .trajectory import Trajectory

__all__ = ["Kernel", "band_limited_kernel", "pixel_kernel", "psf"]

#: Sub-pixel resolution of the fine grid used when static densities are convolved in (at
#: most; less when the kernel is so large that the fine grid would exceed _FINE_CELLS).
_FINE = 32
_FINE_CELLS = 1 << 23
#: Most linear pieces a sampled path may have (memory: 16 bytes a vertex).
MAX_PIECES = 1 << 23
#: Most cells a kernel may have (512 MiB of float64).
MAX_CELLS = 1 << 26


class Kernel(NamedTuple):
    """A blur kernel on the pixel grid.

    ``weights`` is float64 ``(ky, kx)``, non-negative, summing to 1; ``origin`` the
    ``(row, column)`` index of displacement 0; ``error_bound`` a bound (pixels) on how far
    the piecewise-linear path used lies from the model's path (0: exact).

    Examples
    --------
    >>> from dynmtf.mtf import Linear, Motion
    >>> k = pixel_kernel(Motion(1.0, Linear(4.0)))
    >>> round(float(k.weights.sum()), 12), bool(k.weights.min() >= 0)
    (1.0, True)
    """

    weights: np.ndarray
    origin: tuple[int, int]
    error_bound: float


# ------------------------------------------------------------------ exact tent splat
@nb.njit(cache=True, inline="always")
def _deposit(out, ix, iy, ax, bx, ay, by, mass):  # pragma: no cover - compiled
    """Add ``mass`` times the exact averages of the four tent weights over a sub-piece on
    which the fractional positions run linearly from ``(ax, ay)`` to ``(bx, by)`` (each in
    [0, 1], relative to the cell ``(ix, iy)``): Simpson's rule, exact for the quadratic
    products."""
    mx = 0.5 * (ax + bx)
    my = 0.5 * (ay + by)
    s = mass / 6.0
    w11 = s * (ax * ay + 4.0 * mx * my + bx * by)
    w10 = s * (ax + 4.0 * mx + bx) - w11  # x weight times (1 - y weight)
    w01 = s * (ay + 4.0 * my + by) - w11
    w00 = mass - w10 - w01 - w11
    out[iy, ix] += w00
    out[iy, ix + 1] += w10
    out[iy + 1, ix] += w01
    out[iy + 1, ix + 1] += w11


@nb.njit(inline="always")
def _first_crossing(x0, dx):  # pragma: no cover - compiled
    """Along ``x0 + s dx``: the first integer ``k`` crossed for ``s > 0``, the step to the
    next one (+-1), and the parameter ``s = (k - x0) / dx`` of the crossing (inf, never,
    when ``dx = 0``)."""
    if dx > 0.0:
        k = math.floor(x0) + 1.0
        return k, 1.0, (k - x0) / dx
    if dx < 0.0:
        k = math.ceil(x0) - 1.0
        return k, -1.0, (k - x0) / dx
    return 0.0, 0.0, math.inf


@nb.njit(cache=True)
def _splat_pieces(xs, ys, masses, out):  # pragma: no cover - compiled
    """Add the exact tent integral of the piecewise-linear path through the vertices
    ``(xs[j], ys[j])`` (array coordinates: column, row), piece ``j`` carrying ``masses[j]``
    spread uniformly in time, to ``out``. Every vertex must lie inside
    ``[0, kx - 1) x [0, ky - 1)``."""
    for j in range(masses.shape[0]):
        x0 = xs[j]
        y0 = ys[j]
        dx = xs[j + 1] - x0
        dy = ys[j + 1] - y0
        mass = masses[j]
        if dx == 0.0 and dy == 0.0:
            ix = math.floor(x0)
            iy = math.floor(y0)
            fx = x0 - ix
            fy = y0 - iy
            _deposit(out, ix, iy, fx, fx, fy, fy, mass)
            continue
        # the next parameter at which x (y) crosses an integer
        kx, stepx, sx = _first_crossing(x0, dx)
        ky, stepy, sy = _first_crossing(y0, dy)
        s = 0.0
        while s < 1.0:
            t = min(sx, sy, 1.0)
            if t > s:
                xm = x0 + 0.5 * (s + t) * dx
                ym = y0 + 0.5 * (s + t) * dy
                ix = math.floor(xm)
                iy = math.floor(ym)
                ax = min(max(x0 + s * dx - ix, 0.0), 1.0)
                bx = min(max(x0 + t * dx - ix, 0.0), 1.0)
                ay = min(max(y0 + s * dy - iy, 0.0), 1.0)
                by = min(max(y0 + t * dy - iy, 0.0), 1.0)
                _deposit(out, ix, iy, ax, bx, ay, by, mass * (t - s))
            if sx <= t:
                kx += stepx
                sx = (kx - x0) / dx
            if sy <= t:
                ky += stepy
                sy = (ky - y0) / dy
            s = t


def splat_path(x: np.ndarray, y: np.ndarray, masses: np.ndarray) -> Kernel:
    """Exact tent integral of a piecewise-linear path (see the module doc).

    Parameters
    ----------
    x, y : (n + 1,) float arrays
        Vertices of the path, pixels.
    masses : (n,) float array, >= 0
        The share of the exposure spent on each piece (summing to 1); ``n = 0`` with
        one vertex is a point.

    Returns
    -------
    Kernel
        Weights summing to ``masses.sum()`` (1 for an exposure), exact up to rounding.
    """
    x = np.ascontiguousarray(x, dtype=np.float64)
    y = np.ascontiguousarray(y, dtype=np.float64)
    masses = np.ascontiguousarray(masses, dtype=np.float64)
    cx = math.floor(min(0.0, float(x.min())))
    cy = math.floor(min(0.0, float(y.min())))
    kx = math.floor(max(0.0, float(x.max()))) - cx + 2
    ky = math.floor(max(0.0, float(y.max()))) - cy + 2
    out = np.zeros((ky, kx))
    if masses.size == 0:
        masses = np.ones(1)
        x, y = np.repeat(x[:1], 2), np.repeat(y[:1], 2)
    _splat_pieces(x - cx, y - cy, masses, out)
    np.maximum(out, 0.0, out=out)  # rounding of the subtractions in _deposit
    return Kernel(out, (-cy, -cx), 0.0)


# ------------------------------------------------------------------ the model's path
def _parts(model):
    """``(motion, optics, detector)`` of a Motion, Trajectory or System."""
    model = check_model(model)
    return model.motion, model.optics, model.detector


def path_vertices(motion, *, tol: float = 1e-5, unknown_phase: bool = False):
    """Vertices and piece masses of the piecewise-linear path used for ``motion``.

    A :class:`dynmtf.mtf.Trajectory` is its own samples (exact). For a
    :class:`dynmtf.mtf.Motion` the
    drift is one piece; vibrations are sampled on a uniform time grid fine enough that the
    interpolant is within ``tol`` pixels of the path (capped at :data:`MAX_PIECES`; the
    bound then achieved is returned). With ``unknown_phase`` the vibrations are left out:
    their phase-averaged displacement is a static density (see :func:`pixel_kernel`).

    Returns
    -------
    x, y, masses, bound
    """
    if isinstance(motion, Trajectory):  # a measured path: its own samples, exact
        w = np.diff(motion.t) / motion.exposure
        return motion.x, motion.y, w, 0.0
    te = motion.exposure
    moving = [] if unknown_phase else [v for v in motion.vibrations if v.amplitude > 0]
    accel = sum(v.amplitude * (2 * math.pi * v.frequency) ** 2 for v in moving)
    if accel == 0.0:
        t = np.array([0.0, te])
        bound = 0.0
    else:
        n = math.ceil(te / math.sqrt(8.0 * tol / accel))
        n = int(min(max(n, 1), MAX_PIECES))
        t = np.linspace(0.0, te, n + 1)
        bound = accel * (te / n) ** 2 / 8.0
    x = np.zeros_like(t)
    y = np.zeros_like(t)
    if motion.linear is not None:
        s = motion.linear.velocity * t
        x += s * math.cos(motion.linear.angle)
        y += s * math.sin(motion.linear.angle)
    for v in motion.vibrations if not unknown_phase else ():
        s = v.amplitude * np.cos(2 * math.pi * v.frequency * t + v.phase)
        x += s * math.cos(v.angle)
        y += s * math.sin(v.angle)
    masses = np.full(t.size - 1, 1.0 / (t.size - 1))
    return x, y, masses, bound


# ------------------------------------------------------------------ static densities
def _axis_masses(lo: float, hi: float, cdf, q: int) -> tuple[np.ndarray, int]:
    """Masses of a 1-D density on the fine lattice ``i / q`` (tent-weighted, i.e. the density
    splatted linearly), for support ``[lo, hi]``; returns the masses and the index of 0."""
    i0 = math.floor(lo * q) - 1
    i1 = math.ceil(hi * q) + 1
    edges = np.linspace(lo, hi, 8 * (i1 - i0) + 2)
    c = cdf(edges)
    mass = np.diff(c)
    mid = 0.5 * (edges[1:] + edges[:-1]) * q
    out = np.zeros(i1 - i0 + 2)
    base = np.floor(mid).astype(int)
    frac = mid - base
    np.add.at(out, base - i0, mass * (1 - frac))
    np.add.at(out, base - i0 + 1, mass * frac)
    return out, -i0


def _line_density(cdf, reach: float, angle: float, q: int) -> tuple[np.ndarray, tuple[int, int]]:
    """A 1-D density of displacements ``s u(angle)`` (``s`` with the given CDF on
    ``[-reach, reach]``) on the fine grid, splatted bilinearly."""
    n = max(64, int(16 * q * reach) + 2)
    edges = np.linspace(-reach, reach, n + 1)
    mass = np.diff(cdf(edges))
    mid = 0.5 * (edges[1:] + edges[:-1])
    return _points(mid * math.cos(angle), mid * math.sin(angle), mass, q)


def _points(px, py, mass, q: int) -> tuple[np.ndarray, tuple[int, int]]:
    """Point masses at ``(px, py)`` pixels splatted bilinearly on the fine grid."""
    gx, gy = np.asarray(px) * q, np.asarray(py) * q
    cx = math.floor(min(0.0, gx.min())) - 1
    cy = math.floor(min(0.0, gy.min())) - 1
    out = np.zeros(
        (math.floor(max(0.0, gy.max())) - cy + 3, math.floor(max(0.0, gx.max())) - cx + 3)
    )
    ix, iy = np.floor(gx).astype(int), np.floor(gy).astype(int)
    fx, fy = gx - ix, gy - iy
    for dy, wy in ((0, 1 - fy), (1, fy)):
        for dx, wx in ((0, 1 - fx), (1, fx)):
            np.add.at(out, (iy + dy - cy, ix + dx - cx), mass * wy * wx)
    return out, (-cy, -cx)


def _gauss_cdf(sigma: float):
    from scipy import special

    return lambda s: special.ndtr(np.asarray(s) / sigma)


def _static_densities(motion, optics, detector, unknown_phase: bool, q: int):
    """The displacement densities independent of time, each ``(masses, origin)`` on the
    fine grid of spacing ``1/q`` pixel."""
    from scipy import special

    out = []
    iso = 0.0  # isotropic Gaussian variance: jitter and Gaussian optics together
    jitter = motion.jitter
    if jitter is not None and jitter.sigma > 0:
        if jitter.angle is None:
            iso += jitter.sigma**2
        else:
            s = jitter.sigma
            out.append(_line_density(_gauss_cdf(s), 6.0 * s, jitter.angle, q))
    if isinstance(optics, GaussianOptics):
        iso += optics.sigma_px**2
    if iso > 0:
        s = math.sqrt(iso)
        m1, o1 = _axis_masses(-6.0 * s, 6.0 * s, _gauss_cdf(s), q)
        out.append((np.outer(m1, m1), (o1, o1)))
    if unknown_phase:
        for v in motion.vibrations:
            if v.amplitude > 0:
                d = v.amplitude

                def arcsine(s, d=d):
                    return 0.5 + np.arcsin(np.clip(np.asarray(s) / d, -1.0, 1.0)) / math.pi

                out.append(_line_density(arcsine, d, v.angle, q))
    if isinstance(optics, DiffractionOptics):
        r = optics.radius()
        g = np.arange(-math.ceil(r * q), math.ceil(r * q) + 1) / q
        rr = np.hypot(g[:, None], g[None, :])
        k = math.pi * optics.cutoff * rr  # pi r / (lambda N): the first zero at 1.22 lambda N
        with np.errstate(invalid="ignore", divide="ignore"):
            a = np.where(k > 1e-12, (2 * special.j1(k) / k) ** 2, 1.0)
        a[rr > r] = 0.0
        out.append((a / a.sum(), (g.size // 2, g.size // 2)))
    if detector is not None:
        half = 0.5 * detector.aperture

        def box(s):
            return np.clip((np.asarray(s) + half) / (2 * half), 0.0, 1.0)

        m1, o1 = _axis_masses(-half, half, box, q)
        out.append((np.outer(m1, m1), (o1, o1)))
    return out


def _static_reach(motion, optics, detector, unknown_phase: bool) -> float:
    """How far, pixels, the time-independent displacements reach (0: there are none)."""
    reach = 0.0
    jitter = motion.jitter
    if jitter is not None:
        reach += 6.0 * jitter.sigma
    if unknown_phase:
        reach += sum(v.amplitude for v in motion.vibrations)
    if optics is not None:
        reach += optics.radius() * (1.5 if isinstance(optics, GaussianOptics) else 1.0)
    if detector is not None:
        reach += 0.5 * detector.aperture
    return reach


def _tent_matrix(n_fine: int, origin: int, q: int) -> tuple[np.ndarray, int]:
    """Rows: the pixel tent ``Lambda(n - (i - origin)/q)`` over the fine samples ``i``, for
    every pixel ``n`` it reaches; returns the matrix and the row index of pixel 0."""
    lo = math.floor(-origin / q) - 1
    hi = math.ceil((n_fine - 1 - origin) / q) + 1
    n = np.arange(lo, hi + 1)[:, None]
    z = (np.arange(n_fine)[None, :] - origin) / q
    return np.maximum(0.0, 1.0 - np.abs(n - z)), -lo


# ------------------------------------------------------------------ public kernels
def _trim(k: Kernel) -> Kernel:
    """The kernel without its all-zero border rows and columns (same origin)."""
    w = k.weights
    rows = np.flatnonzero(w.any(axis=1))
    cols = np.flatnonzero(w.any(axis=0))
    if rows.size == 0:
        return k
    r0, r1, c0, c1 = int(rows[0]), int(rows[-1]) + 1, int(cols[0]), int(cols[-1]) + 1
    return Kernel(w[r0:r1, c0:c1], (k.origin[0] - r0, k.origin[1] - c0), k.error_bound)


def pixel_kernel(model, *, unknown_phase: bool = False, tol: float = 1e-5) -> Kernel:
    """The pixel kernel of ``model``: its path integrated over a tent-shaped pixel.

    Parameters
    ----------
    model : mtf.Motion, mtf.Trajectory or mtf.System
    unknown_phase : bool
        Vibrations of unknown phase: the kernel averaged over uniform random phases (each
        vibration then displaces by ``D cos(phase)``, the arcsine law along its direction,
        independently of time). Its transfer function is that of
        :meth:`dynmtf.mtf.Motion.expected_otf`.
    tol : float
        Largest distance, pixels, between the model's path and the piecewise-linear path
        integrated (vibrations only; drift and trajectories are exact).

    Returns
    -------
    Kernel
        Non-negative weights summing to 1; ``origin`` is displacement 0.

    Notes
    -----
    Domain: any motion whose path fits in memory (see the module doc for the method and
    its accuracy, ~1e-4 of the peak at the default ``tol``). Non-negativity, unit sum and
    the centroid (the path's mean displacement) hold exactly, up to rounding.

    Examples
    --------
    >>> from dynmtf import mtf
    >>> k = pixel_kernel(mtf.Motion(1.0, mtf.Linear(2.5)))
    >>> k.weights.round(3).tolist(), k.origin
    ([[0.2, 0.4, 0.35, 0.05]], (0, 0))

    References
    ----------
    .. [1] Xu, Y. et al. "Analysis of Dynamic Modulation Transfer Function for Complex
       Image Motion." Sensors 19 (2019): 5142. doi:10.3390/s19235142.
    """
    if not (isinstance(tol, int | float) and 1e-9 <= tol <= 1.0):
        raise ValueError(f"tol must be a number in [1e-9, 1] (pixels), got {tol!r}")
    motion, optics, detector = _parts(model)
    if unknown_phase and not motion.phase_averageable:
        raise ValueError(
            f"unknown_phase=True needs a Motion (vibrations with a phase), got "
            f"{type(motion).__name__}"
        )
    x0, x1, y0, y1 = motion.extent()
    reach = _static_reach(motion, optics, detector, unknown_phase)
    cells = (x1 - x0 + 2 * reach + 3) * (y1 - y0 + 2 * reach + 3)
    if cells > MAX_CELLS:
        raise ValueError(
            f"the blur spans {x1 - x0 + 2 * reach:.4g} x {y1 - y0 + 2 * reach:.4g} px: a kernel "
            f"of {cells:.3g} cells, more than the {MAX_CELLS} allowed (512 MiB)"
        )
    x, y, masses, bound = path_vertices(motion, tol=tol, unknown_phase=unknown_phase)
    if reach == 0.0:
        k = splat_path(x, y, masses)
        return _trim(Kernel(k.weights / k.weights.sum(), k.origin, bound))
    from scipy import signal

    span = (np.ptp(x) + 2 * reach + 3) * (np.ptp(y) + 2 * reach + 3)
    q = int(max(4, min(_FINE, math.sqrt(_FINE_CELLS / span))))
    statics = _static_densities(motion, optics, detector, unknown_phase, q)
    fine = splat_path(np.asarray(x) * q, np.asarray(y) * q, masses)
    acc, (oy, ox) = fine.weights, fine.origin
    for dens, (dy, dx) in statics:
        acc = signal.fftconvolve(acc, dens)
        oy, ox = oy + dy, ox + dx
    np.maximum(acc, 0.0, out=acc)  # rounding of the FFT convolution
    ty, cy = _tent_matrix(acc.shape[0], oy, q)
    tx, cx = _tent_matrix(acc.shape[1], ox, q)
    w = ty @ acc @ tx.T
    w /= w.sum()
    return _trim(Kernel(w, (cy, cx), bound))


def centred(kernel: Kernel, shape: tuple[int, int] | None = None) -> np.ndarray:
    """The kernel in an array whose centre ``[H//2, W//2]`` is displacement 0.

    ``shape=None``: the smallest odd shape holding every weight. A smaller ``shape`` crops
    (and renormalises) the weights outside it.
    """
    w = kernel.weights
    oy, ox = kernel.origin
    if shape is None:
        hy = max(oy, w.shape[0] - 1 - oy)
        hx = max(ox, w.shape[1] - 1 - ox)
        shape = (2 * hy + 1, 2 * hx + 1)
    h, wd = shape
    out = np.zeros((h, wd))
    ys = np.arange(w.shape[0]) - oy + h // 2
    xs = np.arange(w.shape[1]) - ox + wd // 2
    iy = (ys >= 0) & (ys < h)
    ix = (xs >= 0) & (xs < wd)
    out[np.ix_(ys[iy], xs[ix])] = w[np.ix_(iy, ix)]
    total = out.sum()
    return out / total if total > 0 else out


def wrapped(kernel: Kernel, shape: tuple[int, int]) -> np.ndarray:
    """The kernel on a periodic grid of ``shape`` with displacement 0 at ``[0, 0]`` (weights
    beyond the period wrap round): the circular convolution kernel of an FFT filter."""
    h, wd = shape
    w = kernel.weights
    oy, ox = kernel.origin
    out = np.zeros((h, wd))
    ys = (np.arange(w.shape[0]) - oy) % h
    xs = (np.arange(w.shape[1]) - ox) % wd
    np.add.at(out, (ys[:, None], xs[None, :]), w)
    return out


def band_limited_kernel(model, shape: tuple[int, int], *, tol: float = 1e-9) -> np.ndarray:
    """The band-limited kernel on the periodic grid of ``shape``, centred.

    Exactly the circular convolution kernel whose DFT is ``model.otf_grid(shape)``: an FFT
    filter on a frame of ``shape`` applies this kernel. It is not compact (see the module
    doc) and may have large negative lobes. ``[H//2, W//2]`` is displacement 0.

    Parameters
    ----------
    model : BlurModel
    shape : (int, int)
        The periodic grid.
    tol : float
        Accuracy of the OTF samples.

    Returns
    -------
    ndarray of float64, ``shape``, summing to 1 (the centre at ``shape // 2``)

    Examples
    --------
    >>> from dynmtf.mtf import Linear, Motion
    >>> k = band_limited_kernel(Motion(1.0, Linear(5.0, 0.6)), (32, 32))
    >>> k.shape, round(float(k.sum()), 9), bool(k.min() < 0)  # band-limited: it rings
    ((32, 32), 1.0, True)
    """
    from scipy import fft as sfft

    h, w = shape
    k = sfft.irfft2(np.asarray(model.otf_grid((h, w), tol=tol)), s=(h, w))
    return np.roll(k, (h // 2, w // 2), axis=(0, 1))


_KINDS = ("pixel", "band-limited")


def psf(
    model, shape: tuple[int, int] | None = None, *, kind: str = "pixel", tol: float = 1e-5
) -> np.ndarray:
    """The blur kernel of ``model`` on the pixel grid, centred and normalised.

    Parameters
    ----------
    model : mtf.Motion, mtf.Trajectory or mtf.System
    shape : (int, int), optional
        Kernel shape; ``[H//2, W//2]`` is displacement 0. ``kind="pixel"``: default the
        smallest odd shape holding the whole kernel (a smaller one crops and renormalises).
        ``kind="band-limited"``: required, the FFT grid whose periodic kernel is returned.
    kind : {"pixel", "band-limited"}
        ``"pixel"``: :func:`pixel_kernel` (non-negative, compact, centroid exact; what
        tools such as scikit-image's ``richardson_lucy`` expect). ``"band-limited"``: the
        periodic kernel of an FFT filter on a frame of ``shape`` (see the module doc).
    tol : float
        ``kind="pixel"``: path tolerance in pixels (:func:`pixel_kernel`); band-limited:
        the OTF tolerance.

    Returns
    -------
    ndarray of float64 summing to 1.

    Examples
    --------
    >>> from dynmtf import mtf
    >>> k = psf(mtf.Motion(1.0, mtf.Linear(2.0)))  # 2 px along x
    >>> k.tolist()  # centre [0, 2]: displacement 0
    [[0.0, 0.0, 0.25, 0.5, 0.25]]
    >>> float((k * range(-2, 3)).sum())  # the centroid: the mean displacement, 1 px
    1.0
    """
    if kind not in _KINDS:
        raise ValueError(f"kind must be one of {_KINDS}, got {kind!r}")
    if shape is not None:
        from .grid import _check_shape

        shape = _check_shape(shape)
    if kind == "band-limited":
        if shape is None:
            raise ValueError(
                "the band-limited kernel is the periodic kernel of an FFT grid and is not "
                "compact: give the grid's shape (or use kind='pixel')"
            )
        k = band_limited_kernel(model, shape, tol=min(tol, 1e-9))
        return k / k.sum()
    return centred(pixel_kernel(model, tol=tol), shape)
