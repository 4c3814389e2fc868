"""Screening of what goes into a restoration and of what comes out of it.

A frame read from a file can hold values that are not measurements: a nodata fill
(GDAL's ``-3.4028235e38`` corner, a ``0`` border), or a few non-physical outliers
(``1e10`` in a frame of reflectances). Any of them dominates a linear deconvolution or
RL's ratios and turns the whole output to garbage, so they become missing data
(NaN), which both methods handle, and the record says how many there were.

The output is checked before it is written: a constant, all-zero, non-finite or
wildly out-of-range result is an error, never an ``ok``.
"""

from __future__ import annotations

import math

import numpy as np

#: A value further than this many times the frame's robust span (its 0.1-99.9 percentile
#: range, or its magnitude when that range is 0) beyond the span is a non-physical outlier:
#: 1e10 in a frame of reflectances, a fill value; never an HDR sun (1e5 over a sky of 1) or
#: a star 1e4 times the noise. Integer frames are bounded by their type and not screened.
OUTLIER_SPANS = 1e6
#: A restored value further than this many input ranges outside the input's range marks
#: the output as degenerate (deconvolution overshoot at edges is a few ranges at most).
OUTPUT_SPANS = 10.0
_SAMPLES = 1 << 20


def _sample(a: np.ndarray) -> np.ndarray:
    """At most about :data:`_SAMPLES` values, whole pixels (every channel) at a stride."""
    px = a.reshape(a.shape[0] * a.shape[1], -1) if a.ndim >= 2 else a.reshape(-1, 1)
    step = max(1, px.shape[0] * px.shape[1] // _SAMPLES)
    s = px[::step].reshape(-1)
    return s[np.isfinite(s)]


def outlier_limits(pixels: np.ndarray) -> tuple[float, float] | None:
    """``(lo, hi)`` beyond which a value of this frame is a non-physical outlier, or None
    (no finite pixel, or a frame of zeros). Missing pixels (NaN) are ignored."""
    s = _sample(pixels)
    if not s.size:
        return None
    lo, hi = (float(v) for v in np.percentile(s, [0.1, 99.9]))
    span = max(hi - lo, abs(hi), abs(lo))
    if span == 0:
        return None
    return lo - OUTLIER_SPANS * span, hi + OUTLIER_SPANS * span


def screen_input(
    pixels: np.ndarray, *, nodata: float | None = None, outliers: bool = True
) -> tuple[np.ndarray, list[str], tuple[float, float] | None]:
    """Nodata and (with ``outliers``) non-physical outliers -> NaN (missing data), with a
    note for each kind.

    Returns the pixels (``pixels`` itself when nothing is found, else a float32 copy), the
    notes, and the outlier limits used (:func:`outlier_limits`).
    """
    notes: list[str] = []
    bad = None
    if nodata is not None and not math.isnan(nodata):
        with np.errstate(over="ignore"):
            bad = pixels == np.float32(nodata)
        n = int(bad.sum())
        if n:
            notes.append(f"{n} pixels equal to the nodata value {nodata:g} treated as missing")
        else:
            bad = None
    rest = pixels if bad is None else np.where(bad, np.float32(np.nan), pixels)
    limits = outlier_limits(rest) if outliers else None
    if limits is not None:
        with np.errstate(invalid="ignore"):
            out = (rest < limits[0]) | (rest > limits[1])
        n = int(out.sum())
        if n:
            notes.append(
                f"{n} non-physical outlier pixels (beyond {limits[0]:.4g} .. {limits[1]:.4g}, "
                f"{OUTLIER_SPANS:g} times the frame's 0.1-99.9 % range outside it) treated as "
                "missing"
            )
            bad = out if bad is None else (bad | out)
    if bad is None:
        return pixels, notes, limits
    return np.where(bad, np.float32(np.nan), pixels).astype(np.float32, copy=False), notes, limits


def degenerate_output(before: np.ndarray, after: np.ndarray) -> str | None:
    """Why ``after`` is not a usable restoration of ``before``, or None when it is.

    Degenerate: no finite value, all zero, constant where the input is not, or values
    more than :data:`OUTPUT_SPANS` input ranges outside the input's range.
    """
    b, a = _sample(before), _sample(after)
    if a.size == 0:
        return "the restored frame has no finite value"
    a_lo, a_hi = float(a.min()), float(a.max())
    if b.size == 0:
        return None
    b_lo, b_hi = float(b.min()), float(b.max())
    span = b_hi - b_lo
    if a_lo == a_hi == 0.0 and span > 0:
        return "the restored frame is all zero"
    if a_lo == a_hi and span > 0:
        return f"the restored frame is constant ({a_lo:.6g}) where the input is not"
    if span > 0 and (a_lo < b_lo - OUTPUT_SPANS * span or a_hi > b_hi + OUTPUT_SPANS * span):
        return (
            f"the restored values {a_lo:.4g} .. {a_hi:.4g} lie far outside the input's "
            f"{b_lo:.4g} .. {b_hi:.4g} (more than {OUTPUT_SPANS:g}x its range): the "
            "restoration diverged"
        )
    return None
