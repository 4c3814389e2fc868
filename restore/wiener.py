"""Regularised Wiener deconvolution with an automatically fitted prior.

Filter
------
On the rfft2 grid of the working domain (see :mod:`dynmtf.restore.boundary`)

``X(f) = conj(Hm(f)) G(f) / (P(f) + reg * Q(f))``

with ``Hm = H`` and ``P = |H|^2`` for a known motion, ``Hm = E[H]`` and
``P = E|H|^2`` for vibrations of unknown phase (the filter that minimises the
expected error over the phase), and the prior shape ``Q(f)`` of
:mod:`dynmtf.restore.prior` (``prior="spectrum"``, ``|f|^beta + f0^beta``, the default;
or ``prior="laplacian"``), the inverse of the image spectrum ``S(f) = A / Q(f)``, with
``Q(0) = 0`` (the mean is not penalised). The denominator is positive everywhere
(``reg > 0``, ``Q > 0`` off DC), so exact zeros of H never divide.

Automatic regularisation
------------------------
``reg = sigma^2 / A``, the Wiener (minimum mean-square error) choice for that
prior, with ``A``, ``beta`` and the noise variance ``sigma^2`` fitted to the
frame's own periodogram by maximum likelihood (the Whittle likelihood of
``E|G(f)|^2 / N = P(f) A / Q(f) + sigma^2``; the noise level comes from the
frequencies where the blur has removed the signal). The periodogram is the periodic
component's (Moisan 2011): for blurs up to 32 px on frames whose border band is at most
10 % of the pixels, that of the working domain (the frame and its mirror matched to the
blur), which the filter transforms anyway; otherwise that of the frame alone, with ``P``
interpolated bilinearly from the working grid, because a long blur's seams are
inconsistent with the blur and misled the prior (``beta`` at its bound, -14 dB ISNR on
60 px oblique drifts with the plain mirror). ``beta`` is fitted in ``[0.5, 3.5]``, by
Fisher scoring on a random subset of the frequencies (see :func:`fit_prior`). An explicit ``reg``,
``beta`` or ``noise_sigma`` overrides the fitted value. This is the marginal likelihood
(type-II ML, "evidence") rule; unlike GCV it does not chase the fit of the data and stays
stable on high-contrast scenes.

References
----------
.. [1] Whittle, P. "Curve and periodogram smoothing." J. R. Stat. Soc. B 19 (1957): 38-63.
.. [2] Moisan, L. "Periodic plus smooth image decomposition." J. Math. Imaging Vis. 39
   (2011): 161-179.
"""

from __future__ import annotations

import functools
import math

import numba
import numpy as np
from scipy import fft as sfft

from .. import jit
from ..blas import single_threaded
from ..jit import kernel
from ..mtf.periodic import smooth_at, smooth_factors
from .boundary import extend
from .fft import irfft2_box, rfft2, scratch, spatial_rows
from .frame import as_frame, finish
from .options import validate
from .prior import PRIORS, PowerLawSlope, prior_beta, prior_grid, prior_values
from .result import Restoration
from .transfer import Transfer, get_transfer

__all__ = ["PRIORS", "fit_prior", "wiener"]

#: The likelihood fit uses a fixed random subset of the grid's frequencies: 1/64 of them,
#: at least 32768 and at most 262144. The fitted ``reg`` varies between subsets, and on
#: smooth scenes the PSNR with it: the cameraman at 4096^2 (two vibrations) spanned
#: 46.66-46.96 dB over four subsets of 32768, 46.73-46.87 over subsets of 131072, against
#: 46.80 with every frequency; at 2048^2, 32768 stayed within 0.021 dB of the full fit.
_N_FIT_MIN, _N_FIT_MAX, _N_FIT_FRACTION = 1 << 15, 1 << 18, 64
#: The prior exponent's range in the fit: natural scenes have power spectra ~|f|^-beta
#: with beta of 1.5-3.5; fits steeper than 3.5 appeared only on frames dominated by their
#: border band (a 60 px blur on a 200 px frame), where they cost up to 2.5 dB.
_BETA_MAX = 3.5


#: Fewer pixels leave too few frequencies to fit three parameters (A, beta, sigma).
_MIN_FIT_PIXELS = 16


@functools.lru_cache(maxsize=16)
def _sample_index(shape: tuple[int, int], n: int) -> np.ndarray:
    """The fit's fixed subset of a grid's flat indices (read-only, cached per shape: its
    ``unique`` cost 4 ms at 2048^2, every frame of a batch)."""
    size = shape[0] * shape[1]
    if size - 1 <= n:
        idx = np.arange(1, size)
    else:
        idx = np.unique(np.random.default_rng(12345).integers(1, size, n))
    idx.flags.writeable = False
    return idx


def fit_prior(
    spectrum: np.ndarray,
    power: np.ndarray,
    work: tuple[int, int],
    *,
    prior: str = "spectrum",
    beta: float | None = None,
    noise_sigma: float | None = None,
    smooth=None,
    samples: int | None = None,
) -> dict:
    """Maximum-likelihood fit of the image-spectrum prior and the noise to one frame.

    Parameters
    ----------
    spectrum : (Hp, Wp//2+1) complex, rfft2 of the frame
    power : (Hp, Wp//2+1) float ``|H|^2`` or ``E|H|^2``, or the OTF itself (complex), or a
        function ``power(fx, fy)`` of frequency arrays: taken at the sampled frequencies only
    work : (Hp, Wp), the shape whose rfft2 ``spectrum`` is
    prior, beta, noise_sigma : see :func:`wiener`; given values are held fixed.
    smooth : factors from :func:`dynmtf.mtf.periodic.smooth_factors`, optional
        Subtracted from ``spectrum`` (the periodogram of the periodic component).
    samples : int, optional
        How many frequencies the likelihood samples (a fixed random subset; all of them when
        the grid has no more). Default: 1/64 of the grid, 32768 to 262144 (Notes).

    Returns
    -------
    dict with ``A`` (prior scale, intensity^2), ``beta``, ``sigma`` (noise standard
    deviation in the frame's units) and ``reg = sigma^2 / A``.

    Notes
    -----
    The Whittle likelihood ``sum log m + I / m`` of the periodogram ``I`` at a fixed random
    subset of the frequencies (1/64 of them, 32768 to 262144; all of them on grids of fewer
    than 32768), ``m = P A / Q + sigma^2``,
    is minimised over ``(log A, beta, log sigma^2)`` by Fisher scoring (:func:`_fisher_scoring`):
    7-15 evaluations on the round-trip frames, against L-BFGS-B's 13-22 for the same optimum
    (``reg`` within 0.3 %). A frame whose likelihood sees no signal has its ``reg`` capped
    where the filter passes 1e-6 of the fit grid's lowest frequency (the mean alone).
    The subset's size: over six random subsets of the round-trip frames at 2048^2, the PSNR
    was within 0.021 dB of the fit on every frequency with 32768 (0.029 with 16384, 0.079
    with 8192); smooth scenes on larger grids need more (:data:`_N_FIT_FRACTION`).

    Examples
    --------
    White noise of sigma 0.1 seen through no blur: the fit finds the noise.

    >>> import numpy as np
    >>> g = 0.1 * np.random.default_rng(0).standard_normal((128, 128))
    >>> fit = fit_prior(np.fft.rfft2(g), np.ones((128, 65)), (128, 128))
    >>> bool(abs(fit["sigma"] - 0.1) < 0.01)
    True
    """
    npix = float(work[0] * work[1])
    size = spectrum.shape[0] * spectrum.shape[1]
    if samples is None:
        samples = min(max(size // _N_FIT_FRACTION, _N_FIT_MIN), _N_FIT_MAX)
    elif not (isinstance(samples, int | np.integer) and samples >= 3):
        raise ValueError(f"fit_prior: samples must be an integer >= 3, got {samples!r}")
    idx = _sample_index(spectrum.shape, int(samples))
    qi, ri = np.divmod(idx, spectrum.shape[1])
    fx_s, fy_s = sfft.rfftfreq(work[1])[ri], sfft.fftfreq(work[0])[qi]
    vals = spectrum.ravel()[idx].astype(np.complex128)
    if smooth is not None:
        vals = vals - smooth_at(smooth, qi, ri)
    per = (np.abs(vals) ** 2) / npix
    pw = np.asarray(power(fx_s, fy_s)) if callable(power) else power.ravel()[idx]
    pw = (np.abs(pw) ** 2 if np.iscomplexobj(pw) else pw).astype(np.float64)
    if prior == "laplacian":
        fixed_q = prior_values(fx_s, fy_s, work, prior)
        slope = None
    else:
        fixed_q = None
        slope = PowerLawSlope(fx_s, fy_s, work)
    scale = float(np.mean(per)) + 1e-30  # work in units of the mean periodogram
    per = per / scale
    # initial values: noise from the frequencies with the least signal, A from the rest
    low = pw < np.quantile(pw, 0.2) + 1e-12
    s0 = float(np.median(per[low])) / math.log(2) if noise_sigma is None else 0.0
    if noise_sigma is not None:
        s0 = noise_sigma**2 / scale
    s0 = max(s0, 1e-12)
    b0 = 2.0 if beta is None else float(beta)

    def qv(b):  # Q and d log Q / d beta at the sampled frequencies
        if fixed_q is not None:
            return fixed_q, np.zeros_like(fixed_q)
        return slope(b)

    qq0, _ = qv(b0)
    k0 = pw / qq0
    a0 = max(float(np.sum(np.maximum(per - s0, 0) * k0) / np.sum(k0 * k0)), 1e-12)
    free_b = beta is None and fixed_q is None
    free_s = noise_sigma is None
    free = np.array([True, free_b, free_s])
    # the compiled pass where the frame's own kernels are compiled (its grid as large as
    # dynmtf.jit's threshold), numpy otherwise: nothing more to compile on a first run
    sums_of = _k_whittle.parallel if size >= jit.PARALLEL_FROM else _k_whittle.small
    m = np.empty_like(per)

    def unpack(th):
        la, b, ls = th[0], b0, math.log(s0)
        if free_b:
            b = th[1]
        if free_s:
            ls = th[-1]
        return la, b, ls

    def parts(th):  # the likelihood, its gradient and its Fisher information
        la, b, ls = unpack(th)
        qq, dlq = qv(b)
        sums = sums_of(per, pw, qq, dlq, math.exp(la), math.exp(ls), m)
        up = sums[4:]  # the information's upper triangle: 00 01 02 11 12 22
        fisher = np.array([[up[0], up[1], up[2]], [up[1], up[3], up[4]], [up[2], up[4], up[5]]])
        value = float(np.sum(np.log(m))) + float(sums[0])  # (numpy's log: vectorised)
        return value, sums[1:4][free], fisher[np.ix_(free, free)]

    th0 = [math.log(a0)]
    bounds = [(math.log(a0) - 40, math.log(a0) + 40)]
    if free_b:
        th0.append(b0)
        bounds.append((0.5, _BETA_MAX))
    if free_s:
        th0.append(math.log(s0))
        bounds.append((math.log(s0) - 30, math.log(s0) + 15))
    with single_threaded():  # see dynmtf.blas: OpenBLAS's pool would spin on the cores
        th = _fisher_scoring(parts, np.array(th0), np.array(bounds))
    la, b, ls = unpack(th)
    a = math.exp(la) * scale
    s2 = math.exp(ls) * scale if noise_sigma is None else noise_sigma**2
    # a frame without signal the likelihood can see (noise alone) takes A to its bound:
    # beyond _REG_MAX_GAIN the filter passes no frequency anyway, and reg 1e22 overflowed
    # the float32 solver
    f0 = 1.0 / max(work)
    reg_max = 1.0 / (_REG_MAX_GAIN * float(prior_values(f0, 0.0, work, prior, b)))
    a = max(a, s2 / reg_max)
    return {
        "A": a,
        "beta": prior_beta(prior, b),
        "sigma": math.sqrt(s2),
        "reg": s2 / a,
        "prior": prior,
    }


_WHITTLE_CHUNK = 4096


def _whittle_small(per, pw, q, dlq, a, s2, m):
    sig = a * pw / q
    np.add(sig, s2, out=m)
    r = per / m
    w = (1.0 - r) / m
    dm = (sig, -sig * dlq, np.full_like(m, s2))
    d = [v / m for v in dm]
    out = [np.sum(r)] + [np.sum(w * v) for v in dm]
    out += [np.sum(d[i] * d[j]) for i in range(3) for j in range(i, 3)]
    return np.array(out, dtype=np.float64)


@kernel(fastmath=True, small=_whittle_small)
def _k_whittle(per, pw, q, dlq, a, s2, m):  # pragma: no cover - compiled
    """The Whittle likelihood's sums, one pass over the sampled frequencies: the model
    ``m <- a pw / q + s2`` (written out: its logarithm's sum is left to numpy, vectorised),
    ``r = per / m``, ``dm = (a pw / q, -(a pw / q) dlq, s2)`` (the derivatives by
    ``ln A``, ``beta`` and ``ln sigma^2``; ``dlq = d ln Q / d beta``). Returns ``[sum r,
    sum (1 - r) / m dm_k (k = 0..2), sum dm_k dm_l / m^2 (the upper triangle by rows: 00
    01 02 11 12 22)]``: with ``sum ln m``, the likelihood, its gradient and its Fisher
    information."""
    n = per.size
    chunks = (n + _WHITTLE_CHUNK - 1) // _WHITTLE_CHUNK
    acc = np.zeros((chunks, 10))
    for c in numba.prange(chunks):
        sr = g0 = g1 = g2 = f00 = f01 = f02 = f11 = f12 = f22 = 0.0
        for k in range(c * _WHITTLE_CHUNK, min(n, (c + 1) * _WHITTLE_CHUNK)):
            sig = a * pw[k] / q[k]
            mk = sig + s2
            m[k] = mk
            im = 1.0 / mk
            r = per[k] * im
            w = (1.0 - r) * im
            db = -sig * dlq[k]
            sr += r
            g0 += w * sig
            g1 += w * db
            g2 += w * s2
            d0 = sig * im
            d1 = db * im
            d2 = s2 * im
            f00 += d0 * d0
            f01 += d0 * d1
            f02 += d0 * d2
            f11 += d1 * d1
            f12 += d1 * d2
            f22 += d2 * d2
        acc[c, 0] = sr
        acc[c, 1] = g0
        acc[c, 2] = g1
        acc[c, 3] = g2
        acc[c, 4] = f00
        acc[c, 5] = f01
        acc[c, 6] = f02
        acc[c, 7] = f11
        acc[c, 8] = f12
        acc[c, 9] = f22
    out = np.zeros(10)
    for c in range(chunks):
        out += acc[c]
    return out


#: The fitted ``reg`` at most ``1 / (_REG_MAX_GAIN Q(f0))``, ``f0`` the fit grid's lowest
#: frequency: the filter's gain there is then at most ``_REG_MAX_GAIN`` (``|H| <= 1``), and
#: less at every other frequency but 0.
_REG_MAX_GAIN = 1e-6


#: Fisher scoring stops when the Newton step's predicted decrease of the likelihood is below
#: this (in log-likelihood units): the parameters are then within sqrt(2 * 1e-3) = 4.5 % of
#: their statistical standard errors of the optimum, whatever the number of frequencies.
_SCORING_TOL = 1e-3
_SCORING_MAX_STEPS = 100


def _fisher_scoring(parts, th0: np.ndarray, bounds: np.ndarray) -> np.ndarray:
    """Minimise a Whittle negative log-likelihood by Fisher scoring in a box.

    ``parts(th)`` returns the value, its gradient and the Fisher information (the expected
    Hessian, ``sum d log m / d th_j d log m / d th_k`` for the Whittle likelihood of
    ``sum log m + I / m``); ``bounds`` is ``(n, 2)``. Each step solves the information
    against the gradient on the parameters not held at a bound (a bound holds one whose
    gradient points out of the box), with Armijo backtracking; the information is positive
    definite, so each step descends. The method of scoring converges about quadratically
    near the optimum: 7-15 evaluations (the backtracking's included) on the round-trip
    frames, against L-BFGS-B's 13-22 for the same optimum (``reg`` within 0.3 %).
    """
    lo, hi = bounds[:, 0], bounds[:, 1]
    th = np.clip(th0, lo, hi)
    val, grad, fisher = parts(th)
    for _ in range(_SCORING_MAX_STEPS):
        held = ((th <= lo) & (grad > 0)) | ((th >= hi) & (grad < 0))
        free = ~held
        if not free.any():
            break
        f = fisher[np.ix_(free, free)]
        f = f + 1e-12 * np.trace(f) * np.eye(f.shape[0])  # a flat direction stays finite
        step = np.zeros_like(th)
        step[free] = -np.linalg.solve(f, grad[free])
        decrease = -float(grad[free] @ step[free])  # the step's predicted decrease, x 2
        if not decrease > 2.0 * _SCORING_TOL:
            break
        t = 1.0
        while True:
            cand = np.clip(th + t * step, lo, hi)
            v, g, fi = parts(cand)
            if v <= val - 1e-4 * t * decrease or t < 1e-8:
                break
            t *= 0.5
        if not v < val:
            break  # no descent left (rounding): th is the optimum to the likelihood's precision
        th, val, grad, fisher = cand, v, g, fi
    return th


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
    cg_iterations: int = 1000,
    cg_rtol: float | None = None,
    return_info: bool = False,
):
    """Wiener deconvolution of a frame blurred by ``model``.

    Parameters
    ----------
    image : array_like, (H, W) or (H, W, C), any integer or float dtype
        The blurred frame, in any intensity scale. NaN/inf and saturated pixels
        are missing data (see ``saturation``). Channels are restored separately.
    model : BlurModel (:class:`dynmtf.mtf.Motion`, ``System``, ``Trajectory``), a
        :class:`dynmtf.restore.Transfer` from :func:`dynmtf.restore.otf_for`, or an explicit
        OTF array (its shape fixes the working domain) or pair ``(E[H], E|H|^2)``.
    reg : float > 0, optional
        Regularisation weight (see the module doc). Default: fitted per channel.
    prior : {"spectrum", "laplacian"}
        Shape ``Q(f)`` of the regulariser.
    beta : float, optional
        Exponent of the power-law prior (``prior="spectrum"``); default fitted.
    noise_sigma : float, optional
        Noise standard deviation in the frame's units; default fitted.
    boundary : {"reflect", "masked", "periodic"}
        See :mod:`dynmtf.restore.boundary`. Default ``"masked"`` (the exact masked
        problem, solved by conjugate gradients started from the ``"reflect"``
        result); ``"reflect"`` is the one-shot filter (one FFT pair, fastest).
    pad : int or (int, int), optional
        Extension on each side, pixels. Default: the PSF half-extent + 4.
    unknown_phase : bool
        Vibrations of unknown phase: use ``E[H]`` and ``E|H|^2`` (model must be a Motion).
    saturation : float, optional
        Pixels ``>=`` this are missing. Default: the integer dtype's maximum.
    cg_iterations, cg_rtol : int, float or None
        With ``boundary="masked"`` or missing pixels: the cap on the preconditioned
        conjugate gradients that solve the masked problem, and their tolerance. Default
        (None): on frames much larger than a blur of up to 32 px, stop when the last step,
        blurred, changed the frame's pixels by at most 0.15 of the noise's standard
        deviation (RMS), or by at most 0.22 once one more residual has been taken (the noise
        decides how exact the boundary must be: 1-2 iterations on the round-trip motions at
        1024^2-4096^2, within 0.16 dB of the converged solution);
        on longer blurs, smaller frames and frames with missing pixels the residual rule at
        ``2e-5``. A number: the relative residual, and 15 ``cg_rtol`` on the last step's
        size relative to the estimate (``1e-7``: the converged solution). See
        :func:`_masked_pcg`. (Richardson–Lucy's ``iterations`` and ``rtol`` are its own
        iteration count and relative change.)
    return_info : bool
        Return a :class:`dynmtf.restore.result.Restoration` (the image, the options, and
        per channel ``reg``, ``beta``, ``sigma``, the CG ``iterations``, whether they
        ``converged`` within the cap, and the filter's white-noise gain ``noise_gain``)
        instead of the image alone.

    Returns
    -------
    ndarray of float32, the input's shape, or a Restoration with ``return_info=True``.

    Examples
    --------
    >>> import numpy as np
    >>> from dynmtf import mtf
    >>> model = mtf.Motion(1.0, mtf.Linear(6.0, 0.5))
    >>> g = np.random.default_rng(1).random((40, 50)).astype(np.float32)
    >>> wiener(g, model).shape
    (40, 50)
    >>> r = wiener(g, model, return_info=True)
    >>> r.converged, r.options.boundary
    (True, 'masked')

    References
    ----------
    .. [1] Whittle, P. "Curve and periodogram smoothing." J. R. Stat. Soc. B 19 (1957).
    .. [2] Moisan, L. "Periodic plus smooth image decomposition." J. Math. Imaging Vis. 39
       (2011): 161-179.
    """
    o = validate(
        "wiener",
        {
            "reg": reg,
            "prior": prior,
            "beta": beta,
            "noise_sigma": noise_sigma,
            "boundary": boundary,
            "pad": pad,
            "unknown_phase": unknown_phase,
            "saturation": saturation,
            "cg_iterations": cg_iterations,
            "cg_rtol": cg_rtol,
        },
    )
    reg, beta, noise_sigma, pad = o.reg, o.beta, o.noise_sigma, o.pad
    frame = as_frame(image, saturation=saturation)
    shape = frame.data.shape[1:]
    tr = get_transfer(model, shape, boundary=boundary, unknown_phase=unknown_phase, pad=pad)
    if reg is None and shape[0] * shape[1] < _MIN_FIT_PIXELS:
        raise ValueError(
            f"a {shape[0]} x {shape[1]} frame is too small to fit the noise and the prior "
            f"(at least {_MIN_FIT_PIXELS} pixels); give reg= to restore it"
        )
    work = tr.shape
    info: dict = {
        "reg": [],
        "beta": [],
        "sigma": [],
        "noise_gain": [],
        "iterations": [],
        "converged": [],
    }
    chans = []
    for c in range(frame.data.shape[0]):
        missing = not frame.valid[c].all()
        masked = boundary == "masked" or missing
        u, mask, (top, left) = extend(
            frame.data[c],
            frame.valid[c],
            work,
            boundary,
            need_mask=missing,  # without holes the masked solver's mask is the frame's box
            out=None if masked else scratch(work),  # one-shot: u dies in this loop
            skews=tr.skews,
        )
        spec = rfft2(u)
        sf = smooth_factors(u) if boundary != "periodic" else None
        if reg is None:
            f_spec, f_power, f_work, f_smooth = _periodogram(
                spec, sf, u, tr, shape, (top, left), boundary
            )
            fit = fit_prior(
                f_spec,
                f_power,
                f_work,
                smooth=f_smooth,
                prior=prior,
                beta=beta,
                noise_sigma=noise_sigma,
            )
            r, b = fit["reg"], fit["beta"]
            info["sigma"].append(fit["sigma"])
        else:
            r = reg
            b = prior_beta(prior, beta)
            info["sigma"].append(noise_sigma)
        q = prior_grid(work, prior, b)
        x_hat = _one_shot(spec, tr, sf, q, r)  # in place on spec
        del spec
        if masked:
            rtol = o.cg_rtol
            if rtol is None and (missing or not _short_blur(tr.blur_length, shape)):
                # a long blur, a small frame or missing pixels (holes inside the frame are
                # unknowns the noise rule was not sized on): the residual rule
                rtol = _DEFAULT_RTOL
            x_hat, n_it, done = _masked_pcg(
                x_hat,
                u,
                mask,
                tr,
                q,
                r,
                work,
                o.cg_iterations,
                rtol,
                sf=sf,
                sigma=info["sigma"][-1],
                box=(top, top + shape[0], left, left + shape[1]),
                holes=missing,
            )
        else:
            n_it, done = 0, True  # the one-shot filter: nothing to converge
        info["iterations"].append(n_it)
        info["converged"].append(done)
        if return_info:
            info["noise_gain"].append(_noise_gain(tr, q, r, work))
        chans.append(irfft2_box(x_hat, work, (top, top + shape[0], left, left + shape[1])))
        del x_hat
        info["reg"].append(float(r))
        info["beta"].append(float(b))
    result = finish(chans, frame)
    if not return_info:
        return result
    return Restoration.from_lists(result, "wiener", o, info, work, prior=prior)


def _periodogram(spec, sf, u, tr: Transfer, shape, offset, boundary: str) -> tuple:
    """What the prior is fitted to: ``(spectrum, power, work, smooth)``, the arguments of
    :func:`fit_prior`.

    For a short blur on a large frame (:func:`_short_blur`): the working domain's own
    spectrum ``spec`` (the frame and its matched mirror; the smooth component, factors
    ``sf``, subtracted) and the OTF's grid, at no transform of its own. Otherwise the frame
    alone (its periodic component, Moisan), with ``|H|^2`` interpolated from the working
    grid: a long blur's seams, a blur-length wide and inconsistent with it, misled the fit
    (-0.4 to -1.6 dB on a 60 px drift at 35 degrees at 2048^2, -14 dB on 60 px oblique
    drifts with the plain mirror), and a small frame's extension is much of its domain.
    Measured on the round-trip motions at 2048^2 (``reflect``): the two fits within 0.03 dB.
    """
    if boundary != "periodic" and _short_blur(tr.blur_length, shape):
        power = tr.mean if tr.power is None else tr.power  # sampled where it is used
        return spec, power, tr.shape, sf
    top, left = offset
    fr = np.ascontiguousarray(u[top : top + shape[0], left : left + shape[1]])
    return rfft2(fr), _power_at(tr), shape, smooth_factors(fr)


#: The conjugate gradients stop when the preconditioned residual is below ``rtol`` and the
#: last step moved the estimate by less than ``_STEP_RTOL * rtol`` of its norm: on a plateau
#: of a badly conditioned problem (a long oblique blur over much of a small frame) the
#: residual alone fell below 2e-5 while the estimate was still 6 dB from the solution.
_STEP_RTOL = 15.0


def _power_at(tr: Transfer):
    """``P(fx, fy)`` (``|H|^2`` or ``E|H|^2``) at any frequencies, bilinear in the working
    grid's samples (which are finer than the frame's: ``Hp >= H``, ``Wp >= W``). Within 0.3 dB
    of the model evaluated exactly at the frame's frequencies on the hard round trips, at no
    cost beyond the sampled frequencies (the exact series took 5.6 s for 32768 frequencies of
    two vibrations)."""
    hp, wp = tr.shape
    ncol = tr.mean.shape[1]

    def at(y, x):  # P at grid points, computed there only
        if tr.power is not None:
            return tr.power[y, x]
        h = tr.mean[y, x]
        return h.real * h.real + h.imag * h.imag

    def power(fx, fy):
        y = np.asarray(fy) * hp
        x = np.asarray(fx) * wp
        y0 = np.floor(y).astype(np.int64)
        x0 = np.floor(x).astype(np.int64)
        ty, tx = y - y0, x - x0
        x1 = np.minimum(x0 + 1, ncol - 1)
        y0, y1 = y0 % hp, (y0 + 1) % hp
        return (
            at(y0, x0) * (1 - ty) * (1 - tx)
            + at(y1, x0) * ty * (1 - tx)
            + at(y0, x1) * (1 - ty) * tx
            + at(y1, x1) * ty * tx
        )

    return power


def _one_shot(spec, tr, sf, q, reg):
    """``conj(Hm) (U - S) / (P + reg Q) + S`` in place on ``spec`` (S: the smooth
    component, none if ``sf`` is None; ``Q`` the prior on the grid,
    :func:`dynmtf.restore.prior.prior_grid`), one fused parallel pass in float32."""
    _k_filter(spec, tr.mean, tr.power, q, _smooth32(sf), np.float32(reg))
    return spec


@numba.njit(inline="always")
def _power_ij(h, power, i, j):  # pragma: no cover - compiled
    """``P = |H|^2`` for a known motion (``power`` None), ``E|H|^2`` for vibrations of
    unknown phase."""
    if power is None:
        return h[i, j].real * h[i, j].real + h[i, j].imag * h[i, j].imag
    return power[i, j]


@numba.njit(inline="always")
def _precond_ij(h, power, q, reg, i, j):  # pragma: no cover - compiled
    """The preconditioner ``1 / (P + reg Q)`` and the operator's diagonal term ``D = P -
    |H|^2 + reg Q`` (``reg Q`` for a known motion) at ``(i, j)``: made where each pass uses
    them, from the OTF and the prior it reads anyway, rather than stored (two grids fewer
    to fault in, write and read; see :func:`_masked_pcg`)."""
    h2 = h[i, j].real * h[i, j].real + h[i, j].imag * h[i, j].imag
    rq = reg * q[i, j]
    p = _power_ij(h, power, i, j)
    return np.float32(1.0) / (p + rq), (p - h2) + rq


@numba.njit(inline="always")
def _smooth_at(smooth, i, j):  # pragma: no cover - compiled
    """The smooth component's spectrum ``S = (dr[j] aq[i] + dc[i] br[j]) / (cq[i] + cr[j])``
    (Moisan's periodic-plus-smooth split, :func:`dynmtf.mtf.periodic.smooth_factors`),
    0 at the origin and without one (``smooth`` None). Branch-free on the data's path."""
    if smooth is None:
        return np.complex64(0.0)
    aq, dr, dc, br, cq, cr = smooth
    den = cq[i] + cr[j]
    k = np.float32(0.0) if den == 0 else np.float32(1.0) / den
    return (dr[j] * aq[i] + dc[i] * br[j]) * k


# The numpy versions of the kernels below serve small calls (:mod:`dynmtf.jit`):
# each writes what its kernel writes and returns what it returns, sums in float64.


def _power_small(h, power):
    return h.real * h.real + h.imag * h.imag if power is None else power


def _precond_small(h, power, q, reg):
    """:func:`_precond_ij` on the whole grid."""
    h2 = _abs2(h)
    rq = reg * q
    p = h2 if power is None else power
    with np.errstate(divide="ignore"):
        pinv = np.float32(1.0) / (p + rq)
    return pinv, (p - h2) + rq


def _smooth_small(smooth):
    """:func:`_smooth_at` on the whole grid."""
    if smooth is None:
        return np.complex64(0.0)
    aq, dr, dc, br, cq, cr = smooth
    den = cq[:, None] + cr[None, :]
    with np.errstate(divide="ignore"):
        k = np.where(den == 0, np.float32(0.0), np.float32(1.0) / den)
    return (dr[None, :] * aq[:, None] + dc[:, None] * br[None, :]) * k


def _wsum(wts, a):
    """``sum_ij wts[j] a[i, j]`` in float64."""
    return float(np.sum(a, axis=0, dtype=np.float64) @ wts.astype(np.float64))


def _abs2(z):
    return z.real * z.real + z.imag * z.imag


def _filter_small(spec, h, power, q, smooth, reg):
    sm = _smooth_small(smooth)
    spec -= sm
    with np.errstate(divide="ignore", invalid="ignore"):  # silent, as the kernel is
        spec *= np.conj(h) * (np.float32(1.0) / (_power_small(h, power) + reg * q))
    spec += sm


@kernel(fastmath=True, small=_filter_small)
def _k_filter(spec, h, power, q, smooth, reg):  # pragma: no cover - compiled
    """``spec <- conj(H) (spec - S) / (P + reg Q) + S`` on the rfft2 grid, in place: ``h``
    the (mean) OTF, ``power`` its second moment or None, ``q`` the prior ``Q``,
    ``smooth`` the factors of ``S`` or None (no smooth component)."""
    m, n = spec.shape
    for i in numba.prange(m):
        for j in range(n):
            sm = _smooth_at(smooth, i, j)
            gain = np.float32(1.0) / (_power_ij(h, power, i, j) + reg * q[i, j])
            spec[i, j] = np.conj(h[i, j]) * (spec[i, j] - sm) * gain + sm


def _half_weights(work: tuple[int, int]) -> np.ndarray:
    """Column weights of an rfft2 half grid in a real inner product (1 or 2)."""
    wts = np.full(work[1] // 2 + 1, 2.0, dtype=np.float32)
    wts[0] = 1.0
    if work[1] % 2 == 0:
        wts[-1] = 1.0
    return wts


def _update_small(x, r, p, y, h, power, q, reg, alpha, wts):
    pinv, diag = _precond_small(h, power, q, reg)
    x += alpha * p
    r -= alpha * (np.conj(h) * y + diag * p)
    return _wsum(wts, pinv * _abs2(r)), _wsum(wts, _abs2(p)), _wsum(wts, _abs2(x))


@kernel(fastmath=True, small=_update_small)
def _k_update(x, r, p, y, h, power, q, reg, alpha, wts):  # pragma: no cover - compiled
    """The iteration's step, one pass: ``x += alpha p`` and ``r -= alpha A p``, with
    ``A p = conj(H) y + D p`` from ``y = F[M h * p]``; returns ``<r, pinv r>``, ``<p, p>``
    and ``<x, x>`` (the last two for the residual rule's relative step). ``(h, power, q,
    reg)``: the operator (:func:`_precond_ij`)."""
    m, n = x.shape
    acc = np.zeros((m, 3))
    for i in numba.prange(m):
        s = 0.0
        sp = 0.0
        sx = 0.0
        for j in range(n):
            hr = h[i, j].real
            hi = h[i, j].imag
            yr = y[i, j].real
            yi = y[i, j].imag
            pr = p[i, j].real
            pi = p[i, j].imag
            w, d = _precond_ij(h, power, q, reg, i, j)
            ar = hr * yr + hi * yi + d * pr  # (A p), conj(H) y + D p
            ai = hr * yi - hi * yr + d * pi
            xx = x[i, j] + alpha * p[i, j]
            x[i, j] = xx
            rr = r[i, j].real - alpha * ar
            ri = r[i, j].imag - alpha * ai
            r[i, j] = complex(rr, ri)
            c = wts[j]
            s += c * w * (rr * rr + ri * ri)
            sp += c * (pr * pr + pi * pi)
            sx += c * (xx.real * xx.real + xx.imag * xx.imag)
        acc[i, 0] = s
        acc[i, 1] = sp
        acc[i, 2] = sx
    return acc[:, 0].sum(), acc[:, 1].sum(), acc[:, 2].sum()


def _axpy_small(x, alpha, p):
    x += alpha * p


@kernel(fastmath=True, small=_axpy_small)
def _k_axpy(x, alpha, p):  # pragma: no cover - compiled
    """``x += alpha p`` (the noise rule's last step, see :func:`_masked_pcg`)."""
    m, n = x.shape
    for i in numba.prange(m):
        for j in range(n):
            x[i, j] += alpha * p[i, j]


def _box_norm_small(y, c0, c1):
    y[:, :c0] = 0.0
    y[:, c1:] = 0.0
    return float(np.sum(np.square(y[:, c0:c1], dtype=np.float64)))


@kernel(fastmath=True, small=_box_norm_small)
def _k_box_norm(y, c0, c1):  # pragma: no cover - compiled
    """``y <- 0`` outside the columns ``c0 .. c1 - 1`` (real, in place); returns
    ``sum y^2`` (float64)."""
    m, n = y.shape
    acc = np.zeros(m)
    for i in numba.prange(m):
        s = 0.0
        for j in range(c0):
            y[i, j] = 0.0
        for j in range(c1, n):
            y[i, j] = 0.0
        for j in range(c0, c1):
            s += np.float64(y[i, j]) * np.float64(y[i, j])
        acc[i] = s
    return acc.sum()


def _mask_norm_small(y, mask):
    np.copyto(y, 0.0, where=~mask)
    return float(np.sum(np.square(y, dtype=np.float64)))


@kernel(fastmath=True, small=_mask_norm_small)
def _k_mask_norm(y, mask):  # pragma: no cover - compiled
    """``y *= mask`` (real, in place); returns ``sum y^2`` (float64)."""
    m, n = y.shape
    acc = np.zeros(m)
    for i in numba.prange(m):
        s = 0.0
        for j in range(n):
            v = y[i, j] if mask[i, j] else np.float32(0.0)
            y[i, j] = v
            s += np.float64(v) * np.float64(v)
        acc[i] = s
    return acc.sum()


def _direction_small(p, r, beta, h, power, q, reg, wts, t):
    pinv, diag = _precond_small(h, power, q, reg)
    p *= beta
    p += pinv * r
    np.multiply(h, p, out=t)
    return _wsum(wts, diag * _abs2(p))


@kernel(fastmath=True, small=_direction_small)
def _k_direction(p, r, beta, h, power, q, reg, wts, t):  # pragma: no cover - compiled
    """``p <- pinv r + beta p`` and ``t <- h p`` (the next operator's first product);
    returns ``<p, D p>`` (the operator's diagonal part)."""
    m, n = p.shape
    acc = np.zeros(m)
    for i in numba.prange(m):
        s = 0.0
        for j in range(n):
            w, d = _precond_ij(h, power, q, reg, i, j)
            pp = w * r[i, j] + beta * p[i, j]
            p[i, j] = pp
            t[i, j] = h[i, j] * pp
            s += wts[j] * d * (pp.real * pp.real + pp.imag * pp.imag)
        acc[i] = s
    return acc.sum()


def _masked_pcg(x_hat, u, mask, tr, q, reg, work, iterations, rtol, *, sf, sigma, box, holes):
    """Solve the masked problem on the working domain by preconditioned conjugate gradients.

    Minimises ``||M (h * x - g)||^2 + reg ||Q^(1/2) x||^2`` over the whole working
    domain, ``M`` the mask of valid frame pixels (the extension and missing pixels
    are unknowns, not data). The iterate stays in the Fourier domain: per iteration one
    inverse transform of ``H p``, the mask, one forward transform (the rows' transforms and
    the mask fused block by block, :func:`dynmtf.restore.fft.spatial_rows`) and
    ``conj(H)``, with the vector updates fused in two parallel passes (the step, the next
    direction); the preconditioner is the unmasked Wiener filter ``1 / (P + reg Q)``
    (diagonal in frequency), the start ``x_hat`` its result on ``u`` (smooth component
    ``S``, factors ``sf``, added back unfiltered). For ``E|H|^2 > |E[H]|^2`` (unknown
    phase) the phase variance enters as the diagonal term ``D = P - |E[H]|^2 + reg Q``
    (``reg Q`` for a known motion). ``box``, ``(r0, r1, c0, c1)``: the frame's rows and
    columns in the working domain, outside which the mask is False; without ``holes``
    (missing pixels) the mask is that rectangle.

    The start's residual costs one FFT pair, not two: ``b - A x0 = conj(H) F[M (u - h * x0)]
    - D x0`` is one transform of the start's misfit on the valid pixels; the masked data
    need no transform of their own. The step's curvature ``<p, A p> = ||F[M h * p]||^2 +
    <p, D p>`` is taken in space, ``npix sum (M h * p)^2`` (Parseval) summed as the mask is
    applied, plus ``<p, D p>`` from the pass that made ``p``: the step length is known
    before the forward transforms.

    Stopping rule. With ``rtol`` None (the default) and the noise ``sigma`` known, on the
    step, blurred: its RMS change of the valid pixels, ``|alpha| ||M h * p|| / sqrt(n)``,
    known once the blurred direction has been masked. Up to
    :data:`_BLURRED_STEP_OF_NOISE` times ``sigma`` the data cannot tell what the next steps
    would add from their noise: the step ``x += alpha p`` is taken without the forward
    transforms or the residual's pass (:func:`dynmtf.restore.fft.spatial_rows`'s
    ``proceed``), and the solver stops. Up to :data:`_POLISHED_STEP_OF_NOISE` times
    ``sigma``, the iteration is finished and the solver stops after the last step below,
    at half an FFT pair and a pass less than a further iteration. With ``rtol``: when
    ``<r, M^-1 r> <= rtol^2 <b0, M^-1 b0>`` (``b0 = conj(H) U``, the unmasked right-hand
    side) and the last step ``||alpha p|| <= 15 rtol ||x||`` (see :data:`_STEP_RTOL`).
    Either stops at the cap ``iterations``.

    The last step. After a finished last iteration the estimate moves by the preconditioned
    residual, ``x += 2 pinv r`` (one pass, no transform; :data:`_POLISH_STEP`). The masked
    operator is below the preconditioner's inverse (``A = P + reg Q - H* (1 - M) H``), so
    the eigenvalues of ``pinv A`` lie in ``(0, 1]`` and this step never increases the
    error's A-norm.

    The preconditioner ``pinv = 1 / (P + reg Q)`` and the diagonal term ``D`` are made in
    each pass from the OTF and ``Q``, which the passes read anyway (:func:`_precond_ij`).

    ``x_hat`` is updated in place. Returns the spectrum of the solution, the number of
    iterations and whether the rule was met (before the last step).
    """
    op = (tr.mean, tr.power, q, np.float32(reg))  # H, P (None: |H|^2), Q, reg
    r = np.empty_like(x_hat)
    wts = _half_weights(work)
    _k_blur(tr.mean, x_hat, r)  # r = H x0, the start's image (transformed below)
    npix = float(work[0]) * float(work[1])
    rows, (c0, c1) = box[:2], box[2:]
    nframe = float(box[1] - box[0]) * float(box[3] - box[2])
    seen = [0.0]  # sum over the valid pixels of (h * p)^2, accumulated by the visit

    def masked(y, i0, i1):  # y <- M y, and its sum of squares
        if holes:
            seen[0] += _k_mask_norm(y, mask[i0:i1])
        else:
            seen[0] += _k_box_norm(y, c0, c1)

    def misfit(y, i0, i1):  # y <- M (u - y)
        if holes:
            _k_misfit(y, u[i0:i1], mask[i0:i1])
        else:
            np.subtract(u[i0:i1, c0:c1], y[:, c0:c1], out=y[:, c0:c1])
            y[:, :c0] = 0.0
            y[:, c1:] = 0.0

    if rtol is None and sigma is not None and sigma > 0:
        rule = ("noise", _BLURRED_STEP_OF_NOISE * sigma, _POLISHED_STEP_OF_NOISE * sigma)
    else:
        rtol = _DEFAULT_RTOL if rtol is None else rtol
        rule = ("rtol", rtol, _k_rhs_norm(x_hat, *op, _smooth32(sf), wts))
    noise_rule = rule[0] == "noise"
    r = spatial_rows(r, work, misfit, rows)  # F[M (u - h * x0)]
    p = np.empty_like(r)
    t = np.empty_like(r)  # H p: the next operator's input, overwritten by it
    # r0 = conj(H) F[M (u - h * x0)] - D x0, p = pinv r0, t = H p
    rz, pdp = _k_start(r, x_hat, *op, wts, p, t)
    it = 0
    finite = True
    polish = True  # the residual is current: the last preconditioned step applies
    step = math.inf  # the last step: blurred, RMS per valid pixel (rule "noise"), or relative

    def met():
        if noise_rule:
            return step <= rule[2]
        return rz <= (rule[1] ** 2) * rule[2] and step <= _STEP_RTOL * rule[1]

    alpha = 0.0

    def step_length():  # alpha = rz / <p, A p>, and the noise rule's step, once p is masked
        nonlocal alpha, step
        alpha = rz / max(npix * seen[0] + pdp, 1e-300)
        if noise_rule and math.isfinite(alpha):  # the step's RMS on the frame's pixels, blurred
            step = abs(alpha) * math.sqrt(seen[0] / nframe)

    def proceed():  # (the noise rule) asked after the visit: are the forward transforms needed?
        step_length()
        return math.isfinite(alpha) and not (step <= rule[1] or it >= iterations)

    while it < iterations:
        seen[0] = 0.0
        it += 1
        # F[M h * p] in t's place; <p, A p> = ||F[M h * p]||^2 + <p, D p>, the first term
        # npix sum (M h * p)^2 (Parseval)
        ap = spatial_rows(t, work, masked, rows, proceed=proceed if noise_rule else None)
        if not noise_rule:  # (the residual rule decides after the step: rows fused)
            step_length()
        if not math.isfinite(alpha):
            finite = False
            it -= 1
            break
        if ap is None:
            # the noise rule's last step: its residual (the forward transforms and a pass)
            # would serve only the preconditioned step after it, worth 0.01-0.03 dB here
            _k_axpy(x_hat, np.float32(alpha), p)
            polish = False
            break
        rz_new, pp, xx = _k_update(x_hat, r, p, ap, *op, np.float32(alpha), wts)
        if not noise_rule:
            step = abs(alpha) * math.sqrt(pp / max(xx, 1e-300))
        if not (rz_new > 0 and math.isfinite(rz_new)):  # exactly solved, or float32 breakdown
            finite = math.isfinite(rz_new)
            rz = rz_new if finite else rz
            break
        beta = rz_new / rz
        rz = rz_new
        if met() or it >= iterations:
            break  # no next direction: its pass would be wasted
        t = ap  # consumed by the step: the buffer of the next H p
        pdp = _k_direction(p, r, np.float32(beta), *op, wts, t)
    done = met()
    if finite and polish:  # (a float32 breakdown leaves r unusable)
        # the last residual's preconditioned step, no transform
        _k_polish(x_hat, r, *op, np.float32(_POLISH_STEP))
    return x_hat, it, done


#: The default stopping rule of the masked solver, two thresholds on the last step blurred
#: (its RMS change of the frame's pixels, in units of the noise's standard deviation),
#: decided once the blurred direction has been masked (:func:`_masked_pcg`): up to this
#: one, the step is taken and the solver stops without the forward transforms (half an FFT
#: pair); up to :data:`_POLISHED_STEP_OF_NOISE`, the iteration is finished (its residual)
#: and the solver stops after the residual's preconditioned step (:data:`_POLISH_STEP`)
#: instead of a further iteration; above, it iterates on. Sized on the round-trip motions
#: (mosaic at 1000 and 4000 photons, cameraman at 4000) at 1024^2 and 2048^2 against the
#: converged solution (``benchmarks/bench_boundary.py --rule``, 2026-12-22): after one
#: iteration the blurred step was 0.03-0.35 sigma. Stopping there without the residual
#: lost at most 0.082 dB on the frames below 0.15 (0.03-0.14 sigma); with the residual's
#: step, 0.03-0.13 dB on those at 0.16-0.22 (0.162: the oblique drift on the cameraman at
#: 2048^2, -0.127; a second iteration, -0.105), but up to 0.20 dB on those at 0.25-0.35,
#: which iterate on (their second step 0.02-0.05 sigma). Long blurs and small frames get
#: the residual rule instead (:func:`_short_blur`).
_BLURRED_STEP_OF_NOISE = 0.15
#: See :data:`_BLURRED_STEP_OF_NOISE`.
_POLISHED_STEP_OF_NOISE = 0.22
#: The solver's last step ``x += 2 pinv r`` (the residual rule's, and the noise rule's after
#: a finished iteration): the eigenvalues of ``pinv A`` lie in ``(0, 1]``
#: (:func:`_masked_pcg`), so a preconditioned step of up to 2 never increases the error's
#: A-norm, and the error the iterations leave lies in the small eigenvalues (the
#: extension's unknowns by the border), where 2 removes twice what 1 does. Measured after
#: one iteration on the round-trip matrix at 1024^2 and 2048^2: 2 gained 0.001-0.10 dB over
#: 1 on all 18 frames (1.5 lay between them on each).
_POLISH_STEP = 2.0
#: The residual rule's tolerance when the noise is unknown (``reg`` given without it) or the
#: blur is long (below).
_DEFAULT_RTOL = 2e-5
#: The noise rule is used for blurs up to this equivalent length (pixels,
#: :attr:`dynmtf.restore.Transfer.blur_length`): on longer ones the CG's convergence is slow
#: and its small last steps say nothing of what remains. Measured with the rule before it
#: (the step against the expected error, which stopped later than this one): lengths of
#: 16-23 px (the round-trip motions) stop within 0.16 dB of the converged solution; 40 and
#: 60 px drifts stopped 0.5-2 dB short at 2048^2, and -4.3 dB ISNR (worse than the blurred
#: frame) for a 60 px drift on a 160 px frame. Those get the residual rule, at its cost.
_NOISE_RULE_MAX_LENGTH = 32.0
#: ... and for frames whose border band (a blur length wide) holds at most this fraction
#: of the pixels: the rules were sized on 1024^2-4096^2 frames (bands of 4-9 %); on a 250 px
#: frame (a 29 % band) it stopped 0.6 dB short. Small frames cost little to converge.
_NOISE_RULE_MAX_BAND = 0.1


def _short_blur(length: float | None, shape: tuple[int, int]) -> bool:
    """A blur of equivalent ``length`` up to 32 px whose border band holds at most 10 % of
    the frame: the masked CG may stop on the noise (else: the residual rule), and the prior
    is fitted on the working domain (:func:`_periodogram`)."""
    if length is None or length > _NOISE_RULE_MAX_LENGTH:
        return False
    inner = max(0.0, 1.0 - 2.0 * length / shape[0]) * max(0.0, 1.0 - 2.0 * length / shape[1])
    return 1.0 - inner <= _NOISE_RULE_MAX_BAND


def _blur_small(h, x, t):
    np.multiply(h, x, out=t)


@kernel(fastmath=True, small=_blur_small)
def _k_blur(h, x, t):  # pragma: no cover - compiled
    """``t <- H x`` (the start blurred)."""
    m, n = x.shape
    for i in numba.prange(m):
        for j in range(n):
            t[i, j] = h[i, j] * x[i, j]


def _smooth32(sf):
    if sf is None:
        return None
    aq, dr, dc, br, cq, cr = sf
    c64, f32 = np.complex64, np.float32
    return (*(a.astype(c64) for a in (aq, dr, dc, br)), cq.astype(f32), cr.astype(f32))


def _misfit_small(y, u, mask):
    np.subtract(u, y, out=y)
    np.copyto(y, 0.0, where=~mask)


@kernel(fastmath=True, small=_misfit_small)
def _k_misfit(y, u, mask):  # pragma: no cover - compiled
    """``y <- M (u - y)``: the data's misfit on the valid pixels."""
    m, n = y.shape
    for i in numba.prange(m):
        for j in range(n):
            y[i, j] = u[i, j] - y[i, j] if mask[i, j] else 0.0


def _rhs_norm_small(x, h, power, q, reg, smooth, wts):
    pinv, _ = _precond_small(h, power, q, reg)
    sm = _smooth_small(smooth)
    return _wsum(wts, _abs2((x - sm) / pinv + np.conj(h) * sm) * pinv)


@kernel(fastmath=True, small=_rhs_norm_small)
def _k_rhs_norm(x, h, power, q, reg, smooth, wts):  # pragma: no cover - compiled
    """``<b0, M^-1 b0>`` for ``b0 = conj(H) U = (P + rQ) (x0 - S) + conj(H) S``, recovered
    from the one-shot start ``x0`` (its spectrum ``U`` was overwritten)."""
    m, n = x.shape
    acc = np.zeros(m)
    for i in numba.prange(m):
        s = 0.0
        for j in range(n):
            sm = _smooth_at(smooth, i, j)
            w, _ = _precond_ij(h, power, q, reg, i, j)
            b = (x[i, j] - sm) / w + np.conj(h[i, j]) * sm  # (P + reg Q)(x0 - S) + H*S
            s += wts[j] * (b.real * b.real + b.imag * b.imag) * w
        acc[i] = s
    return acc.sum()


def _polish_small(x, r, h, power, q, reg, omega):
    pinv, _ = _precond_small(h, power, q, reg)
    x += omega * (pinv * r)


@kernel(fastmath=True, small=_polish_small)
def _k_polish(x, r, h, power, q, reg, omega):  # pragma: no cover - compiled
    """``x += omega pinv r`` (the solver's last step, see :func:`_masked_pcg`)."""
    m, n = x.shape
    for i in numba.prange(m):
        for j in range(n):
            w, _ = _precond_ij(h, power, q, reg, i, j)
            x[i, j] += omega * (w * r[i, j])


def _start_small(r, x, h, power, q, reg, wts, p, t):
    pinv, diag = _precond_small(h, power, q, reg)
    r *= np.conj(h)
    r -= diag * x
    np.multiply(pinv, r, out=p)
    np.multiply(h, p, out=t)
    return _wsum(wts, pinv * _abs2(r)), _wsum(wts, diag * _abs2(p))


@kernel(fastmath=True, small=_start_small)
def _k_start(r, x, h, power, q, reg, wts, p, t):  # pragma: no cover - compiled
    """The solver's start from ``r = F[M (u - h * x0)]``, one pass: ``r <- conj(H) r - D x``
    (the start's residual, see :func:`_masked_pcg`), ``p <- pinv r``, ``t <- H p``; returns
    ``<r, pinv r>`` and ``<p, D p>``."""
    m, n = r.shape
    acc = np.zeros((m, 2))
    for i in numba.prange(m):
        s = 0.0
        sd = 0.0
        for j in range(n):
            hr, hi = h[i, j].real, h[i, j].imag
            vr, vi = r[i, j].real, r[i, j].imag
            w, d = _precond_ij(h, power, q, reg, i, j)
            rr = hr * vr + hi * vi - d * x[i, j].real
            ri = hr * vi - hi * vr - d * x[i, j].imag
            r[i, j] = complex(rr, ri)
            pr, pi = w * rr, w * ri
            p[i, j] = complex(pr, pi)
            t[i, j] = h[i, j] * p[i, j]
            s += wts[j] * w * (rr * rr + ri * ri)
            sd += wts[j] * d * (pr * pr + pi * pi)
        acc[i, 0] = s
        acc[i, 1] = sd
    return acc[:, 0].sum(), acc[:, 1].sum()


def _gain_small(h, power, q, reg, wts):
    h2 = _abs2(h)
    den = ((h2 if power is None else power) + reg * q).astype(np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        return _wsum(wts, h2 / (den * den))


@kernel(fastmath=True, small=_gain_small)
def _k_gain(h, power, q, reg, wts):  # pragma: no cover - compiled
    """``sum |Hm|^2 / (P + reg Q)^2`` over the full grid (from its rfft2 half grid, column
    weights ``wts``), in float64: the filter's white-noise power gain times the pixels."""
    m, n = q.shape
    acc = np.zeros(m)
    for i in numba.prange(m):
        s = 0.0
        for j in range(n):
            h2 = h[i, j].real * h[i, j].real + h[i, j].imag * h[i, j].imag
            den = np.float64(_power_ij(h, power, i, j) + reg * q[i, j])  # den^2: float64
            s += wts[j] * (h2 / (den * den))
        acc[i] = s
    return acc.sum()


def _noise_gain(tr, q, reg: float, work: tuple[int, int]) -> float:
    """RMS gain of white noise through the filter ``conj(Hm) / (P + reg Q)``."""
    total = _k_gain(tr.mean, tr.power, q, np.float32(reg), _half_weights(work))
    return float(math.sqrt(total / (work[0] * work[1])))
