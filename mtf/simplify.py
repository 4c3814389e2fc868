"""Model only what a scene needs: reduce a Motion to the simplest one within tol.

Bounds used (rigorous, for ``|f| <= fmax``): if two paths differ by at most
``e`` pixels at every instant, their OTFs differ by at most ``2 pi fmax e``
(``|e^{-ix} - 1| <= |x|`` inside the exposure average). Hence

* dropping a vibration of amplitude D costs ``2 pi fmax D``;
* replacing a vibration by its tangent at mid-exposure ``t_m = te/2``
  (a drift ``c1 t`` plus a static offset ``c0``) costs
  ``2 pi fmax D omega^2 (te/2)^2 / 2`` (Taylor remainder of the cosine), with
  ``omega = 2 pi nu``; drift vectors add, so the result stays one Linear;
* dropping Gaussian jitter costs ``1 - exp(-2 pi^2 sigma^2 fmax^2)``.

The simplifications are taken greedily, cheapest first, while their summed
bound stays within tol; the error actually made is then measured on a dense
polar grid of ``|f| <= fmax`` (and along every motion direction).
"""

from __future__ import annotations

import math

import numpy as np

from .model import Linear, Motion, Simplified, Vibration

__all__ = ["simplify"]


def _tangent(vib: Vibration, te: float) -> tuple[float, float, float]:
    """(c0, c1, bound_px): vib(t) ~ c0 + c1 t on [0, te], max deviation bound_px."""
    w = 2.0 * math.pi * vib.frequency
    tm = 0.5 * te
    c1 = -vib.amplitude * w * math.sin(w * tm + vib.phase)
    c0 = vib.amplitude * math.cos(w * tm + vib.phase) - c1 * tm
    return c0, c1, 0.5 * vib.amplitude * (w * tm) ** 2


def _probe_frequencies(motion: Motion, fmax: float) -> tuple[np.ndarray, np.ndarray]:
    r = np.linspace(0.0, fmax, 97)
    angles = list(np.linspace(0.0, math.pi, 48, endpoint=False))
    if motion.linear is not None:
        angles.append(motion.linear.angle)
    angles += [v.angle for v in motion.vibrations]
    th = np.asarray(angles)
    fx = (r[:, None] * np.cos(th)[None, :]).ravel()
    fy = (r[:, None] * np.sin(th)[None, :]).ravel()
    return fx, fy


def simplify(
    motion: Motion, tol: float = 1e-3, fmax: float = 0.5, *, measure: bool = True
) -> Simplified:
    """Return the simplest motion whose OTF is within ``tol`` of ``motion``'s on ``|f| <= fmax``.

    Parameters
    ----------
    motion : Motion
    tol : float, absolute OTF tolerance (> 0).
    fmax : float, cycles/pixel (> 0), the band that matters (0.5 = Nyquist).
    measure : bool
        Measure the error made (two OTFs on a dense polar grid); False leaves ``error``
        NaN, for a caller that judges the result by its own criterion.

    Returns
    -------
    Simplified(motion, error, bound, changes): ``error`` is the measured
    max ``|H_simple - H_full|`` on a dense grid, ``bound`` the a-priori bound
    (``error <= bound <= tol``), ``changes`` a description of each step.

    Examples
    --------
    >>> from dynmtf.mtf import Linear, Motion, Vibration
    >>> m = Motion(1.0, Linear(12.0), [Vibration(8.0, 1.0), Vibration(0.001, 200.0)])
    >>> s = simplify(m, tol=1e-2)
    >>> len(s.motion.vibrations), s.changes[:1]
    (1, ...)
    """
    if not (isinstance(tol, (int, float)) and 0 < tol < 2 and math.isfinite(tol)):
        raise ValueError(f"tol must be a number in (0, 2), got {tol!r}")
    if not (isinstance(fmax, (int, float)) and 0 < fmax and math.isfinite(fmax)):
        raise ValueError(f"fmax must be a positive number, got {fmax!r}")
    te = motion.exposure
    k = 2.0 * math.pi * fmax
    options = []  # (cost, index, action)
    for i, vib in enumerate(motion.vibrations):
        if vib.frequency == 0.0 or vib.amplitude == 0.0:
            continue
        options.append((k * vib.amplitude, i, "drop"))
        c0, c1, dev = _tangent(vib, te)
        options.append((k * dev, i, "tangent"))
    options.sort()
    budget = tol
    spent = 0.0
    chosen: dict[int, str] = {}
    changes: list[str] = []
    for cost, i, action in options:
        if i in chosen or cost > budget - spent:
            continue
        chosen[i] = action
        spent += cost
        vib = motion.vibrations[i]
        if action == "drop":
            changes.append(
                f"dropped vibration {i} (D={vib.amplitude:g} px, {vib.frequency:g} Hz): "
                f"bound {cost:.2e}"
            )
        else:
            changes.append(
                f"vibration {i} ({vib.frequency:g} Hz, te/T={vib.frequency * te:.3g}) "
                f"replaced by its drift equivalent: bound {cost:.2e}"
            )
    vx = vy = 0.0
    if motion.linear is not None:
        vx = motion.linear.velocity * math.cos(motion.linear.angle)
        vy = motion.linear.velocity * math.sin(motion.linear.angle)
    kept: list[Vibration] = []
    for i, vib in enumerate(motion.vibrations):
        action = chosen.get(i)
        if vib.amplitude == 0.0 and action is None:
            changes.append(f"dropped vibration {i} of zero amplitude")
            continue
        if action == "drop":
            continue
        if action == "tangent":
            c0, c1, _ = _tangent(vib, te)
            vx += c1 * math.cos(vib.angle)
            vy += c1 * math.sin(vib.angle)
            if c0 != 0.0:
                kept.append(Vibration(abs(c0), 0.0, 0.0 if c0 > 0 else math.pi, vib.angle))
            continue
        kept.append(vib)
    jitter = motion.jitter
    if jitter is not None:
        cost = 1.0 - math.exp(-2.0 * math.pi**2 * jitter.sigma**2 * fmax**2)
        if cost <= budget - spent:
            spent += cost
            changes.append(f"dropped jitter sigma={jitter.sigma:g} px: bound {cost:.2e}")
            jitter = None
    speed = math.hypot(vx, vy)
    linear = Linear(speed, math.atan2(vy, vx)) if speed > 0 else None
    if linear is None and motion.linear is not None and motion.linear.velocity != 0.0:
        changes.append("drift cancelled out")
    simple = Motion(te, linear, tuple(kept), jitter)
    if not measure:
        return Simplified(simple, math.nan, spent, tuple(changes))
    fx, fy = _probe_frequencies(motion, fmax)
    err = float(np.max(np.abs(simple.otf(fx, fy, tol=1e-12) - motion.otf(fx, fy, tol=1e-12))))
    return Simplified(simple, err, spent, tuple(changes))
