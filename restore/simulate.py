"""Physical simulation of a motion-blurred frame that avoids the "inverse crime".

The restoration multiplies spectra on a pixel grid by the model's OTF. Data
made by that same multiply flatter any restoration; this simulation differs
from it in every step:

1. the scene is a *fine* canvas, ``oversample`` samples per output pixel and axis;
2. the trajectory ``r(t)`` is integrated in time: ``samples`` instants over the
   exposure, each splatted bilinearly at ``oversample * r(t)`` onto a fine-grid
   path kernel (the time integral of a moving delta);
3. the canvas is convolved with that kernel *linearly* (no wrap-around) and
   only the ``valid`` part is kept: every output pixel sees real scene content
   moving in from outside the frame, so the frame is not periodic;
4. fine samples are binned ``oversample x oversample`` into pixels (the
   detector's integration over the pixel area; the sharp reference is binned
   the same way);
5. Poisson noise on ``photons`` electrons per unit of scene value plus Gaussian
   read noise, from ``numpy.random.default_rng(seed)``.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from scipy import signal

__all__ = ["Simulated", "path_kernel", "simulate"]


class Simulated(NamedTuple):
    """Result of :func:`simulate` (all float64, same shape ``(h, w)``, scene units)."""

    blurred: np.ndarray  # the noisy blurred frame
    sharp: np.ndarray  # the same pixels without motion and noise (the reference)
    noise_sigma: float  # RMS standard deviation of the added noise, scene units


def path_kernel(model, oversample: int, samples: int | None = None):
    """Time-integrated path of ``model`` on a grid ``oversample`` times finer than pixels.

    Returns
    -------
    kernel : (ky, kx) float64, sums to 1
    origin : (cy, cx) index of displacement 0 in ``kernel``
    """
    te = float(model.exposure)
    x0, x1, y0, y1 = model.extent()
    length = math.hypot(x1 - x0, y1 - y0)
    if samples is None:
        samples = int(min(max(4000, 40 * length * oversample), 400000))
    t = (np.arange(samples) + 0.5) / samples * te
    t0 = float(getattr(model, "t", [0.0])[0]) if hasattr(model, "t") else 0.0
    px, py = model.position(t + t0)
    px = np.asarray(px, dtype=float) * oversample
    py = np.asarray(py, dtype=float) * oversample
    cx = math.ceil(max(0.0, -px.min())) + 1
    cy = math.ceil(max(0.0, -py.min())) + 1
    kx = cx + math.ceil(max(0.0, px.max())) + 2
    ky = cy + math.ceil(max(0.0, py.max())) + 2
    k = np.zeros((ky, kx))
    gx, gy = px + cx, py + cy
    ix, iy = np.floor(gx).astype(int), np.floor(gy).astype(int)
    fx, fy = gx - ix, gy - iy
    for dy, wy in ((0, 1 - fy), (1, fy)):
        for dx, wx in ((0, 1 - fx), (1, fx)):
            np.add.at(k, (iy + dy, ix + dx), wy * wx)
    jit = getattr(model, "jitter", None)
    if jit is not None and jit.sigma > 0:
        from scipy import ndimage

        s = jit.sigma * oversample
        if jit.angle is None:
            k = ndimage.gaussian_filter(np.pad(k, int(4 * s) + 1), s)
        else:  # anisotropic: rotate-free approximation by separable axes
            sx, sy = abs(s * math.cos(jit.angle)), abs(s * math.sin(jit.angle))
            k = ndimage.gaussian_filter(np.pad(k, int(4 * s) + 1), (sy, sx))
        cy += int(4 * s) + 1
        cx += int(4 * s) + 1
    return k / k.sum(), (cy, cx)


def _bin(a: np.ndarray, n: int) -> np.ndarray:
    h, w = a.shape[0] // n, a.shape[1] // n
    return a[: h * n, : w * n].reshape(h, n, w, n).mean(axis=(1, 3))


def simulate(
    scene,
    model,
    *,
    oversample: int = 2,
    photons: float | None = 1000.0,
    read_noise: float = 0.0,
    seed: int | None = 0,
    margin: int = 0,
    samples: int | None = None,
) -> Simulated:
    """Blur ``scene`` by ``model``'s motion as a camera would (see the module doc).

    Parameters
    ----------
    scene : (Hs, Ws) array_like of finite floats
        Scene radiance on the fine canvas: ``oversample`` samples per output
        pixel along each axis (e.g. a 512 x 512 image with ``oversample=2``
        gives a frame of about 256 x 256 minus the blur's extent).
    model : mtf.Motion or mtf.Trajectory (``exposure``, ``position(t)``, ``extent()``)
        Motion in *output* pixels.
    oversample : int >= 1
    photons : float or None
        Expected photo-electrons for a scene value of 1 (Poisson noise).
        None: no shot noise.
    read_noise : float >= 0
        Gaussian read noise, electrons (scene units when ``photons`` is None).
    seed : int or None
        Seed of ``numpy.random.default_rng``: the result is deterministic for a seed.
    margin : int >= 0
        Extra output pixels cropped from every side.
    samples : int, optional
        Time samples of the exposure (default: 40 per fine pixel of path, >= 4000).

    Returns
    -------
    Simulated(blurred, sharp, noise_sigma): float64 ``(h, w)`` with
    ``h = (Hs - ky + 1) // oversample - 2 margin`` (``ky`` the fine path kernel's height).
    """
    f = np.asarray(scene, dtype=float)
    if f.ndim != 2 or f.size == 0:
        raise ValueError(f"scene must be a non-empty 2-D array, got shape {f.shape}")
    if not np.all(np.isfinite(f)):
        raise ValueError("scene must be finite (no NaN or inf)")
    if int(oversample) != oversample or oversample < 1:
        raise ValueError(f"oversample must be an integer >= 1, got {oversample!r}")
    oversample = int(oversample)
    if photons is not None and not (photons > 0 and math.isfinite(photons)):
        raise ValueError(f"photons must be a positive number or None, got {photons!r}")
    if not (read_noise >= 0 and math.isfinite(read_noise)):
        raise ValueError(f"read_noise must be >= 0, got {read_noise!r}")
    if margin < 0:
        raise ValueError(f"margin must be >= 0, got {margin!r}")
    k, (cy, cx) = path_kernel(model, oversample, samples)
    ky, kx = k.shape
    if ky > f.shape[0] or kx > f.shape[1]:
        raise ValueError(
            f"scene {f.shape} is smaller than the blur's path kernel {k.shape} "
            f"at oversample={oversample}"
        )
    blurred = signal.fftconvolve(f, k, mode="valid")
    # valid index i holds the blurred value at fine position i + (ky - 1 - cy)
    oy, ox = ky - 1 - cy, kx - 1 - cx
    sharp = f[oy : oy + blurred.shape[0], ox : ox + blurred.shape[1]]
    blurred = _bin(blurred, oversample)
    sharp = _bin(sharp, oversample)
    if margin:
        if 2 * margin >= min(blurred.shape):
            raise ValueError(f"margin {margin} leaves no frame of shape {blurred.shape}")
        blurred = blurred[margin:-margin, margin:-margin]
        sharp = sharp[margin:-margin, margin:-margin]
    rng = np.random.default_rng(seed)
    var = np.zeros_like(blurred)
    if photons is not None:
        counts = rng.poisson(np.maximum(blurred, 0.0) * photons).astype(float)
        var += np.maximum(blurred, 0.0) / photons
        if read_noise:
            counts += rng.normal(0.0, read_noise, blurred.shape)
            var += (read_noise / photons) ** 2
        noisy = counts / photons
    else:
        noisy = blurred + (rng.normal(0.0, read_noise, blurred.shape) if read_noise else 0.0)
        var += read_noise**2
    return Simulated(noisy, np.ascontiguousarray(sharp), float(math.sqrt(var.mean())))
