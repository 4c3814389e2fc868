"""Richardson–Lucy deconvolution: FFT-based, masked, accelerated and TV-regularised.

Iteration (on the working domain, see :mod:`dynmtf.restore.boundary`)
-------------------------------------------------------------
``x <- x * H^T(M g / H x) / (w (1 - lam div(grad x / |grad x|)))``, ``w = H^T M``
(the factor in parentheses clipped to ``[0.5, 2]``)

* ``H x`` and ``H^T y`` are products with the precomputed OTF (one rfft2/irfft2
  pair each, no kernel transform per iteration); the rest of an iteration is three
  fused parallel passes (ratio and misfit; TV, update and the norms; the extrapolated
  point) on buffers allocated once; ``H^T M`` of a full frame comes from the 1-D
  transforms of its rectangle (one inverse transform);
* ``M`` masks the valid frame pixels: the extension beyond the frame and the
  NaN/saturated pixels are unknowns left out of the likelihood (the boundary
  treatment of RL, no ringing frame);
* the total-variation term (Dey et al. 2006) is the noise control: the
  iteration converges to the TV-regularised maximum-likelihood estimate, so
  more iterations do not amplify noise; ``|grad x|`` is smoothed by ``3 sigma``
  (a Huber-like TV, which keeps the one-step-late iteration from oscillating). ``tv="auto"`` sets
  ``lam = 0.25 * sigma / mean(g)`` from the noise ``sigma`` estimated on the
  frame (wavelet MAD), the weight of a ROF prior of strength ``~sigma/4``
  carried into RL's Poisson scale;
* acceleration (Biggs & Andrews 1997): the next point is extrapolated along
  the last step, ``y = x_k + alpha (x_k - x_{k-1})`` with
  ``alpha = <g_k, g_{k-1}> / <g_{k-1}, g_{k-1}>`` (``g`` the RL steps) clipped to
  ``[0, alpha_max]``; y is clipped to be non-negative; when the RL correction
  grows after an extrapolated step the extrapolation restarts from ``alpha = 0``;
* ``accelerate="subspace"``: each step minimises the objective
  ``phi(x) = sum M (Hx - g log Hx) + lam sum w |grad x|_eps`` over the plane
  ``x + a d + b p`` spanned by the RL(+TV) step ``d`` at ``x`` and the previous step
  ``p`` (a nonlinear conjugate-gradient step in the RL metric), by two Newton steps on
  ``(a, b)`` from the RL point ``(1, 0)``, safeguarded by the convexity of ``phi``
  (see :func:`_plane_step`). The TV term is weighted by ``w = H^T M`` (0 on the pixels
  no data sees), like the RL update above, whose gradient it is to first order: in the
  frame's interior ``w = 1``; near the border and masked pixels TV is weighted down
  with the data. With an unweighted TV the two methods had different fixed points and
  the plane search stalled where ``w < 1`` covers much of the frame (tested: both now
  end at the same restoration);
  ``H x`` is tracked by linearity (``H(x + a d + b p) = Hx + a Hd + b Hp``), so a step
  costs the two transforms of RL (``H^T`` of the ratio and ``H d``) and two fused
  passes for ``phi``'s derivatives; the new point is clipped to ``[floor, bound]`` and
  ``Hx`` recomputed exactly every 10 steps (the clipped pixels are left out of the
  tracked ``Hx`` in between). Measured: the PSNR Biggs–Andrews reaches in 16 steps in
  <= 11 (tested), the Poisson objective lower than RL's after every step (tested);
* a blur along the rows only (the OTF has one row, e.g. drift and vibration at angle 0)
  is applied with 1-D transforms of the rows: half the work of the 2-D pair
  (:func:`dynmtf.restore.fft.row_otf`);
* stopping: the relative change ``||x_k - x_{k-1}|| / ||x_k|| < rtol``
  (``stop="change"``) or the discrepancy principle ``sum M (g - Hx)^2 <= n sigma^2``
  (``stop="discrepancy"``), always under the cap ``iterations``.

Data must be non-negative for RL: a frame with negative values is shifted by a
constant (restored and shifted back, exact since the PSF sums to 1).
"""

from __future__ import annotations

import math

import numba
import numpy as np
from scipy import fft as sfft

from ..jit import kernel
from .boundary import extend
from .fft import conv_rows, irfft2, rfft2
from .frame import as_frame, finish
from .options import validate
from .reduce import median_nonneg
from .result import Restoration
from .transfer import get_transfer

__all__ = ["estimate_noise", "richardson_lucy"]
_EPS = 3.0  # smoothing of |grad x| in units of the noise sigma
_LAM = 0.25  # tv="auto": lam = _LAM * sigma / mean(g)


def estimate_noise(frame2d: np.ndarray, valid: np.ndarray | None = None) -> float:
    """Noise standard deviation of a frame: MAD of the finest diagonal Haar detail.

    ``median(|d|) / 0.6745`` with ``d = (a - b - c + e) / 2`` over 2 x 2 blocks
    (Donoho's estimator); blocks touching an invalid pixel are skipped.

    Parameters
    ----------
    frame2d : array_like, (H, W)
    valid : array_like of bool, (H, W), optional
        The valid pixels (default all).

    Returns
    -------
    float
        The standard deviation, in the frame's units. Accurate for white noise on a frame
        whose texture is smooth at the pixel scale (within 1.1 % on the tests' frames);
        texture at the pixel scale biases it up.

    Examples
    --------
    >>> import numpy as np
    >>> f = 0.5 + 0.02 * np.random.default_rng(0).standard_normal((256, 256))
    >>> round(estimate_noise(f), 3)
    0.02

    References
    ----------
    .. [1] Donoho, D. L., Johnstone, I. M. "Ideal spatial adaptation by wavelet shrinkage."
       Biometrika 81 (1994): 425-455.
    """
    f = np.asarray(frame2d)
    if not np.issubdtype(f.dtype, np.floating):
        f = f.astype(np.float64)
    h, w = (f.shape[0] // 2) * 2, (f.shape[1] // 2) * 2
    if h < 2 or w < 2:
        d = np.diff(f.ravel().astype(np.float64)) / math.sqrt(2)
        return float(np.median(np.abs(d)) / 0.6745) if d.size else 0.0
    a, b = f[0:h:2, 0:w:2], f[0:h:2, 1:w:2]
    c, e = f[1:h:2, 0:w:2], f[1:h:2, 1:w:2]
    if f.dtype == np.float32:  # one parallel pass, the detail in float32
        d = np.empty(a.shape, np.float32)
        _k_haar(f, d)
    else:  # in float64 on the quarter-size detail only (never a float64 copy of the frame)
        d = a.astype(np.float64)
        d -= b
        d -= c
        d += e
        np.abs(d, out=d)
    if valid is not None:
        v = valid[0:h:2, 0:w:2] & valid[0:h:2, 1:w:2] & valid[1:h:2, 0:w:2] & valid[1:h:2, 1:w:2]
        if not v.all():
            d = d[v]
    return median_nonneg(d) / 2.0 / 0.6745 if d.size else 0.0


def _haar_small(f, d):
    """:func:`_k_haar` in numpy (small calls, :mod:`dynmtf.jit`)."""
    m, n = d.shape
    a, b = f[0 : 2 * m : 2, 0 : 2 * n : 2], f[0 : 2 * m : 2, 1 : 2 * n : 2]
    c, e = f[1 : 2 * m : 2, 0 : 2 * n : 2], f[1 : 2 * m : 2, 1 : 2 * n : 2]
    np.abs(a - b - c + e, out=d)


@kernel(fastmath=True, small=_haar_small)
def _k_haar(f, d):  # pragma: no cover - compiled
    """``d <- |a - b - c + e|`` over the 2 x 2 blocks of ``f`` (the unscaled diagonal detail)."""
    m, n = d.shape
    for i in numba.prange(m):
        for j in range(n):
            d[i, j] = abs(
                f[2 * i, 2 * j]
                - f[2 * i, 2 * j + 1]
                - f[2 * i + 1, 2 * j]
                + f[2 * i + 1, 2 * j + 1]
            )


@kernel(fastmath=True)
def _k_cmul(y, h, conj):  # pragma: no cover - compiled
    """``y *= h`` (or ``conj(h)``) in place."""
    m, n = y.shape
    for i in numba.prange(m):
        for j in range(n):
            hh = h[i, j]
            y[i, j] *= np.conj(hh) if conj else hh


@kernel(fastmath=True)
def _k_rect(h, a, b):  # pragma: no cover - compiled
    """``conj(h) * a[:, None] * b[None, :]``: the spectrum of ``h^T`` applied to a
    separable (rectangle) mask whose 1-D transforms are ``a`` and ``b``."""
    m, n = h.shape
    out = np.empty((m, n), np.complex64)
    for i in numba.prange(m):
        for j in range(n):
            out[i, j] = np.conj(h[i, j]) * (a[i] * b[j])
    return out


@kernel()
def _k_rows_of(row, r0, r1, out):  # pragma: no cover - compiled
    """``out <- 0`` with ``row`` in every row of ``[r0, r1)``, one parallel pass."""
    m, n = out.shape
    for i in numba.prange(m):
        inside = r0 <= i < r1
        for j in range(n):
            out[i, j] = row[j] if inside else np.float32(0.0)


@kernel()
def _k_ratio_of(u, g, mask, tiny, r):  # pragma: no cover - compiled
    """``r <- M g / max(u, tiny)``; returns ``sum M (g - max(u, tiny))^2`` (``r`` may be ``u``)."""
    m, n = u.shape
    acc = np.zeros(m)
    for i in numba.prange(m):
        s = 0.0
        for j in range(n):
            q, e2 = _ratio_at(u[i, j], g[i, j], mask[i, j], tiny)
            s += e2
            r[i, j] = q
        acc[i] = s
    return acc.sum()


@numba.njit(inline="always")
def _ratio_at(u, g, valid, tiny):  # pragma: no cover - compiled
    """RL's ratio ``g / max(u, tiny)`` at one pixel and its squared misfit (both 0 where the
    pixel is not valid data)."""
    v = max(u, tiny)
    if not valid:
        return np.float32(0.0), 0.0
    e = g - v
    return g / v, e * e


@numba.njit(fastmath=True, inline="always")
def _fd(y, i, j, m, n):  # pragma: no cover - compiled
    """Forward differences of ``y`` at ``(i, j)`` (periodic)."""
    c = y[i, j]
    return y[i, j + 1 if j + 1 < n else 0] - c, y[i + 1 if i + 1 < m else 0, j] - c


@numba.njit(fastmath=True, inline="always")
def _ngrad(y, i, j, m, n, eps2):  # pragma: no cover - compiled
    """Forward gradient of ``y`` at ``(i, j)`` (periodic) divided by its smoothed norm."""
    gx, gy = _fd(y, i, j, m, n)
    k = np.float32(1.0) / np.sqrt(gx * gx + gy * gy + eps2)
    return gx * k, gy * k


@numba.njit(fastmath=True, cache=True)
def _row_update(y, i, back, norm, seen, top, lam, eps2, x, gprev, has_prev, xn, gk, out):
    # pragma: no cover - compiled
    m, n = y.shape
    half = np.float32(0.5)
    two = np.float32(2.0)
    one = np.float32(1.0)
    s0 = 0.0
    s1 = 0.0
    s2 = 0.0
    s3 = 0.0
    im = i - 1 if i > 0 else m - 1
    for j in range(n):
        yy = y[i, j]
        v = yy
        if seen[i, j]:
            den = norm[i, j]
            if lam != 0:
                jm = j - 1 if j > 0 else n - 1
                ax, ay = _ngrad(y, i, j, m, n, eps2)
                bx, _ = _ngrad(y, i, jm, m, n, eps2)
                _, cy = _ngrad(y, im, j, m, n, eps2)
                div = ax - bx + ay - cy
                den = den * min(max(one - lam * div, half), two)
            v = min(yy * back[i, j] / den, top)
        d = v - yy
        xn[i, j] = v
        gk[i, j] = d
        s0 += d * d
        if has_prev:
            s1 += d * gprev[i, j]
        e = v - x[i, j]
        s2 += e * e
        s3 += v * v
    out[0] = s0
    out[1] = s1
    out[2] = s2
    out[3] = s3


@kernel()
def _k_update(y, back, norm, seen, top, lam, eps2, x, gprev, has_prev, xn, gk):  # pragma: no cover
    """The RL(+TV) update at ``y`` and its bookkeeping, one pass.

    ``xn <- seen ? min(y back / (norm clip(1 - lam div(grad y / |grad y|)), 0.5, 2), top) : y``,
    ``gk <- xn - y``. Returns ``(|gk|^2, <gk, gprev>, |xn - x|^2, |xn|^2)`` (float64).
    """
    m = y.shape[0]
    acc = np.zeros((m, 4))
    for i in numba.prange(m):
        _row_update(y, i, back, norm, seen, top, lam, eps2, x, gprev, has_prev, xn, gk, acc[i])
    return acc[:, 0].sum(), acc[:, 1].sum(), acc[:, 2].sum(), acc[:, 3].sum()


@kernel(fastmath=True)
def _k_extrap(x, x_prev, alpha, tiny, out):  # pragma: no cover - compiled
    """``out <- max(x + alpha (x - x_prev), tiny)``."""
    m, n = x.shape
    for i in numba.prange(m):
        for j in range(n):
            out[i, j] = max(x[i, j] + alpha * (x[i, j] - x_prev[i, j]), tiny)


@kernel(fastmath=True)
def _k_setup(u, mask, off, tiny, norm, g, x, seen):  # pragma: no cover - compiled
    """``g <- M (u + off)``, ``x <- max(u + off, tiny)``, ``seen <- norm > 1e-2`` and
    ``norm <- 1`` where not seen, one pass."""
    m, n = u.shape
    lim = np.float32(1e-2)
    for i in numba.prange(m):
        for j in range(n):
            v = u[i, j] + off
            g[i, j] = v if mask[i, j] else np.float32(0.0)
            x[i, j] = max(v, tiny)
            s = norm[i, j] > lim
            seen[i, j] = s
            if not s:
                norm[i, j] = np.float32(1.0)


@kernel()
def _k_unshift(v, off):  # pragma: no cover - compiled
    """``v -= off`` in place (a 2-D view); returns whether every result is finite."""
    m, n = v.shape
    bad = np.zeros(m, np.bool_)
    for i in numba.prange(m):
        b = False
        for j in range(n):
            t = v[i, j] - off
            v[i, j] = t
            b |= not np.isfinite(t)
        bad[i] = b
    return not bad.any()


@kernel()
def _k_range(v):  # pragma: no cover - compiled
    """``(min, max, sum)`` of a 2-D float32 array (the sum in float64), one parallel pass."""
    m, n = v.shape
    lo = np.empty(m)
    hi = np.empty(m)
    sm = np.empty(m)
    for i in numba.prange(m):
        a = np.float32(np.inf)
        b = np.float32(-np.inf)
        t = 0.0
        for j in range(n):
            x = v[i, j]
            a = min(a, x)
            b = max(b, x)
            t += x
        lo[i] = a
        hi[i] = b
        sm[i] = t
    return lo.min(), hi.max(), sm.sum()


@kernel(fastmath=True)
def _k_power_sum(h, wts):  # pragma: no cover - compiled
    """``sum_ij wts[j] |h_ij|^2`` (float64)."""
    m, n = h.shape
    acc = np.zeros(m)
    for i in numba.prange(m):
        t = 0.0
        for j in range(n):
            t += wts[j] * (h[i, j].real * h[i, j].real + h[i, j].imag * h[i, j].imag)
        acc[i] = t
    return acc.sum()


@numba.njit(inline="always")
def _data_terms(blurred, data, i, j, a, b):  # pragma: no cover - compiled
    """The Poisson term's ``(g_a, g_b, h_aa, h_ab, h_bb)`` at pixel ``(i, j)``:
    ``v = u + a hd + b hp`` (floored at ``tiny``), ``d/da (v - g log v) = (1 - g/v) hd``,
    ``d2/da2 = g/v^2 hd^2`` (and alike in ``b``)."""
    u, hd, hp = blurred
    g, tiny = data
    v = max(u[i, j] + a * hd[i, j] + b * hp[i, j], tiny)
    iv = np.float32(1.0) / v
    slope = np.float32(1.0) - g[i, j] * iv
    curve = g[i, j] * iv * iv
    e, c = hd[i, j], hp[i, j]
    return slope * e, slope * c, curve * e * e, curve * e * c, curve * c * c


@numba.njit(inline="always")
def _tv_terms(images, tv, i, j, m, n, a, b):  # pragma: no cover - compiled
    """The weighted TV term's ``(g_a, g_b, h_aa, h_ab, h_bb)`` (without ``lam``) at pixel
    ``(i, j)``: ``y = x + a d + b p``, ``|grad y|_eps = sqrt(|grad y|^2 + eps^2)``, weight
    ``wt = norm[i, j]``."""
    x, d, p = images
    norm, eps2 = tv
    wt = norm[i, j]
    xx, xy = _fd(x, i, j, m, n)
    dx, dy = _fd(d, i, j, m, n)
    px, py = _fd(p, i, j, m, n)
    yx = xx + a * dx + b * px
    yy = xy + a * dy + b * py
    k = np.float32(1.0) / np.sqrt(yx * yx + yy * yy + eps2)
    sd = (yx * dx + yy * dy) * k  # d|grad y|/da
    sp = (yx * px + yy * py) * k
    wk = wt * k
    return (
        wt * sd,
        wt * sp,
        wk * (dx * dx + dy * dy - sd * sd),
        wk * (dx * px + dy * py - sd * sp),
        wk * (px * px + py * py - sp * sp),
    )


@kernel(fastmath=True)
def _k_plane(blurred, images, data, tv, mask, seen, a, b, lam):  # pragma: no cover - compiled
    """Gradient and Hessian in ``(a, b)`` of the two terms of the objective
    ``phi(a, b) = sum M (v - g log v) + lam sum wt |grad y|_eps`` at ``v = u + a hd + b hp``,
    ``y = x + a d + b p``, ``wt = norm`` on the ``seen`` pixels and 0 elsewhere (the TV
    weight, see the module doc).

    ``blurred = (u, hd, hp)`` are the blurs of ``images = (x, d, p)``, ``data = (g, tiny)``,
    ``tv = (norm, eps2)``. Returns ``(g_a, g_b, h_aa, h_ab, h_bb)`` of the data term, then of
    the TV term (zeros when ``lam == 0``), float64, one parallel pass (``phi`` itself is
    never needed, see :func:`_plane_step`)."""
    m, n = mask.shape
    acc = np.zeros((m, 10))
    af, bf = np.float32(a), np.float32(b)
    for i in numba.prange(m):
        # one scalar per sum: they stay in registers
        ga = gb = haa = hab = hbb = 0.0  # the data term's gradient and Hessian
        ta = tb = taa = tab = tbb = 0.0  # the TV term's
        for j in range(n):
            if mask[i, j]:
                da, db, daa, dab, dbb = _data_terms(blurred, data, i, j, af, bf)
                ga, gb, haa, hab, hbb = ga + da, gb + db, haa + daa, hab + dab, hbb + dbb
            if lam != 0 and seen[i, j]:
                da, db, daa, dab, dbb = _tv_terms(images, tv, i, j, m, n, af, bf)
                ta, tb, taa, tab, tbb = ta + da, tb + db, taa + daa, tab + dab, tbb + dbb
        acc[i, 0], acc[i, 1], acc[i, 2], acc[i, 3], acc[i, 4] = ga, gb, haa, hab, hbb
        acc[i, 5], acc[i, 6] = lam * ta, lam * tb
        acc[i, 7], acc[i, 8], acc[i, 9] = lam * taa, lam * tab, lam * tbb
    out = np.zeros(10)
    for c in range(10):
        out[c] = acc[:, c].sum()
    return out


@kernel(fastmath=True)
def _k_move(x, u, d, hd, p, hp, a, b, tiny, top, g, mask, r):  # pragma: no cover
    """Step to ``x + a d + b p`` clipped to ``[tiny, top]`` (``u += a hd + b hp``, the
    clipping left out of ``u``); ``p, hp`` become the step taken; ``r <- M g / max(u, tiny)``
    at the new point. Returns ``(|x_new - x|^2, |x_new|^2, misfit, clipped pixels)``."""
    m, n = x.shape
    acc = np.zeros((m, 4))
    af = np.float32(a)
    bf = np.float32(b)
    for i in numba.prange(m):
        s0 = 0.0
        s1 = 0.0
        s2 = 0.0
        c = 0.0
        for j in range(n):
            x0 = x[i, j]
            v = x0 + af * d[i, j] + bf * p[i, j]
            if v < tiny:
                v = tiny
                c += 1.0
            elif v > top:
                v = top
                c += 1.0
            w = af * hd[i, j] + bf * hp[i, j]
            uu = u[i, j] + w
            u[i, j] = uu
            hp[i, j] = w
            e = v - x0
            p[i, j] = e
            x[i, j] = v
            s0 += e * e
            s1 += v * v
            q, e2 = _ratio_at(uu, g[i, j], mask[i, j], tiny)
            s2 += e2
            r[i, j] = q
        acc[i, 0] = s0
        acc[i, 1] = s1
        acc[i, 2] = s2
        acc[i, 3] = c
    return acc[:, 0].sum(), acc[:, 1].sum(), acc[:, 2].sum(), acc[:, 3].sum()


class _State:
    """Fixed data of one channel's RL iteration (see :func:`richardson_lucy`)."""

    def __init__(self, h, h_row, work, mask, g, norm, seen, tiny, top_val, lam, eps):
        self.h, self.h_row, self.work = h, h_row, work
        self.mask, self.g = mask, g
        self.norm, self.seen, self.tiny, self.top_val = norm, seen, tiny, top_val
        self.lam, self.eps2 = np.float32(lam), np.float32(eps * eps)

    def conv(self, x, conj=False):
        """``h * x`` (``h^T x`` with ``conj``): one rfft2/irfft2 pair, the product in place
        (a pair of row transforms for a blur along the rows only)."""
        if self.h_row is not None:
            return conv_rows(x, self.h_row, conj)
        spec = rfft2(x)
        _k_cmul(spec, self.h, conj)
        return irfft2(spec, self.work)

    def step(self, y, x, gprev, xn, gk):
        """One RL(+TV) update at ``y`` into ``xn`` (``gk = xn - y``); see :func:`_k_update`.

        Returns ``(|gk|^2, <gk, gprev>, |xn - x|^2, |xn|^2, misfit at y)``.
        """
        ratio = self.conv(y)
        resid = _k_ratio_of(ratio, self.g, self.mask, self.tiny, ratio)  # in place
        back = self.conv(ratio, conj=True)
        del ratio
        has_prev = gprev is not None
        sums = _k_update(
            y,
            back,
            self.norm,
            self.seen,
            self.top_val,
            self.lam,
            self.eps2,
            x,
            gprev if has_prev else gk,
            has_prev,
            xn,
            gk,
        )
        return (*sums, resid)


def _kernel_power(h, work) -> float:
    """``sum k^2`` of the kernel whose rfft2 (on ``work``) is ``h``, by Parseval (``sum |H|^2 /
    N``). It is ``<= max k`` for a non-negative kernel summing to 1, so ``2 (hi + offset) /
    sum k^2`` bounds the estimate no tighter than the kernel's peak would (no inverse
    transform of the kernel just for its maximum)."""
    wts = np.full(h.shape[1], 2.0)
    wts[0] = 1.0
    if work[1] % 2 == 0:
        wts[-1] = 1.0
    return _k_power_sum(h, wts) / float(work[0] * work[1])


def _norm(h, h_row, work, mask, rect):
    """``h^T M`` (the RL normaliser). ``rect = (r0, r1, c0, c1)`` when M is the indicator of
    a rectangle: its spectrum is then the outer product of two 1-D transforms (one irfft2
    instead of a pair; for a blur along the rows only, the outer product of the rows'
    indicator and one 1-D convolution)."""
    if h_row is not None:
        if rect is None:
            return conv_rows(mask.astype(np.float32), h_row, conj=True)
        r0, r1, c0, c1 = rect
        b = np.zeros(work[1], np.float32)
        b[c0:c1] = 1.0
        row = sfft.irfft(np.conj(h_row) * sfft.rfft(b), n=work[1]).astype(np.float32)
        out = np.empty(work, np.float32)
        _k_rows_of(row, r0, r1, out)
        return out
    if rect is None:
        spec = rfft2(mask.astype(np.float32))
        _k_cmul(spec, h, True)
    else:
        r0, r1, c0, c1 = rect
        a = np.zeros(work[0], np.float32)
        a[r0:r1] = 1.0
        b = np.zeros(work[1], np.float32)
        b[c0:c1] = 1.0
        spec = _k_rect(h, sfft.fft(a).astype(np.complex64), sfft.rfft(b).astype(np.complex64))
    return irfft2(spec, work)


_REFRESH = 10  # subspace: recompute u = H x exactly every this many iterations


def _stopped(stop, k, dx2, xn2, rtol, resid, nvalid, sigma) -> bool:
    """The stopping rule after iteration ``k`` (see :func:`richardson_lucy`)."""
    if stop == "change":
        return k >= 3 and math.sqrt(dx2) / max(math.sqrt(xn2), 1e-30) < rtol
    return stop == "discrepancy" and resid <= nvalid * sigma * sigma


def _plane_step(st, u, hd, hp, x, d, p, has_p):
    """The minimiser ``(a, b)`` of the objective on the plane ``x + a d + b p``.

    Two Newton steps from the RL point ``P0 = (1, 0)`` (``b = 0`` without a previous step):
    the data term's derivatives are computed exactly at ``P0`` and ``P1``, the TV term's at
    ``P0`` and carried to ``P1`` by its quadratic model (one pass less). ``phi`` is convex,
    so ``grad phi(P1) . (P1 - P0) <= 0`` implies ``phi(P1) <= phi(P0)`` (exactly for the data
    term, to the model's accuracy for TV): then the second Newton step is taken. Otherwise
    the minimum along ``P0 -> P1`` lies inside the segment and its secant estimate from the
    two directional derivatives is returned. No objective value, hence no logarithm, is ever
    computed. A non-descent RL direction (``grad phi(P0) . (P1 - P0) >= 0``) or a non-finite
    derivative gives the RL point itself.
    """

    blurred, images = (u, hd, hp), (x, d, p)
    data_args, tv_args = (st.g, st.tiny), (st.norm, st.eps2)

    def derivatives(a, b, lam):
        return _k_plane(blurred, images, data_args, tv_args, st.mask, st.seen, a, b, lam)

    def newton(a, b, dv):
        ga, gb, haa, hab, hbb = dv
        det = haa * hbb - hab * hab
        if has_p and haa > 0 and hbb > 0 and det > 1e-9 * haa * hbb:
            da = -(hbb * ga - hab * gb) / det
            db = -(haa * gb - hab * ga) / det
        else:
            da = -ga / haa if haa > 0 else 0.0
            db = 0.0
        return min(max(a + da, 1e-3), 50.0), (min(max(b + db, -1.0), 10.0) if has_p else 0.0)

    full = derivatives(1.0, 0.0, st.lam)
    tv = full[5:]
    d0 = full[:5] + tv
    a1, b1 = newton(1.0, 0.0, d0)
    da, db = a1 - 1.0, b1
    # the TV term at P1 from its quadratic model at P0
    tv1 = np.array(
        [tv[0] + tv[2] * da + tv[3] * db, tv[1] + tv[3] * da + tv[4] * db, tv[2], tv[3], tv[4]]
    )
    d1 = derivatives(a1, b1, np.float32(0.0))[:5] + tv1
    s0 = d0[0] * da + d0[1] * db  # directional derivatives at P0 and P1
    s1 = d1[0] * da + d1[1] * db
    if not (np.all(np.isfinite(d1)) and math.isfinite(s0) and math.isfinite(s1)) or s0 >= 0:
        return 1.0, 0.0
    if s1 <= 0:
        a2, b2 = newton(a1, b1, d1)
        return (a2, b2) if math.isfinite(a2) and math.isfinite(b2) else (a1, b1)
    t = s0 / (s0 - s1)  # in (0, 1)
    return 1.0 + t * da, t * db


def _extrapolated(
    st, x, crop, off32, iterations, stop, rtol, nvalid, sigma, callback, accelerate, alpha_max
):
    """RL from ``x`` (on the working domain), Biggs–Andrews extrapolated when ``accelerate``
    (see :func:`richardson_lucy`). Returns ``(x, iterations, restarts, stopped)``, ``stopped``
    whether the stop rule was met."""
    xn = np.empty_like(x)  # the next iterate (buffers rotate, nothing is reallocated)
    gk = np.empty_like(x)  # the RL step x_{k+1} - y_k
    g_prev = None
    g_bufs = (gk, np.empty_like(x) if accelerate else gk)
    ybuf = None
    y = x
    step_prev = math.inf
    g2_prev = 0.0
    restarts = 0
    k = 0
    stopped = False
    for k in range(1, int(iterations) + 1):
        g2, gp, dx2, xn2, resid = st.step(y, x, g_prev, xn, gk)
        gnorm = math.sqrt(g2)
        extrapolated = y is not x
        x_prev, x = x, xn
        if callback is not None:
            callback(k, x[crop] - off32)
        if _stopped(stop, k, dx2, xn2, rtol, resid, nvalid, sigma):
            stopped = True
            break
        if accelerate and extrapolated and gnorm > step_prev:
            # divergence: the RL correction grew after an extrapolated step; restart
            restarts += 1
            g_prev = None
        step_prev = gnorm
        if accelerate and g_prev is not None:
            alpha = gp / max(g2_prev, 1e-30)
            alpha = min(max(alpha, 0.0), alpha_max)
            if ybuf is None:
                ybuf = np.empty_like(x)
            _k_extrap(x, x_prev, np.float32(alpha), st.tiny, ybuf)
            y = ybuf
        else:
            y = x
        if accelerate:
            # gk becomes g_prev; the other buffer takes the next step
            g_prev, gk = gk, (g_bufs[1] if gk is g_bufs[0] else g_bufs[0])
            g2_prev = g2
        xn = x_prev  # free: y is x or ybuf, never x_prev
    return x, k, restarts, stopped


def _subspace(st, x, crop, off32, iterations, stop, rtol, nvalid, sigma, callback):
    """RL with a two-dimensional line search (see :func:`richardson_lucy`,
    ``accelerate="subspace"``). ``x`` (the start, on the working domain) is updated in place.
    Returns ``(x, iterations, 0, stopped)`` (no restarts; ``stopped``: the stop rule met)."""
    u = st.conv(x)
    r = np.empty_like(x)
    resid = _k_ratio_of(u, st.g, st.mask, st.tiny, r)
    d = np.empty_like(x)
    # p, hp: the previous step and its blur. Until there is one (b = 0) they alias d, hd,
    # which _k_move reads before it overwrites them with the step (no zeroed buffers)
    p = hp = None
    has_p = False
    since = 0
    k = 0
    stopped = False
    for k in range(1, int(iterations) + 1):
        back = st.conv(r, conj=True)
        # the direction d = z - x to the RL (+TV) point z at x (z into r: consumed above)
        _k_update(x, back, st.norm, st.seen, st.top_val, st.lam, st.eps2, x, st.norm, False, r, d)
        del back
        hd = st.conv(d)
        if p is None:
            p, hp = d, hd
        a, b = _plane_step(st, u, hd, hp, x, d, p, has_p)
        dx2, xn2, resid, _ = _k_move(
            x, u, d, hd, p, hp, a, b, st.tiny, st.top_val, st.g, st.mask, r
        )
        if not has_p:  # d, hd became p, hp: a fresh direction buffer from now on
            d = np.empty_like(x)
        del hd
        has_p = True
        since += 1
        if since >= _REFRESH and k < iterations:
            # the tracked u = H x drifts by the clipping and float32 sums: recompute it
            u = st.conv(x)
            resid = _k_ratio_of(u, st.g, st.mask, st.tiny, r)
            since = 0
        if callback is not None:
            callback(k, x[crop] - off32)
        if _stopped(stop, k, dx2, xn2, rtol, resid, nvalid, sigma):
            stopped = True
            break
    return x, k, 0, stopped


def richardson_lucy(
    image,
    model,
    *,
    iterations: int = 100,
    accelerate: str = "biggs-andrews",
    tv: float | str | None = "auto",
    stop: str = "change",
    rtol: float = 2e-3,
    alpha_max: float = 0.9,
    noise_sigma: float | None = None,
    boundary: str = "masked",
    pad: int | tuple[int, int] | None = None,
    saturation: float | None = None,
    unknown_phase: bool = False,
    callback=None,
    levels: tuple[float, float, float] | None = None,
    return_info: bool = False,
):
    """Richardson–Lucy deconvolution of a frame blurred by ``model`` (see the module doc).

    Parameters
    ----------
    image : array_like, (H, W) or (H, W, C), any integer or float dtype
        NaN/inf and saturated pixels are missing data.
    model : BlurModel (:class:`dynmtf.mtf.Motion`, ``System``, ``Trajectory``), a
        :class:`dynmtf.restore.Transfer` from :func:`dynmtf.restore.otf_for`, or an explicit
        OTF array whose kernel is non-negative.
    iterations : int >= 1
        Iteration cap.
    accelerate : {"biggs-andrews", "subspace", "none"}
        ``"biggs-andrews"``: Biggs–Andrews vector extrapolation; ``"subspace"``: each step
        minimises the objective over the plane of the RL step and the previous step (see
        the module doc); ``"none"``: plain RL.
    tv : float >= 0, "auto" or None
        Total-variation weight (None or 0: plain RL, no noise control).
    stop : {"change", "discrepancy", "none"}
    rtol : float
        Relative-change threshold for ``stop="change"``.
    alpha_max : float in [0, 1)
        Clip of the extrapolation factor.
    noise_sigma : float, optional
        Noise standard deviation (frame units) for ``tv="auto"`` and the
        discrepancy rule; default estimated (:func:`estimate_noise`).
    boundary : {"masked", "reflect", "periodic"}
        ``"masked"`` (default): extension unknown and out of the likelihood;
        ``"reflect"``: the mirrored extension is taken as data; ``"periodic"``:
        no extension.
    pad, saturation : as in :func:`dynmtf.restore.wiener.wiener`.
    callback : callable ``(k, x)`` or None
        Called after each iteration with the iteration number and the current
        estimate cropped to the frame (float32 (H, W), channel by channel).
    levels : (lo, hi, mean), optional
        Intensity levels of the frame's valid values, from which the positivity
        offset, the upper bound, the floor and the TV smoothing are derived.
        Default: measured on this frame. Fixing them (with ``accelerate="none"``,
        a fixed ``tv`` and ``stop="none"``) makes RL a local operator, so tiles
        of a frame restore exactly like the whole frame (:mod:`dynmtf.restore.tiles`).
    return_info : bool
        Return a :class:`dynmtf.restore.result.Restoration` (the image, the options, and
        per channel ``iterations``, ``converged`` (the stop rule met before the cap),
        ``tv``, ``sigma``, ``restarts`` and ``levels``) instead of the image alone.

    Returns
    -------
    ndarray of float32, the input's shape, or a Restoration with ``return_info=True``.

    Examples
    --------
    >>> import numpy as np
    >>> from dynmtf import mtf
    >>> g = np.random.default_rng(2).uniform(0.2, 1.0, (40, 40))
    >>> r = richardson_lucy(g, mtf.Motion(1.0, mtf.Linear(5.0, 0.6)), return_info=True)
    >>> r.image.shape, r.channels[0]["iterations"] <= r.options.iterations
    ((40, 40), True)

    References
    ----------
    .. [1] Richardson, W. H. "Bayesian-based iterative method of image restoration."
       J. Opt. Soc. Am. 62 (1972): 55-59.
    .. [2] Lucy, L. B. "An iterative technique for the rectification of observed
       distributions." Astron. J. 79 (1974): 745-754.
    .. [3] Biggs, D. S. C., Andrews, M. "Acceleration of iterative image restoration
       algorithms." Appl. Opt. 36 (1997): 1766-1775.
    """
    o = validate(
        "rl",
        {
            "iterations": iterations,
            "accelerate": accelerate,
            "tv": tv,
            "stop": stop,
            "rtol": rtol,
            "alpha_max": alpha_max,
            "noise_sigma": noise_sigma,
            "boundary": boundary,
            "pad": pad,
            "saturation": saturation,
            "unknown_phase": unknown_phase,
            "levels": levels,
        },
    )
    mode = o.accelerate
    accelerate = mode == "biggs-andrews"
    iterations, tv, noise_sigma, pad, levels = o.iterations, o.tv, o.noise_sigma, o.pad, o.levels
    if callback is not None and not callable(callback):
        raise ValueError(f"rl: callback must be callable or None, got {callback!r}")
    frame = as_frame(image, saturation=saturation)
    shape = frame.data.shape[1:]
    tr = get_transfer(
        model, shape, boundary=boundary, pad=pad, unknown_phase=unknown_phase, kernel="pixel"
    )
    if tr.power is not None:
        raise ValueError(
            "Richardson-Lucy takes one OTF, not a pair (E[H], E|H|^2): pass the model with "
            "unknown_phase=True, or otf_for(model, shape, method='rl', unknown_phase=True)"
        )
    tr.check_nonnegative()  # free for a pixel kernel (>= 0 by construction), once per Transfer
    work = tr.shape
    h = tr.mean
    h_row = tr.row  # blur along the rows only: 1-D transforms
    k2 = tr.derived(("k2", work), lambda h: _kernel_power(h, work))

    info: dict = {
        "iterations": [],
        "tv": [],
        "sigma": [],
        "restarts": [],
        "levels": [],
        "converged": [],
    }
    chans = []
    finite = True
    for c in range(frame.data.shape[0]):
        all_valid = bool(frame.valid[c].all())
        u, mask, (top, left) = extend(frame.data[c], frame.valid[c], work, boundary, skews=tr.skews)
        crop = (slice(top, top + shape[0]), slice(left, left + shape[1]))
        if boundary == "masked":
            rect = (top, top + shape[0], left, left + shape[1]) if all_valid else None
        else:
            if all_valid:
                mask = np.ones(work, dtype=bool)
            else:
                mask = np.ones(work, dtype=bool)
                mask[crop] = frame.valid[c]
            rect = (0, work[0], 0, work[1]) if all_valid else None
        vals = frame.data[c] if all_valid else frame.data[c][frame.valid[c]]
        if levels is None:
            lo, hi, vsum = _k_range(
                vals.reshape(vals.shape[0], -1) if vals.ndim == 2 else vals[None]
            )
        else:
            lo, hi, mean = (float(v) for v in levels)
            vsum = mean * vals.size
        info["levels"].append((float(lo), float(hi), float(vsum) / max(vals.size, 1)))
        offset = max(0.0, -lo) + 1e-3 * (hi - lo) + 1e-6 * max(abs(hi), abs(lo), 1e-30)
        off32 = np.float32(offset)
        sigma = (
            noise_sigma
            if noise_sigma is not None
            else estimate_noise(frame.data[c], None if all_valid else frame.valid[c])
        )
        mean_g = vsum / vals.size + offset
        lam = 0.0
        if tv == "auto":
            lam = _LAM * sigma / mean_g if mean_g > 0 else 0.0
        elif tv:
            lam = float(tv)
        eps = max(_EPS * sigma, 1e-3 * mean_g, 1e-12)
        norm = _norm(h, h_row, work, mask, rect)
        top_val = np.float32(2.0 * (hi + offset) / max(k2, 1e-6))
        tiny = np.float32(1e-3 * mean_g)
        # one fused pass: g = M (u + offset), x = max(u + offset, tiny), seen = norm > 1e-2
        g = np.empty_like(u)
        # x overwrites u when u is the extension's own buffer (never the caller's frame)
        x = np.empty_like(u) if np.may_share_memory(u, frame.data) else u
        seen = np.empty(work, dtype=bool)
        _k_setup(u, mask, off32, tiny, norm, g, x, seen)
        del u
        nvalid = float(shape[0] * shape[1]) if all_valid else float(mask.sum())

        st = _State(h, h_row, work, mask, g, norm, seen, tiny, top_val, lam, eps)
        if mode == "subspace":
            x, k, restarts, stopped = _subspace(
                st, x, crop, off32, iterations, stop, rtol, nvalid, sigma, callback
            )
        else:
            x, k, restarts, stopped = _extrapolated(
                st,
                x,
                crop,
                off32,
                iterations,
                stop,
                rtol,
                nvalid,
                sigma,
                callback,
                accelerate,
                alpha_max,
            )
        res = x[crop]
        finite &= _k_unshift(res, off32)
        chans.append(res)
        info["iterations"].append(k)
        info["tv"].append(lam)
        info["sigma"].append(sigma)
        info["restarts"].append(restarts)
        info["converged"].append(stop == "none" or stopped)
    result = finish(chans, frame, finite=finite)
    if not return_info:
        return result
    return Restoration.from_lists(result, "rl", o, info, work)
