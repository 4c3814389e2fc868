"""The paper's formulas and the older approximations it compares against.

These are baselines for comparison, not the model: use :meth:`dynmtf.mtf.Motion.otf`.
Frequencies f are cycles/pixel along the motion axis (the paper's motion is
one-dimensional, ``x(t) = v t + D cos(omega t)``); v in px/s, D in px, nu in Hz,
te in s.

Errata of the paper (Xu et al., Sensors 2019) handled here
---------------------------------------------------------
* eq. 14: the sums A, B, C, D lack the factor ``1/te`` (from the exposure
  average); as printed the result is wrong whenever te != 1 s (at te = 2 s,
  f = 0.05, v = 12, D = 8, nu = 1 it gives 0.169 instead of 0.084). Every
  term ``sin(y te)/y`` or ``(1 - cos(y te))/y`` divides 0/0 when
  ``y = 2 n omega +- 2 pi f v = 0`` (resonance, e.g. f = 0.5, v = 12, nu = 1,
  n = 3) and gives NaN. :func:`paper_eq14` implements the corrected form,
  ``as_printed=True`` the printed one.
* eq. 26: ``sin(2 pi f v te)/(2 pi f v te)`` treats the blur *length* v te as
  a radius. The MTF of uniform drift over a length ``L = v te`` is
  ``|sin(pi f L)/(pi f L)|`` (it is what eq. 14 itself reduces to at D = 0).
  :func:`linear_mtf` is the correct form; ``as_printed=True`` the printed one.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import special

from .evaluate import drift_otf
from .model import Motion, _broadcast

__all__ = [
    "former_method_otf",
    "j0_mtf",
    "linear_mtf",
    "paper_eq14",
    "product_otf",
]


def linear_mtf(f, v: float, te: float, *, as_printed: bool = False) -> np.ndarray:
    """MTF of uniform drift (eq. 26): ``|sinc(f v te)|`` (``np.sinc`` is normalised).

    ``as_printed=True`` gives the paper's ``|sin(2 pi f v te)/(2 pi f v te)|``.

    Parameters
    ----------
    f : array_like
        Frequency along the drift, cycles/pixel.
    v : float
        Drift speed, pixels/second.
    te : float
        Exposure, seconds.
    as_printed : bool
        The paper's printed form (its erratum kept) instead of the correct one.

    Returns
    -------
    ndarray

    Examples
    --------
    >>> round(float(linear_mtf(0.05, 10.0, 1.0)), 6)  # sinc(0.5) = 2 / pi
    0.63662
    """
    f = np.asarray(f, dtype=float)
    k = 2.0 if as_printed else 1.0
    return np.abs(np.sinc(k * f * v * te))


def j0_mtf(f, amplitude: float) -> np.ndarray:
    """MTF of a fast sinusoidal vibration (eq. 28): ``|J0(2 pi f D)|``.

    Exact only for an integer number of periods in the exposure (or in the
    limit te/T -> inf); the long-exposure classic.

    Parameters
    ----------
    f : array_like
        Frequency along the vibration, cycles/pixel.
    amplitude : float
        The vibration's amplitude D, pixels.

    Returns
    -------
    ndarray

    Examples
    --------
    >>> from scipy.special import j0
    >>> bool(abs(float(j0_mtf(0.1, 3.0)) - abs(j0(2 * 3.141592653589793 * 0.3))) < 1e-15)
    True
    """
    return np.abs(special.j0(2.0 * math.pi * np.asarray(f, dtype=float) * amplitude))


def _start_velocity(motion: Motion) -> tuple[float, float]:
    """Image velocity (vx, vy) at the start of the exposure, px/s."""
    vx = vy = 0.0
    if motion.linear is not None:
        vx += motion.linear.velocity * math.cos(motion.linear.angle)
        vy += motion.linear.velocity * math.sin(motion.linear.angle)
    for vib in motion.vibrations:
        s = -2.0 * math.pi * vib.frequency * vib.amplitude * math.sin(vib.phase)
        vx += s * math.cos(vib.angle)
        vy += s * math.sin(vib.angle)
    return vx, vy


def former_method_otf(motion: Motion, fx, fy=None) -> np.ndarray:
    """The "former method" (the paper's ref. [17]): the motion taken as uniform.

    For short exposures the image velocity is taken as constant, equal to
    its value at the start of the exposure,
    ``r'(0) = v u_lin - sum_k 2 pi nu_k D_k sin(phi_k) u_k``, and the OTF is
    that of the drift ``r'(0) t`` (a sinc with its linear phase).

    Parameters
    ----------
    motion : Motion
    fx, fy : array_like
        Frequencies, cycles/pixel (``fy=None``: 0).

    Returns
    -------
    ndarray of complex

    Examples
    --------
    >>> from dynmtf.mtf import Linear, Motion
    >>> import numpy as np
    >>> h = former_method_otf(Motion(1.0, Linear(10.0)), 0.05)
    >>> bool(np.isclose(abs(h), abs(np.sinc(0.5))))  # a pure drift: the exact sinc
    True
    """
    fx, fy = _broadcast(fx, fy)
    vx, vy = _start_velocity(motion)
    return drift_otf((fx * vx + fy * vy) * motion.exposure)


def product_otf(motion: Motion, fx, fy=None, *, tol: float = 1e-12) -> np.ndarray:
    """Product of the separate OTFs of the drift and of each vibration (each exact alone).

    The usual error-budget shortcut; wrong for mixed motion because the
    exposure average of a product is not the product of the averages.

    Parameters
    ----------
    motion : Motion
    fx, fy : array_like
    tol : float
        Accuracy of each factor.

    Returns
    -------
    ndarray of complex

    Examples
    --------
    >>> import numpy as np
    >>> from dynmtf.mtf import Linear, Motion, Vibration
    >>> m = Motion(1.0, Linear(12.0), [Vibration(8.0, 1.0)])
    >>> bool(abs(product_otf(m, 0.05) - m.otf(0.05)) > 1e-3)  # the product is not the OTF
    True
    """
    fx, fy = _broadcast(fx, fy)
    out = np.ones(fx.shape, dtype=complex)
    if motion.linear is not None:
        out = out * Motion(motion.exposure, motion.linear).otf(fx, fy, tol=tol)
    for vib in motion.vibrations:
        out = out * Motion(motion.exposure, None, (vib,)).otf(fx, fy, tol=tol)
    if motion.jitter is not None:
        out = out * motion.jitter.otf(fx, fy)
    return out


def _sin_over(y, te):
    """sin(y te)/y, finite at y = 0 (value te)."""
    return te * np.sinc(y * te / math.pi)


def _one_minus_cos_over(y, te):
    """(1 - cos(y te))/y = 2 sin^2(y te / 2)/y, finite at y = 0 (value 0)."""
    u = 0.5 * y * te
    return te * np.sin(u) * np.sinc(u / math.pi)


def paper_eq14(
    f,
    v: float,
    amplitude: float,
    frequency: float,
    te: float,
    *,
    order: int = 20,
    as_printed: bool = False,
) -> np.ndarray:
    """The paper's eq. 14 (real-form Bessel series), truncated at ``n <= order``.

    With the paper's N = 20 the sums reach Bessel orders 40 (``J_{2n}``) and
    39; accuracy is lost once ``2 pi f D`` passes about 40. Vibration phase is
    0 (``x(t) = v t + D cos(omega t)``).

    ``as_printed=False`` (default): corrected, i.e. A..D divided by te and
    every ``sin(y te)/y``, ``(1 - cos(y te))/y`` evaluated in a form finite at
    resonance. ``as_printed=True``: exactly as printed (no 1/te; NaN at
    resonance) to document the errata.

    Parameters
    ----------
    f : array_like
        Frequency along the (common) direction, cycles/pixel.
    v, amplitude, frequency, te : float
        Drift speed (px/s), vibration amplitude (px) and frequency (Hz), exposure (s).
    order : int
        Highest Bessel order kept.
    as_printed : bool
        The equation as printed (with the paper's erratum) instead of the corrected one.

    Returns
    -------
    ndarray

    Examples
    --------
    >>> import numpy as np
    >>> from dynmtf.mtf import Linear, Motion, Vibration
    >>> m = Motion(1.0, Linear(12.0), [Vibration(8.0, 1.0)])
    >>> bool(np.isclose(paper_eq14(0.05, 12.0, 8.0, 1.0, 1.0), m.mtf(0.05), atol=1e-9))
    True
    """
    f = np.asarray(f, dtype=float)
    w = 2.0 * math.pi * frequency
    p = 2.0 * math.pi * f * v
    z = 2.0 * math.pi * f * amplitude
    with np.errstate(invalid="ignore", divide="ignore"):
        if as_printed:

            def S(y):
                return np.sin(y * te) / y

            def C(y):
                return (1.0 - np.cos(y * te)) / y

            j0 = special.j0(z)
            first = j0 * np.sin(p * te) / (p * te)
            second = j0 * np.sin(p * te / 2) ** 2 / (p * te / 2)
            scale = 1.0
        else:

            def S(y):
                return _sin_over(y, te)

            def C(y):
                return _one_minus_cos_over(y, te)

            j0 = special.j0(z)
            first = j0 * np.sinc(p * te / math.pi)
            second = j0 * np.sin(p * te / 2) * np.sinc(p * te / (2 * math.pi))
            scale = 1.0 / te
        A = B = Cc = Dd = 0.0
        for n in range(1, order + 1):
            sgn = (-1.0) ** n
            je = special.jv(2 * n, z)
            jo = special.jv(2 * n - 1, z)
            ye_p, ye_m = 2 * n * w + p, 2 * n * w - p
            yo_p, yo_m = (2 * n - 1) * w + p, (2 * n - 1) * w - p
            A = A + sgn * je * (S(ye_p) + S(ye_m))
            B = B + sgn * jo * (C(yo_p) - C(yo_m))
            Cc = Cc + sgn * je * (C(ye_p) - C(ye_m))
            Dd = Dd + sgn * jo * (S(yo_p) + S(yo_m))
        re = first + scale * (A + B)
        im = second + scale * (Cc - Dd)
    if not as_printed:
        at0 = f == 0
        re = np.where(at0, 1.0, re)
        im = np.where(at0, 0.0, im)
    return np.sqrt(re * re + im * im)
