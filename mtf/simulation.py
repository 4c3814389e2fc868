"""The paper's simulation method (section 4): shift-and-add of an optical PSF.

An optical PSF (Gaussian or Airy) is sampled on a fine grid, shifted to the
image position at each sampled instant of the exposure, accumulated and
normalised; the MTF follows by Fourier transform (eq. 25), divided by the
static optics' transfer function so that it is the motion's alone. The PSF
is evaluated analytically at the shifted coordinates, so the shifts are exact
(no interpolation); the only approximations are the time sampling (midpoint
rule, ``samples`` instants) and the spatial sampling (``step`` pixels).
It is an independent check of the analytic model, not a fast method.

:func:`average_relative_error` is the paper's eq. 27.

Why two simulators: this one reproduces the paper's validation of the *MTF* (a 1-D
curve, the optics divided out) and lives beside the model it checks;
:func:`dynmtf.restore.simulate` makes blurred *frames* (a 2-D scene, noise, the detector)
to test restorations without the inverse crime. They share no code on purpose: each is an
independent reference for a different consumer.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import special

from .model import Motion

__all__ = ["average_relative_error", "simulate_mtf", "simulate_otf"]


def _optics_lsf(x: np.ndarray, kind: str, width: float) -> np.ndarray:
    """Line spread function of the optics along x (unnormalised)."""
    if kind == "gaussian":
        return np.exp(-0.5 * (x / width) ** 2)
    if kind == "airy":
        # LSF of an Airy pattern with first zero radius `width` px: integrate the PSF over y
        return _airy_lsf(x, width)
    raise ValueError(f"optics must be 'gaussian' or 'airy', got {kind!r}")


def _airy_lsf(x: np.ndarray, r0: float) -> np.ndarray:
    k = 3.8317059702075125 / r0
    ys = np.linspace(-8 * r0, 8 * r0, 801)
    r = np.hypot(x[:, None], ys[None, :]) * k
    with np.errstate(invalid="ignore", divide="ignore"):
        psf = np.where(r > 1e-12, (2 * special.j1(r) / r) ** 2, 1.0)
    return psf.sum(axis=1)


def simulate_otf(
    motion,
    f: np.ndarray,
    *,
    optics: str = "gaussian",
    width: float = 0.5,
    samples: int | None = None,
    step: float = 0.05,
) -> np.ndarray:
    """OTF of the motion along x by the shift-and-add simulation.

    Parameters
    ----------
    motion : Motion or Trajectory (``position(t)`` and ``exposure``); only x is used.
    f : array of frequencies, cycles/pixel.
    optics : ``"gaussian"`` (sigma = width px) or ``"airy"`` (first zero at width px).
    width : optics size in pixels.
    samples : number of instants (midpoint rule); default 64 per vibration
        period and at least one per ``step`` of drift, min 256.
    step : spatial sampling of the fine grid, pixels.

    Returns
    -------
    complex ndarray like f: the accumulated PSF's transform divided by the
    static PSF's.

    Examples
    --------
    >>> import numpy as np
    >>> from dynmtf.mtf import Linear, Motion
    >>> f = np.array([0.02, 0.05])
    >>> h = simulate_otf(Motion(1.0, Linear(10.0)), f)
    >>> bool(np.abs(np.abs(h) - np.abs(np.sinc(f * 10.0))).max() < 1e-3)
    True

    References
    ----------
    .. [1] Xu, Y. et al. "Analysis of Dynamic Modulation Transfer Function for Complex
       Image Motion." Sensors 19 (2019): 5142. doi:10.3390/s19235142.
    """
    f = np.asarray(f, dtype=float)
    te = motion.exposure
    if samples is None:
        vibrations = motion.vibrations if isinstance(motion, Motion) else ()
        nu_max = max((v.frequency for v in vibrations), default=0.0)
        x0, x1, _, _ = motion.extent()
        samples = max(256, int(64 * nu_max * te), int((x1 - x0) / step))
    t = (np.arange(samples) + 0.5) * (te / samples)
    xs, _ = motion.position(t)
    x0, x1 = float(xs.min()), float(xs.max())
    reach = 8.0 * width
    grid = np.arange(math.floor((x0 - reach) / step), math.ceil((x1 + reach) / step) + 1) * step
    acc = np.zeros_like(grid)
    if optics == "airy":
        # the Airy LSF has no elementary form: tabulate it finely once, interpolate the shifts
        table_x = np.arange(-reach - step, reach + step, step / 16.0)
        table = _optics_lsf(table_x, optics, width)

        def lsf(x):
            return np.interp(x, table_x, table, left=0.0, right=0.0)
    else:

        def lsf(x):
            return _optics_lsf(x, optics, width)

    for xj in xs:
        acc += lsf(grid - xj)
    static = lsf(grid)
    phase = np.exp(-2j * math.pi * f[..., None] * grid)
    h_acc = phase @ acc / acc.sum()
    h_static = phase @ static / static.sum()
    return h_acc / h_static


def simulate_mtf(motion, f: np.ndarray, **kw) -> np.ndarray:
    """``|simulate_otf|`` (see :func:`simulate_otf`).

    Parameters
    ----------
    motion : Motion or Trajectory
    f : array_like
    **kw
        As for :func:`simulate_otf`.

    Returns
    -------
    ndarray

    Examples
    --------
    >>> from dynmtf.mtf import Linear, Motion
    >>> round(float(simulate_mtf(Motion(1.0, Linear(10.0)), [0.0])[0]), 6)
    1.0
    """
    return np.abs(simulate_otf(motion, f, **kw))


def average_relative_error(mtf_simulated, mtf_theory) -> float:
    """The paper's eq. 27, in percent: ``mean |(MTF_n - MTF'_n)/MTF'_n| * 100``.

    ``mtf_simulated`` plays MTF_n, ``mtf_theory`` MTF'_n (the method under test).

    Parameters
    ----------
    mtf_simulated, mtf_theory : array_like
        The same frequencies; ``mtf_theory`` nonzero.

    Returns
    -------
    float
        Percent.

    Examples
    --------
    >>> round(average_relative_error([1.0, 0.5], [1.0, 0.4]), 9)
    12.5

    References
    ----------
    .. [1] Xu, Y. et al. "Analysis of Dynamic Modulation Transfer Function for Complex
       Image Motion." Sensors 19 (2019): 5142. doi:10.3390/s19235142.
    """
    a = np.asarray(mtf_simulated, dtype=float)
    b = np.asarray(mtf_theory, dtype=float)
    if a.shape != b.shape or a.size == 0:
        raise ValueError(f"need two non-empty arrays of one shape, got {a.shape} and {b.shape}")
    with np.errstate(divide="ignore", invalid="ignore"):
        return float(np.mean(np.abs((a - b) / b)) * 100.0)
