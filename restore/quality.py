"""Quality figures of a restoration: against a sharp reference, of the filter, and without one.

All image metrics take float arrays of equal shape ``(H, W)`` or ``(H, W, C)``
in one intensity scale; ``data_range`` defaults to the reference's
``max - min``. PSNR/ISNR are in dB.

The figures of the reports of ``dynmtf restore`` and ``dynmtf evaluate``:

* :func:`no_reference` (what a restored frame alone, with its input and its model, tells):
  ``noise_input`` / ``noise_output``, the noise standard deviation (wavelet MAD,
  :func:`dynmtf.restore.estimate_noise`), mean over channels, and ``noise_ratio`` their
  ratio (the restoration's noise amplification as seen on the data); ``overshoot``, the
  over/undershoot of the restored values beyond the input's range,
  ``max(p99.9(out) - p99.9(in), p0.1(in) - p0.1(out), 0) / (p99.9(in) - p0.1(in))``
  (ringing at strong edges shows up here first); ``mtf_nyquist_{x,y}_{before,after}``,
  the model's MTF at Nyquist and, for Wiener, the restored system's ``|W H|`` with the
  fitted parameters and prior;
* :func:`with_reference`: ``psnr``, ``ssim`` and, given the blurred input, ``isnr`` and
  ``psnr_blurred``.
"""

from __future__ import annotations

import math
import numbers
from typing import Any

import numpy as np

from .prior import prior_values

__all__ = [
    "border_interior_psnr",
    "edge_quality",
    "edge_ringing",
    "giqe5",
    "isnr",
    "mtf_nyquist",
    "no_reference",
    "noise_gain",
    "overshoot",
    "psnr",
    "ssim",
    "with_reference",
]


def _pair(ref, img, name="image"):
    ref = np.asarray(ref, dtype=np.float64)
    img = np.asarray(img, dtype=np.float64)
    if ref.shape != img.shape:
        raise ValueError(f"{name} shape {img.shape} differs from the reference {ref.shape}")
    if ref.size == 0:
        raise ValueError("empty images")
    return ref, img


def _range(ref, data_range):
    if data_range is None:
        data_range = float(ref.max() - ref.min())
    if not (data_range > 0 and math.isfinite(data_range)):
        raise ValueError(f"data_range must be positive and finite, got {data_range!r}")
    return data_range


def psnr(ref, img, *, data_range: float | None = None) -> float:
    """Peak signal-to-noise ratio ``10 log10(range^2 / MSE)`` in dB (inf if identical).

    Parameters
    ----------
    ref, img : array_like, equal shapes
    data_range : float, optional
        The intensity range (default: the reference's ``max - min``).

    Returns
    -------
    float
        dB.

    Examples
    --------
    >>> import numpy as np
    >>> ref = np.array([[0.0, 1.0]]); img = ref + 0.1
    >>> round(psnr(ref, img), 6)  # 10 log10(1 / 0.01)
    20.0
    """
    ref, img = _pair(ref, img)
    dr = _range(ref, data_range)
    mse = float(np.mean((ref - img) ** 2))
    return math.inf if mse == 0 else 10.0 * math.log10(dr * dr / mse)


#: The Gaussian window of SSIM (sigma 1.5, Wang et al. 2004) spans 11 pixels.
_SSIM_WINDOW = 11


def ssim(ref, img, *, data_range: float | None = None) -> float:
    """Structural similarity (scikit-image ``structural_similarity``, Gaussian window).

    Parameters
    ----------
    ref, img : array_like, equal shapes
    data_range : float, optional
        The intensity range (default: the reference's ``max - min``).

    Returns
    -------
    float
        In [-1, 1]; 1 for identical images.

    Examples
    --------
    >>> import numpy as np
    >>> x = np.random.default_rng(0).random((32, 32))
    >>> ssim(x, x)
    1.0
    """
    from skimage.metrics import structural_similarity

    ref, img = _pair(ref, img)
    dr = _range(ref, data_range)
    if min(ref.shape[:2]) < _SSIM_WINDOW:
        raise ValueError(
            f"ssim needs frames of at least {_SSIM_WINDOW} x {_SSIM_WINDOW} pixels (its "
            f"Gaussian window), got {ref.shape[0]} x {ref.shape[1]}"
        )
    kw = {"channel_axis": -1} if ref.ndim == 3 else {}
    return float(
        structural_similarity(
            ref,
            img,
            data_range=dr,
            gaussian_weights=True,
            sigma=1.5,
            use_sample_covariance=False,
            **kw,
        )
    )


def isnr(ref, blurred, restored) -> float:
    """Improvement in SNR, ``10 log10(||ref - blurred||^2 / ||ref - restored||^2)`` dB.

    Parameters
    ----------
    ref, blurred, restored : array_like, equal shapes

    Returns
    -------
    float
        dB; positive when the restoration is closer to ``ref`` than the blurred frame.
        When ``blurred`` equals ``ref`` the ratio's numerator is 0: ``-inf`` if
        ``restored`` differs from ``ref``, ``nan`` (0 / 0, undefined) if it does not.

    Examples
    --------
    >>> import numpy as np
    >>> ref = np.zeros((2, 2))
    >>> round(isnr(ref, ref + 1.0, ref + 0.1), 6)
    20.0
    >>> isnr(ref, ref, ref + 0.1), isnr(ref, ref, ref)
    (-inf, nan)
    """
    ref, blurred = _pair(ref, blurred, "blurred")
    _, restored = _pair(ref, restored, "restored")
    before = float(np.sum((ref - blurred) ** 2))
    after = float(np.sum((ref - restored) ** 2))
    if before == 0:  # log10(0): the blurred frame is the reference
        return math.nan if after == 0 else -math.inf
    return 10.0 * math.log10(before / max(after, 1e-300))


def border_interior_psnr(ref, img, width, *, data_range: float | None = None):
    """PSNR on the border band of ``width`` pixels and on the interior rest.

    Parameters
    ----------
    width : int or (int, int)
        Band width along rows and columns; a natural choice is the blur's
        extent (the band where the frame lacks the blurred-in scene content).

    Returns
    -------
    (interior_psnr, border_psnr) in dB.

    Examples
    --------
    >>> import numpy as np
    >>> ref = np.zeros((10, 10)); img = ref.copy(); img[0] = 0.1; ref[5, 5] = 1
    >>> b, i = border_interior_psnr(ref, img, 2)
    >>> bool(b < i)
    True
    """
    ref, img = _pair(ref, img)
    dr = _range(ref, data_range)
    wy, wx = (width, width) if np.isscalar(width) else width
    wy, wx = int(wy), int(wx)
    h, w = ref.shape[:2]
    if wy < 1 or wx < 1 or 2 * wy >= h or 2 * wx >= w:
        raise ValueError(f"border width {width!r} does not fit a frame of {h} x {w}")
    inner = np.zeros((h, w), dtype=bool)
    inner[wy:-wy, wx:-wx] = True
    err = (ref - img) ** 2
    if err.ndim == 3:
        err = err.mean(axis=2)
    return (
        10 * math.log10(dr * dr / max(float(err[inner].mean()), 1e-300)),
        10 * math.log10(dr * dr / max(float(err[~inner].mean()), 1e-300)),
    )


def noise_gain(filt) -> float:
    """RMS gain of white noise through a linear filter given on the full fft2 grid.

    ``sqrt(mean |W(f)|^2)``: the ratio of output to input noise standard
    deviation (Parseval). For a restoration returned with ``return_info=True``
    the Wiener solver reports the same figure computed on its rfft2 grid.

    Parameters
    ----------
    filt : array_like, complex
        The filter's transfer ``W(f)`` on the full fft2 grid.

    Returns
    -------
    float

    Examples
    --------
    >>> import numpy as np
    >>> noise_gain(np.full((4, 4), 2.0))
    2.0
    """
    w = np.asarray(filt)
    if w.size == 0:
        raise ValueError("empty filter")
    return float(np.sqrt(np.mean(np.abs(w) ** 2)))


def mtf_nyquist(model, filt_gain=None, *, reg: float | None = None, prior_q=None):
    """MTF at Nyquist along x and y, before restoration and (optionally) after.

    Parameters
    ----------
    model : anything with ``otf(fx, fy)`` (mtf.Motion, mtf.System, ...)
    filt_gain : callable ``(fx, fy) -> complex`` or None
        The restoration filter's transfer ``W(f)``; the restored system's MTF
        is ``|W H|``.
    reg, prior_q : unused unless ``filt_gain`` is None and both are given:
        then ``W = conj(H) / (|H|^2 + reg * prior_q(fx, fy))`` (a Wiener filter).

    Returns
    -------
    dict ``{"before": (mtf_x, mtf_y), "after": (mtf_x, mtf_y) or None}``.

    Examples
    --------
    >>> from dynmtf import mtf
    >>> r = mtf_nyquist(mtf.Motion(1.0, mtf.Linear(1.0)))
    >>> [round(v, 6) for v in r["before"]], r["after"]  # sinc(1/2) = 2/pi along the drift
    ([0.63662, 1.0], None)
    """
    fx = np.array([0.5, 0.0])
    fy = np.array([0.0, 0.5])
    h = np.asarray(model.otf(fx, fy))
    before = tuple(float(v) for v in np.abs(h))
    after = None
    if filt_gain is None and reg is not None and prior_q is not None:
        w = np.conj(h) / (np.abs(h) ** 2 + reg * np.asarray(prior_q(fx, fy)))
        after = tuple(float(v) for v in np.abs(w * h))
    elif filt_gain is not None:
        after = tuple(float(v) for v in np.abs(np.asarray(filt_gain(fx, fy)) * h))
    return {"before": before, "after": after}


def overshoot(profile, low: float, high: float) -> float:
    """Overshoot of a step-edge profile: ``max(max - high, low - min, 0) / (high - low)``.

    Parameters
    ----------
    profile : array_like
        Values across the edge.
    low, high : float
        The levels on either side.

    Returns
    -------
    float
        A fraction of the step.

    Examples
    --------
    >>> overshoot([0.0, 0.0, 1.1, 1.0], 0.0, 1.0)
    0.10000000000000009
    """
    p = np.asarray(profile, dtype=float)
    step = float(high - low)
    if step == 0:
        raise ValueError("low and high must differ")
    if step < 0:
        p, low, high, step = -p, -low, -high, -step
    return max(float(p.max()) - high, low - float(p.min()), 0.0) / step


def edge_ringing(ref, img, *, width: int = 6, threshold: float = 0.25) -> float:
    """RMS error near the strong edges of ``ref`` relative to the edge contrast.

    The band is the pixels within ``width`` of where the reference's gradient
    magnitude exceeds ``threshold`` times its maximum; the contrast is the
    reference's 99th minus 1st percentile. 0 for a perfect restoration.

    Parameters
    ----------
    ref, img : array_like, (H, W)
    width : int
        Pixels around each edge.
    threshold : float
        Edges are where the gradient exceeds this fraction of its maximum.

    Returns
    -------
    float

    Examples
    --------
    >>> from dynmtf.restore import images
    >>> e = images.edge((64, 64))
    >>> edge_ringing(e, e)
    0.0
    """
    ref, img = _pair(ref, img)
    if ref.ndim == 3:
        ref, img = ref.mean(axis=2), img.mean(axis=2)
    from scipy import ndimage

    g = np.hypot(ndimage.sobel(ref, 0), ndimage.sobel(ref, 1))
    if g.max() == 0:
        return 0.0
    band = ndimage.binary_dilation(g > threshold * g.max(), iterations=width)
    contrast = float(np.percentile(ref, 99) - np.percentile(ref, 1)) or 1.0
    return float(np.sqrt(np.mean((ref[band] - img[band]) ** 2))) / contrast


def _channels(a: np.ndarray) -> list[np.ndarray]:
    a = np.asarray(a, dtype=np.float32)
    return [a] if a.ndim == 2 else [a[..., c] for c in range(a.shape[2])]


def _noise(a: np.ndarray) -> float:
    from .lucy import estimate_noise

    vals = []
    for c in _channels(a):
        ok = np.isfinite(c)
        vals.append(estimate_noise(np.where(ok, c, 0.0), ok))
    return float(np.mean(vals))


def _nyquist(model, method: str, info: dict[str, Any] | None) -> dict[str, float | None]:
    out: dict[str, float | None] = {}
    try:
        reg = prior = beta = None
        if method == "wiener" and info and info.get("reg"):
            reg = float(info["reg"][0])
            prior = info.get("prior", "spectrum")
            beta = float(info["beta"][0]) if info.get("beta") else None
        work = tuple((info or {}).get("work_shape") or (1024, 1024))

        def prior_q(fx, fy):
            return prior_values(fx, fy, work, prior, beta)

        r = mtf_nyquist(model, reg=reg, prior_q=prior_q if reg is not None else None)
    except (AttributeError, TypeError):  # an explicit OTF array has no otf(fx, fy)
        return {
            k: None
            for k in (
                "mtf_nyquist_x_before",
                "mtf_nyquist_y_before",
                "mtf_nyquist_x_after",
                "mtf_nyquist_y_after",
            )
        }
    out["mtf_nyquist_x_before"], out["mtf_nyquist_y_before"] = r["before"]
    after = r["after"] or (None, None)
    out["mtf_nyquist_x_after"], out["mtf_nyquist_y_after"] = after
    return out


def no_reference(
    before: np.ndarray,
    after: np.ndarray,
    model,
    method: str = "wiener",
    info: dict[str, Any] | None = None,
) -> dict[str, float | None]:
    """No-reference figures of one restoration (see the module doc).

    Parameters
    ----------
    before, after : ndarray
        The input and the restored frame (the same shape).
    model : BlurModel or None
        For the MTF at Nyquist (None: those figures are left out).
    method : {"wiener", "rl"}
    info : dict, optional
        :attr:`Restoration.info` of the restoration (Wiener: its fitted ``reg``, ``beta`` and
        prior give the restored system's MTF).

    Returns
    -------
    dict of str to float or None

    Raises
    ------
    ValueError
        When ``before`` or ``after`` has no finite pixel (no figure can be computed).

    Examples
    --------
    >>> import numpy as np
    >>> g = np.random.default_rng(0).random((32, 32))
    >>> f = no_reference(g, g, None)
    >>> f["noise_ratio"], f["overshoot"]
    (1.0, 0.0)
    """
    b = np.asarray(before, dtype=np.float32)
    a = np.asarray(after, dtype=np.float32)
    for arr, name in ((b, "input"), (a, "restored frame")):
        if not np.isfinite(arr).any():
            raise ValueError(f"the {name} has no finite pixels (shape {arr.shape})")
    nb, na = _noise(b), _noise(a)
    fb, fa = b[np.isfinite(b)], a[np.isfinite(a)]
    lo, hi = np.percentile(fb, [0.1, 99.9])
    alo, ahi = np.percentile(fa, [0.1, 99.9])
    span = float(hi - lo) or 1.0
    out: dict[str, float | None] = {
        "noise_input": nb,
        "noise_output": na,
        "noise_ratio": (na / nb) if nb > 0 else None,
        "overshoot": max(float(ahi - hi), float(lo - alo), 0.0) / span,
    }
    if model is not None:
        out.update(_nyquist(model, method, info))
    return out


def _nonfinite(a: np.ndarray) -> str:
    """``"3 NaN and 2 infinite pixels"`` for the non-finite pixels of ``a``; "" if none."""
    n_nan = int(np.count_nonzero(np.isnan(a)))
    n_inf = int(np.count_nonzero(np.isinf(a)))
    parts = [f"{n} {what}" for n, what in ((n_nan, "NaN"), (n_inf, "infinite")) if n]
    return f"{' and '.join(parts)} pixel{'s' if n_nan + n_inf > 1 else ''}" if parts else ""


def with_reference(
    reference: np.ndarray,
    restored: np.ndarray,
    blurred: np.ndarray | None = None,
    *,
    names: tuple[str, str, str] = ("reference", "restored frame", "blurred input"),
) -> dict[str, float | None]:
    """PSNR, SSIM against ``reference`` (its own range), and ISNR if ``blurred`` is given.

    Parameters
    ----------
    reference, restored : array_like, equal shapes
        Finite throughout (a figure over part of the frame would not compare with
        another's); the reference not constant (its ``max - min`` is PSNR's range).
    blurred : array_like, optional
        Finite throughout, as the others.
    names : (str, str, str)
        What the error messages call the reference, the restored frame and the blurred
        input (e.g. ``"reference sharp/x.tif"``).

    Returns
    -------
    dict
        ``psnr``, ``ssim`` (None for a frame smaller than its 11 x 11 window), ``isnr``
        (None without ``blurred``, and when ``blurred`` equals ``reference``: the ISNR is
        then infinite or undefined, see :func:`isnr`) and, given ``blurred``,
        ``psnr_blurred``; an infinite PSNR is written as +-1e300 (JSON has no infinity).

    Raises
    ------
    ValueError
        Shapes that differ, a non-finite pixel in any frame, or a constant reference.

    Examples
    --------
    >>> import numpy as np
    >>> ref = np.zeros((16, 16)); ref[4:9, 4:9] = 1
    >>> r = with_reference(ref, ref + 0.1, ref + 0.2)
    >>> round(r["psnr"], 3), round(r["isnr"], 3)
    (20.0, 6.021)
    >>> with_reference(ref, ref + 0.1, ref)["isnr"] is None  # the blurred frame is ref
    True
    """
    ref_name, img_name, bl_name = names
    ref = np.asarray(reference, dtype=np.float64)
    img = np.asarray(restored, dtype=np.float64)
    if ref.shape != img.shape:
        raise ValueError(f"{img_name} has shape {img.shape}, the {ref_name} {ref.shape}")
    if ref.size == 0:
        raise ValueError(f"{ref_name} is empty (shape {ref.shape})")
    bl = None
    if blurred is not None:
        bl = np.asarray(blurred, dtype=np.float64)
        if bl.shape != ref.shape:
            raise ValueError(f"{bl_name} has shape {bl.shape}, the {ref_name} {ref.shape}")
    for a, name in ((ref, ref_name), (img, img_name), (bl, bl_name)):
        bad = _nonfinite(a) if a is not None else ""
        if bad:
            raise ValueError(
                f"{name} has {bad} (of {a.size}): PSNR, SSIM and ISNR need finite frames"
            )
    lo, hi = float(ref.min()), float(ref.max())
    if not (hi - lo > 0 and math.isfinite(hi - lo)):
        what = f"is constant ({lo:g})" if hi == lo else f"has a range too wide ({lo:g} to {hi:g})"
        raise ValueError(f"{ref_name} {what}: PSNR and SSIM need a finite range max - min > 0")
    small = min(ref.shape[:2]) < _SSIM_WINDOW  # no SSIM for a frame smaller than its window
    out: dict[str, float | None] = {
        "psnr": psnr(ref, img),
        "ssim": None if small else ssim(ref, img),
    }
    out["isnr"] = None
    if bl is not None:
        gain = isnr(ref, bl, img)
        out["isnr"] = gain if math.isfinite(gain) else None
        out["psnr_blurred"] = psnr(ref, bl)
    for k, v in out.items():
        if isinstance(v, float) and math.isinf(v):
            out[k] = 1e300 if v > 0 else -1e300
    return out


def giqe5(
    rer_1: float, rer_2: float, gsd: float, snr: float, elevation: float = math.pi / 2
) -> tuple[float, float, float]:
    """NIIRS predicted by the General Image Quality Equation, version 5 (NGA, 2015).

    ``NIIRS = 9.57 - 3.32 log10(GSD_w) + 3.32 (1 - exp(-1.9 / SNR)) log10(RER)
    - 2 (log10 RER)^4 - 1.8 / SNR`` with ``GSD_w = gsd / sin(elevation)^(1/4)`` in inches
    and ``RER = (max(RER_1, RER_2) min(RER_1, RER_2)^2)^(1/3)`` from the relative edge
    responses in two directions (e.g. :attr:`dynmtf.mtf.EdgeMeasurement.rer` of two edges
    with different normals).

    Parameters
    ----------
    rer_1, rer_2 : float
        Relative edge responses, > 0 (unitless).
    gsd : float
        Ground sample distance, metres, > 0.
    snr : float
        Signal-to-noise ratio, > 0 (GIQE's is that of a 7-15 % reflectance difference; an
        edge's ``contrast / noise`` stands in for it here, and says more the closer the
        edge's contrast is to that).
    elevation : float
        The sensor's elevation angle seen from the ground, radians in ``(0, pi/2]``.

    Returns
    -------
    niirs, gsd_w, rer : float
        The NIIRS, the elevation-weighted GSD (m) and the combined RER.

    Notes
    -----
    The same formula as pyBSM's ``pybsm.metrics.functional.giqe5`` (checked to 1e-12 in
    ``tests/test_edge_quality.py`` against values from pyBSM 0.16.1). Valid over the
    ranges GIQE-5 was fitted on (roughly NIIRS 2-9).

    Examples
    --------
    GIQE-5's NIIRS 5 case: RER 0.35, GSD 20.8 in, SNR 50, at nadir.

    >>> round(giqe5(0.35, 0.35, 0.52832, 50.0)[0], 3)
    5.015

    References
    ----------
    .. [1] National Geospatial-Intelligence Agency, "General Image Quality Equation
       (GIQE) version 5.0", 16 Sep 2015.
    .. [2] Griffith, D. "General Image Quality Equation (GIQE)", JACIE Conference (2012).
    """
    vals = {"rer_1": rer_1, "rer_2": rer_2, "gsd": gsd, "snr": snr}
    for name, v in vals.items():
        if not (isinstance(v, numbers.Real) and math.isfinite(v) and v > 0):
            raise ValueError(f"{name} must be a positive number, got {v!r}")
    if not (math.isfinite(elevation) and 0 < elevation <= math.pi / 2 + 1e-12):
        raise ValueError(f"elevation must be in (0, pi/2] radians, got {elevation!r}")
    gsd_w = gsd / math.sin(elevation) ** 0.25
    rer = (max(rer_1, rer_2) * min(rer_1, rer_2) ** 2) ** (1.0 / 3.0)
    lr = math.log10(rer)
    niirs = (
        9.57
        - 3.32 * math.log10(gsd_w / 0.0254)
        + 3.32 * (1.0 - math.exp(-1.9 / snr)) * lr
        - 2.0 * lr**4
        - 1.8 / snr
    )
    return float(niirs), float(gsd_w), float(rer)


def edge_quality(
    blurred: np.ndarray,
    restored: np.ndarray,
    *,
    count: int = 2,
    rois=None,
    gsd: float | None = None,
    elevation: float = math.pi / 2,
    saturation: float | None = None,
) -> dict[str, Any]:
    """Edge figures of a frame before and after its restoration, on the same edges.

    The edges are found in the blurred frame (:func:`dynmtf.mtf.find_edges`) or given
    as ``rois``; each is measured (:func:`dynmtf.mtf.measure_edge`) in both frames. The
    figures are the means over the edges: ``edge_mtf_nyquist``, ``rer``,
    ``edge_overshoot``, ``edge_snr`` (contrast over noise) with ``_before`` and
    ``_after``, and ``edge_noise_gain`` (the noise after over before). With ``gsd`` (m)
    also ``niirs_before`` and ``niirs_after`` by :func:`giqe5`, from the RERs of the two
    edges whose normals differ most (one edge: its RER both ways) and the edge SNR.

    Parameters
    ----------
    blurred, restored : array_like, (H, W) or (H, W, C)
        A multi-channel frame is measured on its channels' mean.
    count : int
        At most this many edges.
    rois : sequence of (x0, y0, x1, y1), optional
    gsd : float, optional
    elevation : float
        Radians, for :func:`giqe5`.
    saturation : float, optional
        Pixels of ``blurred`` at or above it are left out (as an integer type's maximum
        is): a frame read as floats no longer says where its detector clipped.

    Returns
    -------
    dict
        The figures above and ``edges`` (how many were measured; 0 leaves them None).

    Examples
    --------
    >>> import numpy as np
    >>> from scipy.special import erf
    >>> y, x = np.mgrid[0:96, 0:96]
    >>> d = x - 47.5 + 0.1 * (y - 47.5)
    >>> q = edge_quality(0.5 * (1 + erf(d / 4.0)), 0.5 * (1 + erf(d / 1.5)), gsd=0.5)
    >>> q["edges"] >= 1, q["rer_after"] > q["rer_before"], q["niirs_after"] > q["niirs_before"]
    (True, True, True)

    References
    ----------
    .. [1] ISO 12233:2017, Annex D.
    .. [2] National Geospatial-Intelligence Agency, "General Image Quality Equation
       (GIQE) version 5.0", 16 Sep 2015.
    """
    from ..mtf.edge import find_edges, measure_edge

    def plane(a, name, sat=None):
        """One plane, NaN where any channel is saturated (an integer type's maximum, or
        ``sat``) or not finite, so that the edge measurement leaves those pixels out."""
        raw = np.asarray(a)
        if raw.ndim not in (2, 3):
            raise ValueError(f"{name} must be (H, W) or (H, W, C), got shape {raw.shape}")
        data = raw.astype(np.float64)
        bad = ~np.isfinite(data)
        if np.issubdtype(raw.dtype, np.integer):
            bad |= raw >= np.iinfo(raw.dtype).max
        if sat is not None:
            with np.errstate(invalid="ignore"):
                bad |= data >= sat
        if data.ndim == 3:
            bad, data = bad.any(axis=-1), data.mean(axis=-1)
        return np.where(bad, np.nan, data)

    b, r = plane(blurred, "blurred", saturation), plane(restored, "restored")
    if saturation is not None:  # the restored pixels of clipped ones are no data either
        r = np.where(np.isnan(b), np.nan, r)
    if b.shape != r.shape:
        raise ValueError(f"restored shape {r.shape} differs from the blurred {b.shape}")
    keys = ("edge_mtf_nyquist", "rer", "edge_overshoot", "edge_snr", "niirs")
    out: dict[str, Any] = {f"{k}_{t}": None for k in keys for t in ("before", "after")}
    out.update(edges=0, edge_noise_gain=None)
    regions = list(rois) if rois is not None else [c.roi for c in find_edges(b, count=3 * count)]
    pairs = []
    for roi in regions:
        try:
            pairs.append((measure_edge(b, roi), measure_edge(r, roi)))
        except ValueError:
            continue
        if len(pairs) >= count:
            break
    if not pairs:
        return out
    out["edges"] = len(pairs)

    def mean(values):
        v = [x for x in values if math.isfinite(x)]
        return float(np.mean(v)) if v else None

    for t, i in (("before", 0), ("after", 1)):
        ms = [p[i] for p in pairs]
        out[f"edge_mtf_nyquist_{t}"] = mean(m.mtf_nyquist for m in ms)
        out[f"rer_{t}"] = mean(m.rer for m in ms)
        out[f"edge_overshoot_{t}"] = mean(m.overshoot for m in ms)
        out[f"edge_snr_{t}"] = mean(m.snr for m in ms)
        if gsd is not None:
            j, k = max(
                ((j, k) for j in range(len(ms)) for k in range(len(ms))),
                key=lambda jk: abs(math.sin(ms[jk[0]].normal - ms[jk[1]].normal)),
            )
            rer_1, rer_2, snr = ms[j].rer, ms[k].rer, out[f"edge_snr_{t}"]
            if snr is not None and all(math.isfinite(v) and v > 0 for v in (rer_1, rer_2, snr)):
                out[f"niirs_{t}"] = giqe5(rer_1, rer_2, gsd, snr, elevation)[0]
    out["edge_noise_gain"] = mean(a.noise / bm.noise for bm, a in pairs)
    return out
