"""The OTF on a frame's FFT grid, and the spatial kernel (PSF).

Convention: a frame blurred by the motion is ``g = f * psf`` (convolution),
``psf`` being the density of the image positions ``r(t)`` over the exposure,
so ``G = F . H`` with H exactly :meth:`mtf.Motion.otf` sampled at the DFT
frequencies. Rows of a frame are y, columns x.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import fft as sfft

__all__ = ["fft_frequencies", "otf_grid", "psf", "psf_shape"]


def _check_shape(shape) -> tuple[int, int]:
    try:
        h, w = (int(s) for s in shape)
    except (TypeError, ValueError):
        raise ValueError(f"shape must be (rows, columns), got {shape!r}") from None
    if h < 1 or w < 1:
        raise ValueError(f"shape must be positive, got {shape!r}")
    return h, w


def fft_frequencies(shape: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """``(fy, fx)`` of the ``scipy.fft.rfft2`` grid: ``fftfreq(H)[:, None]``, ``rfftfreq(W)[None, :]``."""
    h, w = _check_shape(shape)
    return sfft.fftfreq(h)[:, None], sfft.rfftfreq(w)[None, :]


def otf_grid(model, shape: tuple[int, int], *, tol: float = 1e-9) -> np.ndarray:
    """OTF of ``model`` on the rfft2 grid of a frame of ``shape`` (complex128, ``(H, W//2+1)``).

    Accuracy: absolute error <= tol at every grid point (same guarantee as
    :meth:`mtf.Motion.otf`).
    """
    fy, fx = fft_frequencies(shape)
    fast = getattr(model, "_otf_on_grid", None)
    if fast is not None:
        return fast(fx, fy, tol=tol)
    fx_b, fy_b = np.broadcast_arrays(fx, fy)
    return np.asarray(model.otf(fx_b, fy_b, tol=tol), dtype=complex)


def psf_shape(model, margin: int = 2) -> tuple[int, int]:
    """Odd kernel shape whose centre is displacement 0 and which covers the whole path."""
    x0, x1, y0, y1 = model.extent()
    jitter = getattr(model, "jitter", None)
    pad = 4.0 * jitter.sigma if jitter is not None else 0.0
    hx = math.ceil(max(abs(x0), abs(x1)) + pad) + margin
    hy = math.ceil(max(abs(y0), abs(y1)) + pad) + margin
    return 2 * hy + 1, 2 * hx + 1


def psf(model, shape: tuple[int, int] | None = None, *, tol: float = 1e-9) -> np.ndarray:
    """Normalised spatial kernel (sums to 1), centred: ``psf[H//2, W//2]`` is displacement 0.

    The kernel is the exact pixel-grid convolution kernel whose DFT on a
    ``shape`` grid equals the OTF samples (the periodic, band-limited kernel
    that FFT-based deconvolution applies). It may have small negative lobes:
    the OTF of a sharp path is not band-limited. Odd shapes covering the path
    by default (:func:`psf_shape`).

    Returns
    -------
    ndarray of float64, ``shape``
    """
    if shape is None:
        shape = psf_shape(model)
    h, w = _check_shape(shape)
    k = sfft.irfft2(otf_grid(model, (h, w), tol=tol), s=(h, w))
    k = np.roll(k, (h // 2, w // 2), axis=(0, 1))
    return k / k.sum()
