"""Richardson–Lucy deconvolution: FFT-based, masked, accelerated and TV-regularised.

Iteration (on the working domain, see :mod:`restore.boundary`)
-------------------------------------------------------------
``x <- x * H^T(M g / H x) / (H^T M - lam div(grad x / |grad x|))``

* ``H x`` and ``H^T y`` are products with the precomputed OTF (one rfft2/irfft2
  pair each, no kernel transform per iteration);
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
  ``[0, alpha_max]``; y is clipped to be non-negative; when the objective
  rises the extrapolation restarts from ``alpha = 0``;
* stopping: the relative change ``||x_k - x_{k-1}|| / ||x_k|| < rtol``
  (``stop="change"``) or the discrepancy principle ``sum M (g - Hx)^2 <= n sigma^2``
  (``stop="discrepancy"``), always under the cap ``iterations``.

Data must be non-negative for RL: a frame with negative values is shifted by a
constant (restored and shifted back, exact since the PSF sums to 1).
"""

from __future__ import annotations

import math

import numpy as np
from scipy import fft as sfft

from . import _common as C
from .boundary import BOUNDARIES, extend

__all__ = ["estimate_noise", "richardson_lucy"]
_EPS = 3.0  # smoothing of |grad x| in units of the noise sigma
_LAM = 0.25  # tv="auto": lam = _LAM * sigma / mean(g)


def estimate_noise(frame2d: np.ndarray, valid: np.ndarray | None = None) -> float:
    """Noise standard deviation of a frame: MAD of the finest diagonal Haar detail.

    ``median(|d|) / 0.6745`` with ``d = (a - b - c + e) / 2`` over 2 x 2 blocks
    (Donoho's estimator); blocks touching an invalid pixel are skipped.
    """
    f = np.asarray(frame2d, dtype=np.float64)
    h, w = (f.shape[0] // 2) * 2, (f.shape[1] // 2) * 2
    if h < 2 or w < 2:
        d = np.diff(f.ravel()) / math.sqrt(2)
        return float(np.median(np.abs(d)) / 0.6745) if d.size else 0.0
    a, b = f[0:h:2, 0:w:2], f[0:h:2, 1:w:2]
    c, e = f[1:h:2, 0:w:2], f[1:h:2, 1:w:2]
    d = (a - b - c + e) / 2.0
    if valid is not None:
        v = valid[0:h:2, 0:w:2] & valid[0:h:2, 1:w:2] & valid[1:h:2, 0:w:2] & valid[1:h:2, 1:w:2]
        d = d[v]
    return float(np.median(np.abs(d)) / 0.6745) if d.size else 0.0


def _grad(x):
    gx = np.roll(x, -1, axis=1) - x
    gy = np.roll(x, -1, axis=0) - x
    return gx, gy


def _tv_div(x, eps):
    """``div(grad x / |grad x|_eps)`` (backward differences of the normalised forward gradient)."""
    gx, gy = _grad(x)
    n = np.sqrt(gx * gx + gy * gy + eps * eps)
    gx /= n
    gy /= n
    div = gx - np.roll(gx, 1, axis=1) + gy - np.roll(gy, 1, axis=0)
    return div, float(np.sum(n))


class _State:
    """Fixed data of one channel's RL iteration (see :func:`richardson_lucy`)."""

    def __init__(self, h, hc, work, mask, m, g, glogg, norm, seen, tiny, top_val, lam, eps):
        self.h, self.hc, self.work = h, hc, work
        self.mask, self.m, self.g, self.glogg = mask, m, g, glogg
        self.norm, self.seen, self.tiny, self.top_val = norm, seen, tiny, top_val
        self.lam, self.eps = lam, eps

    def conv(self, x, otf):
        return sfft.irfft2(sfft.rfft2(x, workers=C.WORKERS) * otf, s=self.work, workers=C.WORKERS)

    def step(self, y):
        """One RL(+TV) update at y; returns the new point, the objective and misfit at y."""
        mask, m, g, norm, lam = self.mask, self.m, self.g, self.norm, self.lam
        hy = np.maximum(self.conv(y, self.h), self.tiny)
        ratio = np.where(mask, g / hy, 0.0).astype(np.float32)
        back = self.conv(ratio, self.hc)
        # Poisson deviance (>= 0, zero for a perfect fit) plus the TV term
        obj = float(np.sum(self.glogg - m * (g * np.log(hy) - hy + g), dtype=np.float64))
        den = norm
        if lam:
            div, tvv = _tv_div(y, self.eps)
            obj += lam * tvv
            # TV weighted by the local data weight: bounded factor, no blow-up
            den = norm * np.clip(1.0 - np.float32(lam) * div, 0.5, 2.0)
        new = np.where(self.seen, np.minimum(y * back / den, self.top_val), y).astype(np.float32)
        resid = float(np.sum(m * (g - hy) ** 2, dtype=np.float64))
        return new, obj, resid


def richardson_lucy(
    image,
    model,
    *,
    iterations: int = 100,
    accelerate: bool = True,
    tv: float | str | None = "auto",
    stop: str = "change",
    rtol: float = 2e-3,
    alpha_max: float = 0.9,
    noise_sigma: float | None = None,
    boundary: str = "masked",
    pad: int | tuple[int, int] | None = None,
    saturation: float | None = None,
    callback=None,
    return_info: bool = False,
):
    """Richardson–Lucy deconvolution of a frame blurred by ``model`` (see the module doc).

    Parameters
    ----------
    image : array_like, (H, W) or (H, W, C), any integer or float dtype
        NaN/inf and saturated pixels are missing data.
    model : mtf.Motion (anything with ``otf_grid``) or an explicit OTF array
        (see :func:`restore.otf_for`).
    iterations : int >= 1
        Iteration cap.
    accelerate : bool
        Biggs–Andrews vector extrapolation.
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
    pad, saturation : as in :func:`restore.wiener.wiener`.
    callback : callable ``(k, x)`` or None
        Called after each iteration with the iteration number and the current
        estimate cropped to the frame (float32 (H, W), channel by channel).
    return_info : bool
        Also return a dict with per-channel ``iterations``, ``tv``, ``sigma``, ``restarts``.

    Returns
    -------
    ndarray float32 of the input's shape (and the info dict if asked).
    """
    C.check_choice("boundary", boundary, BOUNDARIES)
    C.check_choice("stop", stop, ("change", "discrepancy", "none"))
    if int(iterations) != iterations or iterations < 1:
        raise ValueError(f"iterations must be an integer >= 1, got {iterations!r}")
    if not (0.0 <= alpha_max < 1.0):
        raise ValueError(f"alpha_max must be in [0, 1), got {alpha_max!r}")
    C.check_positive("rtol", rtol)
    noise_sigma = C.check_positive("noise_sigma", noise_sigma, strict=False)
    if isinstance(tv, str):
        C.check_choice("tv", tv, ("auto",))
    elif tv is not None:
        C.check_positive("tv", tv, strict=False)
    frame = C.as_frame(image, saturation=saturation)
    shape = frame.data.shape[1:]
    tr = C.get_transfer(model, shape, boundary=boundary, pad=pad)
    work = tr.shape
    h, hc = tr.mean, np.conj(tr.mean)

    def conv(x, otf):
        return sfft.irfft2(sfft.rfft2(x, workers=C.WORKERS) * otf, s=work, workers=C.WORKERS)

    info: dict = {"iterations": [], "tv": [], "sigma": [], "restarts": [], "work_shape": work}
    out = np.empty(frame.data.shape, dtype=np.float32)
    for c in range(frame.data.shape[0]):
        u, mask, (top, left) = extend(frame.data[c], frame.valid[c], work, boundary)
        if boundary != "masked":
            mask = np.ones(work, dtype=bool)
            if not frame.valid[c].all():
                mask[top : top + shape[0], left : left + shape[1]] = frame.valid[c]
        vals = frame.data[c][frame.valid[c]]
        lo, hi = float(vals.min()), float(vals.max())
        offset = max(0.0, -lo) + 1e-3 * (hi - lo) + 1e-6 * max(abs(hi), abs(lo), 1e-30)
        m = mask.astype(np.float32)
        g = ((u + np.float32(offset)) * m).astype(np.float32)
        sigma = (
            noise_sigma
            if noise_sigma is not None
            else estimate_noise(frame.data[c], frame.valid[c])
        )
        mean_g = float(vals.mean()) + offset
        lam = 0.0
        if tv == "auto":
            lam = _LAM * sigma / mean_g if mean_g > 0 else 0.0
        elif tv:
            lam = float(tv)
        eps = max(_EPS * sigma, 1e-3 * mean_g, 1e-12)
        norm = conv(m, hc)
        seen = norm > 1e-2
        kern = sfft.irfft2(h, s=work, workers=C.WORKERS)
        top_val = np.float32(2.0 * (hi + offset) / max(float(kern.max()), 1e-6))
        norm = np.where(seen, norm, 1.0).astype(np.float32)
        tiny = np.float32(1e-3 * mean_g)
        x = np.maximum(u + np.float32(offset), tiny).astype(np.float32)
        nvalid = float(m.sum())

        glogg = np.where(mask, g * np.log(np.maximum(g, tiny)), 0.0).astype(np.float32)

        st = _State(h, hc, work, mask, m, g, glogg, norm, seen, tiny, top_val, lam, eps)
        step = st.step

        x_prev = x
        g_prev = None
        y = x
        step_prev = math.inf
        restarts = 0
        k = 0
        changes = []
        for k in range(1, int(iterations) + 1):
            x_new, _obj, resid = step(y)
            gk = x_new - y
            gnorm = float(np.linalg.norm(gk))
            extrapolated = y is not x
            x_prev, x = x, x_new
            if callback is not None:
                callback(k, x[top : top + shape[0], left : left + shape[1]] - np.float32(offset))
            change = float(np.linalg.norm(x - x_prev)) / max(float(np.linalg.norm(x)), 1e-30)
            changes.append(change)
            if stop == "change" and k >= 3 and change < rtol:
                break
            if stop == "discrepancy" and resid <= nvalid * sigma * sigma:
                break
            if accelerate and extrapolated and gnorm > step_prev:
                # divergence: the RL correction grew after an extrapolated step; restart
                restarts += 1
                g_prev = None
            step_prev = gnorm
            if accelerate and g_prev is not None:
                alpha = float(np.vdot(gk, g_prev)) / max(float(np.vdot(g_prev, g_prev)), 1e-30)
                alpha = min(max(alpha, 0.0), alpha_max)
                y = np.maximum(x + np.float32(alpha) * (x - x_prev), tiny)
            else:
                y = x
            g_prev = gk if accelerate else None
        out[c] = x[top : top + shape[0], left : left + shape[1]] - np.float32(offset)
        info["iterations"].append(k)
        info["tv"].append(lam)
        info["sigma"].append(sigma)
        info["restarts"].append(restarts)
    result = C.finish(out, frame)
    return (result, info) if return_info else result
