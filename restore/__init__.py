"""dynmtf.restore — restoration of frames blurred by image motion.

``deconvolve(image, model, method="wiener" | "rl", **options)`` restores a frame
with the motion model of :mod:`dynmtf.mtf` (or an explicit OTF); :func:`simulate`
makes blurred frames without the inverse crime; :mod:`dynmtf.restore.quality` holds
the metrics. See ``docs/restore.md``.
"""

from __future__ import annotations

import dataclasses

from . import images, quality
from .domain import check_blur_fits
from .lucy import estimate_noise, richardson_lucy
from .options import RLOptions, WienerOptions, validate
from .result import Restoration
from .simulate import Simulated, simulate
from .transfer import Transfer, otf_for
from .wiener import wiener

__all__ = [
    "RLOptions",
    "Restoration",
    "Simulated",
    "Transfer",
    "WienerOptions",
    "check_blur_fits",
    "deconvolve",
    "estimate_noise",
    "images",
    "otf_for",
    "quality",
    "richardson_lucy",
    "simulate",
    "wiener",
]

_METHODS = {"wiener": wiener, "rl": richardson_lucy}


def deconvolve(image, model, method: str = "wiener", *, options=None, simplify=False, **kwargs):
    """Restore a frame blurred by ``model``.

    Parameters
    ----------
    image : array_like, (H, W) or (H, W, C), any integer or float dtype
        NaN/inf and saturated pixels are missing data.
    model : BlurModel or Transfer or array
        A :class:`dynmtf.mtf.Motion`, :class:`~dynmtf.mtf.System` or
        :class:`~dynmtf.mtf.Trajectory`, a :class:`Transfer` from :func:`otf_for`, or an
        explicit OTF array (checked each call).
    method : {"wiener", "rl"}
        :func:`dynmtf.restore.wiener.wiener` or :func:`dynmtf.restore.lucy.richardson_lucy`.
    options : WienerOptions or RLOptions, optional
        The method's options as an object (:mod:`dynmtf.restore.options`); keyword
        arguments override its fields.
    simplify : bool
        Restore with the simplest model that the frame's noise cannot tell from ``model``
        (:func:`dynmtf.restore.visible.visible_model`: at most 0.05 dB of the
        restoration's expected error); the :class:`Restoration` says what was dropped
        (``.model``). The command line does this unless given ``--exact``.
    **kwargs
        The method's options by name (validated: an unknown name gets the valid ones and
        the closest match), ``return_info`` (return a :class:`Restoration`) and, for
        Richardson–Lucy, ``callback``.

    Returns
    -------
    ndarray or Restoration
        float32, the image's shape, in its intensity scale (no clipping); with
        ``return_info=True`` a :class:`Restoration` (the image, the options used, per
        channel the fitted parameters and figures, and whether the iterations converged).

    Examples
    --------
    >>> import numpy as np
    >>> from dynmtf import mtf, restore
    >>> g = np.random.default_rng(3).random((32, 32))
    >>> m = mtf.Motion(1.0, mtf.Linear(4.0))
    >>> restore.deconvolve(g, m).shape
    (32, 32)
    >>> opts = restore.RLOptions(iterations=5, stop="none")
    >>> r = restore.deconvolve(g, m, "rl", options=opts, return_info=True)
    >>> r.channels[0]["iterations"], r.converged
    (5, True)

    References
    ----------
    .. [1] Xu, Y. et al. "Analysis of Dynamic Modulation Transfer Function for Complex
       Image Motion." Sensors 19 (2019): 5142. doi:10.3390/s19235142.
    """
    if method not in _METHODS:
        raise ValueError(f"method must be 'wiener' or 'rl', got {method!r}")
    if options is not None:
        kind = {WienerOptions: "wiener", RLOptions: "rl"}.get(type(options))
        if kind is None:
            raise ValueError(
                f"options must be a WienerOptions or RLOptions, got {type(options).__name__}"
            )
        if kind != method:
            raise ValueError(f"options are {type(options).__name__}, but method is {method!r}")
        kwargs = {**dataclasses.asdict(options), **kwargs}
    api_only = {"return_info", "callback"} if method == "rl" else {"return_info"}
    validate(method, {k: v for k, v in kwargs.items() if k not in api_only})
    if not isinstance(simplify, bool):
        raise ValueError(f"simplify must be True or False, got {simplify!r}")
    if not simplify:
        return _METHODS[method](image, model, **kwargs)
    from .visible import visible_for_options

    model, report = visible_for_options(image, model, kwargs)
    out = _METHODS[method](image, model, **kwargs)
    if isinstance(out, Restoration):
        out = dataclasses.replace(out, model=report)
    return out
