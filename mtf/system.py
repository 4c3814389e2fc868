"""Static parts of the imaging system, composed with the motion when a scene has them.

The total OTF is the product ``H = H_motion . H_optics . H_detector`` (all
transfer functions of one linear shift-invariant chain). Frequencies are in
cycles/pixel, the same convention as :mod:`dynmtf.mtf.model`; static parts are real
and even (no phase). The motion alone stays the default: a :class:`System`
is only needed when the optics or the detector footprint matter.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .model import Motion, _broadcast, _finite
from .protocol import grown
from .trajectory import Trajectory

__all__ = ["Detector", "DiffractionOptics", "GaussianOptics", "System"]


@dataclass(frozen=True)
class DiffractionOptics:
    """Diffraction-limited circular aperture (incoherent light, no aberration).

    ``H(f) = (2/pi) (arccos(rho) - rho sqrt(1 - rho^2))`` for ``rho = |f| / fc <= 1``,
    0 beyond, with the cut-off ``fc = pixel_pitch / (wavelength * f_number)``
    cycles/pixel (``1/(lambda N)`` cycles per unit length).

    Parameters
    ----------
    f_number : float > 0
    wavelength_um : float > 0, micrometres
    pixel_pitch_um : float > 0, micrometres

    Examples
    --------
    >>> o = DiffractionOptics(f_number=8.0, wavelength_um=0.55, pixel_pitch_um=6.5)
    >>> round(o.cutoff, 4), round(float(o.otf(0.0)), 6)
    (1.4773, 1.0)

    References
    ----------
    .. [1] Goodman, J. W. Introduction to Fourier Optics, 3rd ed., Roberts (2005), 6.3.
    """

    f_number: float
    wavelength_um: float
    pixel_pitch_um: float

    def __post_init__(self) -> None:
        for name in ("f_number", "wavelength_um", "pixel_pitch_um"):
            v = _finite("DiffractionOptics", name, getattr(self, name))
            if v <= 0:
                raise ValueError(f"DiffractionOptics.{name} must be > 0, got {v!r}")
            object.__setattr__(self, name, v)

    @property
    def cutoff(self) -> float:
        """Cut-off frequency in cycles/pixel."""
        return self.pixel_pitch_um / (self.wavelength_um * self.f_number)

    def otf(self, fx, fy=None) -> np.ndarray:
        fx, fy = _broadcast(fx, fy)
        rho = np.minimum(np.hypot(fx, fy) / self.cutoff, 1.0)
        return (2.0 / math.pi) * (np.arccos(rho) - rho * np.sqrt(1.0 - rho * rho))

    def radius(self) -> float:
        """Radius (pixels) holding the Airy core and first rings: 3 first-zero radii."""
        return 3.0 * 1.22 * self.wavelength_um * self.f_number / self.pixel_pitch_um


@dataclass(frozen=True)
class GaussianOptics:
    """Gaussian optical blur of standard deviation ``sigma_px`` pixels per axis.

    ``H(f) = exp(-2 pi^2 sigma^2 (fx^2 + fy^2))``.

    Examples
    --------
    >>> round(float(GaussianOptics(1.0).otf(0.1)), 6)
    0.820869
    """

    sigma_px: float

    def __post_init__(self) -> None:
        v = _finite("GaussianOptics", "sigma_px", self.sigma_px)
        if v < 0:
            raise ValueError(f"GaussianOptics.sigma_px must be >= 0, got {v!r}")
        object.__setattr__(self, "sigma_px", v)

    def otf(self, fx, fy=None) -> np.ndarray:
        fx, fy = _broadcast(fx, fy)
        return np.exp(-2.0 * math.pi**2 * self.sigma_px**2 * (fx * fx + fy * fy))

    def radius(self) -> float:
        return 4.0 * self.sigma_px


@dataclass(frozen=True)
class Detector:
    """Square pixel aperture (footprint) of area fill factor ``fill_factor``.

    The sensitive area is a centred square of side ``a = sqrt(fill_factor)`` pixels,
    ``H(f) = sinc(a fx) sinc(a fy)`` (``sinc(x) = sin(pi x)/(pi x)``); at
    Nyquist and full fill ``2/pi = 0.637``.

    Examples
    --------
    >>> round(float(Detector(1.0).otf(0.5, 0.0)), 6)  # 2 / pi
    0.63662
    """

    fill_factor: float = 1.0

    def __post_init__(self) -> None:
        v = _finite("Detector", "fill_factor", self.fill_factor)
        if not (0 < v <= 1):
            raise ValueError(f"Detector.fill_factor must be in (0, 1], got {v!r}")
        object.__setattr__(self, "fill_factor", v)

    @property
    def aperture(self) -> float:
        return math.sqrt(self.fill_factor)

    def otf(self, fx, fy=None) -> np.ndarray:
        fx, fy = _broadcast(fx, fy)
        a = self.aperture
        return np.sinc(a * fx) * np.sinc(a * fy)

    def radius(self) -> float:
        return 0.5 * self.aperture


class System:
    """Motion composed with optional optics and detector: usable wherever a Motion is.

    Parameters
    ----------
    motion : mtf.Motion or mtf.Trajectory
    optics : DiffractionOptics, GaussianOptics or None
    detector : Detector or None

    ``otf``, ``otf_grid``, ``expected_otf`` and ``otf_second_moment`` are the
    motion's times the static transfer (squared for the second moment);
    ``extent`` and ``position`` are the motion's path, ``support`` grows the motion's
    support by the static parts' radii (see :mod:`dynmtf.mtf.protocol`).

    Examples
    --------
    >>> from dynmtf.mtf import Linear, Motion
    >>> s = System(Motion(1.0, Linear(6.0)), optics=GaussianOptics(0.8), detector=Detector())
    >>> h = s.otf(0.1, 0.0)
    >>> bool(abs(h) < abs(Motion(1.0, Linear(6.0)).otf(0.1, 0.0)))
    True
    >>> [round(v, 2) for v in s.support()]  # the path grown by the static parts' radii
    [-3.7, 9.7, -3.7, 3.7]
    """

    def __init__(self, motion, optics=None, detector=None) -> None:
        if not isinstance(motion, Motion | Trajectory):
            raise ValueError(f"System.motion must be a Motion or Trajectory, got {motion!r}")
        if optics is not None and not isinstance(optics, DiffractionOptics | GaussianOptics):
            raise ValueError(
                f"System.optics must be DiffractionOptics, GaussianOptics or None, got {optics!r}"
            )
        if detector is not None and not isinstance(detector, Detector):
            raise ValueError(f"System.detector must be a Detector or None, got {detector!r}")
        self.motion = motion
        self.optics = optics
        self.detector = detector

    @property
    def exposure(self) -> float:
        return self.motion.exposure

    @property
    def jitter(self):
        return self.motion.jitter

    @property
    def phase_averageable(self) -> bool:
        return self.motion.phase_averageable

    def _parts(self):
        return [p for p in (self.optics, self.detector) if p is not None]

    def static_otf(self, fx, fy=None) -> np.ndarray:
        """Product of the static parts' OTFs (real, float64); 1 when there are none."""
        fx, fy = _broadcast(fx, fy)
        out = np.ones_like(fx)
        for p in self._parts():
            out = out * p.otf(fx, fy)
        return out

    def otf(self, fx, fy=None, *, tol: float = 1e-12, **kw) -> np.ndarray:
        fx, fy = _broadcast(fx, fy)
        return self.motion.otf(fx, fy, tol=tol, **kw) * self.static_otf(fx, fy)

    def mtf(self, fx, fy=None, **kw) -> np.ndarray:
        return np.abs(self.otf(fx, fy, **kw))

    def expected_otf(self, fx, fy=None, *, tol: float = 1e-12) -> np.ndarray:
        fx, fy = _broadcast(fx, fy)
        return self.motion.expected_otf(fx, fy, tol=tol) * self.static_otf(fx, fy)

    def otf_second_moment(self, fx, fy=None, *, tol: float = 1e-12) -> np.ndarray:
        fx, fy = _broadcast(fx, fy)
        return self.motion.otf_second_moment(fx, fy, tol=tol) * self.static_otf(fx, fy) ** 2

    def otf_grid(self, shape, *, tol: float = 1e-9) -> np.ndarray:
        """OTF on the rfft2 grid of ``shape`` (complex128 ``(H, W//2+1)``)."""
        from .grid import fft_frequencies

        h = self.motion.otf_grid(shape, tol=tol)
        if not self._parts():
            return h
        fy, fx = fft_frequencies(shape)
        return h * self.static_otf(*np.broadcast_arrays(fx, fy))

    def extent(self) -> tuple[float, float, float, float]:
        """The motion's path box (the PSF's is :meth:`support`)."""
        return self.motion.extent()

    def support(self) -> tuple[float, float, float, float]:
        """The PSF's box: the motion's support grown by the optics' and detector's radii."""
        return grown(self.motion.support(), sum(p.radius() for p in self._parts()))

    def position(self, t):
        return self.motion.position(t)

    def psf(self, shape=None, *, kind: str = "pixel") -> np.ndarray:
        """The blur kernel on the pixel grid, centred and normalised (:func:`dynmtf.mtf.kernel.psf`:
        ``kind="pixel"``, non-negative and compact, or ``"band-limited"``)."""
        from .kernel import psf

        return psf(self, shape, kind=kind)

    def __repr__(self) -> str:
        return f"System({self.motion!r}, optics={self.optics!r}, detector={self.detector!r})"
