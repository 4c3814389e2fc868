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

It is not :mod:`dynmtf.mtf.simulation`, the paper's shift-and-add of an optical PSF that
checks the model's *MTF curve*; this one makes *frames* for restoration tests, and shares
no code with the OTF the restorers use.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from ..mtf.protocol import check_model
from ..mtf.system import DiffractionOptics, GaussianOptics

__all__ = ["Simulated", "path_kernel", "simulate"]


class Simulated(NamedTuple):
    """Result of :func:`simulate` (all float64, same shape ``(h, w)``, scene units).

    Examples
    --------
    >>> import numpy as np
    >>> from dynmtf import mtf
    >>> sim = simulate(np.ones((64, 64)), mtf.Motion(1.0, mtf.Linear(4.0)), photons=None)
    >>> bool(np.allclose(sim.blurred, sim.sharp)), sim.noise_sigma  # a flat scene: unchanged
    (True, 0.0)
    """

    blurred: np.ndarray  # the noisy blurred frame
    sharp: np.ndarray  # the same pixels without motion and noise (the reference)
    noise_sigma: float  # RMS standard deviation of the added noise, scene units


def path_kernel(model, oversample: int, samples: int | None = None):
    """The blur of ``model`` on a grid ``oversample`` times finer than pixels.

    The path ``model.position(t)`` at ``samples`` instants (midpoint rule) splatted
    bilinearly; then, each convolved in on the fine grid, Gaussian jitter (isotropic, or
    along its direction), the optics of a :class:`dynmtf.mtf.System` (Gaussian, or the Airy pattern
    out to 99 % of its energy) and its detector aperture (a square of side
    ``sqrt(fill_factor)`` pixels, on top of the pixel binning of :func:`simulate`).

    Parameters
    ----------
    model : BlurModel
    oversample : int
        Fine samples per pixel and axis.
    samples : int, optional
        Time samples of the exposure.

    Returns
    -------
    kernel : (ky, kx) float64, sums to 1
    origin : (cy, cx) index of displacement 0 in ``kernel``

    Examples
    --------
    >>> from dynmtf import mtf
    >>> k, (cy, cx) = path_kernel(mtf.Motion(1.0, mtf.Linear(3.0)), 4)
    >>> round(float(k.sum()), 12), k.sum(axis=1).round(12).tolist()  # along x: one row
    (1.0, [0.0, 1.0, 0.0])
    """
    motion = check_model(model).motion
    te = float(motion.exposure)
    x0, x1, y0, y1 = motion.extent()
    length = math.hypot(x1 - x0, y1 - y0)
    if samples is None:
        samples = int(min(max(4000, 40 * length * oversample), 400000))
    t = (np.arange(samples) + 0.5) / samples * te
    px, py = motion.position(t)
    k, (cy, cx) = _splat(np.asarray(px, float) * oversample, np.asarray(py, float) * oversample)
    from scipy import signal  # imported here: it takes ~1.5 s, and only simulations need it

    for part, (oy, ox) in _static_kernels(model, oversample):
        k = signal.fftconvolve(k, part)
        cy, cx = cy + oy, cx + ox
    k = np.maximum(k, 0.0)
    return k / k.sum(), (cy, cx)


def _splat(gx: np.ndarray, gy: np.ndarray, weights=None):
    """Points ``(gx, gy)`` (fine-grid units) splatted bilinearly; returns the array and the
    index of displacement 0."""
    w = np.ones_like(gx) if weights is None else weights
    cx = math.ceil(max(0.0, -gx.min())) + 1
    cy = math.ceil(max(0.0, -gy.min())) + 1
    kx = cx + math.ceil(max(0.0, gx.max())) + 2
    ky = cy + math.ceil(max(0.0, gy.max())) + 2
    k = np.zeros((ky, kx))
    gx, gy = gx + cx, gy + cy
    ix, iy = np.floor(gx).astype(int), np.floor(gy).astype(int)
    fx, fy = gx - ix, gy - iy
    for dy, wy in ((0, 1 - fy), (1, fy)):
        for dx, wx in ((0, 1 - fx), (1, fx)):
            np.add.at(k, (iy + dy, ix + dx), w * wy * wx)
    return k, (cy, cx)


def _static_kernels(model, oversample: int):
    """Fine-grid kernels of jitter, optics and detector, each ``(kernel, origin)``."""
    from scipy import special

    out = []
    jit = model.jitter
    if jit is not None and jit.sigma > 0:
        s = jit.sigma * oversample
        if jit.angle is None:
            out.append(_gaussian2d(s))
        else:  # a Gaussian along the jitter's direction: a line of weights
            u = np.linspace(-6 * s, 6 * s, max(64, int(24 * s)))
            w = np.exp(-0.5 * (u / s) ** 2)
            out.append(_splat(u * math.cos(jit.angle), u * math.sin(jit.angle), w))
    optics = model.optics
    if isinstance(optics, GaussianOptics) and optics.sigma_px > 0:
        out.append(_gaussian2d(optics.sigma_px * oversample))
    elif isinstance(optics, DiffractionOptics):
        # Airy pattern of first zero r0 = 1.22 lambda N; its encircled energy
        # 1 - J0^2 - J1^2 reaches 99 % near k r = 64
        r0 = 1.22 * optics.wavelength_um * optics.f_number / optics.pixel_pitch_um * oversample
        kk = 3.8317059702075125 / r0
        rad = math.ceil(64.0 / kk)
        g = np.arange(-rad, rad + 1)
        r = np.hypot(g[:, None], g[None, :]) * kk
        with np.errstate(invalid="ignore", divide="ignore"):
            a = np.where(r > 1e-12, (2 * special.j1(r) / r) ** 2, 1.0)
        a[r > 64.0] = 0.0
        out.append((a, (rad, rad)))
    det = model.detector
    if det is not None:
        half = 0.5 * math.sqrt(det.fill_factor) * oversample
        n = math.ceil(half + 0.5)
        i = np.arange(-n, n + 1)
        # overlap of the fine cell [i - 1/2, i + 1/2] with the aperture [-half, half]
        w1 = np.clip(np.minimum(i + 0.5, half) - np.maximum(i - 0.5, -half), 0.0, None)
        out.append((np.outer(w1, w1), (n, n)))
    return out


def _gaussian2d(s: float):
    r = math.ceil(5 * s) + 1
    g = np.exp(-0.5 * (np.arange(-r, r + 1) / s) ** 2)
    return np.outer(g, g), (r, r)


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
    model : mtf.Motion, mtf.Trajectory or mtf.System
        Motion in *output* pixels; a System's optics and detector are applied too
        (see :func:`path_kernel`).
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

    Examples
    --------
    >>> import numpy as np
    >>> from dynmtf import mtf
    >>> scene = np.random.default_rng(0).random((96, 96))
    >>> sim = simulate(scene, mtf.Motion(1.0, mtf.Linear(6.0)), oversample=2, seed=1)
    >>> sim.blurred.shape == sim.sharp.shape, sim.noise_sigma > 0
    (True, True)

    References
    ----------
    .. [1] Kaipio, J., Somersalo, E. "Statistical inverse problems: discretization, model
       reduction and inverse crimes." J. Comput. Appl. Math. 198 (2007): 493-504.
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
    from scipy import signal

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
