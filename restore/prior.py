"""The image prior of the Wiener filter: one definition of ``Q(f)``.

The prior models the image's power spectrum as ``S(f) = A / Q(f)``:

* ``prior="spectrum"`` (default): ``Q(f) = |f|^beta + f0^beta``, a power law with exponent
  ``beta`` (natural scenes: 1.5-3.5), floored at ``f0 = 1 / max(Hp, Wp)`` so that the lowest
  frequencies of the working grid are not left unregularised;
* ``prior="laplacian"``: ``Q(f) = |L(f)|^2 / 64 + f0^4`` with ``L`` the 5-point Laplacian,
  ``|L(f)| = 4 sin^2(pi fx) + 4 sin^2(pi fy)`` (``beta`` is 4 by construction);

and ``Q(0) = 0``: the mean is not penalised (``H(0) = 1`` restores it exactly).

Frequencies are in cycles per pixel, ``fx`` along columns and ``fy`` along rows, in
``[-0.5, 0.5]``; ``work`` is the ``(Hp, Wp)`` shape of the working grid, which sets ``f0``.
The filter (:mod:`dynmtf.restore.wiener`), the prior fit, the tiles' reach
(:mod:`dynmtf.restore.tiles`) and the quality figures (:mod:`dynmtf.restore.quality`) all
evaluate ``Q`` through this module.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from scipy import fft as sfft

from ..jit import kernel

__all__ = ["PRIORS", "PowerLawSlope", "prior_beta", "prior_grid", "prior_values"]

#: The prior shapes the Wiener filter knows.
PRIORS = ("spectrum", "laplacian")

_LAPLACIAN_BETA = 4.0
_DEFAULT_BETA = 2.0


def prior_beta(prior: str, beta: float | None) -> float:
    """The exponent of ``Q`` at high frequency: 4 for the Laplacian, ``beta`` (default 2)
    for the power law.

    Parameters
    ----------
    prior : {"spectrum", "laplacian"}
    beta : float or None

    Returns
    -------
    float

    Examples
    --------
    >>> prior_beta("spectrum", None), prior_beta("spectrum", 2.7), prior_beta("laplacian", 1.0)
    (2.0, 2.7, 4.0)
    """
    _check(prior)
    if prior == "laplacian":
        return _LAPLACIAN_BETA
    return _DEFAULT_BETA if beta is None else float(beta)


def _check(prior: str) -> None:
    if prior not in PRIORS:
        raise ValueError(f"prior must be one of {', '.join(PRIORS)}, got {prior!r}")


def _floor(work: tuple[int, int]) -> float:
    return 1.0 / max(work)


def _laplacian(fx, fy):
    return 4 * np.sin(np.pi * fy) ** 2 + 4 * np.sin(np.pi * fx) ** 2


def prior_values(fx, fy, work: tuple[int, int], prior: str = "spectrum", beta=None):
    """``Q(fx, fy)`` in float64 at arbitrary frequencies (broadcast), 0 at the origin.

    Parameters
    ----------
    fx, fy : array_like
        Frequencies in cycles per pixel (columns, rows).
    work : (int, int)
        Shape of the working grid (sets the floor ``f0 = 1 / max(work)``).
    prior : {"spectrum", "laplacian"}
    beta : float, optional
        Exponent of the power law (default 2; ignored by the Laplacian).

    Returns
    -------
    ndarray of float64

    Examples
    --------
    >>> q = prior_values([0.0, 0.5], [0.0, 0.0], (100, 100), "spectrum", 2.0)
    >>> [round(float(v), 6) for v in q]
    [0.0, 0.2501]
    """
    b = prior_beta(prior, beta)
    fx = np.asarray(fx, dtype=np.float64)
    fy = np.asarray(fy, dtype=np.float64)
    f0 = _floor(work)
    if prior == "laplacian":
        lap = _laplacian(fx, fy)
        q = lap * lap / 64.0 + f0**4
    else:
        q = (fx * fx + fy * fy) ** (0.5 * b) + f0**b
    return np.where((fx == 0) & (fy == 0), 0.0, q)


class PowerLawSlope:
    """``Q`` of the power law and ``d log Q / d beta`` at fixed (nonzero) frequencies, for
    many ``beta`` (the likelihood fit of ``beta``): ``Q = |f|^beta + f0^beta`` and
    ``dQ/dbeta = |f|^beta ln|f| + f0^beta ln f0``; ``ln|f|`` is taken once (the fit
    evaluates the prior at the same frequencies at every step). Called with ``beta``, it
    returns ``(q, dlogq)`` in float64.

    Parameters
    ----------
    fx, fy : array_like
        Nonzero frequencies, cycles per pixel.
    work : (int, int)

    Examples
    --------
    >>> import numpy as np
    >>> q, s = PowerLawSlope(np.array([0.3]), np.array([0.4]), (10, 10))(2.0)
    >>> round(float(q[0]), 6), round(float(s[0]), 4)  # (0.25 ln 0.5 + 0.01 ln 0.1) / 0.26
    (0.26, -0.755)
    """

    def __init__(self, fx, fy, work: tuple[int, int]) -> None:
        self.f0 = _floor(work)
        fx = np.asarray(fx, np.float64)
        fy = np.asarray(fy, np.float64)
        self.log_f = 0.5 * np.log(fx * fx + fy * fy)

    def __call__(self, beta: float) -> tuple[np.ndarray, np.ndarray]:
        e1 = np.exp(beta * self.log_f)
        e0 = self.f0**beta
        q = e1 + e0
        return q, (e1 * self.log_f + e0 * math.log(self.f0)) / q


def prior_grid(
    work: tuple[int, int], prior: str = "spectrum", beta=None, dtype=np.float32
) -> np.ndarray:
    """``Q`` on the rfft2 grid of ``work``, shape ``(Hp, Wp // 2 + 1)``, ``Q[0, 0] = 0``.

    ``dtype=float32`` (the filter's) builds it in one buffer; ``float64`` is for the reach of
    the filter's impulse response, whose float32 rounding would put a floor of about
    ``1e-7 N`` under it.

    Parameters
    ----------
    work : (int, int)
    prior : {"spectrum", "laplacian"}
    beta : float, optional
    dtype : numpy.float32 or numpy.float64

    Returns
    -------
    ndarray, ``(Hp, Wp // 2 + 1)``

    Examples
    --------
    >>> q = prior_grid((8, 8), "laplacian")
    >>> q.shape, q.dtype, float(q[0, 0])
    ((8, 5), dtype('float32'), 0.0)
    """
    b = prior_beta(prior, beta)
    fy = sfft.fftfreq(work[0])
    fx = sfft.rfftfreq(work[1])
    f0 = _floor(work)
    if prior == "laplacian":
        lap = _laplacian(fx[None, :], fy[:, None])
        q = (lap * lap / 64.0 + f0**4).astype(dtype)
    else:
        fy, fx = fy.astype(dtype), fx.astype(dtype)
        q = np.empty((work[0], fx.size), dtype)
        if dtype == np.float32:
            _k_power_grid(q, fy * fy, fx * fx, dtype(0.5 * b), dtype(f0**b))
        else:
            _power_grid_small(q, fy * fy, fx * fx, dtype(0.5 * b), dtype(f0**b))
    q[0, 0] = 0.0
    return q


def _power_grid_small(q, fy2, fx2, half_b, floor):
    """:func:`_k_power_grid` in numpy (small calls, and the float64 grids)."""
    np.add.outer(fy2, fx2, out=q)
    np.power(q, half_b, out=q)
    q += floor


@kernel(small=_power_grid_small)
def _k_power_grid(q, fy2, fx2, half_b, floor):  # pragma: no cover - compiled
    """``q[i, j] = (fy2[i] + fx2[j]) ** half_b + floor``, one parallel pass. Rows past the
    middle are copies of their mirror rows ``m - i``: ``fftfreq``'s ``-i / m`` is exactly
    ``-(i / m)``, so half the powers are computed, bit for bit the same."""
    m, n = q.shape
    half = m // 2 + 1
    for i in numba.prange(half):
        for j in range(n):
            q[i, j] = (fy2[i] + fx2[j]) ** half_b + floor
    for i in numba.prange(half, m):
        for j in range(n):
            q[i, j] = q[m - i, j]
