"""The blur on a working domain, as the solvers use it: one frozen :class:`Transfer`.

A :class:`Transfer` holds the transfer function on the ``rfft2`` grid of a working domain
(see :mod:`dynmtf.restore.domain`), checked once when it is made: finite, ``|H| <= 1``, the
DFT of a real kernel (:func:`hermitian`), and for Richardson–Lucy a non-negative kernel.
Its arrays are read-only, so what is derived from them (the row of a blur along the rows,
the kernel's range, RL's ``|k|^2``) is computed once and cached on the object.
:func:`otf_for` makes one to restore many frames of a shape; the solvers make one from a
model (:func:`model_transfer`) or from an explicit OTF array (:func:`array_transfer`,
checked each time it is given).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy import fft as sfft

from ..mtf.protocol import BlurModel, check_model
from .boundary import blur_covariance, blur_skews
from .domain import work_shape_for
from .fft import irfft2, rfft2, row_otf
from .reduce import _otf_stats

__all__ = ["KERNELS", "Transfer", "array_transfer", "model_transfer", "otf_for"]

#: The two kernels a model gives: its exact band-limited OTF (Wiener) or the DFT of its
#: non-negative pixel kernel (Richardson–Lucy).
KERNELS = ("band-limited", "pixel")

_KERNEL_OF = {"wiener": "band-limited", "rl": "pixel"}


def _check_choice(name: str, value, choices) -> str:
    if value not in choices:
        raise ValueError(f"{name} must be one of {', '.join(map(repr, choices))}, got {value!r}")
    return value


@dataclass(frozen=True, eq=False)
class Transfer:
    """The blur on the ``rfft2`` grid of a working domain (checked, read-only).

    Attributes
    ----------
    mean : ndarray of complex64, ``(Hp, Wp // 2 + 1)``
        The OTF ``H``; for vibrations of unknown phase its expectation ``E[H]``.
    power : ndarray of float32 or None
        ``E|H|^2`` for vibrations of unknown phase; None for a known motion, where it is
        ``|mean|^2`` (:attr:`power_grid` computes it; it is never stored).
    shape : (int, int)
        The working domain ``(Hp, Wp)``.
    frame_shape : (int, int) or None
        The frame it was made for (None: an explicit array, valid for any frame that fits).
    kernel : {"band-limited", "pixel", "explicit"}
        Which kernel of the model (see :data:`KERNELS`; ``"pixel"`` is non-negative), or
        ``"explicit"`` for an array given by the caller.

    Examples
    --------
    >>> from dynmtf import mtf
    >>> t = otf_for(mtf.Motion(1.0, mtf.Linear(6.0)), (32, 40), method="rl")
    >>> t.shape, t.mean.dtype, t.mean.flags.writeable, t.unknown_phase
    ((40, 54), dtype('complex64'), False, False)
    """

    mean: np.ndarray
    power: np.ndarray | None
    shape: tuple[int, int]
    frame_shape: tuple[int, int] | None = None
    kernel: str = "band-limited"
    _cache: dict = field(default_factory=dict, init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        for name in ("mean", "power"):
            a = getattr(self, name)
            if a is not None:  # a read-only view of a read-only base: cannot be made writeable
                a.flags.writeable = False
                object.__setattr__(self, name, a.view())

    @property
    def unknown_phase(self) -> bool:
        """Whether this is the phase-averaged pair ``(E[H], E|H|^2)``."""
        return self.power is not None

    @property
    def power_grid(self) -> np.ndarray:
        """``P`` on the whole grid (float32): :attr:`power` or ``|mean|^2``."""
        if self.power is not None:
            return self.power
        h = self.mean
        return h.real * h.real + h.imag * h.imag

    def derived(self, name: Any, fn: Callable[[np.ndarray], Any]) -> Any:
        """``fn(self.mean)``, computed once (the arrays are read-only, so it cannot go stale)."""
        if name not in self._cache:
            self._cache[name] = fn(self.mean)
        return self._cache[name]

    @property
    def blur_length(self) -> float | None:
        """The blur's equivalent length, pixels: ``sqrt(12 lambda_max(S))`` of its covariance
        ``S`` (:func:`dynmtf.restore.boundary.blur_covariance`), the length of a linear drift
        with the same largest variance; None when the OTF gives no moments."""

        def length(h):
            cov = blur_covariance(h, self.shape)
            if cov is None:
                return None
            sxx, syy, sxy = cov
            lam = 0.5 * (sxx + syy) + math.sqrt(0.25 * (sxx - syy) ** 2 + sxy * sxy)
            return math.sqrt(12.0 * max(lam, 0.0))

        return self.derived("blur_length", length)

    @property
    def skews(self) -> tuple[float, float]:
        """The skews of the mirror matched to this blur
        (:func:`dynmtf.restore.boundary.blur_skews`)."""
        return self.derived("skews", lambda h: blur_skews(h, self.shape))

    @property
    def row(self) -> np.ndarray | None:
        """The one row of a blur along the rows only (:func:`dynmtf.restore.fft.row_otf`)."""
        return self.derived("row", row_otf)

    def check_nonnegative(self, name: str = "otf") -> None:
        """Raise unless the kernel is non-negative (to float32 rounding): the condition of
        Richardson–Lucy's multiplicative update. One inverse transform, done once."""
        if self.kernel == "pixel":
            return  # non-negative by construction (dynmtf.mtf.kernel)

        def extremes(h):
            k = irfft2(np.array(h, dtype=np.complex64), self.shape)
            return float(k.min()), float(k.max()), float(np.minimum(k, 0).sum())

        lo, hi, mass = self.derived("kernel_range", extremes)
        if lo < -1e-4 * max(hi, 1e-30):
            raise ValueError(
                f"{name}: the kernel of this OTF has negative weights (min {lo:.3g} against a "
                f"peak of {hi:.3g}, negative mass {mass:.3g}); Richardson-Lucy needs a "
                "non-negative blur. Pass the model itself, or otf_for(model, shape, "
                "method='rl') (the non-negative pixel kernel)"
            )

    def fits(self, frame_shape: tuple[int, int]) -> None:
        """Raise unless a frame of ``frame_shape`` fits in the working domain."""
        h, w = frame_shape
        if self.shape[0] < h or self.shape[1] < w:
            raise ValueError(
                f"OTF made for a {self.shape[0]} x {self.shape[1]} domain, too small for a "
                f"{h} x {w} frame"
            )


def _check_otf_values(arr: np.ndarray, name: str) -> None:
    top, finite = _otf_stats(arr)
    if not finite:
        raise ValueError(f"{name}: the model's OTF has non-finite values")
    if top > (1.0 + 1e-3) ** 2:
        raise ValueError(
            f"{name}: |OTF| must be <= 1 (a normalised blur), got max {math.sqrt(top):.4g}"
        )


def model_transfer(
    model: BlurModel,
    work: tuple[int, int],
    *,
    unknown_phase: bool = False,
    tol: float = 1e-6,
    kernel: str = "band-limited",
    frame_shape: tuple[int, int] | None = None,
) -> Transfer:
    """The transfer function of ``model`` on the rfft2 grid of the working shape ``work``.

    ``kernel="band-limited"`` (Wiener): the model's exact OTF, ``model.otf_grid``;
    ``unknown_phase=True`` then uses ``model.expected_otf`` and
    ``model.otf_second_moment`` (vibrations of unknown phase: the Wiener filter for the
    phase-averaged blur). ``kernel="pixel"`` (Richardson–Lucy): the DFT of the model's
    non-negative pixel kernel (:func:`dynmtf.mtf.kernel.pixel_kernel`, phase-averaged with
    ``unknown_phase``), so that ``H x >= 0`` for every ``x >= 0``.

    Parameters
    ----------
    model : BlurModel
    work : (int, int)
        The working domain.
    unknown_phase : bool
    tol : float
        Accuracy of the OTF samples.
    kernel : {"band-limited", "pixel"}
    frame_shape : (int, int), optional
        Recorded on the result.

    Returns
    -------
    Transfer

    Examples
    --------
    >>> from dynmtf import mtf
    >>> t = model_transfer(mtf.Motion(1.0, mtf.Linear(4.0)), (16, 16))
    >>> t.mean.shape, round(float(abs(t.mean[0, 0])), 6)
    ((16, 9), 1.0)
    """
    model = check_model(model)
    hp, wp = work
    _check_choice("kernel", kernel, KERNELS)
    if kernel == "pixel":
        return _pixel_transfer(model, work, unknown_phase, frame_shape)
    if unknown_phase:
        if not model.phase_averageable:
            raise ValueError(
                f"unknown_phase=True needs vibrations with a phase (a Motion, or a System of "
                f"one), got {type(model.motion).__name__}"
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
        mean = hermitian(mean.astype(np.complex64), wp)
        power = hermitian(power.astype(np.float32), wp)
        return Transfer(mean, power, (hp, wp), frame_shape, kernel)
    mean = np.asarray(model.otf_grid((hp, wp), tol=tol))
    if mean.shape != (hp, wp // 2 + 1):
        raise ValueError(
            f"model.otf_grid({(hp, wp)}) returned shape {mean.shape}, expected {(hp, wp // 2 + 1)}"
        )
    mean = hermitian(mean.astype(np.complex64), wp)
    _check_otf_values(mean, "model")
    return Transfer(mean, None, (hp, wp), frame_shape, kernel)


def hermitian(h: np.ndarray, wp: int) -> np.ndarray:
    """``h`` (an rfft2 half grid of width ``wp``) made the DFT of a real kernel, in place.

    Samples of an OTF at the DFT frequencies are not quite that: in the column ``fx = 0``
    and, for an even ``wp``, the Nyquist column ``fx = 1/2`` (which stands for both
    ``+1/2`` and ``-1/2``), a real kernel's DFT satisfies ``H[-q] = conj(H[q])``, but a
    sub-pixel displacement's phase does not. Used as they are, the blur and its adjoint
    (``conj(H)``) would not be the transposes of one real operator, and the masked solver
    would converge to a different solution (2 % of the range on a 20 x 22 frame, tested).
    Each of those columns is replaced by its Hermitian part, ``(H[q] + conj(H[-q])) / 2``:
    exactly what ``irfft2`` keeps of it.
    """
    cols = [0] + ([wp // 2] if wp % 2 == 0 and h.shape[1] > 1 else [])
    for c in cols:
        col = h[:, c]
        flip = np.conj(np.roll(col[::-1], 1))  # conj(H[-q])
        h[:, c] = 0.5 * (col + flip)
    return h


def _pixel_transfer(model, work, unknown_phase, frame_shape) -> Transfer:
    """The DFT, on the rfft2 grid of ``work``, of the model's pixel kernel wrapped round the
    periodic working domain (:func:`dynmtf.mtf.kernel.wrapped`): non-negative in space by
    construction. A kernel along the rows only gives bit-identical rows (the row fast path
    of :func:`dynmtf.restore.fft.row_otf`)."""
    from ..mtf.kernel import pixel_kernel, wrapped

    k = pixel_kernel(model, unknown_phase=unknown_phase)
    hp, wp = work
    if k.weights.shape[0] == 1 and k.origin[0] == 0:
        row = sfft.rfft(wrapped(k, (1, wp))[0]).astype(np.complex64)
        mean = np.empty((hp, wp // 2 + 1), np.complex64)
        mean[:] = row
    else:
        mean = rfft2(wrapped(k, work).astype(np.float32)).astype(np.complex64, copy=False)
    return Transfer(mean, None, (hp, wp), frame_shape, "pixel")


def _is_full_grid(h: np.ndarray) -> bool:
    """Whether ``h`` is a full fft2 grid of a real kernel (``H[-q, -r] = conj H[q, r]``);
    an rfft2 half grid is not, except by accident."""
    flip = np.roll(np.roll(h[::-1, ::-1], 1, axis=0), 1, axis=1)
    return bool(np.max(np.abs(h - np.conj(flip))) <= 1e-5 * max(float(np.max(np.abs(h))), 1e-30))


def array_transfer(otf, frame_shape: tuple[int, int]) -> Transfer:
    """An explicit OTF array (or a pair ``(E[H], E|H|^2)``) as a checked :class:`Transfer`.

    Accepted layouts: the full ``fft2`` grid ``(Hp, Wp)`` or the ``rfft2`` half grid
    ``(Hp, Wp//2+1)`` of a working domain with ``Hp >= H``, ``Wp >= W``. An array of
    ``n >= W`` columns is read as a full grid when it has a full grid's Hermitian symmetry.
    For the half grid ``Wp`` is ambiguous (``2n-2`` or ``2n-1``): ``W`` itself when it
    fits, else ``2n-2``. The extension ``(Hp - H, Wp - W)`` is the room for the boundary
    treatment (none: periodic). The array is copied (never the caller's) and made the DFT
    of a real kernel (:func:`hermitian`). A :class:`Transfer` from :func:`otf_for` carries
    its domain and needs none of this.

    Parameters
    ----------
    otf : ndarray or (ndarray, ndarray)
        The OTF on a full or half grid, or the pair ``(E[H], E|H|^2)``.
    frame_shape : (int, int)

    Returns
    -------
    Transfer

    Examples
    --------
    >>> import numpy as np
    >>> t = array_transfer(np.ones((8, 5)), (8, 8))
    >>> t.shape, t.frame_shape
    ((8, 8), (8, 8))
    """
    if isinstance(otf, tuple | list):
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
    if n >= w and _is_full_grid(mean):  # full fft2 grid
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
    mean = hermitian(np.array(mean, dtype=np.complex64), wp)
    _check_otf_values(mean, "otf")
    if power is None:
        return Transfer(mean, None, (hp, wp), tuple(frame_shape), "explicit")
    if power.shape != mean.shape:
        raise ValueError(f"E|H|^2 shape {power.shape} differs from E[H] shape {mean.shape}")
    if not np.all(np.isfinite(power)):
        raise ValueError("otf: E|H|^2 has non-finite values")
    mpow = mean.real * mean.real + mean.imag * mean.imag
    power = np.maximum(hermitian(power.real.astype(np.float32), wp), mpow)
    return Transfer(mean, power, (hp, wp), tuple(frame_shape), "explicit")


def get_transfer(
    model,
    frame_shape: tuple[int, int],
    *,
    boundary: str,
    unknown_phase: bool = False,
    pad: int | tuple[int, int] | None = None,
    kernel: str = "band-limited",
) -> Transfer:
    """The transfer function on the working domain used by the solvers: a
    :class:`Transfer` as given (checked when made), an explicit array (checked now), or
    a model's (see :func:`model_transfer` for ``kernel``)."""
    if isinstance(model, Transfer):
        model.fits(frame_shape)
        return model
    if isinstance(model, np.ndarray | tuple | list):
        return array_transfer(model, frame_shape)
    model = check_model(model, "model")
    work = work_shape_for(model, frame_shape, boundary=boundary, pad=pad)
    return model_transfer(
        model, work, unknown_phase=unknown_phase, kernel=kernel, frame_shape=tuple(frame_shape)
    )


def otf_for(
    model: BlurModel,
    image_shape,
    *,
    method: str = "wiener",
    boundary: str = "reflect",
    unknown_phase: bool = False,
    pad=None,
) -> Transfer:
    """The :class:`Transfer` that :func:`dynmtf.restore.deconvolve` uses for a frame.

    Precompute it once to restore many frames of the same shape and motion: pass the result
    as ``model`` (it is not checked again). ``image_shape`` is ``(H, W)`` or ``(H, W, C)``.

    Parameters
    ----------
    model : BlurModel
        :class:`dynmtf.mtf.Motion`, :class:`dynmtf.mtf.Trajectory` or
        :class:`dynmtf.mtf.System`.
    image_shape : tuple of int
    method : {"wiener", "rl"}
        ``"wiener"``: the model's exact (band-limited) OTF, with ``unknown_phase=True`` the
        pair ``(E[H], E|H|^2)``; ``"rl"``: the DFT of the non-negative pixel kernel
        (:func:`dynmtf.mtf.kernel.pixel_kernel`), phase-averaged with ``unknown_phase``.
    boundary, pad : as for the method; they fix the working domain.
    unknown_phase : bool

    Returns
    -------
    Transfer
        ``.mean`` is the complex64 rfft2 half grid, ``.power`` the second moment or None.

    Examples
    --------
    >>> import numpy as np
    >>> from dynmtf import mtf, restore
    >>> model = mtf.Motion(1.0, mtf.Linear(5.0))
    >>> t = restore.otf_for(model, (40, 40), boundary="periodic")
    >>> frames = [np.random.default_rng(i).random((40, 40)) for i in range(3)]
    >>> [restore.wiener(f, t, boundary="periodic").shape for f in frames]
    [(40, 40), (40, 40), (40, 40)]
    """
    _check_choice("method", method, tuple(_KERNEL_OF))
    shape = tuple(int(s) for s in image_shape[:2])
    return get_transfer(
        model,
        shape,
        boundary=boundary,
        unknown_phase=unknown_phase,
        pad=pad,
        kernel=_KERNEL_OF[method],
    )
