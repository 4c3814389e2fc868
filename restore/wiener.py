"""Regularised Wiener deconvolution with an automatically fitted prior.

Filter
------
On the rfft2 grid of the working domain (see :mod:`restore.boundary`)

``X(f) = conj(Hm(f)) G(f) / (P(f) + reg * Q(f))``

with ``Hm = H`` and ``P = |H|^2`` for a known motion, ``Hm = E[H]`` and
``P = E|H|^2`` for vibrations of unknown phase (the filter that minimises the
expected error over the phase), and the prior shape

* ``prior="spectrum"`` (default): ``Q(f) = |f|^beta + f0^beta``, the inverse of a
  power-law image spectrum ``S(f) = A / Q(f)`` (``f0 = 1/max(Hp, Wp)``);
* ``prior="laplacian"``: ``Q(f) = |L(f)|^2 / 64 + f0^4`` with ``L`` the
  5-point Laplacian, ``|L| = 4 sin^2(pi fx) + 4 sin^2(pi fy)``;

and ``Q(0) = 0`` (the mean is not penalised; ``H(0) = 1``). The denominator is
positive everywhere (``reg > 0``, ``Q > 0`` off DC), so exact zeros of H never divide.

Automatic regularisation
------------------------
``reg = sigma^2 / A``, the Wiener (minimum mean-square error) choice for that
prior, with ``A``, ``beta`` and the noise variance ``sigma^2`` fitted to the
frame's own periodogram by maximum likelihood (the Whittle likelihood of
``E|G(f)|^2 / N = P(f) A / Q(f) + sigma^2``; the noise level comes from the
frequencies where the blur has removed the signal). An explicit ``reg``,
``beta`` or ``noise_sigma`` overrides the fitted value. This is the marginal
likelihood (type-II ML, "evidence") rule; unlike GCV it does not chase the
fit of the data and stays stable on high-contrast scenes.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import fft as sfft
from scipy import optimize

from . import _common as C
from .boundary import BOUNDARIES, extend, smooth_at, smooth_factors

try:  # the one-shot filter fused in one parallel pass (falls back to numpy)
    import numba
except ImportError:  # pragma: no cover
    numba = None

__all__ = ["PRIORS", "fit_prior", "prior_shape", "wiener"]

PRIORS = ("spectrum", "laplacian")
_N_FIT = 1 << 15  # frequencies used by the likelihood fit (a fixed random subset)


def _radius2(work: tuple[int, int]) -> np.ndarray:
    fy = sfft.fftfreq(work[0]).astype(np.float32)[:, None]
    fx = sfft.rfftfreq(work[1]).astype(np.float32)[None, :]
    return fy * fy + fx * fx


def prior_shape(work: tuple[int, int], prior: str, beta: float) -> np.ndarray:
    """``Q(f)`` on the rfft2 grid of ``work`` (float32, ``(Hp, Wp//2+1)``); see the module doc."""
    f0 = 1.0 / max(work)
    if prior == "laplacian":
        fy = sfft.fftfreq(work[0])[:, None]
        fx = sfft.rfftfreq(work[1])[None, :]
        lap = 4 * np.sin(np.pi * fy) ** 2 + 4 * np.sin(np.pi * fx) ** 2
        q = (lap * lap / 64.0 + f0**4).astype(np.float32)
    else:
        r2 = _radius2(work)
        q = (r2 ** np.float32(0.5 * beta) + np.float32(f0**beta)).astype(np.float32)
    q[0, 0] = 0.0  # no prior on the mean: H(0) = 1 restores it exactly
    return q


def _sample_index(shape: tuple[int, int], n: int) -> np.ndarray:
    size = shape[0] * shape[1]
    if size - 1 <= n:
        return np.arange(1, size)
    rng = np.random.default_rng(12345)
    return np.unique(rng.integers(1, size, n))


def fit_prior(
    spectrum: np.ndarray,
    power: np.ndarray,
    work: tuple[int, int],
    *,
    prior: str = "spectrum",
    beta: float | None = None,
    noise_sigma: float | None = None,
    smooth=None,
) -> dict:
    """Maximum-likelihood fit of the image-spectrum prior and the noise to one frame.

    Parameters
    ----------
    spectrum : (Hp, Wp//2+1) complex, rfft2 of the (extended) frame
    power : (Hp, Wp//2+1) float, ``|H|^2`` or ``E|H|^2``
    work : (Hp, Wp)
    prior, beta, noise_sigma : see :func:`wiener`; given values are held fixed.
    smooth : factors from :func:`restore.boundary.smooth_factors`, optional
        Subtracted from ``spectrum`` (the periodogram of the periodic component).

    Returns
    -------
    dict with ``A`` (prior scale, intensity^2), ``beta``, ``sigma`` (noise standard
    deviation in the frame's units) and ``reg = sigma^2 / A``.
    """
    npix = float(work[0] * work[1])
    idx = _sample_index(spectrum.shape, _N_FIT)
    vals = spectrum.ravel()[idx].astype(np.complex128)
    if smooth is not None:
        qi, ri = np.divmod(idx, spectrum.shape[1])
        vals = vals - smooth_at(smooth, qi, ri)
    per = (np.abs(vals) ** 2) / npix
    pw = power.ravel()[idx].astype(np.float64)
    f0 = 1.0 / max(work)
    if prior == "laplacian":
        q = prior_shape(work, "laplacian", 4.0).ravel()[idx].astype(np.float64)
        lr = None
    else:
        qi, ri = np.divmod(idx, spectrum.shape[1])
        r2 = sfft.fftfreq(work[0])[qi] ** 2 + sfft.rfftfreq(work[1])[ri] ** 2
        lr = 0.5 * np.log(r2)  # log |f|
    scale = float(np.mean(per)) + 1e-30  # work in units of the mean periodogram
    per = per / scale
    # initial values: noise from the frequencies with the least signal, A from the rest
    low = pw < np.quantile(pw, 0.2) + 1e-12
    s0 = float(np.median(per[low])) / math.log(2) if noise_sigma is None else 0.0
    if noise_sigma is not None:
        s_fixed = noise_sigma**2 / scale
        s0 = s_fixed
    s0 = max(s0, 1e-12)
    b0 = 2.0 if beta is None else float(beta)

    def qv(b):
        if lr is None:
            return q, np.zeros_like(q)
        e1 = np.exp(b * lr)
        e0 = f0**b
        qq = e1 + e0
        return qq, (e1 * lr + e0 * math.log(f0)) / qq

    qq0, _ = qv(b0)
    k0 = pw / qq0
    a0 = max(float(np.sum(np.maximum(per - s0, 0) * k0) / np.sum(k0 * k0)), 1e-12)
    free_b = beta is None and lr is not None
    free_s = noise_sigma is None

    def unpack(th):
        i = 0
        la = th[i]
        i += 1
        b = b0
        if free_b:
            b = th[i]
            i += 1
        ls = math.log(s0)
        if free_s:
            ls = th[i]
        return la, b, ls

    def nll(th):
        la, b, ls = unpack(th)
        qq, dlq = qv(b)
        a, s = math.exp(la), math.exp(ls)
        sig = a * pw / qq
        m = sig + s
        r = per / m
        val = float(np.sum(np.log(m) + r))
        dm = (1.0 - r) / m
        g = [float(np.sum(dm * sig))]
        if free_b:
            g.append(float(np.sum(dm * (-sig * dlq))))
        if free_s:
            g.append(float(np.sum(dm * s)))
        return val, np.array(g)

    th0 = [math.log(a0)]
    bounds = [(math.log(a0) - 40, math.log(a0) + 40)]
    if free_b:
        th0.append(b0)
        bounds.append((0.5, 5.0))
    if free_s:
        th0.append(math.log(s0))
        bounds.append((math.log(s0) - 30, math.log(s0) + 15))
    res = optimize.minimize(nll, np.array(th0), jac=True, method="L-BFGS-B", bounds=bounds)
    la, b, ls = unpack(res.x)
    a = math.exp(la) * scale
    s2 = math.exp(ls) * scale if noise_sigma is None else noise_sigma**2
    return {
        "A": a,
        "beta": 4.0 if prior == "laplacian" else float(b),
        "sigma": math.sqrt(s2),
        "reg": s2 / a,
        "prior": prior,
    }


def _filter(num: np.ndarray, power: np.ndarray, q: np.ndarray, reg: float) -> np.ndarray:
    """``conj(Hm) / (P + reg Q)`` as complex64 (the denominator is > 0 since Q > 0)."""
    return num / (power + np.float32(reg) * q)


def wiener(
    image,
    model,
    *,
    reg: float | None = None,
    prior: str = "spectrum",
    beta: float | None = None,
    noise_sigma: float | None = None,
    boundary: str = "masked",
    pad: int | tuple[int, int] | None = None,
    unknown_phase: bool = False,
    saturation: float | None = None,
    iterations: int = 300,
    rtol: float = 3e-5,
    return_info: bool = False,
):
    """Wiener deconvolution of a frame blurred by ``model``.

    Parameters
    ----------
    image : array_like, (H, W) or (H, W, C), any integer or float dtype
        The blurred frame, in any intensity scale. NaN/inf and saturated pixels
        are missing data (see ``saturation``). Channels are restored separately.
    model : mtf.Motion, mtf.System, mtf.Trajectory (anything with ``otf_grid``), or
        an explicit OTF array (see :func:`restore.otf_for`; its shape fixes the
        working domain), or a pair ``(E[H], E|H|^2)``.
    reg : float > 0, optional
        Regularisation weight (see the module doc). Default: fitted per channel.
    prior : {"spectrum", "laplacian"}
        Shape ``Q(f)`` of the regulariser.
    beta : float, optional
        Exponent of the power-law prior (``prior="spectrum"``); default fitted.
    noise_sigma : float, optional
        Noise standard deviation in the frame's units; default fitted.
    boundary : {"reflect", "masked", "periodic"}
        See :mod:`restore.boundary`. Default ``"masked"`` (the exact masked
        problem, solved by conjugate gradients started from the ``"reflect"``
        result); ``"reflect"`` is the one-shot filter (one FFT pair, fastest).
    pad : int or (int, int), optional
        Extension on each side, pixels. Default: the PSF half-extent + 4.
    unknown_phase : bool
        Vibrations of unknown phase: use ``E[H]`` and ``E|H|^2`` (model must be a Motion).
    saturation : float, optional
        Pixels ``>=`` this are missing. Default: the integer dtype's maximum.
    iterations, rtol : int, float
        With ``boundary="masked"`` or missing pixels: the cap on, and the relative
        residual that stops, the preconditioned conjugate gradients that solve the
        masked problem (see :func:`_masked_pcg`).
    return_info : bool
        Also return a dict (per channel lists of ``reg``, ``beta``, ``sigma``, the
        working shape and the filter's white-noise gain).

    Returns
    -------
    ndarray float32 of the input's shape (and the info dict if asked).
    """
    C.check_choice("prior", prior, PRIORS)
    C.check_choice("boundary", boundary, BOUNDARIES)
    reg = C.check_positive("reg", reg)
    beta = C.check_positive("beta", beta)
    noise_sigma = C.check_positive("noise_sigma", noise_sigma, strict=False)
    frame = C.as_frame(image, saturation=saturation)
    shape = frame.data.shape[1:]
    tr = C.get_transfer(model, shape, boundary=boundary, unknown_phase=unknown_phase, pad=pad)
    work = tr.shape
    num = np.conj(tr.mean)
    info: dict = {
        "reg": [],
        "beta": [],
        "sigma": [],
        "work_shape": work,
        "noise_gain": [],
        "iterations": [],
    }
    out = np.empty(frame.data.shape, dtype=np.float32)
    q_cache: dict = {}
    for c in range(frame.data.shape[0]):
        u, mask, (top, left) = extend(frame.data[c], frame.valid[c], work, boundary)
        missing = not frame.valid[c].all()
        spec = sfft.rfft2(u, workers=C.WORKERS)
        sf = smooth_factors(u) if boundary != "periodic" else None
        if reg is None:
            fit = fit_prior(
                spec, tr.power, work, prior=prior, beta=beta, noise_sigma=noise_sigma, smooth=sf
            )
            r, b = fit["reg"], fit["beta"]
            info["sigma"].append(fit["sigma"])
        else:
            r = reg
            b = 4.0 if prior == "laplacian" else (2.0 if beta is None else beta)
            info["sigma"].append(noise_sigma)
        x_hat = _one_shot(spec, tr, sf, work, prior, b, r)
        if boundary == "masked" or missing or return_info:
            key = (prior, round(b, 6))
            if key not in q_cache:
                q_cache[key] = prior_shape(work, prior, b)
        if boundary == "masked" or missing:
            x_hat, n_it = _masked_pcg(x_hat, u, mask, tr, q_cache[key], r, work, iterations, rtol)
            info["iterations"].append(n_it)
        if return_info:
            info["noise_gain"].append(_noise_gain(_filter(num, tr.power, q_cache[key], r), work))
        est = sfft.irfft2(x_hat, s=work, workers=C.WORKERS)
        out[c] = est[top : top + shape[0], left : left + shape[1]]
        info["reg"].append(float(r))
        info["beta"].append(float(b))
    result = C.finish(out, frame)
    return (result, info) if return_info else result


def _one_shot(spec, tr, sf, work, prior, beta, reg):
    """``conj(Hm) (U - S) / (P + reg Q) + S`` (S: smooth component, none if ``sf`` is None)."""
    m, n2 = spec.shape
    if sf is None:
        z1 = np.zeros(m, np.complex64)
        z2 = np.zeros(n2, np.complex64)
        f = (z1, z2, z1, z2, np.ones(m, np.float32), np.ones(n2, np.float32))
    else:
        f = tuple(
            np.asarray(a, dtype=np.complex64 if np.iscomplexobj(a) else np.float32) for a in sf
        )
    fy = sfft.fftfreq(work[0]).astype(np.float32)
    fx = sfft.rfftfreq(work[1]).astype(np.float32)
    f0 = 1.0 / max(work)
    lap = prior == "laplacian"
    if lap:
        ay = (4 * np.sin(np.pi * fy) ** 2).astype(np.float32)
        ax = (4 * np.sin(np.pi * fx) ** 2).astype(np.float32)
        p0 = np.float32(f0**4)
    else:
        ay, ax = fy * fy, fx * fx
        p0 = np.float32(f0**beta)
    if numba is not None:
        out = np.empty_like(spec)
        _fused(
            spec,
            tr.mean,
            tr.power,
            *f,
            ay,
            ax,
            np.float32(0.5 * beta),
            p0,
            np.float32(reg),
            lap,
            sf is not None,
            out,
        )
        return out
    q = prior_shape(work, prior, beta)
    x = _filter(np.conj(tr.mean), tr.power, q, reg)
    if sf is None:
        return x * spec
    s = smooth_component_spectrum_from(f, spec.shape)
    return x * (spec - s) + s


def smooth_component_spectrum_from(f, shape):
    return smooth_at(f, np.arange(shape[0])[:, None], np.arange(shape[1])[None, :]).astype(
        np.complex64
    )


if numba is not None:

    @numba.njit(parallel=True, fastmath=True, cache=True)
    def _fused(u, h, p, aq, dr, dc, br, cq, cr, ay, ax, bh, p0, reg, lap, use_s, out):
        m, n2 = u.shape
        for i in numba.prange(m):
            for j in range(n2):
                if use_s:
                    den = cq[i] + cr[j]
                    s = (dr[j] * aq[i] + dc[i] * br[j]) / den if den != 0 else 0j
                else:
                    s = 0j
                if i == 0 and j == 0:
                    q = np.float32(0.0)
                elif lap:
                    t = ay[i] + ax[j]
                    q = t * t / np.float32(64.0) + p0
                else:
                    q = (ay[i] + ax[j]) ** bh + p0
                hh = h[i, j]
                out[i, j] = np.conj(hh) * (u[i, j] - s) / (p[i, j] + reg * q) + s


def _dot(a: np.ndarray, b: np.ndarray, wts: np.ndarray) -> float:
    """Real inner product of two real signals from their rfft2 half spectra (up to 1/N)."""
    return float(np.sum((a.real * b.real + a.imag * b.imag) @ wts))


def _masked_pcg(x_hat, u, mask, tr, q, reg, work, iterations, rtol):
    """Solve the masked problem on the working domain by preconditioned conjugate gradients.

    Minimises ``||M (h * x - g)||^2 + reg ||Q^(1/2) x||^2`` over the whole working
    domain, ``M`` the mask of valid frame pixels (the extension and missing pixels
    are unknowns, not data). The operator is applied in the Fourier domain
    (one rfft2/irfft2 pair per iteration); the preconditioner is the
    unmasked Wiener filter ``1 / (P + reg Q)``, the start ``x_hat`` its result.
    For ``E|H|^2 > |E[H]|^2`` (unknown phase) the phase variance enters as the
    diagonal term ``P - |E[H]|^2``.

    Returns the spectrum of the solution and the number of iterations.
    """
    h = tr.mean
    hc = np.conj(h)
    m = mask.astype(np.float32)
    diag = (tr.power - (h.real * h.real + h.imag * h.imag)) + np.float32(reg) * q
    pinv = 1.0 / (tr.power + np.float32(reg) * q)
    wts = np.full(h.shape[1], 2.0, dtype=np.float32)
    wts[0] = 1.0
    if work[1] % 2 == 0:
        wts[-1] = 1.0

    def apply(xh):
        y = sfft.irfft2(h * xh, s=work, workers=C.WORKERS)
        y *= m
        return hc * sfft.rfft2(y, workers=C.WORKERS) + diag * xh

    b = hc * sfft.rfft2(m * u, workers=C.WORKERS)
    r = b - apply(x_hat)
    z = pinv * r
    p = z.copy()
    rz = _dot(r, z, wts)
    rz0 = _dot(b, pinv * b, wts)
    it = 0
    while it < iterations and rz > (rtol**2) * rz0:
        ap = apply(p)
        alpha = rz / max(_dot(p, ap, wts), 1e-300)
        x_hat = x_hat + np.float32(alpha) * p
        r -= np.float32(alpha) * ap
        z = pinv * r
        rz_new = _dot(r, z, wts)
        p = z + np.float32(rz_new / rz) * p
        rz = rz_new
        it += 1
    return x_hat, it


def _noise_gain(wf: np.ndarray, work: tuple[int, int]) -> float:
    """RMS gain of white noise through the filter, from its rfft2 half grid."""
    w2 = np.abs(wf).astype(np.float64) ** 2
    wts = np.full(w2.shape[1], 2.0)
    wts[0] = 1.0
    if work[1] % 2 == 0:
        wts[-1] = 1.0
    return float(math.sqrt(float((w2 * wts).sum()) / (work[0] * work[1])))
