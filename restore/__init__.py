"""dynmtf.restore — restoration of frames blurred by image motion.

``deconvolve(image, model, method="wiener" | "rl", **options)`` restores a frame
with the motion model of :mod:`dynmtf.mtf` (or an explicit OTF); :func:`simulate`
makes blurred frames without the inverse crime; :mod:`dynmtf.restore.quality` holds
the metrics. See ``docs/restore.md``.
"""

from __future__ import annotations

from . import images, quality
from .domain import check_blur_fits
from .lucy import estimate_noise, richardson_lucy
from .options import validate
from .simulate import Simulated, simulate
from .transfer import Transfer, otf_for
from .wiener import wiener

__all__ = [
    "Simulated",
    "Transfer",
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


def deconvolve(image, model, method: str = "wiener", **options):
    """Restore a frame blurred by ``model``.

    Parameters
    ----------
    image : array_like, (H, W) or (H, W, C), any integer or float dtype
        NaN/inf and saturated pixels are missing data.
    model : mtf.Motion, mtf.System, mtf.Trajectory (anything with ``otf_grid``),
        or an explicit OTF array from :func:`otf_for`.
    method : {"wiener", "rl"}
        :func:`dynmtf.restore.wiener.wiener` or :func:`dynmtf.restore.lucy.richardson_lucy`.
    **options
        The method's options (:class:`dynmtf.restore.options.WienerOptions`,
        :class:`dynmtf.restore.options.RLOptions`; checked by
        :func:`dynmtf.restore.options.validate`,
        which names the valid ones), and ``return_info``.

    Returns
    -------
    float32 array of the image's shape, in the image's intensity scale (no clipping).
    """
    if method not in _METHODS:
        raise ValueError(f"method must be 'wiener' or 'rl', got {method!r}")
    api_only = {"return_info", "callback"} if method == "rl" else {"return_info"}
    validate(method, {k: v for k, v in options.items() if k not in api_only})
    return _METHODS[method](image, model, **options)
