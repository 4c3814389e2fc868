"""Model only what the frame can see: the simplest motion the frame's noise cannot tell apart.

A vibration of a tenth of a pixel, or jitter far below the pixel, changes the OTF by less
than the frame's noise can resolve; restoring with it costs series terms (and, for
Richardson–Lucy, the 1-D fast path of a blur along the rows) and buys nothing.
:func:`visible_model` reduces a :class:`dynmtf.mtf.Motion` (or a
:class:`dynmtf.mtf.System`'s motion) with :func:`dynmtf.mtf.simplify.simplify` as far as
the frame allows and says what it dropped and why.

The tolerance, from the fitted noise and prior
--------------------------------------------------
The frame's noise ``sigma`` and image prior (power spectrum ``S = sigma^2 / (reg Q)``, the
Wiener filter's own fit, :func:`dynmtf.restore.wiener.fit_prior`) give, at each frequency,
the Wiener filter ``W = conj(H) / (|H|^2 + reg Q)`` and its expected squared error
``sigma^2 / (|H|^2 + reg Q)``. Restoring with a simpler OTF ``H'`` (filter ``W'``) adds
``|W' - W|^2 (|H|^2 S + sigma^2) = sigma^2 |W' - W|^2 (|H|^2 + reg Q) / (reg Q)``. The ratio
of the two, summed over the frequencies of a uniform grid,

    ``rho = sum |W' - W|^2 (|H|^2 + reg Q) / (reg Q)  /  sum 1 / (|H|^2 + reg Q)``,

is the share of the restoration's expected error that the simplification adds; its cost
in PSNR is ``10 log10(1 + rho)`` dB (the two errors are uncorrelated to first order). A
simplification is accepted when that cost is at most ``max_loss_db`` (default 0.05 dB,
``rho <= 1.2 %``). The candidates are :func:`~dynmtf.mtf.simplify.simplify`'s at OTF
tolerances from 0.5 down to 1e-3, simplest first; the first one accepted is used. ``sigma``
cancels: what matters is how the noise compares with the scene's own spectrum at each
frequency, which is ``reg Q``.

This module does not import :mod:`dynmtf.cli`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np
from scipy import fft as sfft

from ..mtf.model import Motion
from .prior import prior_values

__all__ = ["MAX_LOSS_DB", "added_error", "describe", "visible_for_options", "visible_model"]

#: Default bound on the PSNR a simplification may cost, dB.
MAX_LOSS_DB = 0.05
#: OTF tolerances of the candidate simplifications, simplest first.
_TOLS = (0.5, 0.2, 0.1, 0.05, 0.02, 0.01, 0.005, 0.002, 0.001)


def describe(motion: Motion) -> list[str]:
    """The components of a motion, one line each (units: px, px/s, Hz, degrees).

    Parameters
    ----------
    motion : Motion

    Returns
    -------
    list of str

    Examples
    --------
    >>> from dynmtf.mtf import Linear, Motion, Vibration
    >>> describe(Motion(1.0, Linear(12.0), [Vibration(8.0, 1.0)]))
    ['drift 12 px/s at 0 deg', 'vibration 8 px at 1 Hz, 0 deg']
    """
    out = []
    if motion.linear is not None and motion.linear.velocity != 0:
        out.append(
            f"drift {motion.linear.velocity:.4g} px/s at "
            f"{math.degrees(motion.linear.angle):.3g} deg"
        )
    for v in motion.vibrations:
        if v.frequency == 0:
            out.append(f"static offset {v.amplitude:.3g} px at {math.degrees(v.angle):.3g} deg")
        else:
            out.append(
                f"vibration {v.amplitude:.3g} px at {v.frequency:.4g} Hz, "
                f"{math.degrees(v.angle):.3g} deg"
            )
    if motion.jitter is not None:
        out.append(f"jitter sigma {motion.jitter.sigma:.3g} px")
    return out


def added_error(h_full: np.ndarray, h_simple: np.ndarray, rq: np.ndarray) -> float:
    """``rho``: the share of the Wiener restoration's expected squared error that filtering
    with ``h_simple`` instead of ``h_full`` adds (see the module doc).

    Parameters
    ----------
    h_full, h_simple : ndarray of complex
        The two OTFs on a uniform frequency grid.
    rq : ndarray of float
        ``reg Q`` on the same grid (0 at the origin, which is left out).

    Returns
    -------
    float

    Examples
    --------
    >>> import numpy as np
    >>> h = np.array([1.0, 0.5, 0.1 + 0.1j]); rq = np.array([0.0, 0.01, 0.01])
    >>> added_error(h, h, rq), bool(added_error(h, 0.9 * h, rq) > 0)
    (0.0, True)
    """
    ok = rq > 0
    h, hs, rq = h_full[ok], h_simple[ok], rq[ok]
    p = h.real**2 + h.imag**2
    w = np.conj(h) / (p + rq)
    ws = np.conj(hs) / (hs.real**2 + hs.imag**2 + rq)
    added = np.sum(np.abs(ws - w) ** 2 * (p + rq) / rq)
    own = np.sum(1.0 / (p + rq))
    return float(added / own)


def _grid_shape(model, shape: tuple[int, int]) -> tuple[int, int]:
    """A uniform rfft2 grid fine enough for the model's OTF (4 samples per ``1/span``), at
    least 128 and at most 512 per axis (even)."""
    x0, x1, y0, y1 = model.support()
    span = max(x1 - x0, y1 - y0, 1.0)
    n = min(512, max(128, int(sfft.next_fast_len(int(4 * span), real=True))))
    n += n % 2
    return n, n


def _with_motion(model, motion: Motion):
    if isinstance(model, Motion):
        return motion
    from ..mtf.system import System

    return System(motion, model.optics, model.detector)


def visible_model(
    image,
    model,
    *,
    fits: list[dict[str, float]] | None = None,
    prior: str = "spectrum",
    saturation: float | None = None,
    unknown_phase: bool = False,
    max_loss_db: float = MAX_LOSS_DB,
) -> tuple[Any, dict[str, Any]]:
    """The simplest model of ``model`` that restores ``image`` within ``max_loss_db`` of it.

    Parameters
    ----------
    image : array_like, (H, W) or (H, W, C)
        The blurred frame: its noise and prior set the tolerance (see the module doc).
    model : BlurModel
        A :class:`dynmtf.mtf.Motion` or a :class:`dynmtf.mtf.System` of one is reduced;
        anything else (a measured trajectory, an explicit OTF) is kept as given.
    fits : list of dict, optional
        Per channel ``reg`` and ``beta`` already fitted (e.g. a restoration's info);
        default: fitted here on the frame's periodogram (one transform of the frame).
    prior : {"spectrum", "laplacian"}
    saturation : float, optional
        As for :func:`dynmtf.restore.wiener.wiener`.
    unknown_phase : bool
        Vibrations of unknown phase: the model is kept as given (the criterion is written
        for a known OTF).
    max_loss_db : float
        The PSNR a simplification may cost, dB (> 0).

    Returns
    -------
    model : BlurModel
        The model to restore with (``model`` itself when nothing can go).
    report : dict
        ``simplified`` (bool), ``kept`` and ``dropped`` (lines), ``loss_db`` (the expected
        cost of the simplification), ``max_loss_db`` and ``why``.

    Examples
    --------
    A vibration of 0.02 px beside a 12 px drift is below what a noisy frame can resolve:

    >>> import numpy as np
    >>> from dynmtf.mtf import Linear, Motion, Vibration
    >>> m = Motion(1.0, Linear(12.0), [Vibration(0.02, 3.0, angle=2.0)])
    >>> g = np.random.default_rng(0).random((128, 128))
    >>> simple, rep = visible_model(g, m)
    >>> simple.vibrations, rep["kept"]
    ((), ['drift 12 px/s at 0 deg'])

    References
    ----------
    .. [1] Xu, Y. et al. "Analysis of Dynamic Modulation Transfer Function for Complex
       Image Motion." Sensors 19 (2019): 5142 (the OTF of drift plus vibration).
    """
    if not (isinstance(max_loss_db, int | float) and 0 < max_loss_db < 10):
        raise ValueError(f"max_loss_db must be a number in (0, 10), got {max_loss_db!r}")
    from ..mtf.system import System

    motion = model.motion if isinstance(model, System) else model
    if not isinstance(motion, Motion):
        return model, {
            "simplified": False,
            "kept": [type(motion).__name__],
            "dropped": [],
            "loss_db": 0.0,
            "max_loss_db": max_loss_db,
            "why": "only a Motion's drift, vibrations and jitter are simplified",
        }
    kept_all = describe(motion)
    base = {"kept": kept_all, "dropped": [], "loss_db": 0.0, "max_loss_db": max_loss_db}
    if not motion.vibrations and motion.jitter is None:
        return model, {**base, "simplified": False, "why": "nothing to simplify"}
    if unknown_phase:
        why = "vibrations of unknown phase are kept as given"
        return model, {**base, "simplified": False, "why": why}
    from .frame import as_frame

    frame = as_frame(image, saturation=saturation)
    shape = frame.data.shape[1:]
    grid = _grid_shape(model, shape)
    h_full = model.otf_grid(grid)
    if fits is None:
        fits = [
            _fit(frame.data[c], frame.valid[c], h_full, grid, prior) for c in range(len(frame.data))
        ]
    fy = sfft.fftfreq(grid[0])[:, None]
    fx = sfft.rfftfreq(grid[1])[None, :]
    rqs = [f["reg"] * prior_values(fx, fy, shape, prior, f["beta"]) for f in fits]
    limit = 10.0 ** (max_loss_db / 10.0) - 1.0
    tried = []
    for tol in _TOLS:
        s = motion.simplify(tol=tol, measure=False)
        if not s.changes or s.motion in tried:
            continue
        tried.append(s.motion)
        cand = _with_motion(model, s.motion)
        h_simple = cand.otf_grid(grid)
        rho = max(added_error(h_full, h_simple, rq) for rq in rqs)
        if rho <= limit:
            return cand, {
                "simplified": True,
                "kept": describe(s.motion),
                "dropped": list(s.changes),
                "loss_db": round(10.0 * math.log10(1.0 + rho), 5),
                "max_loss_db": max_loss_db,
                "why": (
                    f"the frame's noise cannot resolve the difference: it costs "
                    f"{10.0 * math.log10(1.0 + rho):.3g} dB of the restoration's expected "
                    f"error (limit {max_loss_db:g} dB; OTF bound {s.bound:.2g})"
                ),
            }
    return model, {
        **base,
        "simplified": False,
        "why": f"every simplification costs more than {max_loss_db:g} dB on this frame",
    }


def visible_for_options(image, model, options: Mapping[str, Any]) -> tuple[Any, dict[str, Any]]:
    """:func:`visible_model` with what a method's ``options`` say of the frame: a given
    ``reg`` (and ``beta``) instead of a fit, the ``prior``, ``saturation`` and
    ``unknown_phase``.

    Parameters
    ----------
    image : array_like
    model : BlurModel
    options : mapping
        A Wiener or Richardson–Lucy option set (by name).

    Returns
    -------
    model, report : as for :func:`visible_model`

    Examples
    --------
    >>> import numpy as np
    >>> from dynmtf.mtf import Linear, Motion, Vibration
    >>> m = Motion(1.0, Linear(12.0), [Vibration(0.02, 3.0, angle=2.0)])
    >>> g = np.random.default_rng(0).random((128, 128))
    >>> visible_for_options(g, m, {"reg": 0.1})[1]["simplified"]  # a noisy frame
    True
    """
    from .prior import prior_beta

    prior = options.get("prior") or "spectrum"
    fits = None
    if options.get("reg") is not None:
        fits = [{"reg": float(options["reg"]), "beta": prior_beta(prior, options.get("beta"))}]
    return visible_model(
        image,
        model,
        fits=fits,
        prior=prior,
        saturation=options.get("saturation"),
        unknown_phase=bool(options.get("unknown_phase", False)),
    )


def _fit(data, valid, h_grid, grid, prior: str) -> dict[str, float]:
    """The Wiener prior fitted to one channel (:func:`dynmtf.restore.wiener.fit_prior`), with
    ``|H|^2`` interpolated in the criterion's grid (enough to set a tolerance)."""
    from ..mtf.periodic import smooth_factors
    from .fft import rfft2
    from .transfer import Transfer
    from .wiener import _power_at, fit_prior

    x = np.where(valid, data, np.float32(data[valid].mean() if valid.any() else 0.0))
    x = np.ascontiguousarray(x, dtype=np.float32)
    coarse = Transfer(h_grid.astype(np.complex64), None, grid, None, "explicit")
    power = _power_at(coarse)
    fit = fit_prior(rfft2(x), power, x.shape, prior=prior, smooth=smooth_factors(x))
    return {"reg": float(fit["reg"]), "beta": float(fit["beta"])}
