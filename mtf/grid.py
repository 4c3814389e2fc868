"""The OTF on a frame's FFT grid.

Convention: a frame blurred by the motion is ``g = f * psf`` (convolution),
``psf`` being the density of the image positions ``r(t)`` over the exposure,
so ``G = F . H`` with H exactly :meth:`dynmtf.mtf.Motion.otf` sampled at the DFT
frequencies. Rows of a frame are y, columns x. The kernels on the pixel grid are
in :mod:`dynmtf.mtf.kernel`.
"""

from __future__ import annotations

import math
from dataclasses import is_dataclass, replace

import numpy as np
from scipy import fft as sfft

from . import series as series_mod
from .protocol import check_model

__all__ = ["fft_frequencies", "otf_grid", "psf_shape"]


def _check_shape(shape) -> tuple[int, int]:
    try:
        h, w = (int(s) for s in shape)
    except (TypeError, ValueError):
        raise ValueError(f"shape must be (rows, columns), got {shape!r}") from None
    if h < 1 or w < 1:
        raise ValueError(f"shape must be positive, got {shape!r}")
    return h, w


def fft_frequencies(shape: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """``(fy, fx)`` of the rfft2 grid: ``fftfreq(H)[:, None]``, ``rfftfreq(W)[None, :]``.

    Parameters
    ----------
    shape : (int, int)

    Returns
    -------
    fy, fx : ndarray
        Column and row vectors that broadcast to ``(H, W // 2 + 1)``.

    Examples
    --------
    >>> fy, fx = fft_frequencies((4, 6))
    >>> fy.ravel().tolist(), fx.ravel().tolist()
    ([0.0, 0.25, -0.5, -0.25], [0.0, 0.16666666666666666, 0.3333333333333333, 0.5])
    """
    h, w = _check_shape(shape)
    return sfft.fftfreq(h)[:, None], sfft.rfftfreq(w)[None, :]


def otf_grid(model, shape: tuple[int, int], *, tol: float = 1e-9) -> np.ndarray:
    """OTF of ``model`` on the rfft2 grid of a frame of ``shape`` (complex128, ``(H, W//2+1)``).

    ``model`` is a :class:`dynmtf.mtf.Motion`, a :class:`dynmtf.mtf.Trajectory`, a
    :class:`dynmtf.mtf.System`
    (the motion's grid times the static parts' closed forms: an Airy pattern or a Gaussian
    is not compact, so the interpolation below would not be exact for it); any
    :class:`~dynmtf.mtf.protocol.BlurModel`.

    Method: the motion's PSF lives in a small box (:meth:`dynmtf.mtf.Motion.extent`),
    so its OTF is band-limited in the sense of Shannon and is fixed by exact
    samples on a coarse lattice of spacing ``1/P`` (P a little larger than the
    box). With a window ``W`` that is 1 on the box and 0 on every periodic
    copy (a box convolved with a Kaiser–Bessel bump), the identity
    ``H0(f) = (1/P) sum_k H0(k/P) W^(f - k/P)`` holds exactly; truncated to
    the few coarse samples around the frame's band it is a real matrix
    applied along each axis (two BLAS products). Coarse samples are exact
    (:meth:`dynmtf.mtf.Motion.otf` at tol/10) and the window truncation is bounded
    by ``~2 beta e^-beta`` with ``beta = ln(1/tol) + 4``, so every grid value is
    within tol of the direct evaluation (checked in ``tests/test_grid.py``).
    Small frames are evaluated directly.
    Gaussian jitter is applied afterwards in closed form.

    Parameters
    ----------
    model : BlurModel
    shape : (int, int)
        The frame's ``(H, W)``.
    tol : float
        Absolute accuracy of every grid value.

    Returns
    -------
    ndarray of complex128, ``(H, W // 2 + 1)``

    Examples
    --------
    >>> import numpy as np
    >>> from dynmtf.mtf import Linear, Motion
    >>> m = Motion(1.0, Linear(7.0, 0.4))
    >>> g = otf_grid(m, (64, 64))
    >>> fy, fx = fft_frequencies((64, 64))
    >>> bool(np.abs(g - m.otf(*np.broadcast_arrays(fx, fy))).max() < 1e-9)
    True
    """
    series_mod._check_tol(tol)
    h, w = _check_shape(shape)
    check_model(model)
    if model.motion is not model:  # a System: the motion's grid times the static parts
        return model.otf_grid((h, w), tol=tol)
    fy, fx = fft_frequencies((h, w))
    out = _interpolated(model, fy[:, 0], fx[0], tol)
    if out is not None:
        return out
    fx_b, fy_b = np.broadcast_arrays(fx, fy)
    return np.asarray(model.otf(fx_b, fy_b, tol=tol), dtype=complex)


def _kb_window_ft(xi: np.ndarray, b: float, delta: float, beta: float) -> np.ndarray:
    """FT of box[-b, b] convolved with the unit-mass Kaiser–Bessel bump of half-width delta.

    ``sin(2 pi b xi)/(pi xi) * KB^(xi)/KB^(0)`` with
    ``KB^(xi) ~ sinh(sqrt(beta^2 - (2 pi delta xi)^2)) / sqrt(...)`` (``sin`` past the
    bump's cutoff, where the root is imaginary). In numpy: the arrays are a lattice axis
    by a frame axis, and the complex phase applied to the result costs as much.
    """
    xi = np.asarray(xi, dtype=np.float64)
    u = 2.0 * math.pi * b * xi
    with np.errstate(divide="ignore", invalid="ignore"):
        box = np.where(u == 0.0, 2.0 * b, np.sin(u) / (math.pi * xi))
    arg = beta * beta - (2.0 * math.pi * delta * xi) ** 2
    r = np.sqrt(np.abs(arg))
    kb = np.ones_like(r)
    inside, outside = (arg >= 0.0) & (r >= 1e-8), (arg < 0.0) & (r >= 1e-8)
    kb[inside] = np.sinh(r[inside]) / r[inside]
    kb[outside] = np.sin(r[outside]) / r[outside]
    return box * kb * (beta / math.sinh(beta))


def _axis_plan(a: float, fmin: float, fmax: float, beta: float):
    """Coarse lattice for one axis: period P, indices k, and the window parameters."""
    delta = max(2.0, math.sqrt(beta * max(a, 1e-3) / math.pi))
    period = 2.0 * a + 2.0 * delta
    cutoff = beta / (2.0 * math.pi * delta)
    k0 = math.floor((fmin - cutoff) * period) - 2
    k1 = math.ceil((fmax + cutoff) * period) + 2
    k = np.arange(k0, k1 + 1)
    return period, k, a + delta, delta


def _interpolated(model, fy: np.ndarray, fx: np.ndarray, tol: float) -> np.ndarray | None:
    x0, x1, y0, y1 = model.extent()
    cx, ax = 0.5 * (x0 + x1), 0.5 * (x1 - x0) + 1e-9
    cy, ay = 0.5 * (y0 + y1), 0.5 * (y1 - y0) + 1e-9
    beta = math.log(1.0 / tol) + 4.0
    jitter = model.jitter
    if jitter is not None and not is_dataclass(model):
        return None  # no way to split the jitter off: evaluate directly
    core = replace(model, jitter=None) if jitter is not None else model
    px, kx, bx, dx = _axis_plan(ax, float(fx.min()), float(fx.max()), beta)
    flat_y = ay < 1e-6  # no motion along y: H0 does not depend on fy
    if flat_y:
        py, ky, by, dy = 1.0, np.zeros(1), 0.0, 1.0
    else:
        py, ky, by, dy = _axis_plan(ay, float(fy.min()), float(fy.max()), beta)
    if kx.size * ky.size * 2 > fx.size * fy.size:
        return None
    cfx = kx / px
    cfy = ky / py
    gfx, gfy = np.meshgrid(cfx, cfy)
    coarse = np.asarray(core.otf(gfx, gfy, tol=max(tol / 10.0, 1e-15)), dtype=complex)
    # recentre the box on the origin (exact phase, reduced in cycles)
    ph = gfx * cx + gfy * cy
    coarse *= np.exp(2j * math.pi * (ph - np.round(ph)))
    bxm = _kb_window_ft(fx[None, :] - cfx[:, None], bx, dx, beta) / px  # (nkx, W')
    ph = fx * cx
    bxm = bxm * np.exp(-2j * math.pi * (ph - np.round(ph)))[None, :]
    if jitter is not None and jitter.angle is None:
        bxm = bxm * np.exp(-2.0 * math.pi**2 * jitter.sigma**2 * fx**2)[None, :]
    t = coarse @ bxm  # (nky, W') complex
    if flat_y:
        out = np.repeat(t, fy.size, axis=0)
    else:
        bym = _kb_window_ft(fy[:, None] - cfy[None, :], by, dy, beta) / py  # (H, nky) real
        # real matrix times interleaved (re, im) columns: the product is the complex result
        t = np.ascontiguousarray(t)
        out = (bym @ t.view(np.float64)).view(np.complex128)
    rowph = fy * cy
    row = np.exp(-2j * math.pi * (rowph - np.round(rowph)))
    if jitter is not None and jitter.angle is None:
        row = row * np.exp(-2.0 * math.pi**2 * jitter.sigma**2 * fy**2)
    np.multiply(out, row[:, None], out=out)
    if jitter is not None and jitter.angle is not None:
        out *= jitter.otf(fx[None, :], fy[:, None])
    return out


def psf_shape(model, margin: int = 2) -> tuple[int, int]:
    """Odd kernel shape whose centre is displacement 0 and which covers the PSF's
    :meth:`~dynmtf.mtf.protocol.BlurModel.support` (plus ``margin`` pixels).

    Parameters
    ----------
    model : BlurModel
    margin : int
        Pixels added on each side.

    Returns
    -------
    (int, int)

    Examples
    --------
    >>> from dynmtf.mtf import Linear, Motion
    >>> psf_shape(Motion(1.0, Linear(6.0)))  # 6 px along +x: half-width 6 + 2
    (5, 17)
    """
    x0, x1, y0, y1 = check_model(model).support()
    hx = math.ceil(max(abs(x0), abs(x1))) + margin
    hy = math.ceil(max(abs(y0), abs(y1))) + margin
    return 2 * hy + 1, 2 * hx + 1
