"""The working domain of a restoration: the frame plus the room its boundary treatment needs.

The blur is ``g = f * psf`` so ``G = F . H`` with ``H`` on the ``scipy.fft.rfft2`` grid of
the working domain: the frame extended by at least the PSF's span and rounded up to fast
FFT lengths. Its size is checked against the frame (a blur longer than the frame cannot be
restored from it) and against the memory before anything is allocated.
"""

from __future__ import annotations

import math
import os

from scipy import fft as sfft

from ..mtf.protocol import BlurModel, check_model
from .fft import fast_len
from .options import check_pad

__all__ = [
    "BYTES_PER_WORK_PIXEL",
    "check_blur_fits",
    "check_memory",
    "pad_for",
    "psf_span",
    "work_shape_for",
    "working_shape",
]


_MARGIN = 4  # pixels added on each side to the PSF's half span (see pad_for)


def psf_span(model: BlurModel) -> tuple[float, float]:
    """Rows and columns ``(sy, sx)`` in pixels spanned by the PSF together with displacement 0:
    the model's :meth:`~dynmtf.mtf.protocol.BlurModel.support` joined with 0.

    Parameters
    ----------
    model : BlurModel

    Returns
    -------
    (float, float)

    Examples
    --------
    >>> from dynmtf import mtf
    >>> psf_span(mtf.Motion(1.0, mtf.Linear(-6.0)))
    (0.0, 6.0)
    """
    x0, x1, y0, y1 = check_model(model).support()
    return max(y1, 0.0) - min(y0, 0.0), max(x1, 0.0) - min(x0, 0.0)


def working_shape(shape: tuple[int, int], pad: tuple[int, int]) -> tuple[int, int]:
    """Smallest fast FFT shape ``>= shape + 2 * pad`` (per axis); the width is even.

    The rows are a complex transform of the rfft2 (fast lengths with factors up to 11),
    the columns the real one (5-smooth). An even width makes an rfft2 half grid
    ``(Hp, Wp//2+1)`` unambiguous (``Wp = 2 n - 2``), so a precomputed OTF
    (:func:`dynmtf.restore.otf_for`) maps back to its domain.

    Parameters
    ----------
    shape : (int, int)
    pad : (int, int)
        Pixels on each side.

    Returns
    -------
    (int, int)

    Examples
    --------
    >>> working_shape((100, 100), (7, 7))
    (120, 120)
    """
    wp = fast_len(shape[1] + 2 * pad[1])
    while wp % 2:
        wp = fast_len(wp + 1)
    return int(sfft.next_fast_len(int(shape[0] + 2 * pad[0]), real=False)), wp


def pad_for(model, boundary: str, pad) -> tuple[int, int]:
    """The extension ``(py, px)`` on each side of the frame: ``pad`` when given (checked),
    none for the periodic boundary, else half the PSF's span plus a margin of 4.

    Parameters
    ----------
    model : BlurModel
    boundary : {"masked", "reflect", "periodic"}
    pad : int or (int, int) or None

    Returns
    -------
    (int, int)

    Examples
    --------
    >>> from dynmtf import mtf
    >>> pad_for(mtf.Motion(1.0, mtf.Linear(10.0)), "masked", None)
    (4, 9)
    """
    if pad is not None:
        return check_pad("otf", pad)
    if boundary == "periodic":
        return 0, 0
    # The working domain is periodic: an extension of E >= the PSF's span (with 0) per axis
    # keeps every valid pixel's blur window off the far side of the frame and the blur
    # spilling over the two opposite edges apart. Split over both sides, plus _MARGIN for
    # the tails of the sampled (band-limited) kernel and the smooth transition. An axis
    # without blur still gets the margin: with none the prior couples the frame's opposite
    # edges across the seam (measured: -0.15 dB masked, -0.07 dB reflect at 2048^2).
    return tuple(math.ceil(sp / 2) + _MARGIN for sp in psf_span(model))


def work_shape_for(model, frame_shape, *, boundary: str, pad=None) -> tuple[int, int]:
    """The working shape for a frame: the frame plus the pad, at fast FFT lengths. The blur
    is checked against the frame and the domain against the memory first.

    Parameters
    ----------
    model : BlurModel
    frame_shape : (int, int)
    boundary : {"masked", "reflect", "periodic"}
    pad : int or (int, int), optional

    Returns
    -------
    (int, int)

    Examples
    --------
    >>> from dynmtf import mtf
    >>> work_shape_for(mtf.Motion(1.0, mtf.Linear(10.0)), (64, 64), boundary="periodic")
    (64, 64)
    """
    check_blur_fits(model, frame_shape)
    py, px = pad_for(model, boundary, pad)
    if boundary == "periodic" and pad is None:
        work = tuple(frame_shape)
    else:
        work = working_shape(frame_shape, (py, px))
    check_memory(work, frame_shape, pad=pad)
    return work


#: Bytes per working-domain pixel a solver holds at once (float32 frames, complex64 half
#: spectra: about a dozen buffers), per channel in flight.
BYTES_PER_WORK_PIXEL = 56


def available_memory() -> int:
    """Bytes of memory available to a new allocation (``MemAvailable``; 1 TiB if unknown)."""
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return int(os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
    except (ValueError, OSError, AttributeError):
        return 1 << 40


def check_memory(work: tuple[int, int], frame_shape: tuple[int, int], *, pad=None) -> None:
    """Raise before allocating when the working domain cannot fit in the available memory.

    Parameters
    ----------
    work : (int, int)
        The working domain.
    frame_shape : (int, int)
    pad : optional
        Named in the message.

    Returns
    -------
    None

    Examples
    --------
    >>> check_memory((1 << 20, 1 << 20), (10, 10))
    Traceback (most recent call last):
    ...
    ValueError: the working domain of 1048576 x 1048576 pixels ... GiB available: ...
    """
    need = BYTES_PER_WORK_PIXEL * work[0] * work[1]
    avail = available_memory()
    if need > avail:
        why = f" (pad={pad!r})" if pad is not None else " (the frame plus the blur's span)"
        raise ValueError(
            f"the working domain of {work[0]} x {work[1]} pixels{why} for a "
            f"{frame_shape[0]} x {frame_shape[1]} frame needs about {need / 2**30:.1f} GiB, "
            f"more than the {avail / 2**30:.1f} GiB available: restore in tiles or give a "
            "smaller pad"
        )


def check_blur_fits(model, frame_shape: tuple[int, int]) -> None:
    """Raise when the blur spans more pixels than the frame along an axis: nothing in the
    frame then constrains the deconvolution along it (the result would be meaningless).

    Parameters
    ----------
    model : BlurModel
    frame_shape : (int, int)

    Returns
    -------
    None

    Raises
    ------
    ValueError
        The blur's span exceeds the frame along an axis (the message names both).

    Examples
    --------
    >>> from dynmtf import mtf
    >>> check_blur_fits(mtf.Motion(1.0, mtf.Linear(80.0)), (64, 64))
    Traceback (most recent call last):
    ...
    ValueError: the blur spans 80 px along the columns (x), more than the frame's 64 px ...
    """
    sy, sx = psf_span(model)
    h, w = frame_shape
    for span, size, axis in ((sx, w, "columns (x)"), (sy, h, "rows (y)")):
        if span > size:
            raise ValueError(
                f"the blur spans {span:.4g} px along the {axis}, more than the frame's "
                f"{size} px ({h} x {w} frame): it cannot be restored from this frame; check "
                "the motion's units (pixels, pixels/s, seconds)"
            )
