"""A frame as the solvers take it: float32 channels and a mask of valid pixels.

Not :class:`dynmtf.io.Frame` (a frame read from a file, with its metadata): this one is what
:func:`as_frame` makes of any array given to a solver, and :func:`finish` turns the
per-channel results back into the caller's layout.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba
import numpy as np

from ..jit import kernel
from .reduce import all_finite

__all__ = ["MaskedFrame", "as_frame", "finish"]


class MaskedFrame(NamedTuple):
    """A validated frame: ``data`` float32 ``(C, H, W)``, ``valid`` bool ``(C, H, W)``.

    ``data`` may be a view of the caller's float32 array: never write to it.

    Examples
    --------
    >>> import numpy as np
    >>> f = as_frame(np.array([[1.0, np.nan], [3.0, 4.0]]))
    >>> f.data.shape, f.valid[0].tolist(), float(f.data[0, 0, 1])
    ((1, 2, 2), [[True, False], [True, True]], 0.0)
    """

    data: np.ndarray
    valid: np.ndarray
    channels_last: bool  # the input was (H, W, C)
    dtype: np.dtype


def as_frame(image, *, saturation: float | None = None, name: str = "image") -> MaskedFrame:
    """Validate ``image`` and split it into float32 data and a mask of valid pixels.

    Parameters
    ----------
    image : array_like, (H, W) or (H, W, C), any integer, bool or float dtype
        Non-finite pixels (NaN, inf) are missing data.
    saturation : float or None
        Pixels ``>= saturation`` are missing data (clipped by the detector).
        ``None``: the dtype's maximum for integer inputs, no limit for floats.

    Raises
    ------
    ValueError
        Empty array, wrong number of dimensions, a non-numeric dtype, or a
        frame with no valid pixel at all.

    Examples
    --------
    >>> import numpy as np
    >>> f = as_frame(np.array([[10, 255]], np.uint8))  # 255: saturated in a uint8 frame
    >>> f.valid.tolist(), f.channels_last
    ([[[True, False]]], False)
    """
    arr = np.asarray(image)
    if arr.dtype == object or not (np.issubdtype(arr.dtype, np.number) or arr.dtype == np.bool_):
        raise ValueError(f"{name} must be a numeric array, got dtype {arr.dtype}")
    if np.issubdtype(arr.dtype, np.complexfloating):
        raise ValueError(f"{name} must be real, got dtype {arr.dtype}")
    if arr.ndim not in (2, 3):
        raise ValueError(f"{name} must be (H, W) or (H, W, C), got shape {arr.shape}")
    if arr.size == 0:
        raise ValueError(f"{name} is empty (shape {arr.shape})")
    channels_last = arr.ndim == 3
    if saturation is None and np.issubdtype(arr.dtype, np.integer):
        saturation = float(np.iinfo(arr.dtype).max)
    if saturation is not None:
        saturation = float(saturation)
        if math.isnan(saturation):
            raise ValueError(f"saturation must be a number or None, got {saturation!r}")
    # float32 input is used as is (never written to): no copy of a big frame
    with np.errstate(over="ignore"):  # beyond float32's range: inf, i.e. missing
        data = arr if arr.dtype == np.float32 else arr.astype(np.float32)
    if channels_last:
        data = np.moveaxis(data, -1, 0)
    else:
        data = data[None]
    data = np.ascontiguousarray(data)
    valid = np.empty(data.shape, dtype=bool)
    flat = data.reshape(-1, data.shape[-1])
    with np.errstate(over="ignore"):
        sat = np.float32(math.inf if saturation is None else saturation)
    n_bad = _k_valid(flat, flat.view(np.uint32), sat, valid.reshape(flat.shape))
    if n_bad:
        if n_bad == valid.size:
            raise ValueError(f"{name} has no valid pixel (all NaN, inf or saturated)")
        if np.shares_memory(data, arr):
            data = data.copy()
        data[~valid] = 0.0
    return MaskedFrame(data, valid, channels_last, arr.dtype)


def _valid_small(v, b, sat, out):
    """:func:`_k_valid` in numpy (small calls, :mod:`dynmtf.jit`)."""
    ex = np.uint32(0x7F800000)
    np.not_equal(b & ex, ex, out=out)
    with np.errstate(invalid="ignore"):
        out &= ~(v >= sat)
    return out.size - np.count_nonzero(out)


@kernel(small=_valid_small)
def _k_valid(v, b, sat, out):  # pragma: no cover - compiled
    """``out <- isfinite(v) & !(v >= sat)`` (finiteness from the exponent bits, so ``sat``
    may be inf); returns the number of invalid pixels. One parallel pass over a float32
    ``v`` (``b`` its bits)."""
    m, n = v.shape
    ex = np.uint32(0x7F800000)
    bad = np.zeros(m, np.int64)
    for i in numba.prange(m):
        c = 0
        for j in range(n):
            ok = (b[i, j] & ex) != ex
            if ok and v[i, j] >= sat:
                ok = False
            out[i, j] = ok
            c += not ok
        bad[i] = c
    return bad.sum()


def finish(chans: list[np.ndarray], frame: MaskedFrame, *, finite: bool = False) -> np.ndarray:
    """Per-channel ``(H, W)`` float32 results -> the caller's layout, finite.

    The result is a compact array of its own: a channel that is a view into a solver's
    working buffer is copied out, so the buffer is freed. ``finite``: the caller has checked
    every channel (no second pass).

    Parameters
    ----------
    chans : list of ndarray, (H, W)
    frame : MaskedFrame
        The input's layout.
    finite : bool

    Returns
    -------
    ndarray of float32

    Examples
    --------
    >>> import numpy as np
    >>> f = as_frame(np.zeros((2, 3, 2)))
    >>> finish([np.ones((2, 3)), np.full((2, 3), np.inf)], f)[..., 1].tolist()
    [[0.0, 0.0, 0.0], [0.0, 0.0, 0.0]]
    """
    if frame.channels_last:
        out = np.stack(chans, axis=-1).astype(np.float32, copy=False)
    else:
        out = np.asarray(chans[0], dtype=np.float32)
        base = out.base
        if not out.flags.c_contiguous or (base is not None and base.nbytes > out.nbytes):
            out = out.copy()
    if not finite and not all_finite(out):  # never hand back NaN/inf
        out = np.nan_to_num(out, nan=0.0, posinf=0.0, neginf=0.0)
    return out
