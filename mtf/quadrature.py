r"""Composite Gauss–Legendre quadrature of the exposure average, with a rigorous error bound.

``H = integral_0^1 exp(-i phi(s)) ds`` with ``s = t / te`` and
``phi(s) = 2 pi d s + sum_k z_k cos(2 pi c_k s + phi_k)`` (``d``, ``z_k``,
``c_k`` as in :mod:`dynmtf.mtf.series`). The integrand is entire. On a panel of
half-width h mapped to [-1, 1] it is bounded on the Bernstein ellipse
``E_rho`` (imaginary half-axis ``sigma = (rho - 1/rho)/2``) by
``M(rho) = exp(2 pi |d| h sigma + sum_k |z_k| sinh(2 pi c_k h sigma))``
(``|Im cos(x+iy)| <= sinh|y|``), so n-point Gauss–Legendre on each of P
panels errs by at most ``(1/2) (64/15) M(rho) rho^{-2(n-1)} / (rho^2 - 1)``
(Trefethen, SIAM Review 50, 2008, Thm 4.5, whose ``I_n`` has n + 1 nodes;
summed over panels of total length 1). For each frequency the panel count P
(a power of two) and n are
chosen to minimise ``P n`` subject to that bound <= tol, minimised over a
grid of rho.

This is the vectorised numpy peer of the series in benchmarks, and the
method ``"auto"`` picks where it is cheaper (many vibrations, or a fraction
of a cycle in the exposure).
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

__all__ = ["gauss_legendre_otf", "quadrature_plan"]

_RHO = np.exp(np.linspace(np.log(1.02), np.log(60.0), 48))
_PANELS = 2 ** np.arange(0, 21)


@lru_cache(maxsize=1024)  # a scene's frequencies can ask for 100+ node counts: keep them all
def _gl(n: int) -> tuple[np.ndarray, np.ndarray]:
    x, w = np.polynomial.legendre.leggauss(n)
    return x, w


def quadrature_plan(
    d: np.ndarray, z: np.ndarray, c: np.ndarray, tol: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Panels P and nodes per panel n for each frequency, and the error bound.

    d : (m,) drift cycles; z : (K, m) vibration arguments; c : (K,) cycles per exposure.
    Returns (P, n, bound) arrays of shape (m,).

    Parameters
    ----------
    d : (m,) drift phase in cycles; z : (K, m); c : (K,) ``nu_k te``.
    tol : float

    Returns
    -------
    panels, nodes, bound : (m,) arrays

    Examples
    --------
    >>> import numpy as np
    >>> p, n, b = quadrature_plan(np.array([0.6]), np.array([[2.5]]), np.array([1.0]), 1e-12)
    >>> bool(b[0] <= 1e-12)
    True
    """
    d = np.abs(np.asarray(d, float))
    z = np.abs(np.atleast_2d(np.asarray(z, float)))
    c = np.abs(np.asarray(c, float)).reshape(-1)
    m = d.shape[0]
    best_cost = np.full(m, np.inf)
    best_p = np.ones(m, dtype=np.int64)
    best_n = np.full(m, 1, dtype=np.int64)
    best_b = np.full(m, np.inf)
    sig = 0.5 * (_RHO - 1.0 / _RHO)  # (R,)
    log_rho = np.log(_RHO)
    for P in _PANELS:
        h = 0.5 / P
        # log M(rho) for all rho: (m, R)
        logm = 2 * math.pi * d[:, None] * h * sig[None, :]
        with np.errstate(over="ignore", invalid="ignore"):
            for k in range(z.shape[0]):
                sh = np.sinh(np.minimum(2 * math.pi * c[k] * h * sig, 700.0))
                logm = logm + z[k][:, None] * sh[None, :]
        # n - 1 >= (log(32/15 / (rho^2-1)) + logM - log tol) / (2 log rho)
        num = math.log(32.0 / 15.0) - np.log(_RHO**2 - 1.0)[None, :] + logm - math.log(tol)
        n_req = np.maximum(np.ceil(num / (2 * log_rho[None, :])) + 1.0, 2.0)
        n_req[~np.isfinite(n_req)] = np.inf
        j = np.argmin(n_req, axis=1)
        n_best = n_req[np.arange(m), j]
        cost = P * n_best
        better = cost < best_cost
        if np.any(better):
            # a huge n on a coarse panel is replaced by a finer panel's as P grows: its
            # transient overflow (cast, exp) is harmless
            with np.errstate(over="ignore", invalid="ignore"):
                nb_ = n_best[better].astype(np.int64)
                best_cost[better] = cost[better]
                best_p[better] = P
                best_n[better] = nb_
                jj = j[better]
                rho = _RHO[jj]
                best_b[better] = np.exp(
                    math.log(32.0 / 15.0)
                    - np.log(rho**2 - 1.0)
                    + logm[better, jj]
                    - 2 * (nb_ - 1) * np.log(rho)
                )
        # more panels cannot help once a single panel's n is at its minimum
        if np.all(n_best <= 8) and np.all(~better):
            break
    return best_p, best_n, best_b


def gauss_legendre_otf(
    d: np.ndarray,
    z: np.ndarray,
    c: np.ndarray,
    phi: np.ndarray,
    tol: float = 1e-12,
    *,
    max_block: int = 2**22,
    plan: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Exposure-average OTF by composite Gauss–Legendre, vectorised with numpy.

    Parameters
    ----------
    d : (m,) drift phase in cycles, ``(f.u_lin) v te``.
    z : (K, m) ``2 pi (f.u_k) D_k``; c : (K,) ``nu_k te``; phi : (K,) phases.
    tol : requested absolute accuracy (bounded rigorously, rounding aside).
    plan : optional, :func:`quadrature_plan` of these arguments, when the caller has it.

    Returns
    -------
    values (m,) complex128 and the error bounds (m,).

    Examples
    --------
    A pure drift is ``exp(-i pi d) sinc(d)``:

    >>> import numpy as np
    >>> h, b = gauss_legendre_otf(np.array([0.3]), np.zeros((1, 1)), np.ones(1), np.zeros(1))
    >>> bool(abs(h[0] - np.exp(-1j * np.pi * 0.3) * np.sinc(0.3)) < 1e-13)
    True
    """
    d = np.asarray(d, float).ravel()
    z = np.atleast_2d(np.asarray(z, float))
    if z.size == 0:
        z = np.zeros((0, d.size))
    c = np.asarray(c, float).reshape(-1)
    phi = np.asarray(phi, float).reshape(-1)
    P, n, bound = quadrature_plan(d, z, c, tol) if plan is None else plan
    out = np.empty(d.shape, dtype=complex)
    keys = P * 100000 + n
    for key in np.unique(keys):
        sel = np.nonzero(keys == key)[0]
        p_, n_ = int(key // 100000), int(key % 100000)
        x, w = _gl(n_)
        # nodes on [0, 1]: panel j covers [j/P, (j+1)/P]
        s = ((np.arange(p_)[:, None] + 0.5 * (x[None, :] + 1.0)) / p_).ravel()
        wt = np.tile(w, p_) / (2.0 * p_)
        step = max(1, max_block // s.size)
        for a in range(0, sel.size, step):
            idx = sel[a : a + step]
            ph = (2 * math.pi * d[idx])[:, None] * s[None, :]
            for k in range(z.shape[0]):
                ph += z[k, idx][:, None] * np.cos(2 * math.pi * c[k] * s + phi[k])[None, :]
            out[idx] = np.exp(-1j * ph) @ wt
    return out, bound
