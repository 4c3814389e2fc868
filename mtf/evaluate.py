"""Dispatch of OTF evaluation: closed forms first, then the series or quadrature.

"Model only what a scene needs": a vibration of zero amplitude is dropped, a
vibration of zero frequency is a static offset (a pure phase factor), pure
drift is the closed form ``E(-2 pi d)`` (a sinc with its linear phase) and
``f = 0`` gives 1 exactly. What is left goes to the Bessel series or to
Gauss–Legendre, per frequency, by cost.
"""

from __future__ import annotations

import math
import sys
from typing import TYPE_CHECKING

import numpy as np

from . import quadrature
from ._tol import check_tol
from .otfinfo import OTFInfo

if TYPE_CHECKING:  # the model calls this module; this module never imports the model
    from .model import Motion

_METHODS = ("auto", "series", "quadrature")
# relative cost of one series term vs one quadrature node (numpy complex exp)
_QUAD_NODE_COST = 6.0
#: With ``method="auto"``, inputs whose quadrature needs at most this many nodes in all
#: (a few milliseconds of numpy: a few hundred frequencies of the paper's scene) are
#: integrated by quadrature: the series' compiled kernels cost about a second to load the
#: first time a process uses them (the first-call rows of ``benchmarks/bench_otf.py``), more
#: than the whole evaluation of a small input. Larger inputs, and small ones once the
#: process has loaded the series, go by the cost model, where the loaded series wins.
#: Both methods meet ``tol`` with a rigorous bound; ``info.method`` says which one ran.
_SMALL_NODES = 2e4


def exposure_average(b: np.ndarray) -> np.ndarray:
    """``E(b) = (e^{ib} - 1)/(ib) = e^{ib/2} sin(b/2)/(b/2)``, finite at b = 0 (E(0) = 1)."""
    b = np.asarray(b, dtype=float)
    half = 0.5 * b
    return np.exp(1j * half) * np.sinc(half / math.pi)


def drift_otf(d: np.ndarray) -> np.ndarray:
    """Closed-form OTF of pure drift given ``d = (f.u) v te`` cycles: ``e^{-i pi d} sinc(d)``.

    Computed with the phase reduced exactly (``d mod 2``) so it holds for any d.
    """
    d = np.asarray(d, dtype=float)
    r = d - 2.0 * np.round(0.5 * d)
    return np.exp(-1j * math.pi * r) * np.sinc(d)


def _components(motion: Motion, fx: np.ndarray, fy: np.ndarray):
    """Projected quantities: d (drift cycles), the static offsets' displacement along f
    (None without any) and the active vibrations."""
    te = motion.exposure
    if motion.linear is not None and motion.linear.velocity != 0.0:
        a = motion.linear.angle
        fpar = fx if a == 0.0 else fx * math.cos(a) + fy * math.sin(a)
        v = motion.linear.velocity
    else:
        fpar = np.zeros_like(fx)
        v = 0.0
    static = None  # static offsets: phase -2 pi f.u D cos(phi)
    active = []
    for vib in motion.vibrations:
        if vib.amplitude == 0.0:
            continue
        q = fx if vib.angle == 0.0 else fx * math.cos(vib.angle) + fy * math.sin(vib.angle)
        if vib.frequency == 0.0:
            shift = q * (vib.amplitude * math.cos(vib.phase))
            static = shift if static is None else static + shift
            continue
        active.append((vib, q))
    return fpar, v, te, static, active


def _split(rest, use_series: np.ndarray):
    """The selections (a slice, an index array or None for none) of the frequencies
    ``rest`` (a slice of all, or an index array) that go to the series and to quadrature."""
    if use_series.all():
        return rest, None
    if not use_series.any():
        return None, rest
    idx = np.flatnonzero(use_series) if isinstance(rest, slice) else rest[use_series]
    other = np.flatnonzero(~use_series) if isinstance(rest, slice) else rest[~use_series]
    return idx, other


_CODES = np.array(["closed", "series", "quadrature"])


def motion_otf(
    motion: Motion, fx: np.ndarray, fy: np.ndarray, *, tol: float, method: str, info: bool = True
):
    """OTF of the deterministic motion (no jitter) on broadcast arrays fx, fy, and its
    :class:`OTFInfo` (None with ``info=False``: one vibration's series then skips its
    per-frequency bound)."""
    if method not in _METHODS:
        raise ValueError(f"method must be one of {_METHODS}, got {method!r}")
    check_tol(tol)
    shape = fx.shape
    fx = fx.ravel()
    fy = fy.ravel()
    fpar, v, te, static, active = _components(motion, fx, fy)
    n_f = fx.size
    K = len(active)
    out = np.empty(n_f, dtype=complex)
    code = np.zeros(n_f, dtype=np.int8)  # _CODES: 0 closed, 1 series, 2 quadrature
    orders = np.zeros((max(K, 1), n_f), dtype=np.int64)
    bounds = np.zeros(n_f)

    d = fpar * (v * te)
    if K == 0:
        out[:] = drift_otf(d)
    else:
        z = np.stack([2 * math.pi * q * vib.amplitude for vib, q in active])
        nu = np.array([vib.frequency for vib, _ in active])
        phi = np.array([vib.phase for vib, _ in active])
        zero = np.all(z == 0.0, axis=0)  # frequencies where every vibration vanishes
        rest = slice(None)
        if zero.any():
            out[zero] = drift_otf(d[zero])
            rest = np.flatnonzero(~zero)
        if n_f and (isinstance(rest, slice) or rest.size):
            use_series, plan = _choose(method, d[rest], z[:, rest], nu * te, tol)
            s_sel, q_sel = _split(rest, use_series)
            if s_sel is not None:
                from . import series  # numba: loaded on the first call that needs it

                vals, ords, bnd = series.otf_series(
                    fpar[s_sel], v, te, z[:, s_sel], nu, phi, tol=tol, bound=info
                )
                out[s_sel] = vals
                orders[:K, s_sel] = ords
                if info:
                    bounds[s_sel] = bnd
                code[s_sel] = 1
            if q_sel is not None:
                vals, bnd = quadrature.gauss_legendre_otf(
                    d[q_sel], z[:, q_sel], nu * te, phi, tol=tol, plan=plan
                )
                out[q_sel] = vals
                bounds[q_sel] = bnd
                code[q_sel] = 2
    if static is not None:
        r = static - np.round(static)
        out *= np.exp(-2j * math.pi * r)
    if not info:
        return out.reshape(shape), None
    return out.reshape(shape), OTFInfo(
        _CODES[code].reshape(shape),
        orders.reshape((orders.shape[0], *shape)),
        bounds.reshape(shape),
    )


def _series_ready(k: int) -> bool:
    """Whether this process has already loaded the series kernel that a small input with
    ``k`` vibrations runs (then its load is paid, and the cost model alone decides: the
    series is ~15x quicker than quadrature on 150 frequencies of a 5-cycle vibration,
    0.9 against 16 ms)."""
    mod = sys.modules.get(__name__.rsplit(".", 1)[0] + ".series")
    if mod is None:
        return False
    small = (mod._series1 if k == 1 else mod._series_multi).small
    return bool(getattr(small, "signatures", None))


def _choose(method: str, d: np.ndarray, z: np.ndarray, c: np.ndarray, tol: float):
    """``(use_series, plan)``: True where the series is used, and the quadrature plan of all
    the frequencies when it was made to decide that they all go to quadrature (else None).

    Cost models, in units of one series term (one numba loop iteration):
    the series costs ``prod_k (2 N_k + 1) + sum_k M_k`` with
    ``N ~ |z| + 3 |z|^(1/3) log10(1/tol)^(2/3)``; Gauss–Legendre needs about
    ``pi (|d| + sum_k |z_k| c_k) + log(1/tol)/2`` nodes (half the exposure
    times the largest phase rate, plus the exponential convergence margin),
    each costing ``_QUAD_NODE_COST`` terms. Many vibration cycles favour the
    series; several vibrations with a fraction of a cycle each favour quadrature.
    """
    if method == "series":
        return np.ones(d.shape, dtype=bool), None
    if method == "quadrature":
        return np.zeros(d.shape, dtype=bool), None
    az = np.abs(z)
    spread = (math.log10(1.0 / tol)) ** (2.0 / 3.0)  # N ~ |z| + 3 |z|^(1/3) spread
    margin = 0.5 * math.log(1.0 / tol) + 4.0  # quadrature's nodes beyond the phase rate
    n_nodes = math.pi * (float(np.abs(d).sum()) + float(np.abs(c) @ az.sum(axis=1)))
    small = n_nodes + d.size * margin <= _SMALL_NODES
    if small and not _series_ready(z.shape[0]):  # maybe cheaper than loading the series:
        panels, per_panel, bound = quadrature.quadrature_plan(d, z, c, tol)  # real counts
        planned = np.all(bound <= tol) and np.all(per_panel > 0)
        if planned and float(np.sum(panels * per_panel.astype(float))) <= _SMALL_NODES:
            return np.zeros(d.shape, dtype=bool), (panels, per_panel, bound)
    if z.shape[0] == 1 and _series_everywhere(float(abs(c[0])), spread, margin):
        return np.ones(d.shape, dtype=bool), None
    n_est = az + 3.0 * np.cbrt(az) * spread + 4.0
    series_cost = np.prod(2.0 * n_est + 1.0, axis=0) + np.sum(n_est + 10.0, axis=0)
    nodes = math.pi * (np.abs(d) + np.sum(az * np.abs(c)[:, None], axis=0)) + margin
    return series_cost <= _QUAD_NODE_COST * nodes, None


def _series_everywhere(c: float, spread: float, margin: float) -> bool:
    """Whether, for one vibration of ``c`` cycles, the series' cost model is below
    quadrature's at every ``|z|`` and ``d`` (then no frequency needs the per-frequency test).

    With ``a = |z|`` the series costs ``3 a + 9 spread a^(1/3) + 23`` terms and quadrature
    ``Q (pi (|d| + a c) + margin)`` (``Q = _QUAD_NODE_COST``); the series wins everywhere
    when ``max_a [9 spread a^(1/3) - k a] = 6 spread sqrt(3 spread / k) <= Q margin - 23``,
    ``k = Q pi c - 3 > 0`` (the maximum is at ``a^(2/3) = 3 spread / k``; ``d = 0`` is the
    worst case).
    """
    k = _QUAD_NODE_COST * math.pi * c - 3.0
    if k <= 0.0:
        return False
    return 6.0 * spread * math.sqrt(3.0 * spread / k) <= _QUAD_NODE_COST * margin - 23.0


def expected_otf(motion: Motion, fx: np.ndarray, fy: np.ndarray) -> np.ndarray:
    from scipy import special  # only here: importing it costs more than the OTF's series

    fpar, v, te, _static, active = _components(motion, fx, fy)
    out = drift_otf(fpar * (v * te))
    for vib, q in active:
        out = out * special.j0(2 * math.pi * q * vib.amplitude)
    for vib in motion.vibrations:
        if vib.frequency == 0.0 and vib.amplitude > 0.0:
            q = fx * math.cos(vib.angle) + fy * math.sin(vib.angle)
            out = out * special.j0(2 * math.pi * q * vib.amplitude)
    return out


def second_moment(motion: Motion, fx: np.ndarray, fy: np.ndarray, *, tol: float) -> np.ndarray:
    shape = fx.shape
    fx = fx.ravel()
    fy = fy.ravel()
    fpar, v, te, _, active = _components(motion, fx, fy)
    # static offsets with random phase: |H|^2 is unchanged by a pure phase factor
    d = fpar * (v * te)
    if not active:
        return (np.abs(drift_otf(d)) ** 2).reshape(shape)
    z = np.stack([2 * math.pi * q * vib.amplitude for vib, q in active])
    nu = np.array([vib.frequency for vib, _ in active])
    from . import series

    out = series.second_moment_series(fpar, v, te, z, nu, tol=tol)
    return np.clip(out, 0.0, 1.0).reshape(shape)
