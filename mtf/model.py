"""The motion model: linear drift, sinusoidal vibrations and Gaussian jitter.

Units and conventions (used throughout :mod:`dynmtf.mtf`)
-------------------------------------------------
* positions in pixels, time in seconds, temporal frequency in Hz, angles in
  radians; spatial frequency in cycles/pixel (see :func:`lpmm_to_cpp`).
* direction ``u(angle) = (cos angle, sin angle)`` in image coordinates
  (x = column, y = row).
* the image-plane trajectory is
  ``r(t) = v t u(angle_lin) + sum_k D_k cos(2 pi nu_k t + phi_k) u(angle_k)``
  for ``0 <= t <= te``;
* the optical transfer function of the motion is
  ``H(fx, fy) = (1/te) * integral_0^te exp(-2 pi i (fx x(t) + fy y(t))) dt``,
  so ``H(0) = 1``, ``|H| <= 1`` and ``H(-f) = conj(H(f))``. ``mtf = |H|`` and
  ``ptf = arg H``.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from .otfinfo import OTFInfo
from .protocol import JITTER_SIGMAS, grown

__all__ = [
    "Jitter",
    "Linear",
    "Motion",
    "OTFInfo",
    "Simplified",
    "Vibration",
    "cpp_to_lpmm",
    "lpmm_to_cpp",
]


def _finite(owner: str, name: str, value: object) -> float:
    try:
        x = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise ValueError(f"{owner}.{name} must be a real number, got {value!r}") from None
    if not math.isfinite(x):
        raise ValueError(f"{owner}.{name} must be finite, got {value!r}")
    return x


def lpmm_to_cpp(f_lpmm: np.ndarray | float, pixel_pitch_um: float) -> np.ndarray | float:
    """Convert line pairs per millimetre to cycles per pixel for a pitch in micrometres.

    Parameters
    ----------
    f_lpmm : float or array_like
        Spatial frequency in line pairs (cycles) per millimetre.
    pixel_pitch_um : float
        Pixel pitch in micrometres (> 0).

    Returns
    -------
    float or ndarray
        The frequency in cycles per pixel.

    Examples
    --------
    >>> float(lpmm_to_cpp(50.0, 10.0))
    0.5
    """
    if not (pixel_pitch_um > 0 and math.isfinite(pixel_pitch_um)):
        raise ValueError(f"pixel_pitch_um must be a positive finite number, got {pixel_pitch_um!r}")
    return np.asarray(f_lpmm) * (pixel_pitch_um * 1e-3)


def cpp_to_lpmm(f_cpp: np.ndarray | float, pixel_pitch_um: float) -> np.ndarray | float:
    """Convert cycles per pixel to line pairs per millimetre for a pitch in micrometres.

    Parameters
    ----------
    f_cpp : float or array_like
        Spatial frequency in cycles per pixel.
    pixel_pitch_um : float
        Pixel pitch in micrometres (> 0).

    Returns
    -------
    float or ndarray
        The frequency in line pairs per millimetre.

    Examples
    --------
    >>> float(cpp_to_lpmm(0.5, 10.0))  # Nyquist of a 10 um pixel
    50.0
    """
    if not (pixel_pitch_um > 0 and math.isfinite(pixel_pitch_um)):
        raise ValueError(f"pixel_pitch_um must be a positive finite number, got {pixel_pitch_um!r}")
    return np.asarray(f_cpp) / (pixel_pitch_um * 1e-3)


@dataclass(frozen=True)
class Linear:
    """Uniform drift of the image: ``r(t) = velocity * t * u(angle)``.

    Parameters
    ----------
    velocity : float
        Image velocity in pixels/second (any sign).
    angle : float
        Direction of the drift in radians (0 = along +x, the column axis).

    Examples
    --------
    >>> import math
    >>> m = Motion(1.0, Linear(12.0, math.radians(30)))
    >>> [round(v, 3) for v in m.extent()]
    [0.0, 10.392, 0.0, 6.0]
    """

    velocity: float
    angle: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "velocity", _finite("Linear", "velocity", self.velocity))
        object.__setattr__(self, "angle", _finite("Linear", "angle", self.angle))


@dataclass(frozen=True)
class Vibration:
    """Sinusoidal vibration ``amplitude * cos(2 pi frequency t + phase) * u(angle)``.

    Parameters
    ----------
    amplitude : float
        Amplitude D in pixels (>= 0).
    frequency : float
        Frequency nu in Hz (>= 0; 0 is a static offset ``D cos(phase)``).
    phase : float
        Phase phi at the start of the exposure, radians.
    angle : float
        Direction of the vibration, radians.

    Examples
    --------
    >>> m = Motion(1.0, vibrations=[Vibration(8.0, 1.0)])
    >>> round(float(m.mtf(0.05)), 6)  # a whole period: |J0(2 pi f D)| = |J0(2.513)|
    0.05496
    """

    amplitude: float
    frequency: float
    phase: float = 0.0
    angle: float = 0.0

    def __post_init__(self) -> None:
        for name in ("amplitude", "frequency", "phase", "angle"):
            object.__setattr__(self, name, _finite("Vibration", name, getattr(self, name)))
        if self.amplitude < 0:
            raise ValueError(f"Vibration.amplitude must be >= 0, got {self.amplitude!r}")
        if self.frequency < 0:
            raise ValueError(f"Vibration.frequency must be >= 0, got {self.frequency!r}")


@dataclass(frozen=True)
class Jitter:
    """Gaussian random jitter of standard deviation ``sigma`` pixels.

    ``angle=None`` is isotropic (sigma along each axis); otherwise the jitter is
    along ``u(angle)``. Its (expected) OTF is the closed form
    ``exp(-2 pi^2 sigma^2 f^2)`` with ``f^2 = fx^2 + fy^2`` (isotropic) or
    ``f = f . u(angle)``; it is real and positive.

    Examples
    --------
    >>> round(float(Jitter(0.5).otf(0.25)), 6)  # exp(-2 pi^2 sigma^2 f^2)
    0.734603
    """

    sigma: float
    angle: float | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "sigma", _finite("Jitter", "sigma", self.sigma))
        if self.sigma < 0:
            raise ValueError(f"Jitter.sigma must be >= 0, got {self.sigma!r}")
        if self.angle is not None:
            object.__setattr__(self, "angle", _finite("Jitter", "angle", self.angle))

    def otf(self, fx: np.ndarray | float, fy: np.ndarray | float | None = None) -> np.ndarray:
        fx, fy = _broadcast(fx, fy)
        if self.angle is None:
            f2 = fx * fx + fy * fy
        else:
            f2 = (fx * math.cos(self.angle) + fy * math.sin(self.angle)) ** 2
        return np.exp(-2.0 * math.pi**2 * self.sigma**2 * f2)


class Simplified(NamedTuple):
    """Result of :meth:`Motion.simplify`.

    Examples
    --------
    >>> m = Motion(1.0, Linear(12.0), [Vibration(8.0, 1.0), Vibration(1e-4, 40.0)])
    >>> s = m.simplify(tol=1e-3)
    >>> len(s.motion.vibrations), bool(s.error <= 1e-3)
    (1, True)
    """

    motion: Motion
    error: float  # max |H_simple - H_full| measured on a dense grid, |f| <= fmax
    bound: float  # a-priori bound of that error from the simplifications made
    changes: tuple[str, ...]


def _broadcast(fx, fy) -> tuple[np.ndarray, np.ndarray]:
    fx = np.asarray(fx, dtype=float)
    fy = np.zeros_like(fx) if fy is None else np.asarray(fy, dtype=float)
    fx, fy = np.broadcast_arrays(fx, fy)
    if not (np.all(np.isfinite(fx)) and np.all(np.isfinite(fy))):
        raise ValueError("spatial frequencies fx, fy must be finite")
    return fx, fy


@dataclass(frozen=True)
class Motion:
    """Image motion during one exposure: drift + vibrations (+ Gaussian jitter).

    Parameters
    ----------
    exposure : float
        Exposure time te in seconds (> 0).
    linear : Linear or None
        The drift, if any.
    vibrations : sequence of Vibration
        Any number of sinusoidal vibrations (stored as a tuple).
    jitter : Jitter or None
        Gaussian random jitter; multiplies the OTF by its closed form.

    Examples
    --------
    The paper's scene (v = 12 px/s, D = 8 px, 1 Hz, te = 1 s):

    >>> m = Motion(1.0, Linear(12.0), [Vibration(8.0, 1.0)])
    >>> float(m.mtf(0.0))
    1.0
    """

    exposure: float
    linear: Linear | None = None
    vibrations: Sequence[Vibration] = field(default=())
    jitter: Jitter | None = None

    def __post_init__(self) -> None:
        te = _finite("Motion", "exposure", self.exposure)
        if te <= 0:
            raise ValueError(f"Motion.exposure must be > 0, got {self.exposure!r}")
        object.__setattr__(self, "exposure", te)
        if self.linear is not None and not isinstance(self.linear, Linear):
            raise ValueError(f"Motion.linear must be a Linear or None, got {self.linear!r}")
        if isinstance(self.vibrations, Vibration):
            vibs: tuple[Vibration, ...] = (self.vibrations,)
        else:
            try:
                vibs = tuple(self.vibrations)
            except TypeError:
                raise ValueError(
                    f"Motion.vibrations must be a sequence of Vibration, got {self.vibrations!r}"
                ) from None
        for i, vib in enumerate(vibs):
            if not isinstance(vib, Vibration):
                raise ValueError(f"Motion.vibrations[{i}] must be a Vibration, got {vib!r}")
        object.__setattr__(self, "vibrations", vibs)
        if self.jitter is not None and not isinstance(self.jitter, Jitter):
            raise ValueError(f"Motion.jitter must be a Jitter or None, got {self.jitter!r}")

    # ------------------------------------------------------------ BlurModel members
    @property
    def motion(self) -> Motion:
        """The moving part: the motion itself (see :mod:`dynmtf.mtf.protocol`)."""
        return self

    optics = None
    detector = None
    phase_averageable = True

    def support(self) -> tuple[float, float, float, float]:
        """A box ``(xmin, xmax, ymin, ymax)``, pixels, holding the PSF: the path's
        :meth:`extent` grown by four standard deviations of jitter."""
        r = JITTER_SIGMAS * self.jitter.sigma if self.jitter is not None else 0.0
        return grown(self.extent(), r)

    # ------------------------------------------------------------------ path
    def position(self, t: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        """Deterministic image position (x, y) in pixels at times t (seconds)."""
        t = np.asarray(t, dtype=float)
        x = np.zeros_like(t)
        y = np.zeros_like(t)
        if self.linear is not None:
            s = self.linear.velocity * t
            x = x + s * math.cos(self.linear.angle)
            y = y + s * math.sin(self.linear.angle)
        for vib in self.vibrations:
            s = vib.amplitude * np.cos(2 * math.pi * vib.frequency * t + vib.phase)
            x = x + s * math.cos(vib.angle)
            y = y + s * math.sin(vib.angle)
        return x, y

    def centroid(self) -> tuple[float, float]:
        """The path's mean displacement over the exposure, ``(x, y)`` in pixels: the PSF's
        centroid (closed form; jitter has mean 0).

        The drift contributes ``v te / 2`` along its direction, a vibration
        ``D (sin(w + phi) - sin(phi)) / w`` with ``w = 2 pi nu te`` (``D cos(phi)`` for
        a static offset, ``nu = 0``).

        Returns
        -------
        (float, float)

        Examples
        --------
        >>> m = Motion(1.0, Linear(12.0), [Vibration(8.0, 1.0)])  # a whole period: 0
        >>> [round(c, 12) for c in m.centroid()]
        [6.0, 0.0]
        """
        te = self.exposure
        cx = cy = 0.0
        if self.linear is not None:
            half = 0.5 * self.linear.velocity * te
            cx, cy = half * math.cos(self.linear.angle), half * math.sin(self.linear.angle)
        for v in self.vibrations:
            w = 2.0 * math.pi * v.frequency * te
            if w < 1e-12:
                mean = v.amplitude * math.cos(v.phase)
            else:
                mean = v.amplitude * (math.sin(w + v.phase) - math.sin(v.phase)) / w
            cx, cy = cx + mean * math.cos(v.angle), cy + mean * math.sin(v.angle)
        return cx, cy

    def extent(self) -> tuple[float, float, float, float]:
        """A box ``(xmin, xmax, ymin, ymax)`` in pixels that contains the whole path."""
        te = self.exposure
        x0 = y0 = x1 = y1 = 0.0
        if self.linear is not None:
            ex = self.linear.velocity * te * math.cos(self.linear.angle)
            ey = self.linear.velocity * te * math.sin(self.linear.angle)
            x0, x1 = min(0.0, ex), max(0.0, ex)
            y0, y1 = min(0.0, ey), max(0.0, ey)
        for vib in self.vibrations:
            ax = abs(vib.amplitude * math.cos(vib.angle))
            ay = abs(vib.amplitude * math.sin(vib.angle))
            x0, x1, y0, y1 = x0 - ax, x1 + ax, y0 - ay, y1 + ay
        return x0, x1, y0, y1

    # ------------------------------------------------------------------- OTF
    def otf(
        self,
        fx: np.ndarray | float,
        fy: np.ndarray | float | None = None,
        *,
        tol: float = 1e-12,
        method: str = "auto",
        info: bool = False,
    ) -> np.ndarray | tuple[np.ndarray, OTFInfo]:
        """Complex OTF ``H(fx, fy)`` of the motion (see the module docstring).

        Parameters
        ----------
        fx, fy : array_like
            Spatial frequencies in cycles/pixel, broadcast together; ``fy=None``
            means 0. Any finite values.
        tol : float
            Requested absolute accuracy (default 1e-12, >= 1e-15). Truncation
            and quadrature errors are bounded rigorously by tol; rounding adds
            a few ulps times the number of terms (verified against mpmath to
            1e-12 for 2 pi f D up to 1000, te/T from 1e-3 to 1e4).
        method : {"auto", "series", "quadrature"}
            ``"series"``: the Jacobi–Anger Bessel series (:mod:`dynmtf.mtf.series`);
            ``"quadrature"``: composite Gauss–Legendre (:mod:`dynmtf.mtf.quadrature`);
            ``"auto"``: per frequency the cheaper of the two by their cost
            models, after closed forms (pure drift, f = 0, static offsets).
        info : bool
            Also return an :class:`OTFInfo` (method, orders, error bound).

        Returns
        -------
        ndarray of complex128, the broadcast shape of fx and fy
        """
        from . import evaluate

        fx, fy = _broadcast(fx, fy)
        values, meta = evaluate.motion_otf(self, fx, fy, tol=tol, method=method, info=info)
        if self.jitter is not None:
            values = values * self.jitter.otf(fx, fy)
        return (values, meta) if info else values

    def mtf(self, fx, fy=None, *, tol: float = 1e-12, method: str = "auto") -> np.ndarray:
        """Modulation transfer function ``|H|`` (see :meth:`otf`)."""
        return np.abs(self.otf(fx, fy, tol=tol, method=method))

    def ptf(self, fx, fy=None, *, tol: float = 1e-12, method: str = "auto") -> np.ndarray:
        """Phase transfer function ``arg H`` in radians, in (-pi, pi]."""
        return np.angle(self.otf(fx, fy, tol=tol, method=method))

    def expected_otf(self, fx, fy=None, *, tol: float = 1e-12) -> np.ndarray:
        """Expected OTF over independent uniform random phases of all vibrations.

        Only the zero-order Jacobi–Anger term survives the phase average:
        ``E[H] = prod_k J0(2 pi f.u_k D_k) * Hdrift(f)`` (times the jitter OTF).
        Vibrations with frequency 0 are random static offsets and average the
        same way. Exact (closed form, scipy's J0 to ~1e-15).
        """
        from . import evaluate

        fx, fy = _broadcast(fx, fy)
        out = evaluate.expected_otf(self, fx, fy)
        if self.jitter is not None:
            out = out * self.jitter.otf(fx, fy)
        return out

    def otf_second_moment(self, fx, fy=None, *, tol: float = 1e-12) -> np.ndarray:
        """``E|H|^2`` over independent uniform random vibration phases.

        ``E|H|^2 = sum_{n1..nK} prod_k J_{nk}(z_k)^2 |E(2 pi (sum_k nk nu_k te - f.v te))|^2``
        with ``z_k = 2 pi f.u_k D_k``; the truncation error is below tol (the
        tail of ``sum J_n^2`` is bounded with the Kapteyn bound). Real, in [0, 1],
        and ``>= |E[H]|^2``. Jitter enters squared.
        """
        from . import evaluate

        fx, fy = _broadcast(fx, fy)
        out = evaluate.second_moment(self, fx, fy, tol=tol)
        if self.jitter is not None:
            out = out * self.jitter.otf(fx, fy) ** 2
        return out

    # ------------------------------------------------------------- grids/psf
    def otf_grid(self, shape: tuple[int, int], *, tol: float = 1e-9) -> np.ndarray:
        """OTF on the ``scipy.fft.rfft2`` grid of a frame of ``shape = (H, W)``.

        Rows are ``fftfreq(H)`` (fy), columns ``rfftfreq(W)`` (fx); complex128
        of shape ``(H, W // 2 + 1)``. See :func:`dynmtf.mtf.grid.otf_grid`.
        """
        from .grid import otf_grid

        return otf_grid(self, shape, tol=tol)

    def psf(self, shape=None, *, kind: str = "pixel") -> np.ndarray:
        """The blur kernel on the pixel grid, centred and normalised (:func:`dynmtf.mtf.kernel.psf`:
        ``kind="pixel"``, non-negative and compact, or ``"band-limited"``)."""
        from .kernel import psf

        return psf(self, shape, kind=kind)

    # -------------------------------------------------------------- simplify
    def simplify(self, tol: float = 1e-3, fmax: float = 0.5, *, measure: bool = True) -> Simplified:
        """The simplest motion whose OTF stays within ``tol`` of this one on ``|f| <= fmax``.

        See :func:`dynmtf.mtf.simplify.simplify`.
        """
        from .simplify import simplify

        return simplify(self, tol=tol, fmax=fmax, measure=measure)

    def with_vibrations(self, vibrations: Iterable[Vibration]) -> Motion:
        return Motion(self.exposure, self.linear, tuple(vibrations), self.jitter)
