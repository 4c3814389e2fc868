r"""Jacobi–Anger Bessel series of the dynamic OTF, with rigorous truncation.

Derivation (complex form of the paper's eq. 9–14)
-------------------------------------------------
For ``r(t) = v t u_lin + sum_k D_k cos(2 pi nu_k t + phi_k) u_k`` and a
spatial frequency f, write ``d = (f.u_lin) v te`` (cycles of drift phase over
the exposure), ``z_k = 2 pi (f.u_k) D_k`` and ``c_k = nu_k te`` (vibration
cycles per exposure). Jacobi–Anger, ``exp(-i z cos th) = sum_n (-i)^n J_n(z) e^{i n th}``,
turns the exposure average into

.. math::

    H = \sum_{n_1..n_K} \prod_k (-i)^{n_k} J_{n_k}(z_k) e^{i n_k \phi_k}
        \; E\big(2\pi(\textstyle\sum_k n_k c_k - d)\big),
    \qquad E(b) = \frac{e^{ib}-1}{ib} = e^{ib/2}\frac{\sin(b/2)}{b/2},

which is finite everywhere (``E(0) = 1``): there is no 0/0 at resonance,
unlike the paper's eq. 14, and it needs no ``1/te`` fix (eq. 14 as printed
lacks it on A–D).

Truncation (rigorous)
---------------------
Kapteyn's inequality ``|J_n(n x)| <= x^n exp(n s)/(1+s)^n``, ``s = sqrt(1-x^2)``,
``0 < x <= 1`` (Watson, *Bessel Functions*, §8.7), gives for ``n >= |z|``
``|J_n(z)| <= K(n, z) = exp(-n (arccosh(n/|z|) - s))`` which is within a
factor ``sqrt(2 pi n s)`` of the truth, and ``K(n+1)/K(n) <= q(n) =
exp(-arccosh(n/|z|))``. Hence, for ``m = N + 1 > |z|``,

``T(N, z) = sum_{|n|>N} |J_n(z)| <= 2 K(m, z) / (1 - q(m))``.

Since ``|E| <= 1``, truncating one vibration at ``|n| <= N`` errs by at most
``T(N, z)``; with K vibrations the error is at most
``sum_k T_k prod_{j != k} (sqrt(2 N_j + 1) + T_j)`` (Cauchy–Schwarz with
``sum J_n^2 = 1``). The order is the smallest N meeting ``tol`` for each
frequency: ``N ~ |z| + O(|z|^{1/3} log(1/tol)^{2/3})``, e.g. 1058 for
``|z| = 1000`` at 1e-12, where the paper's crude ``(|z|/2)^n / n!`` needs
about 1400 and its fixed order 40 fails once ``|z| > ~40``.

Evaluation
----------
``J_0..J_M`` come from Miller's backward recurrence normalised by
``J_0 + 2 sum J_2k = 1`` (M from the same bound at ``tol * 1e-3``), one pass for each
frequency (for 32 at once with one vibration), no calls to ``scipy.special.jv``.
Phases ``n c - d`` are carried in double-double arithmetic so the exponential and the
resonance denominator stay accurate when the exposure spans 1e4 vibration cycles; ``E`` near
``b = 0`` uses ``sin b / b`` and ``2 sin^2(b/2) / b`` (no cancellation).
One vibration is summed for 32 frequencies at a time, ordered by their truncation order,
with the loops over those lanes innermost so that they compile to vector instructions:
``e^{ib}`` is the product of a table ``e^{2 pi i n c}`` and the lane's ``e^{-2 pi i d}``
(from a polynomial ``sin(pi r)``, ``cos(pi r)``), the two terms ``+-n`` share one
division, and the few terms near resonance (``|b| < 0.5``) are summed apart, per lane.
Accuracy: absolute error <= tol + ~1e-15 * (number of terms)^(1/2) on every
test case (mpmath reference, ``tests/test_series.py``).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from ..jit import kernel
from ._tol import check_tol

__all__ = [
    "bessel_bound",
    "miller_bessel",
    "otf_series",
    "second_moment_series",
    "tail_bound",
    "truncation_order",
]

_TWO_PI = 2.0 * math.pi
_MILLER_TOL = 1e-20  # miller_bessel's own start (J_M below this)
#: The series start Miller's recurrence where Kapteyn's bound puts ``|J_M|`` below this
#: fraction of ``tol``: the recurrence's error at an order n <= N is then about
#: ``J_M^2 M |Y_n| <= 1e-6 tol M / N`` (``|Y_N| ~ 1 / (pi N |J_N|)``, ``|J_N| ~ tol``), far
#: below ``tol``; a looser ``tol`` starts lower and costs less.
_MILLER_OF_TOL = 1e-3


@nb.njit(cache=True, inline="always")
def _miller_tol(tol):
    return max(tol * _MILLER_OF_TOL, _MILLER_TOL)


_SPLIT = 134217729.0  # 2**27 + 1, Dekker's splitter


# --------------------------------------------------------------- bounds
@nb.njit(cache=True)
def _log_kapteyn(n, x):
    """log of Kapteyn's bound on |J_n(x)| (x >= 0, integer n >= 0); 0 where n <= x."""
    if x == 0.0:
        return 0.0 if n == 0 else -np.inf
    if n <= x:
        return 0.0
    r = x / n
    s = math.sqrt((1.0 - r) * (1.0 + r))
    return n * (math.log(r) + s - math.log1p(s))


@nb.njit(cache=True)
def _tail(N, x):
    """Bound on sum_{|n|>N} |J_n(x)|, x >= 0."""
    if x == 0.0:
        return 0.0
    m = N + 1.0
    if m <= x:
        return np.inf
    q = x / (m + math.sqrt((m - x) * (m + x)))
    return 2.0 * math.exp(_log_kapteyn(m, x)) / (1.0 - q)


@nb.njit(cache=True)
def _tail_sq(N, x):
    """Bound on sum_{|n|>N} J_n(x)^2, x >= 0."""
    if x == 0.0:
        return 0.0
    m = N + 1.0
    if m <= x:
        return np.inf
    q = x / (m + math.sqrt((m - x) * (m + x)))
    return 2.0 * math.exp(2.0 * _log_kapteyn(m, x)) / (1.0 - q * q)


@nb.njit(cache=True)
def _order(x, tau):
    """Smallest N >= 0 with _tail(N, x) <= tau (x >= 0)."""
    if x == 0.0:
        return 0
    lo = math.floor(x)  # _tail(lo - 1) is inf, so the answer is >= lo
    if _tail(lo, x) <= tau:
        # small x: step down is impossible below floor(x); answer is lo or less
        while lo > 0 and _tail(lo - 1, x) <= tau:
            lo -= 1
        return lo
    step = 1
    hi = lo + step
    while _tail(hi, x) > tau:
        lo = hi
        step *= 2
        hi = lo + step
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if _tail(mid, x) <= tau:
            hi = mid
        else:
            lo = mid
    return hi


@nb.njit(cache=True)
def _zmax_table(nmax, tau):
    """zmax[N]: _tail(N, z') <= tau for all 0 <= z' <= zmax[N] (bisection, conservative)."""
    out = np.empty(nmax + 1)
    for N in range(nmax + 1):
        lo = 0.0
        hi = N + 1.0
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            if _tail(N, mid) <= tau:
                lo = mid
            else:
                hi = mid
        out[N] = lo
    # enforce monotonicity (bisection rounding)
    for N in range(1, nmax + 1):
        if out[N] < out[N - 1]:
            out[N] = out[N - 1]
    return out


@nb.njit(cache=True)
def _lookup(table, x):
    """First N with table[N] >= x (table non-decreasing); len(table) if none."""
    lo = 0
    hi = table.shape[0]
    while lo < hi:
        mid = (lo + hi) // 2
        if table[mid] >= x:
            hi = mid
        else:
            lo = mid + 1
    return lo


def bessel_bound(n: np.ndarray | int, z: np.ndarray | float) -> np.ndarray:
    """Kapteyn's rigorous bound on ``|J_n(z)|`` (1 where ``|n| <= |z|``).

    Valid for integer n and real z; within a factor ``~sqrt(2 pi n)`` of the truth.

    Parameters
    ----------
    n : int or array of int
        The order.
    z : float or array
        The argument.

    Returns
    -------
    ndarray
        ``B >= |J_n(z)|``.

    Examples
    --------
    >>> from scipy.special import jv
    >>> bool(bessel_bound(30, 10.0) >= abs(jv(30, 10.0)))
    True

    References
    ----------
    .. [1] Watson, G. N. A Treatise on the Theory of Bessel Functions, 2nd ed. (1944), 8.7.
    """
    n = np.abs(np.asarray(n, dtype=float))
    z = np.abs(np.asarray(z, dtype=float))
    n, z = np.broadcast_arrays(n, z)
    out = np.empty(n.shape)
    for idx in np.ndindex(n.shape):
        out[idx] = math.exp(_log_kapteyn(n[idx], z[idx]))
    return out


def tail_bound(N: np.ndarray | int, z: np.ndarray | float) -> np.ndarray:
    """Rigorous bound on ``sum_{|n| > N} |J_n(z)|`` (inf where ``N + 1 <= |z|``).

    Parameters
    ----------
    N : int or array of int
        The last order kept.
    z : float or array

    Returns
    -------
    ndarray

    Examples
    --------
    >>> import numpy as np
    >>> from scipy.special import jv
    >>> n = np.arange(21, 200)
    >>> bool(tail_bound(20, 8.0) >= 2 * np.abs(jv(n, 8.0)).sum())  # both signs of n
    True
    """
    N = np.asarray(N, dtype=float)
    z = np.abs(np.asarray(z, dtype=float))
    N, z = np.broadcast_arrays(N, z)
    out = np.empty(N.shape)
    for idx in np.ndindex(N.shape):
        out[idx] = _tail(N[idx], z[idx])
    return out


def truncation_order(z: np.ndarray | float, tol: float = 1e-12) -> np.ndarray:
    """Smallest order N with ``tail_bound(N, z) <= tol`` (per element of z).

    Parameters
    ----------
    z : float or array
    tol : float
        The tail's tolerance, in ``[1e-16, 1)``.

    Returns
    -------
    ndarray of int

    Examples
    --------
    >>> int(truncation_order(50.0, 1e-12)) > 50  # the series needs orders past |z|
    True
    """
    _check_tol(tol)
    z = np.abs(np.asarray(z, dtype=float))
    out = np.empty(z.shape, dtype=np.int64)
    for idx in np.ndindex(z.shape):
        out[idx] = _order(z[idx], tol)
    return out


_check_tol = check_tol  # the series' entry points check their tol like every evaluation


# -------------------------------------------------------- double-double
@nb.njit(cache=True, inline="always")
def _two_sum(a, b):
    s = a + b
    bb = s - a
    return s, (a - (s - bb)) + (b - bb)


@nb.njit(cache=True, inline="always")
def _two_prod(a, b):
    p = a * b
    t = _SPLIT * a
    ah = t - (t - a)
    al = a - ah
    t = _SPLIT * b
    bh = t - (t - b)
    bl = b - bh
    return p, ((ah * bh - p) + ah * bl + al * bh) + al * bl


@nb.njit(cache=True, inline="always")
def _dd_prod3(a, b, c):
    """a*b*c as a double-double (hi, lo), error ~1e-32 relative."""
    p, e = _two_prod(a, b)
    q, e2 = _two_prod(p, c)
    return _two_sum(q, e2 + e * c)


@nb.njit(cache=True, inline="always")
def _frac(hi, lo):
    """(hi + lo) minus the nearest integer, as one double in [-0.5, 0.5]."""
    return (hi - math.floor(hi + 0.5)) + lo


# --------------------------------------------------------------- Bessel
@nb.njit(cache=True)
def _miller(x, M, out):
    """out[0..M] = J_0..J_M(x) for x >= 0 by Miller's backward recurrence."""
    for n in range(M + 1):
        out[n] = 0.0
    if x < 1e-8:
        out[0] = 1.0 - 0.25 * x * x
        if M >= 1:
            out[1] = 0.5 * x
        if M >= 2:
            out[2] = 0.125 * x * x
        return
    jp = 0.0
    j = 1e-30
    out[M] = j
    two_over_x = 2.0 / x
    for n in range(M, 0, -1):
        jm = (n * two_over_x) * j - jp
        jp = j
        j = jm
        out[n - 1] = j
        if abs(j) > 1e250:
            for k in range(n - 1, M + 1):
                out[k] *= 1e-250
            j *= 1e-250
            jp *= 1e-250
    s = out[0]
    for k in range(2, M + 1, 2):
        s += 2.0 * out[k]
    inv = 1.0 / s
    for k in range(M + 1):
        out[k] *= inv


def miller_bessel(x: float, nmax: int) -> np.ndarray:
    """``J_0(x) .. J_nmax(x)`` for real x by Miller's algorithm (abs. error ~1e-16).

    Parameters
    ----------
    x : float
    nmax : int
        The highest order returned.

    Returns
    -------
    ndarray of float64, ``(nmax + 1,)``

    Examples
    --------
    >>> import numpy as np
    >>> from scipy.special import jv
    >>> bool(np.abs(miller_bessel(7.5, 20) - jv(np.arange(21), 7.5)).max() < 1e-15)
    True
    """
    ax = abs(float(x))
    M = max(_order(ax, _MILLER_TOL), nmax) + 2
    out = np.empty(M + 1)
    _miller(ax, M, out)
    res = out[: nmax + 1].copy()
    if x < 0:
        res[1::2] *= -1
    return res


@nb.njit(cache=True, inline="always")
def _E(b, cr, ci):
    """E(b) = (e^{ib} - 1)/(ib) given e^{ib} = cr + i ci (accurate) and b (accurate)."""
    if abs(b) >= 0.5:
        return ci / b, (1.0 - cr) / b
    if b == 0.0:
        return 1.0, 0.0
    h = math.sin(0.5 * b)
    return math.sin(b) / b, 2.0 * h * h / b


# ----------------------------------------------------- one-vibration kernel
# One vibration is summed for LANES frequencies at once, the loops over the lanes innermost
# so that they compile to vector instructions. The frequencies of a chunk are ordered by
# their truncation order first (a counting sort), so that the lanes of a block share it.
LANES = 32
_CHUNK = 2048
#: Past this ``|z|`` the one-vibration sum runs in the general kernel, whose Bessel buffer
#: holds one frequency's orders, not 32 (25 MiB a thread at this |z|).
_LANES_MAX_Z = 1e5
#: ``|n c - d|`` below this (``|b| < 0.5``): the term near resonance, where ``E`` needs its
#: small-``b`` form; summed apart, per lane, after the vector pass.
_NEAR = 0.25 / math.pi
_INDEX_STEP = 0.25  # spacing of the index tables that start the order lookups


#: Taylor coefficients of ``sin(pi r) / r`` and ``cos(pi r)`` in powers of ``r^2``, the
#: highest first: ``(-1)^k pi^(2k+1) / (2k+1)!`` for k <= 10 and ``(-1)^k pi^2k / (2k)!``
#: for k <= 11 (the first terms left out are below 1.3e-18 and 8.2e-20 at ``r = 1/2``).
_SIN_PI = tuple(
    (-1) ** k * math.pi ** (2 * k + 1) / math.factorial(2 * k + 1) for k in reversed(range(11))
)
_COS_PI = tuple((-1) ** k * math.pi ** (2 * k) / math.factorial(2 * k) for k in reversed(range(12)))


@nb.njit(cache=True, inline="always")
def _sincospi(r):
    """``(sin(pi r), cos(pi r))`` for ``|r| <= 1/2``, to about an ulp (measured against
    mpmath: 2.5e-16 relative for the sine, 2.3e-16 absolute for the cosine), by Horner's
    rule on :data:`_SIN_PI` and :data:`_COS_PI`. A polynomial, unlike ``math.sin``,
    compiles to vector instructions."""
    u = r * r
    s = 0.0
    for a in _SIN_PI:
        s = s * u + a
    c = 0.0
    for a in _COS_PI:
        c = c * u + a
    return s * r, c


def _sincospi_numpy(r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`_sincospi` on an array (the same polynomial, for its test)."""
    return _sincospi.py_func(np.asarray(r, dtype=float))


@nb.njit(cache=True)
def _order_index(table, step):
    """``idx[j]``: the first N with ``table[N] >= j step``, where :func:`_find` starts."""
    out = np.empty(int(table[-1] / step) + 2, dtype=np.int64)
    for j in range(out.shape[0]):
        out[j] = _lookup(table, j * step)
    return out


@nb.njit(cache=True, inline="always")
def _find(table, index, x):
    """:func:`_lookup` ``(table, x)``, a step or two on from ``index``'s start."""
    j = int(x / _INDEX_STEP)
    if j >= index.shape[0]:
        return table.shape[0]
    N = index[j]
    while N < table.shape[0] and table[N] < x:
        N += 1
    return N


@nb.njit(cache=True, inline="always")
def _miller_lanes(x, start, top, J, norm):
    """``J[n, j] = J_n(x[j])`` for ``n <= top``: Miller's backward recurrence, each lane
    started at its own order ``start[j]`` (zero above it), so that a lane grows by about
    ``1/J_start(x)`` at most and cannot overflow; ``norm[j] = 1/(J_0 + 2 sum_k J_2k)``, the
    normalisation, applied to the lane's sum at the end. ``x < 1e-8``: the series' first
    terms."""
    two_over_x = np.empty(LANES)
    above = np.zeros(LANES)  # J_{n+1}, unnormalised
    above2 = np.zeros(LANES)  # J_{n+2}
    for j in range(LANES):
        two_over_x[j] = 2.0 / max(x[j], 1e-8)
    for n in range(top, -1, -1):
        row = J[n]
        for j in range(LANES):
            jn = ((n + 1.0) * two_over_x[j]) * above[j] - above2[j]
            jn = 1e-30 if n == start[j] else jn
            above2[j] = above[j]
            above[j] = jn
            row[j] = jn
    for j in range(LANES):
        norm[j] = J[0, j]
    for k in range(2, top + 1, 2):
        row = J[k]
        for j in range(LANES):
            norm[j] += 2.0 * row[j]
    for j in range(LANES):
        norm[j] = 1.0 / norm[j]
        if x[j] < 1e-8:
            for k in range(top + 1):
                J[k, j] = 0.0
            J[0, j] = 1.0 - 0.25 * x[j] * x[j]
            if top >= 1:
                J[1, j] = 0.5 * x[j]
            if top >= 2:
                J[2, j] = 0.125 * x[j] * x[j]
            norm[j] = 1.0


# the rows of a block's per-lane array: the drift phase d (double-double), e^{-2 pi i d},
# the orders near resonance of the terms n c - d and -n c - d, the lane's order and the
# sign of its z
_DH, _DL, _EDR, _EDI, _NEAR1, _NEAR1_END, _NEAR2, _NEAR2_END, _ORDER, _ZSIGN = range(10)


@nb.njit(cache=True, inline="always")
def _lanes_zero_order(fpar, v, te, c, lane, sr, si):
    """Per lane: ``d = f v te`` (double-double), ``e^{-2 pi i d}``, the n = 0 term
    ``E(-2 pi d) = e^{i pi r} sin(pi r)/(pi P)`` (``P = -d``, ``r = frac(P)``: accurate for
    any d) and the ranges of orders whose terms fall near resonance."""
    for j in range(LANES):
        d_hi, d_lo = _dd_prod3(fpar[j], v, te)
        lane[_DH, j] = d_hi
        lane[_DL, j] = d_lo
        r = -((d_hi - np.floor(d_hi + 0.5)) + d_lo)
        s, co = _sincospi(r)
        lane[_EDR, j] = co * co - s * s
        lane[_EDI, j] = 2.0 * s * co
        p = -(d_hi + d_lo)
        q = s / (math.pi * p) if p != 0.0 else 1.0
        sr[j] = co * q
        si[j] = s * q
        N = lane[_ORDER, j]  # c > 0; the ranges clamped to [1, N + 1] (empty past N)
        lane[_NEAR1, j] = min(max(np.ceil((-p - _NEAR) / c), 1.0), N + 1.0)
        lane[_NEAR1_END, j] = min(np.floor((-p + _NEAR) / c), N)
        lane[_NEAR2, j] = min(max(np.ceil((p - _NEAR) / c), 1.0), N + 1.0)
        lane[_NEAR2_END, j] = min(np.floor((p + _NEAR) / c), N)


@nb.njit(cache=True, inline="always")
def _lanes_order(lane, jrow, n, nc, tables, sums):
    """Add the terms of orders +n and -n away from resonance to each lane's two sums.

    With ``e^{ib} = u e_d`` (``u = e^{+-2 pi i n c}``, ``e_d = e^{-2 pi i d}``) a term is
    ``J w E(b) = -i (J/b) w (u e_d - 1)``, so the lane's terms add up to
    ``-i (e_d S1 - S2)`` with ``S1 = sum (J/b) w u`` and ``S2 = sum (J/b) w``: per term a
    real ``J/b`` (one division for both signs of n) times the tables' ``w u`` and ``w``.
    ``b`` needs no double-double here: its parts' difference is rounded once, to a
    relative 1e-16, and ``|b| >= 0.5``.
    """
    fn = float(n)
    odd = n % 2 == 1
    t_hi, t_lo = nc
    a1r, a1i, a2r, a2i, w1r, w1i, w2r, w2i = tables
    s1r, s1i, s2r, s2i = sums
    for j in range(LANES):
        d_hi = lane[_DH, j]
        d_lo = lane[_DL, j]
        # past the lane's own order the term is left out: b may be 0 there (a resonance
        # the near ranges, clipped to the order, do not cover), so it is masked like a
        # term near resonance
        done = fn > lane[_ORDER, j]
        near1 = ((fn >= lane[_NEAR1, j]) & (fn <= lane[_NEAR1_END, j])) | done
        near2 = ((fn >= lane[_NEAR2, j]) & (fn <= lane[_NEAR2_END, j])) | done
        b1 = 1.0 if near1 else _TWO_PI * ((t_hi - d_hi) + (t_lo - d_lo))
        b2 = 1.0 if near2 else _TWO_PI * ((-t_hi - d_hi) - (t_lo + d_lo))
        jn = jrow[j] * (lane[_ZSIGN, j] if odd else 1.0)  # J_n(-x) = (-1)^n J_n(x)
        q = jn / (b1 * b2)
        g1 = 0.0 if near1 else b2 * q
        g2 = 0.0 if near2 else b1 * q
        s1r[j] += g1 * a1r + g2 * a2r
        s1i[j] += g1 * a1i + g2 * a2i
        s2r[j] += g1 * w1r + g2 * w2r
        s2i[j] += g1 * w1i + g2 * w2i


@nb.njit(cache=True, inline="always")
def _lanes_near(lane, J, c, ur, ui, wr, wi, sr, si):
    """Add the terms :func:`_lanes_order` left out, near resonance, with the phase
    ``+-n c - d`` in double-double and ``E`` by :func:`_E` (its small-b form there)."""
    c_hi, c_lo = c
    for j in range(LANES):
        d_hi = lane[_DH, j]
        d_lo = lane[_DL, j]
        edr = lane[_EDR, j]
        edi = lane[_EDI, j]
        for branch in range(2):
            sgn = 1.0 if branch == 0 else -1.0
            first = lane[_NEAR1, j] if branch == 0 else lane[_NEAR2, j]
            last = lane[_NEAR1_END, j] if branch == 0 else lane[_NEAR2_END, j]
            for n in range(int(first), int(max(last, 0.0)) + 1):
                jn = J[n, j] * (lane[_ZSIGN, j] if n % 2 == 1 else 1.0)
                p, e = _two_prod(sgn * n, c_hi)
                ph, t = _two_sum(p, -d_hi)
                pl = t + e + sgn * n * c_lo - d_lo
                cr = ur[n] * edr - sgn * ui[n] * edi
                ci = ur[n] * edi + sgn * ui[n] * edr
                er, ei = _E(_TWO_PI * (ph + pl), cr, ci)
                w_r = wr[branch, n]
                w_i = wi[branch, n]
                sr[j] += jn * (w_r * er - w_i * ei)
                si[j] += jn * (w_r * ei + w_i * er)


_TWO_PI_LO = 2.4492935982947064e-16  # 2 pi - float(2 pi)


@nb.njit(cache=True)
def _phase_cycles(phi):
    """``phi / 2 pi`` reduced to ``[-1/2, 1/2]``, to ~1e-17 absolute for any double ``phi``
    (reduced by 2 pi in double-double: float(2 pi) alone would cost ``k 2.4e-16`` rad for
    ``phi`` about ``2 pi k``, and the weights ``e^{i n phi}`` n times that)."""
    k = math.floor(phi / _TWO_PI + 0.5)
    p, e = _two_prod(k, _TWO_PI)
    return (((phi - p) - e) - k * _TWO_PI_LO) / _TWO_PI


@nb.njit(cache=True)
def _order_tables(c_hi, c_lo, phi, nmax):
    """Per order n: ``n c`` (double-double, ``nc[:, n]``), ``u_n = e^{2 pi i n c}`` (reduced
    exactly, ``u[:, n]``), the weights ``w_+ = (-i)^n e^{i n phi}`` and ``w_- = (-i)^n
    e^{-i n phi}`` (``wr, wi[0 or 1, n]``) and :func:`_lanes_order`'s products ``w_+ u_n``,
    ``w_- conj(u_n)``, ``w_+``, ``w_-`` (``prod[:, n]``, real and imaginary parts)."""
    nc = np.empty((2, nmax + 1))
    u = np.empty((2, nmax + 1))
    wr = np.empty((2, nmax + 1))
    wi = np.empty((2, nmax + 1))
    prod = np.empty((8, nmax + 1))
    phi_cycles = _phase_cycles(phi)
    for n in range(nmax + 1):
        p, e = _two_prod(float(n), c_hi)
        nc[0, n], nc[1, n] = _two_sum(p, e + n * c_lo)
        r = _frac(p, e + n * c_lo)
        ur = math.cos(_TWO_PI * r)
        ui = math.sin(_TWO_PI * r)
        u[0, n] = ur
        u[1, n] = ui
        # (-i)^n e^{+-i n phi}: the cycles n (+-phi / 2 pi) - n / 4 reduced exactly (a
        # large phi, or n in the thousands, would otherwise cost digits in cos and sin)
        pe, ee = _two_prod(float(n), phi_cycles)
        for branch in range(2):
            sign = 1.0 if branch == 0 else -1.0
            r = _frac(sign * pe, sign * ee) - 0.25 * (n % 4)
            wr[branch, n] = math.cos(_TWO_PI * r)
            wi[branch, n] = math.sin(_TWO_PI * r)
        prod[0, n] = wr[0, n] * ur - wi[0, n] * ui
        prod[1, n] = wr[0, n] * ui + wi[0, n] * ur
        prod[2, n] = wr[1, n] * ur + wi[1, n] * ui
        prod[3, n] = wi[1, n] * ur - wr[1, n] * ui
        prod[4, n] = wr[0, n]
        prod[5, n] = wi[0, n]
        prod[6, n] = wr[1, n]
        prod[7, n] = wi[1, n]
    return nc, u, wr, wi, prod


@kernel(error_model="numpy")  # no zero-division test in the loops: they vectorise
def _series1(fpar, v, te, zarr, nu, phi, tol, out_re, out_im, orders, bounds):
    """One vibration: the sum of ``(-i)^n J_n(z) e^{i n phi} E(2 pi (n c - d))`` over
    ``|n| <= N`` for each frequency, N the smallest order meeting ``tol``; ``bounds`` the
    truncation bound (an empty array: not wanted)."""
    n_f = fpar.shape[0]
    zabs_max = 0.0
    for i in range(n_f):
        zabs_max = max(zabs_max, abs(zarr[i]))
    # one spare order: a lookup at the largest |z| may land one past a conservative table
    mtol = _miller_tol(tol)
    nmax = _order(zabs_max, tol) + 1
    mneed = max(_order(zabs_max, mtol) + 1, nmax)
    ztab = _zmax_table(nmax, tol)
    mtab = _zmax_table(mneed, mtol)
    zindex = _order_index(ztab, _INDEX_STEP)
    mindex = _order_index(mtab, _INDEX_STEP)
    mmax = mneed + 3  # largest start: max(lookup <= mneed + 1, N <= nmax) + 2
    c_hi, c_lo = _two_prod(nu, te)
    c = c_hi + c_lo
    nc, u, wr, wi, prod = _order_tables(c_hi, c_lo, phi, nmax)
    want_bounds = bounds.shape[0] == n_f
    n_chunks = (n_f + _CHUNK - 1) // _CHUNK
    for ch in nb.prange(n_chunks):
        i0 = ch * _CHUNK
        m = min(n_f, i0 + _CHUNK) - i0
        # the chunk's frequencies in the order of their truncation order (counting sort)
        order = np.empty(m, dtype=np.int64)
        counts = np.zeros(nmax + 2, dtype=np.int64)
        for k in range(m):
            order[k] = min(_find(ztab, zindex, abs(zarr[i0 + k])), nmax)
            counts[order[k] + 1] += 1
        for N in range(1, nmax + 2):
            counts[N] += counts[N - 1]
        by_order = np.empty(m, dtype=np.int64)
        for k in range(m):
            by_order[counts[order[k]]] = k
            counts[order[k]] += 1
        J = np.empty((mmax + 1, LANES))
        lane = np.empty((10, LANES))
        sr = np.empty(LANES)
        si = np.empty(LANES)
        s1r = np.empty(LANES)
        s1i = np.empty(LANES)
        s2r = np.empty(LANES)
        s2i = np.empty(LANES)
        idx = np.empty(LANES, dtype=np.int64)
        x = np.empty(LANES)
        f = np.empty(LANES)
        norm = np.empty(LANES)
        start = np.empty(LANES, dtype=np.int64)
        for blk in range((m + LANES - 1) // LANES):
            top_order = 0
            top_start = 0
            for j in range(LANES):  # a short last block repeats its last frequency
                k = by_order[min(blk * LANES + j, m - 1)]
                idx[j] = i0 + k
                z = zarr[i0 + k]
                x[j] = abs(z)
                f[j] = fpar[i0 + k]
                lane[_ORDER, j] = order[k]
                lane[_ZSIGN, j] = -1.0 if z < 0.0 else 1.0
                start[j] = max(_find(mtab, mindex, x[j]), order[k]) + 2
                top_order = max(top_order, order[k])
                top_start = max(top_start, start[j])
            _miller_lanes(x, start, top_start, J, norm)
            _lanes_zero_order(f, v, te, c, lane, sr, si)
            for j in range(LANES):
                sr[j] *= J[0, j]
                si[j] *= J[0, j]
                s1r[j] = 0.0
                s1i[j] = 0.0
                s2r[j] = 0.0
                s2i[j] = 0.0
            for n in range(1, top_order + 1):
                _lanes_order(
                    lane,
                    J[n],
                    n,
                    (nc[0, n], nc[1, n]),
                    (
                        prod[0, n],
                        prod[1, n],
                        prod[2, n],
                        prod[3, n],
                        prod[4, n],
                        prod[5, n],
                        prod[6, n],
                        prod[7, n],
                    ),
                    (s1r, s1i, s2r, s2i),
                )
            _lanes_near(lane, J, (c_hi, c_lo), u[0], u[1], wr, wi, sr, si)
            for j in range(min(LANES, m - blk * LANES)):
                i = idx[j]
                N = int(lane[_ORDER, j])
                # the terms away from resonance: -i (e_d S1 - S2)
                xr = lane[_EDR, j] * s1r[j] - lane[_EDI, j] * s1i[j] - s2r[j]
                xi = lane[_EDR, j] * s1i[j] + lane[_EDI, j] * s1r[j] - s2i[j]
                out_re[i] = (sr[j] + xi) * norm[j]
                out_im[i] = (si[j] - xr) * norm[j]
                orders[0, i] = N
                if want_bounds:
                    bounds[i] = _tail(N, x[j])


# --------------------------------------------------- several vibrations
@nb.njit(cache=True)
def _orders_multi(xs, tol, squared):
    """Orders N_k for the multi-index series of |z_k| = xs[k] and their joint error bound."""
    K = xs.shape[0]
    N = np.zeros(K, dtype=np.int64)
    tau = np.empty(K)
    for k in range(K):
        tau[k] = math.sqrt(2.0 * tol / K) if squared else tol / K
    bound = np.inf
    for _ in range(200):
        for k in range(K):
            N[k] = _order(xs[k], tau[k])
        if squared:
            bound = 0.0
            for k in range(K):
                bound += _tail_sq(N[k], xs[k])
        else:
            bound = 0.0
            for k in range(K):
                term = _tail(N[k], xs[k])
                for j in range(K):
                    if j != k:
                        term *= math.sqrt(2.0 * N[j] + 1.0) + _tail(N[j], xs[j])
                bound += term
        if bound <= tol:
            break
        for k in range(K):
            tau[k] *= 0.5 * tol / bound if bound < np.inf else 0.5
    return N, bound


@nb.njit(cache=True, inline="always")
def _max_order(N):
    top = 0
    for k in range(N.shape[0]):
        top = max(top, N[k])
    return top


# the rows of one vibration's tables (:func:`_vibration_tables`)
_COEF_RE, _COEF_IM, _NC_HI, _NC_LO, _U_RE, _U_IM = range(6)


@nb.njit(cache=True)
def _vibration_tables(J, N, negative, phi_cycles, c, out):
    """One vibration's table for orders ``n`` in ``[-N, N]``, at column ``n + width // 2``
    of ``out`` (6, width): the coefficient ``(-i)^n J_n(z) e^{i n phi}`` (``J_{-n} =
    (-1)^n J_n``, and ``J_n(-x) = (-1)^n J_n(x)`` for a negative z), ``n c`` in
    double-double (``c = (hi, lo)``) and ``e^{2 pi i n c}``, every phase reduced exactly."""
    c_hi, c_lo = c
    half = out.shape[1] // 2
    for n in range(-N, N + 1):
        m = n + half
        jn = J[abs(n)]
        if (n % 2 != 0) and ((n < 0) != negative):
            jn = -jn
        pe, ee = _two_prod(float(n), phi_cycles)
        r = _frac(pe, ee) - 0.25 * (n % 4)
        out[_COEF_RE, m] = jn * math.cos(_TWO_PI * r)
        out[_COEF_IM, m] = jn * math.sin(_TWO_PI * r)
        p, e = _two_prod(float(n), c_hi)
        out[_NC_HI, m], out[_NC_LO, m] = _two_sum(p, e + n * c_lo)
        rc = _frac(p, e + n * c_lo)
        out[_U_RE, m] = math.cos(_TWO_PI * rc)
        out[_U_IM, m] = math.sin(_TWO_PI * rc)


@kernel()
def _series_multi(fpar, v, te, zarr, nu, phi, tol, squared, out_re, out_im, orders, bounds):
    """General K-vibration sum (odometer over the index box).

    squared=False: the OTF. squared=True: E|H|^2 over random phases,
    sum prod J_nk^2 |E|^2 (out_im unused).
    """
    K, n_f = zarr.shape
    mtol = _miller_tol(tol)
    c_hi = np.empty(K)
    c_lo = np.empty(K)
    phi_cycles = np.empty(K)
    for k in range(K):
        c_hi[k], c_lo[k] = _two_prod(nu[k], te)
        phi_cycles[k] = _phase_cycles(phi[k])
    chunk = 64
    n_chunks = (n_f + chunk - 1) // chunk
    for ch in nb.prange(n_chunks):
        xs = np.empty(K)
        idx = np.zeros(K, dtype=np.int64)
        for i in range(ch * chunk, min(n_f, (ch + 1) * chunk)):
            for k in range(K):
                xs[k] = abs(zarr[k, i])
            N, bound = _orders_multi(xs, tol, squared)
            Mx = 0
            for k in range(K):
                Mk = max(_order(xs[k], mtol), N[k]) + 2
                Mx = max(Mx, Mk)
            J = np.zeros((K, Mx + 1))
            for k in range(K):
                Mk = max(_order(xs[k], mtol), N[k]) + 2
                _miller(xs[k], Mk, J[k])
            d_hi, d_lo = _dd_prod3(fpar[i], v, te)
            for k in range(K):
                idx[k] = -N[k]
            sr = 0.0
            si = 0.0
            if not squared:
                # per vibration and order n in [-N, N], at column n + max_k N_k: the
                # coefficient, n c and e^{2 pi i n c}, so that a term of the index box is a
                # product of table entries, with no cos or sin
                half = _max_order(N)
                tab = np.empty((K, 6, 2 * half + 1))
                for k in range(K):
                    _vibration_tables(
                        J[k], N[k], zarr[k, i] < 0.0, phi_cycles[k], (c_hi[k], c_lo[k]), tab[k]
                    )
                r0 = _frac(-d_hi, -d_lo)
                edr = math.cos(_TWO_PI * r0)
                edi = math.sin(_TWO_PI * r0)
            done = False
            while not done:
                if squared:
                    # prod_k J_|n|^2 |E(b)|^2, |E(b)|^2 = (sin(pi P)/(pi P))^2, P = n.c - d
                    mag = 1.0
                    p_hi = -d_hi
                    p_lo = -d_lo
                    for k in range(K):
                        n = idx[k]
                        mag *= J[k, abs(n)]
                        p, e = _two_prod(float(n), c_hi[k])
                        p_hi, t = _two_sum(p_hi, p)
                        p_lo += t + e + n * c_lo[k]
                    if mag != 0.0:
                        b = _TWO_PI * (p_hi + p_lo)
                        if b == 0.0:
                            e2 = 1.0
                        else:
                            sn = math.sin(math.pi * _frac(p_hi, p_lo)) / (0.5 * b)
                            e2 = sn * sn
                        sr += mag * mag * e2
                else:
                    cr, ci = 1.0, 0.0  # the coefficient
                    qr, qi = edr, edi  # e^{ib} = e_d prod_k e^{2 pi i n_k c_k}
                    p_hi = -d_hi
                    p_lo = -d_lo
                    for k in range(K):
                        m = idx[k] + half
                        tk = tab[k]
                        ar, ai = tk[_COEF_RE, m], tk[_COEF_IM, m]
                        ur, ui = tk[_U_RE, m], tk[_U_IM, m]
                        cr, ci = cr * ar - ci * ai, cr * ai + ci * ar
                        qr, qi = qr * ur - qi * ui, qr * ui + qi * ur
                        p_hi, e = _two_sum(p_hi, tk[_NC_HI, m])
                        p_lo += e + tk[_NC_LO, m]
                    if cr != 0.0 or ci != 0.0:
                        er, ei = _E(_TWO_PI * (p_hi + p_lo), qr, qi)
                        sr += cr * er - ci * ei
                        si += cr * ei + ci * er
                # advance odometer
                k = 0
                while True:
                    if k == K:
                        done = True
                        break
                    idx[k] += 1
                    if idx[k] <= N[k]:
                        break
                    idx[k] = -N[k]
                    k += 1
            out_re[i] = sr
            out_im[i] = si
            for k in range(K):
                orders[k, i] = N[k]
            bounds[i] = bound


def _prepare(fpar, v, te, z, nu, phi):
    fpar = np.ascontiguousarray(fpar, dtype=np.float64).ravel()
    z = np.ascontiguousarray(np.atleast_2d(z), dtype=np.float64).reshape(len(nu), -1)
    return fpar, float(v), float(te), z, np.asarray(nu, float), np.asarray(phi, float)


def otf_series(
    fpar: np.ndarray,
    v: float,
    te: float,
    z: np.ndarray,
    nu: np.ndarray,
    phi: np.ndarray,
    tol: float = 1e-12,
    *,
    bound: bool = True,
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """Evaluate the series for flat arrays of frequencies.

    Parameters
    ----------
    fpar : (n,) drift-projected frequencies ``f.u_lin`` (cycles/pixel).
    v, te : drift velocity (px/s) and exposure (s); ``d = fpar * v * te``.
    z : (K, n) ``2 pi (f.u_k) D_k`` for each vibration (K >= 1).
    nu, phi : (K,) vibration frequencies (Hz) and phases (rad).
    tol : absolute truncation tolerance.
    bound : bool
        Also compute each frequency's truncation bound (``False``: ``bounds`` is None;
        one vibration's sum is then a quarter to a third quicker, measured at 3e5 and 1e6
        frequencies).

    Returns
    -------
    values : (n,) complex128; orders : (K, n) int; bounds : (n,) error bounds, or None.

    Examples
    --------
    The paper's scene at one frequency, against its one-vibration closed form
    ``sum_n (-i)^n J_n(z) E(2 pi (n nu te - d))``:

    >>> import numpy as np
    >>> from scipy.special import jv
    >>> f = np.array([0.05])
    >>> z = 2 * np.pi * f[None, :] * 8.0
    >>> h, orders, bound = otf_series(f, 12.0, 1.0, z, np.array([1.0]), np.array([0.0]))
    >>> n = np.arange(-60, 61)
    >>> b = 2 * np.pi * (n - 0.05 * 12.0)
    >>> ref = np.sum((-1j) ** n * jv(n, z[0, 0]) * (np.exp(1j * b) - 1) / (1j * b))
    >>> bool(abs(h[0] - ref) < 1e-12), bool(bound[0] <= 1e-12)
    (True, True)

    References
    ----------
    .. [1] Xu, Y. et al. "Analysis of Dynamic Modulation Transfer Function for Complex
       Image Motion." Sensors 19 (2019): 5142. doi:10.3390/s19235142.
    """
    _check_tol(tol)
    fpar, v, te, z, nu, phi = _prepare(fpar, v, te, z, nu, phi)
    if not (np.isfinite(fpar).all() and np.isfinite(z).all()):
        raise ValueError("otf_series: fpar and z must be finite")
    K, n_f = z.shape
    values = np.empty(n_f, dtype=np.complex128)
    orders = np.zeros((K, n_f), dtype=np.int64)
    bounds = np.empty(n_f)
    if n_f == 0:
        return values, orders, bounds if bound else None
    re, im = values.real, values.imag  # views: the kernels write the complex array
    c = float(nu[0] * te)
    if K == 1 and c != 0.0 and float(np.abs(z).max()) <= _LANES_MAX_Z:
        # the lanes' kernel takes c > 0: cos(-2 pi nu t + phi) = cos(2 pi nu t - phi)
        nu1, phi1 = (nu[0], phi[0]) if c > 0 else (-nu[0], -phi[0])
        wanted = bounds if bound else np.empty(0)
        _series1(fpar, v, te, z[0], nu1, phi1, tol, re, im, orders, wanted)
    else:
        _series_multi(fpar, v, te, z, nu, phi, tol, False, re, im, orders, bounds)
    return values, orders, bounds if bound else None


def second_moment_series(
    fpar: np.ndarray,
    v: float,
    te: float,
    z: np.ndarray,
    nu: np.ndarray,
    tol: float = 1e-12,
) -> np.ndarray:
    """``E|H|^2`` over uniform random phases (see :meth:`dynmtf.mtf.Motion.otf_second_moment`).

    Parameters
    ----------
    fpar, v, te, z, nu : as for :func:`otf_series`.
    tol : float

    Returns
    -------
    ndarray of float64, ``(n,)``

    Examples
    --------
    >>> import numpy as np
    >>> f = np.array([0.0, 0.05])
    >>> m2 = second_moment_series(f, 12.0, 1.0, 2 * np.pi * f[None, :] * 8.0, np.array([1.0]))
    >>> float(m2[0]), bool(0 <= m2[1] <= 1)
    (1.0, True)
    """
    _check_tol(tol)
    fpar, v, te, z, nu, phi = _prepare(fpar, v, te, z, nu, np.zeros(len(nu)))
    K, n_f = z.shape
    re = np.empty(n_f)
    im = np.empty(n_f)
    orders = np.zeros((K, n_f), dtype=np.int64)
    bounds = np.empty(n_f)
    if n_f:
        _series_multi(fpar, v, te, z, nu, phi, tol, True, re, im, orders, bounds)
    return re
