"""Shared helpers of :mod:`restore`: input validation, masks, working domain, OTFs.

Conventions
-----------
* A frame is ``(H, W)`` or ``(H, W, C)`` (channels last), rows = y, columns = x.
* The blur is ``g = f * psf`` (convolution) so ``G = F . H`` with ``H`` the
  model's OTF on the ``scipy.fft.rfft2`` grid of the *working domain*: the frame
  extended (bottom/right, wrapping round to top/left) by at least the PSF
  extent and rounded up to fast FFT lengths. The frame sits at ``[0:H, 0:W]``
  of the working domain only conceptually; the padding helpers place it at an
  offset ``(top, left)`` and crop it back.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from scipy import fft as sfft

__all__ = [
    "Frame",
    "Transfer",
    "as_frame",
    "model_transfer",
    "working_shape",
]

WORKERS = -1  # scipy.fft workers: all cores


class Frame(NamedTuple):
    """A validated frame: ``data`` float32 ``(C, H, W)``, ``valid`` bool ``(C, H, W)``."""

    data: np.ndarray
    valid: np.ndarray
    channels_last: bool  # the input was (H, W, C)
    dtype: np.dtype


def as_frame(image, *, saturation: float | None = None, name: str = "image") -> Frame:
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
    data = arr.astype(np.float32) if arr.dtype != np.float32 else arr.copy()
    if channels_last:
        data = np.moveaxis(data, -1, 0)
    else:
        data = data[None]
    data = np.ascontiguousarray(data)
    with np.errstate(invalid="ignore", over="ignore"):
        # float64 values beyond float32 range became inf: missing, like inf itself
        valid = np.isfinite(data)
        if saturation is not None:
            valid &= ~(data >= saturation)
    if not valid.any():
        raise ValueError(f"{name} has no valid pixel (all NaN, inf or saturated)")
    data[~valid] = 0.0
    return Frame(data, valid, channels_last, arr.dtype)


def fast_len(n: int) -> int:
    return int(sfft.next_fast_len(int(n), real=True))


def psf_half_extent(model) -> tuple[int, int]:
    """Half-sizes ``(hy, hx)`` in pixels of a box around displacement 0 holding the PSF."""
    from mtf.grid import psf_shape

    try:
        ky, kx = psf_shape(model, margin=2)
    except (AttributeError, TypeError):
        return 0, 0
    return ky // 2, kx // 2


def working_shape(shape: tuple[int, int], pad: tuple[int, int]) -> tuple[int, int]:
    """Fast FFT shape ``>= shape + 2 * pad`` (per axis); the width is even.

    An even width makes an rfft2 half grid ``(Hp, Wp//2+1)`` unambiguous
    (``Wp = 2 n - 2``), so a precomputed OTF (:func:`otf_for`) maps back to its domain.
    """
    wp = fast_len(shape[1] + 2 * pad[1])
    while wp % 2:
        wp = fast_len(wp + 1)
    return fast_len(shape[0] + 2 * pad[0]), wp


class Transfer(NamedTuple):
    """Transfer function on an rfft2 grid: ``mean`` (complex) and ``power`` (real).

    ``power`` is ``|mean|^2`` for a known motion, ``E|H|^2`` for a vibration of
    unknown phase (then ``mean = E[H]``). Both ``(Hp, Wp//2+1)``; ``shape = (Hp, Wp)``.
    """

    mean: np.ndarray
    power: np.ndarray
    shape: tuple[int, int]


def _power(arr: np.ndarray) -> np.ndarray:
    return (arr.real * arr.real + arr.imag * arr.imag).astype(np.float32, copy=False)


def _check_otf_values(arr: np.ndarray, name: str, power: np.ndarray | None = None) -> None:
    if power is None:
        power = _power(arr)
    top = float(power.max())
    if not (math.isfinite(top) and np.isfinite(power.sum(dtype=np.float64))) or np.isnan(
        arr.real.sum()
    ):
        raise ValueError(f"{name}: the model's OTF has non-finite values")
    if top > (1.0 + 1e-3) ** 2:
        raise ValueError(
            f"{name}: |OTF| must be <= 1 (a normalised blur), got max {math.sqrt(top):.4g}"
        )


def model_transfer(
    model, work: tuple[int, int], *, unknown_phase: bool = False, tol: float = 1e-6
) -> Transfer:
    """OTF of ``model`` on the rfft2 grid of the working shape ``work``, as complex64/float32.

    ``unknown_phase=True`` uses ``model.expected_otf`` and ``model.otf_second_moment``
    (vibrations of unknown phase: the Wiener filter for the phase-averaged blur).
    """
    hp, wp = work
    if unknown_phase:
        if not (hasattr(model, "expected_otf") and hasattr(model, "otf_second_moment")):
            raise ValueError(
                f"unknown_phase=True needs a model with expected_otf and otf_second_moment, "
                f"got {type(model).__name__}"
            )
        fy = sfft.fftfreq(hp)[:, None]
        fx = sfft.rfftfreq(wp)[None, :]
        fxb, fyb = np.broadcast_arrays(fx, fy)
        mean = np.asarray(model.expected_otf(fxb, fyb), dtype=complex)
        power = np.asarray(model.otf_second_moment(fxb, fyb, tol=tol), dtype=float)
        _check_otf_values(mean, "model")
        if not np.all(np.isfinite(power)):
            raise ValueError("model: E|H|^2 has non-finite values")
        power = np.maximum(power, np.abs(mean) ** 2)
    else:
        mean = np.asarray(model.otf_grid((hp, wp), tol=tol))
        if mean.shape != (hp, wp // 2 + 1):
            raise ValueError(
                f"model.otf_grid({(hp, wp)}) returned shape {mean.shape}, "
                f"expected {(hp, wp // 2 + 1)}"
            )
        _check_otf_values(mean, "model")
        power = np.abs(mean) ** 2
    return Transfer(mean.astype(np.complex64), power.astype(np.float32), (hp, wp))


def array_transfer(otf, frame_shape: tuple[int, int]) -> Transfer:
    """An explicit OTF array (or a pair ``(E[H], E|H|^2)``) as a :class:`Transfer`.

    Accepted layouts: the full ``fft2`` grid ``(Hp, Wp)`` or the ``rfft2`` half
    grid ``(Hp, Wp//2+1)`` of a working domain with ``Hp >= H``, ``Wp >= W``.
    For the half grid ``Wp`` is ambiguous (``2n-2`` or ``2n-1``): ``W`` itself
    when it fits, else ``2n-2``. The extension ``(Hp - H, Wp - W)`` is the room
    for the boundary treatment (none: periodic).
    """
    if isinstance(otf, tuple):
        if len(otf) != 2:
            raise ValueError("an OTF pair must be (E[H], E|H|^2)")
        mean = np.asarray(otf[0])
        power = np.asarray(otf[1])
    else:
        mean = np.asarray(otf)
        power = None
    if mean.ndim != 2 or mean.size == 0:
        raise ValueError(f"an explicit OTF must be a 2-D array, got shape {mean.shape}")
    if not np.issubdtype(mean.dtype, np.number):
        raise ValueError(f"an explicit OTF must be numeric, got dtype {mean.dtype}")
    h, w = frame_shape
    hp, n = mean.shape
    if hp < h:
        raise ValueError(f"OTF has {hp} rows, fewer than the frame's {h}")
    if n >= w:  # full fft2 grid
        wp = n
        mean = mean[:, : wp // 2 + 1]
        if power is not None:
            power = np.asarray(power)[:, : wp // 2 + 1]
    else:
        cands = (2 * n - 2, 2 * n - 1)
        if w in cands:
            wp = w
        elif cands[0] >= w:
            wp = cands[0]
        else:
            raise ValueError(
                f"OTF of shape {mean.shape} is too narrow for a frame of width {w} "
                f"(rfft2 half grid of width {n} means {cands[0]} or {cands[1]} columns)"
            )
    mean = mean.astype(np.complex64, copy=False)
    mpow = _power(mean)
    _check_otf_values(mean, "otf", mpow)
    if power is None:
        power = mpow
    else:
        if power.shape != mean.shape:
            raise ValueError(f"E|H|^2 shape {power.shape} differs from E[H] shape {mean.shape}")
        if not np.all(np.isfinite(power)):
            raise ValueError("otf: E|H|^2 has non-finite values")
        power = np.maximum(power.real.astype(np.float32), mpow)
    return Transfer(mean, power.astype(np.float32, copy=False), (hp, wp))


def get_transfer(
    model,
    frame_shape: tuple[int, int],
    *,
    boundary: str,
    unknown_phase: bool = False,
    pad: int | tuple[int, int] | None = None,
) -> Transfer:
    """The transfer function on the working domain used by the solvers."""
    if isinstance(model, np.ndarray | tuple | list):
        return array_transfer(model if not isinstance(model, list) else tuple(model), frame_shape)
    if not hasattr(model, "otf_grid"):
        raise ValueError(
            f"model must be an mtf.Motion (or any object with otf_grid) or an OTF array, "
            f"got {type(model).__name__}"
        )
    work = work_shape_for(model, frame_shape, boundary=boundary, pad=pad)
    return model_transfer(model, work, unknown_phase=unknown_phase)


def pad_for(model, boundary: str, pad) -> tuple[int, int]:
    if pad is not None:
        if np.isscalar(pad):
            pad = (pad, pad)
        try:
            py, px = (int(p) for p in pad)
        except (TypeError, ValueError):
            raise ValueError(f"pad must be an int or (rows, cols), got {pad!r}") from None
        if py < 0 or px < 0:
            raise ValueError(f"pad must be >= 0, got {pad!r}")
        return py, px
    if boundary == "periodic":
        return 0, 0
    hy, hx = psf_half_extent(model)
    # room for the blur on both sides plus a little for the smooth transition
    return hy + 4, hx + 4


def work_shape_for(model, frame_shape, *, boundary: str, pad=None) -> tuple[int, int]:
    py, px = pad_for(model, boundary, pad)
    if boundary == "periodic" and pad is None:
        return tuple(frame_shape)
    return working_shape(frame_shape, (py, px))


def otf_for(
    model, image_shape, *, boundary: str = "reflect", unknown_phase: bool = False, pad=None
) -> np.ndarray:
    """The OTF (complex64, rfft2 half grid) that :func:`restore.deconvolve` uses for a frame.

    Precompute it once to restore many frames of the same shape and motion:
    pass the result as ``model``. ``image_shape`` is ``(H, W)`` or ``(H, W, C)``.
    With ``unknown_phase=True`` the result is the pair ``(E[H], E|H|^2)``.
    """
    shape = tuple(int(s) for s in image_shape[:2])
    t = get_transfer(model, shape, boundary=boundary, unknown_phase=unknown_phase, pad=pad)
    if unknown_phase:
        return t.mean, t.power
    return t.mean


def finish(out: np.ndarray, frame: Frame) -> np.ndarray:
    """``(C, H, W)`` float -> the caller's layout, float32, finite."""
    out = np.asarray(out, dtype=np.float32)
    if not np.all(np.isfinite(out)):  # never hand back NaN/inf
        out = np.nan_to_num(out, nan=0.0, posinf=0.0, neginf=0.0)
    if frame.channels_last:
        return np.ascontiguousarray(np.moveaxis(out, 0, -1))
    return out[0]


def check_choice(name: str, value, choices) -> str:
    if value not in choices:
        raise ValueError(f"{name} must be one of {', '.join(map(repr, choices))}, got {value!r}")
    return value


def check_positive(name: str, value, *, allow_none: bool = True, strict: bool = True):
    if value is None and allow_none:
        return None
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a positive number, got {value!r}") from None
    if not math.isfinite(x) or (x <= 0 if strict else x < 0):
        raise ValueError(
            f"{name} must be a {'positive' if strict else 'non-negative'} "
            f"finite number, got {value!r}"
        )
    return x
