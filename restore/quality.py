"""Quality metrics of a restoration against a sharp reference (and of the filter).

All image metrics take float arrays of equal shape ``(H, W)`` or ``(H, W, C)``
in one intensity scale; ``data_range`` defaults to the reference's
``max - min``. PSNR/ISNR are in dB.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import ndimage

__all__ = [
    "border_interior_psnr",
    "edge_ringing",
    "isnr",
    "mtf_nyquist",
    "noise_gain",
    "overshoot",
    "psnr",
    "ssim",
]


def _pair(ref, img, name="image"):
    ref = np.asarray(ref, dtype=np.float64)
    img = np.asarray(img, dtype=np.float64)
    if ref.shape != img.shape:
        raise ValueError(f"{name} shape {img.shape} differs from the reference {ref.shape}")
    if ref.size == 0:
        raise ValueError("empty images")
    return ref, img


def _range(ref, data_range):
    if data_range is None:
        data_range = float(ref.max() - ref.min())
    if not (data_range > 0 and math.isfinite(data_range)):
        raise ValueError(f"data_range must be positive and finite, got {data_range!r}")
    return data_range


def psnr(ref, img, *, data_range: float | None = None) -> float:
    """Peak signal-to-noise ratio ``10 log10(range^2 / MSE)`` in dB (inf if identical)."""
    ref, img = _pair(ref, img)
    dr = _range(ref, data_range)
    mse = float(np.mean((ref - img) ** 2))
    return math.inf if mse == 0 else 10.0 * math.log10(dr * dr / mse)


def ssim(ref, img, *, data_range: float | None = None) -> float:
    """Structural similarity (scikit-image ``structural_similarity``, Gaussian window)."""
    from skimage.metrics import structural_similarity

    ref, img = _pair(ref, img)
    dr = _range(ref, data_range)
    kw = {"channel_axis": -1} if ref.ndim == 3 else {}
    return float(
        structural_similarity(
            ref,
            img,
            data_range=dr,
            gaussian_weights=True,
            sigma=1.5,
            use_sample_covariance=False,
            **kw,
        )
    )


def isnr(ref, blurred, restored) -> float:
    """Improvement in SNR, ``10 log10(||ref - blurred||^2 / ||ref - restored||^2)`` dB."""
    ref, blurred = _pair(ref, blurred, "blurred")
    _, restored = _pair(ref, restored, "restored")
    return 10.0 * math.log10(
        float(np.sum((ref - blurred) ** 2)) / max(float(np.sum((ref - restored) ** 2)), 1e-300)
    )


def border_interior_psnr(ref, img, width, *, data_range: float | None = None):
    """PSNR on the border band of ``width`` pixels and on the interior rest.

    Parameters
    ----------
    width : int or (int, int)
        Band width along rows and columns; a natural choice is the blur's
        extent (the band where the frame lacks the blurred-in scene content).

    Returns
    -------
    (interior_psnr, border_psnr) in dB.
    """
    ref, img = _pair(ref, img)
    dr = _range(ref, data_range)
    wy, wx = (width, width) if np.isscalar(width) else width
    wy, wx = int(wy), int(wx)
    h, w = ref.shape[:2]
    if wy < 1 or wx < 1 or 2 * wy >= h or 2 * wx >= w:
        raise ValueError(f"border width {width!r} does not fit a frame of {h} x {w}")
    inner = np.zeros((h, w), dtype=bool)
    inner[wy:-wy, wx:-wx] = True
    err = (ref - img) ** 2
    if err.ndim == 3:
        err = err.mean(axis=2)
    return (
        10 * math.log10(dr * dr / max(float(err[inner].mean()), 1e-300)),
        10 * math.log10(dr * dr / max(float(err[~inner].mean()), 1e-300)),
    )


def noise_gain(filt) -> float:
    """RMS gain of white noise through a linear filter given on the full fft2 grid.

    ``sqrt(mean |W(f)|^2)``: the ratio of output to input noise standard
    deviation (Parseval). For a restoration returned with ``return_info=True``
    the Wiener solver reports the same figure computed on its rfft2 grid.
    """
    w = np.asarray(filt)
    if w.size == 0:
        raise ValueError("empty filter")
    return float(np.sqrt(np.mean(np.abs(w) ** 2)))


def mtf_nyquist(model, filt_gain=None, *, reg: float | None = None, prior_q=None):
    """MTF at Nyquist along x and y, before restoration and (optionally) after.

    Parameters
    ----------
    model : anything with ``otf(fx, fy)`` (mtf.Motion, mtf.System, ...)
    filt_gain : callable ``(fx, fy) -> complex`` or None
        The restoration filter's transfer ``W(f)``; the restored system's MTF
        is ``|W H|``.
    reg, prior_q : unused unless ``filt_gain`` is None and both are given:
        then ``W = conj(H) / (|H|^2 + reg * prior_q(fx, fy))`` (a Wiener filter).

    Returns
    -------
    dict ``{"before": (mtf_x, mtf_y), "after": (mtf_x, mtf_y) or None}``.
    """
    fx = np.array([0.5, 0.0])
    fy = np.array([0.0, 0.5])
    h = np.asarray(model.otf(fx, fy))
    before = tuple(float(v) for v in np.abs(h))
    after = None
    if filt_gain is None and reg is not None and prior_q is not None:
        w = np.conj(h) / (np.abs(h) ** 2 + reg * np.asarray(prior_q(fx, fy)))
        after = tuple(float(v) for v in np.abs(w * h))
    elif filt_gain is not None:
        after = tuple(float(v) for v in np.abs(np.asarray(filt_gain(fx, fy)) * h))
    return {"before": before, "after": after}


def overshoot(profile, low: float, high: float) -> float:
    """Overshoot of a step-edge profile: ``max(max - high, low - min, 0) / (high - low)``."""
    p = np.asarray(profile, dtype=float)
    step = float(high - low)
    if step == 0:
        raise ValueError("low and high must differ")
    if step < 0:
        p, low, high, step = -p, -low, -high, -step
    return max(float(p.max()) - high, low - float(p.min()), 0.0) / step


def edge_ringing(ref, img, *, width: int = 6, threshold: float = 0.25) -> float:
    """RMS error near the strong edges of ``ref`` relative to the edge contrast.

    The band is the pixels within ``width`` of where the reference's gradient
    magnitude exceeds ``threshold`` times its maximum; the contrast is the
    reference's 99th minus 1st percentile. 0 for a perfect restoration.
    """
    ref, img = _pair(ref, img)
    if ref.ndim == 3:
        ref, img = ref.mean(axis=2), img.mean(axis=2)
    g = np.hypot(ndimage.sobel(ref, 0), ndimage.sobel(ref, 1))
    if g.max() == 0:
        return 0.0
    band = ndimage.binary_dilation(g > threshold * g.max(), iterations=width)
    contrast = float(np.percentile(ref, 99) - np.percentile(ref, 1)) or 1.0
    return float(np.sqrt(np.mean((ref[band] - img[band]) ** 2))) / contrast
