"""The motion fitted to edges: drift, a vibration, jitter, and the optics and the detector, from
measured edge MTFs and PTFs.

An edge with normal ``n`` measures ``H(f n)``: the blur's OTF along ``n`` (times the
pixel's aperture), its phase referred to the LSF's centroid
(:func:`dynmtf.mtf.measure_edge`). :func:`fit_motion` fits the parameters of a
:class:`~dynmtf.mtf.Motion` to one edge or several by weighted least squares on the
complex OTF, with the exact model:

``r_j(f) = [W_j{H_model(f n_j) S(f n_j)} - M_j(f) exp(i phi_j(f))] / s_j(f)``

for ``0 < f <= fmax``, ``S`` the static parts (the optics, if any, and the detector's
pixel aperture, the full square pixel by default), ``W_j`` the edge's measurement of an
OTF: its LSF times the window ``measure_edge`` applied, transformed and referred to its
centroid (:class:`_EdgeBlock`; without a window, the OTF itself referred to the model's
centroid along ``n_j``, in closed form), ``M, phi`` the measured MTF and PTF and ``s``
the MTF's standard error (``mtf_sigma``, with the method's own error of 0.003 added in
quadrature). The drift is fitted as its displacement vector over the exposure and a
vibration as its displacement amplitude vector ``D (cos a, sin a)``, its frequency and
phase; the jitter (optional) as an isotropic Gaussian ``sigma``; the optics and the
detector, when free, as a diffraction lens's cut-off (or a Gaussian optic's sigma) and
the pixel aperture's side.

What one exposure cannot tell apart (the result's ``notes`` say which apply):

* an edge sees the distribution of the displacement along its normal, not the path: a
  vibration's frequency and phase trade against each other (several cycles in the
  exposure leave almost the arcsine distribution whatever the phase; under one cycle,
  frequency and phase together set which part of the cosine is swept);
* edges of one normal see only the motion's projections onto it: the drift's and the
  vibration's components along the edge are not measured (fitted as 1-D motions along
  the normal instead);
* a drift's LSF is symmetric, so its sign along each normal is not measured: with edges
  of two normals, the drift with the same spreads but the opposite sign along one of
  them fits as well (the fit tries it for each pair of normals and says so; a third
  normal resolves it);
* a Gaussian jitter and a Gaussian optic are the same blur;
* along one normal a pixel's aperture and a drift are both boxes, their widths
  interchangeable (``sinc(a f) sinc(L f)``): the fill factor needs edges of several
  normals.

The MTF's noise is correlated over about one over the LSF window's length in frequency,
so the data hold about ``2 fmax W`` independent numbers per edge (``W`` the window's
length); the chi-square, the information criterion and the covariance count those, not
the samples. Uncertainties come from the Gauss-Newton covariance at the optimum (scaled
by the reduced chi-square where it exceeds 1); a parameter whose standard error exceeds
30 % of its value,
or which correlates beyond 0.98 with another, is marked not identifiable. With
``vibrations="auto"`` the model is picked by the Bayesian information criterion among
drift alone and drift plus one vibration (the vibration only when it lowers the criterion
by 10 or more, "very strong" evidence: its frequency and phase are searched over a grid,
which fits some noise whatever), and the result is then simplified
(:meth:`Motion.simplify`) to within the measurement's noise, so it holds only what the
edges need.

References
----------
.. [1] Xu, Y., et al., "Analysis of Dynamic Modulation Transfer Function for Complex
   Image Motion", Sensors 19 (2019) 5142, doi:10.3390/s19235142.
.. [2] Hadar, O., Fisher, M., Kopeika, N. S. "Image resolution limits resulting from
   mechanical vibrations. Part III: numerical calculation of modulation transfer
   function." Optical Engineering 31 (1992): 581-589.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..blas import single_threaded
from .model import Jitter, Linear, Motion, Vibration
from .system import Detector, DiffractionOptics, GaussianOptics, System

__all__ = ["MotionFit", "fit_motion"]


@dataclass(frozen=True)
class MotionFit:
    """What :func:`fit_motion` found.

    Attributes
    ----------
    motion : Motion
        The fitted motion (simplified to what the edges need when asked).
    kind : str
        The model fitted: ``"drift"`` or ``"drift+vibration"`` (``+jitter``).
    parameters, sigma : dict
        Each fitted parameter and its standard error: ``drift_px`` (length over the
        exposure), ``drift_deg``, ``vibration_px`` (amplitude), ``vibration_hz``,
        ``vibration_phase_deg``, ``vibration_deg``, ``jitter_px``.
    identifiable : dict
        Per parameter: whether the edges determine it (see the module doc).
    correlation : dict
        The strongest correlations between parameters, ``"a~b": rho`` for ``|rho| > 0.9``.
    notes : tuple of str
        What the edges cannot tell apart, and what was simplified away.
    chi2 : float
        The reduced chi-square of the fit (about 1 when the model explains the edges to
        their noise).
    bic : dict
        The information criterion of each model tried.
    optics : DiffractionOptics, GaussianOptics or None
        The optics of the fit: as given, or fitted (``free=("optics",)``).
    detector : Detector or None
        The detector of the fit: as given, or fitted (``free=("detector",)``); None for
        the default full square pixel.

    Examples
    --------
    >>> fit = MotionFit(Motion(1.0, Linear(6.0)), "drift", {"drift_px": 6.0}, {}, {}, {}, (), 1.0)
    >>> fit.motion.linear.velocity, fit.kind
    (6.0, 'drift')
    """

    motion: Motion
    kind: str
    parameters: dict[str, float]
    sigma: dict[str, float]
    identifiable: dict[str, bool]
    correlation: dict[str, float]
    notes: tuple[str, ...]
    chi2: float
    bic: dict[str, float] = field(default_factory=dict)
    optics: DiffractionOptics | GaussianOptics | None = None
    detector: Detector | None = None

    @property
    def model(self) -> Motion | System:
        """The motion with the fit's optics and detector (a :class:`System`), or the motion
        alone when the fit has neither."""
        if self.optics is None and self.detector is None:
            return self.motion
        return System(self.motion, self.optics, self.detector)

    def scene_toml(self, description: str = "fitted to edges by dynmtf measure") -> str:
        """The fitted motion as a scene file for ``dynmtf restore --scene``.

        Parameters
        ----------
        description : str

        Returns
        -------
        str

        Examples
        --------
        >>> fit = MotionFit(Motion(1.0, Linear(6.0, 0.5)), "drift", {}, {}, {}, {}, (), 1.0)
        >>> print(fit.scene_toml().splitlines()[1])
        exposure_s = 1.0
        """
        return scene_toml(self.motion, description, optics=self.optics, detector=self.detector)


def _toml_string(text: str) -> str:
    """``text`` as a TOML basic string (quotes, backslashes and control characters
    escaped)."""
    out = []
    for ch in str(text):
        code = ord(ch)
        if ch in ('"', "\\"):
            out.append("\\" + ch)
        elif code < 0x20 or code == 0x7F:
            out.append(f"\\u{code:04X}")
        elif 0xD800 <= code <= 0xDFFF:  # a lone surrogate (from a file name): no character
            out.append("\\uFFFD")
        else:
            out.append(ch)
    return '"' + "".join(out) + '"'


def scene_toml(motion: Motion, description: str, *, optics=None, detector=None) -> str:
    """A scene file's text for ``motion`` and the optics and detector, if any (the keys of
    ``samples/scenes/example.toml``)."""
    lines = [f"description = {_toml_string(description)}", f"exposure_s = {motion.exposure!r}"]
    if motion.linear is not None and motion.linear.velocity != 0.0:
        lin = motion.linear
        lines += [
            "",
            "[drift]",
            f"velocity_px_s = {lin.velocity!r}",
            f"angle_deg = {math.degrees(lin.angle)!r}",
        ]
    for v in motion.vibrations:
        lines += [
            "",
            "[[vibrations]]",
            f"amplitude_px = {v.amplitude!r}",
            f"frequency_hz = {v.frequency!r}",
            f"phase_deg = {math.degrees(v.phase)!r}",
            f"angle_deg = {math.degrees(v.angle)!r}",
        ]
    if motion.jitter is not None:
        lines += ["", "[jitter]", f"sigma_px = {motion.jitter.sigma!r}"]
        if motion.jitter.angle is not None:
            lines.append(f"angle_deg = {math.degrees(motion.jitter.angle)!r}")
    if isinstance(optics, DiffractionOptics):
        lines += [
            "",
            "[optics]",
            'type = "diffraction"',
            f"f_number = {optics.f_number!r}",
            f"wavelength_um = {optics.wavelength_um!r}",
            f"pixel_pitch_um = {optics.pixel_pitch_um!r}",
        ]
    elif isinstance(optics, GaussianOptics):
        lines += ["", "[optics]", 'type = "gaussian"', f"sigma_px = {optics.sigma_px!r}"]
    if detector is not None:
        lines += ["", "[detector]", f"fill_factor = {detector.fill_factor!r}"]
    return "\n".join(lines) + "\n"


# ------------------------------------------------------------------------- the model
#: The slanted-edge method's own error, added in quadrature to each datum's noise: its
#: largest MTF error to Nyquist on noise-free edges is 0.0023 (``tests/test_edge.py``);
#: without it a fit reads the method's bias as motion (a 0.14 px vibration on a drift).
_SYSTEMATIC = 0.003


def _window_length(e) -> float:
    """The LSF window's length, px (its support where the measurement has no window)."""
    w = getattr(e, "window", None)
    d = getattr(e, "distance", None)
    if w is not None and d is not None and np.any(w > 0):
        span = d[w > 0]
        return float(span[-1] - span[0])
    return float(e.support[1] - e.support[0])


@dataclass(frozen=True)
class _Static:
    """The optics and the detector of a fit, each given (fixed) or fitted (free): a free
    diffraction optic is fitted as its cut-off ``fc`` (cycles/px; the wavelength and the
    pitch stay as given), a free Gaussian optic as its ``sigma`` (px), a free detector as
    its square aperture's side ``a`` (px, the fill factor ``a^2``)."""

    optics: DiffractionOptics | GaussianOptics | None = None
    detector: Detector | None = None
    free_optics: bool = False
    free_detector: bool = False

    @property
    def names(self) -> list[str]:
        out = []
        if self.free_optics:
            diffraction = isinstance(self.optics, DiffractionOptics)
            out.append("optics_cutoff" if diffraction else "optics_sigma")
        if self.free_detector:
            out.append("aperture")
        return out

    def start(self) -> list[float]:
        out = []
        if self.free_optics:
            o = self.optics
            out.append(o.cutoff if isinstance(o, DiffractionOptics) else max(o.sigma_px, 0.3))
        if self.free_detector:
            out.append(self.detector.aperture if self.detector is not None else 1.0)
        return out

    def bounds(self) -> tuple[list[float], list[float]]:
        lo = {"optics_cutoff": 0.05, "optics_sigma": 0.0, "aperture": 0.05}
        hi = {"optics_cutoff": 50.0, "optics_sigma": 20.0, "aperture": 1.0}
        return [lo[n] for n in self.names], [hi[n] for n in self.names]

    def parts(self, q: dict):
        """``(optics, detector)`` at the free values ``q`` (name -> value)."""
        optics, detector = self.optics, self.detector
        if "optics_cutoff" in q:
            o = optics
            f_number = o.pixel_pitch_um / (o.wavelength_um * q["optics_cutoff"])
            optics = DiffractionOptics(f_number, o.wavelength_um, o.pixel_pitch_um)
        elif "optics_sigma" in q:
            optics = GaussianOptics(abs(q["optics_sigma"]))
        if "aperture" in q:
            detector = Detector(min(max(q["aperture"], 1e-6), 1.0) ** 2)
        return optics, detector

    def otf(self, fx, fy, q: dict) -> np.ndarray:
        """The optics' and the detector's OTF (real): the full square pixel without a
        detector."""
        optics, detector = self.parts(q)
        h = (detector or Detector(1.0)).otf(fx, fy)
        return h if optics is None else h * optics.otf(fx, fy)


class _Problem:
    """The edges' data and the map from a parameter vector to a Motion (and the free
    static parts, last in the vector)."""

    def __init__(self, edges, exposure, fmax, kind, jitter, along, static=_Static()):
        self.te = float(exposure)
        self.kind, self.jitter, self.along = kind, jitter, along
        self.static = static
        fs, nx, ny, data, sig = [], [], [], [], []
        self.blocks = []  # per edge: the model's frequencies and how they map to the data
        m0 = 0
        for e in edges:
            k = (e.frequency > 0) & (e.frequency <= fmax)
            f = e.frequency[k]
            fs.append(f)
            data.append(e.mtf[k] * np.exp(1j * e.ptf[k]))
            sig.append(np.hypot(e.mtf_sigma[k], _SYSTEMATIC))
            block = _EdgeBlock(e, f)
            nx.append(np.full(block.nu.size, math.cos(e.normal)))
            ny.append(np.full(block.nu.size, math.sin(e.normal)))
            self.blocks.append((slice(m0, m0 + block.nu.size), block))
            m0 += block.nu.size
        self.f = np.concatenate(fs)
        self.data, self.sig = np.concatenate(data), np.concatenate(sig)
        # the model's frequencies: the data's, or for a windowed edge a grid (_EdgeBlock)
        self.nu = np.concatenate([b.nu for _, b in self.blocks])
        self.nx, self.ny = np.concatenate(nx), np.concatenate(ny)
        self.fixed_static = None if static.names else self._static({})
        self.names = self._names() + static.names
        lo, hi = static.bounds()
        self.bounds = (
            [-np.inf] * (len(self.names) - len(lo)) + lo,
            [np.inf] * (len(self.names) - len(hi)) + hi,
        )
        # the MTF's noise is correlated over 1 / (the LSF window's length) in frequency:
        # the independent data are about 2 fmax W per edge (real and imaginary parts),
        # fewer than the samples
        n_eff = sum(2.0 * fmax * max(_window_length(e), 1.0) for e in edges)
        self.n = 2 * self.f.size
        self.n_eff = min(float(self.n), max(n_eff, len(self.names) + 1.0))
        self.oversampling = self.n / self.n_eff

    def _names(self):
        names = ["drift_x", "drift_y"] if self.along is None else ["drift_n"]
        if self.kind == "drift+vibration":
            names += ["vib_x", "vib_y"] if self.along is None else ["vib_n"]
            names += ["vib_hz", "vib_phase"]
        if self.jitter:
            names.append("jitter")
        return names

    def _static(self, q: dict) -> np.ndarray:
        return self.static.otf(self.nu * self.nx, self.nu * self.ny, q)

    def split(self, p) -> tuple[list[float], list[float], list[float]]:
        """``p`` as (the drift's components, the jitter if fitted, the static parts)."""
        p = [float(v) for v in p]
        n_drift = 1 if self.along is not None else 2
        n_static = len(self.static.names)
        tail = p[len(p) - n_static :] if n_static else []
        body = p[: len(p) - n_static]
        return body[:n_drift], body[-1:] if self.jitter else [], tail

    def parts(self, p):
        """``(optics, detector)`` at ``p``."""
        return self.static.parts(dict(zip(self.names, p, strict=True)))

    def motion(self, p) -> Motion:
        q = dict(zip(self.names, p, strict=True))
        if self.along is None:
            dx, dy = q["drift_x"], q["drift_y"]
        else:
            dx, dy = q["drift_n"] * math.cos(self.along), q["drift_n"] * math.sin(self.along)
        lin = Linear(math.hypot(dx, dy) / self.te, math.atan2(dy, dx)) if dx or dy else None
        vibs = []
        if self.kind == "drift+vibration":
            if self.along is None:
                vx, vy = q["vib_x"], q["vib_y"]
            else:
                vx, vy = q["vib_n"] * math.cos(self.along), q["vib_n"] * math.sin(self.along)
            amp, hz, phase = math.hypot(vx, vy), q["vib_hz"], q["vib_phase"]
            if hz < 0:  # cos(-w t + p) = cos(w t - p)
                hz, phase = -hz, -phase
            phase = math.remainder(phase, 2.0 * math.pi)
            if amp > 0:
                vibs.append(Vibration(amp, hz, phase, math.atan2(vy, vx)))
        jit = Jitter(abs(q["jitter"])) if self.jitter and q["jitter"] != 0 else None
        return Motion(self.te, lin, vibs, jit)

    def centroid(self, m: Motion) -> np.ndarray:
        """The model's mean displacement along each datum's normal (closed form)."""
        cx, cy = m.centroid()
        return cx * self.nx + cy * self.ny

    def residual(self, p) -> np.ndarray:
        m = self.motion(p)
        # the series is ~15x quicker than what "auto" picks on these few frequencies, and
        # 1e-8 is far below the edges' noise
        h = np.asarray(
            m.otf(self.nu * self.nx, self.nu * self.ny, tol=1e-8, method="series"), dtype=complex
        )
        static = self.fixed_static
        if static is None:
            static = self._static(dict(zip(self.names, p, strict=True)))
        # the LSF centred on its centroid
        h = h * static * np.exp(2j * math.pi * self.nu * self.centroid(m))
        pred = np.concatenate([b.measured(h[sl]) for sl, b in self.blocks])
        r = (pred - self.data) / self.sig
        return np.concatenate([r.real, r.imag])


class _EdgeBlock:
    """What an edge measures of a model's OTF ``H`` along its normal.

    Without a window (data given as a spectrum) the edge measures ``H(f)`` itself, its
    phase referred to the centroid. :func:`~dynmtf.mtf.measure_edge` transforms the LSF
    times a window sized to the LSF's support found in the noise: a blur whose LSF has
    long tails (a diffraction-limited lens: its LSF falls as ``1/x^2``) is measured
    through that window, its MTF higher at low frequencies than ``|H|`` (by 0.05 for a
    0.6 cycles/px cut-off and a +-4.5 px window at SNR 100). The model is then measured
    the same way: its LSF ``L(d) = int H(nu) exp(2 pi i nu (d - c)) dnu`` (``c`` the
    measured centroid; ``nu`` on a grid of period 2.5x the window's reach, at least 32 px,
    to half a cycle/px above the data's highest frequency) at the window's bins, times
    the window, transformed at the data's frequencies and referred to its own centroid,
    as the measurement is. Measured on a 6 px drift through a lens of 0.6 cycles/px
    cut-off at SNR 100 (three edges): the reduced chi-square of the true model 23 with
    ``|H|``, 0.5 through the window; the cut-off fitted free 0.601 +- 0.008."""

    def __init__(self, e, f):
        self.f = f
        w = getattr(e, "window", None)
        d = getattr(e, "distance", None)
        self.windowed = w is not None and d is not None and np.any(w > 0) and d.size > 1
        if not self.windowed:
            self.nu = f
            return
        step = float(d[1] - d[0])
        lsf = np.asarray(e.lsf, dtype=float)
        c = float(np.sum(lsf * d) / np.sum(lsf))
        keep = w > 0
        self.d = d[keep]
        self.w = w[keep] * step
        reach = float(np.max(np.abs(self.d - c))) + 1.0
        period = max(32.0, 2.5 * reach)
        # H far above the data's frequencies reaches them only through the smooth window's
        # transform: half a cycle/px beyond the highest is enough (measured: the fits of
        # tests/test_fit.py alike to 2 cycles/px, 1.4x quicker)
        top = min(0.5 / step, float(f.max(initial=0.0)) + 0.5)
        dnu = 1.0 / period
        n = math.ceil(top / dnu)  # nu_j = j dnu, j = 0 .. n
        self.nu = np.arange(n + 1) * dnu
        a = np.full(n + 1, 2.0 * dnu)
        a[0] = a[-1] = dnu  # the trapezoid rule of the (Hermitian) integral over nu
        self.inverse = a[None, :] * np.exp(2j * math.pi * np.outer(self.d - c, self.nu))
        self.forward = self.w[None, :] * np.exp(-2j * math.pi * np.outer(f, self.d))

    def measured(self, h: np.ndarray) -> np.ndarray:
        """The edge's measurement at its frequencies of the OTF ``h`` (on :attr:`nu`,
        its phase referred to the LSF's centroid)."""
        if not self.windowed:
            return h
        lsf = (self.inverse @ h).real
        area = float(self.w @ lsf)
        centroid = float(self.w @ (lsf * self.d)) / area
        return (self.forward @ lsf) / area * np.exp(2j * math.pi * self.f * centroid)


def _drift_starts(prob: _Problem, edges) -> list[list[float]]:
    """Drift lengths from the LSFs' widths, at several angles."""
    width = max(float(e.support[1] - e.support[0]) for e in edges)
    lengths = [0.3 * width, 0.6 * width, 0.9 * width]
    if prob.along is not None:
        return [[ell] for ell in lengths]
    return [
        [ell * math.cos(a), ell * math.sin(a)]
        for ell in lengths
        for a in np.radians(np.arange(0.0, 180.0, 22.5))
    ]


#: Vibration frequencies tried, cycles per exposure: a vibration's distribution changes
#: with the fraction of a cycle swept, so the cost is many-valleyed in frequency.
_CYCLES = (*np.arange(0.25, 8.01, 0.25), 10.0, 13.0, 17.0, 25.0, 40.0)
_PHASES = np.arange(8) * (math.pi / 4)


def _least_squares(prob: _Problem, x0, max_nfev: int = 600):
    from scipy.optimize import least_squares

    lo, hi = (np.asarray(b, dtype=float) for b in prob.bounds)
    x0 = np.clip(np.asarray(x0, dtype=float), lo, hi)
    return least_squares(
        prob.residual, x0, method="trf", x_scale="jac", max_nfev=max_nfev, bounds=(lo, hi)
    )


def _solve(prob: _Problem, edges, drift=None):
    """The best of local fits from a grid of starts (for a vibration: a grid of its
    frequency, phase and direction around the drift fitted alone)."""

    def cost(x):
        r = prob.residual(x)
        return float(r @ r)

    if prob.kind == "drift":
        tail = ([0.3] if prob.jitter else []) + prob.static.start()
        starts = [np.array(d + tail) for d in _drift_starts(prob, edges)]
        keep = 3
    else:
        width = max(float(e.support[1] - e.support[0]) for e in edges)
        amp = 0.2 * width
        dirs = [None] if prob.along is not None else list(np.arange(4) * (math.pi / 4))
        d0, jit0, static0 = prob.split(drift)
        starts = []
        # the drift fitted alone also takes up the vibration's spread: the starts try it
        # shortened too, each length its own valley
        for cyc in _CYCLES:  # the best start of each frequency and drift: one per valley
            for scale in (1.0, 0.4):
                group = []
                for ph in _PHASES:
                    for a in dirs:
                        vib = [amp] if a is None else [amp * math.cos(a), amp * math.sin(a)]
                        x = [scale * v for v in d0] + vib + [cyc / prob.te, ph] + jit0 + static0
                        group.append(np.array(x))
                # a few steps from it: the drift fitted alone is biased by the vibration,
                # so the starts' own costs do not rank the valleys
                starts.append(_least_squares(prob, min(group, key=cost), max_nfev=15).x)
        keep = 4
    costs = [cost(x) for x in starts]
    best = None
    for i in np.argsort(costs)[:keep]:
        fit = _least_squares(prob, starts[i])
        if best is None or fit.cost < best.cost:
            best = fit
    return best


def fit_motion(
    edges,
    exposure: float = 1.0,
    *,
    vibrations: str | int = "auto",
    jitter: bool = False,
    fmax: float = 0.5,
    simplify: bool = True,
    optics: DiffractionOptics | GaussianOptics | None = None,
    detector: Detector | None = None,
    free: tuple[str, ...] = (),
) -> MotionFit:
    """The motion that explains the MTFs and PTFs measured on edges.

    Parameters
    ----------
    edges : EdgeMeasurement or sequence of them
        From :func:`dynmtf.mtf.measure_edge`, of one frame (one exposure).
    exposure : float
        The exposure, s (sets the vibration's frequency in Hz; the displacements are in
        pixels whatever it is).
    vibrations : "auto", 0 or 1
        Fit no vibration, one, or pick by the information criterion (``"auto"``).
    jitter : bool
        Also fit an isotropic Gaussian jitter (it absorbs a Gaussian optic).
    fmax : float
        Fit the data up to this frequency, cycles/px (above Nyquist aliasing enters).
    simplify : bool
        Simplify the fitted motion to within the measurement's noise.
    optics : DiffractionOptics, GaussianOptics or None
        The system's optics, multiplied into the model (default: none, an ideal lens).
    detector : Detector or None
        The detector's pixel aperture (default: the full square pixel, fill factor 1).
    free : tuple of {"optics", "detector"}
        Fit these too, from the values given as the start: the diffraction optic's cut-off
        (its f-number, the wavelength and the pitch as given) or the Gaussian optic's
        sigma, and the detector's fill factor (from 1 when no detector is given). Free
        optics need ``optics`` (its type); a free Gaussian optic and ``jitter`` are the
        same blur and cannot both be fitted.

    Returns
    -------
    MotionFit

    Raises
    ------
    ValueError
        Without edges, or for bad arguments (naming the argument and the value).

    Examples
    --------
    A 9 px drift at 0.3 rad seen by two edges (their OTFs written from the closed form
    ``sinc(f L cos(t - a))`` times the pixel, as measured data):

    >>> import numpy as np
    >>> from types import SimpleNamespace
    >>> f = np.linspace(0, 1, 101)
    >>> def edge(t):
    ...     c = np.sinc(f * np.cos(t)) * np.sinc(f * np.sin(t))
    ...     h = np.sinc(f * 9.0 * np.cos(t - 0.3)) * c
    ...     return SimpleNamespace(frequency=f, mtf=np.abs(h), ptf=np.angle(h), normal=t,
    ...                            mtf_sigma=np.full(f.size, 1e-3), support=(-5.0, 5.0))
    >>> fit = fit_motion([edge(0.2), edge(1.4)], vibrations=0)
    >>> round(fit.parameters["drift_px"], 3), round(fit.parameters["drift_deg"], 2)
    (9.0, 17.19)

    References
    ----------
    .. [1] Xu, Y., et al., "Analysis of Dynamic Modulation Transfer Function for Complex
       Image Motion", Sensors 19 (2019) 5142.
    """
    with single_threaded():
        return _fit_motion(
            edges, exposure, vibrations, jitter, fmax, simplify, optics, detector, free
        )


def _fit_motion(
    edges, exposure, vibrations, jitter, fmax, simplify, optics, detector, free
) -> MotionFit:
    many = isinstance(edges, list | tuple) or hasattr(edges, "__next__")
    edges = list(edges) if many else [edges]
    if not edges:
        raise ValueError("fit_motion needs at least one edge measurement")
    try:
        te = float(exposure)
    except (TypeError, ValueError):
        te = math.nan
    if not (math.isfinite(te) and te > 0):
        raise ValueError(f"exposure must be a positive number of seconds, got {exposure!r}")
    exposure = te
    if vibrations not in ("auto", 0, 1):
        raise ValueError(f"vibrations must be 'auto', 0 or 1, got {vibrations!r}")
    if not 0 < fmax <= 1.0:
        raise ValueError(f"fmax must be in (0, 1] cycles/px, got {fmax!r}")
    static = _static_parts(optics, detector, free, jitter)
    for k, e in enumerate(edges):
        f = np.asarray(getattr(e, "frequency", ()), dtype=float)
        if not np.any((f > 0) & (f <= fmax)):
            raise ValueError(
                f"edge {k} has no measured frequency in (0, {fmax:g}] cycles/px (measure it "
                "with frequencies there, e.g. measure_edge's default)"
            )
    normals = [e.normal for e in edges]
    spread = max(
        abs(math.remainder(a - b, math.pi)) for a in normals for b in normals
    )  # normals modulo pi: an edge and its opposite see the same projection
    along = None if spread > math.radians(10) else float(normals[0])
    notes = []
    if along is not None:
        notes.append(
            f"all edges share one normal ({math.degrees(along):.1f} deg): only the motion's "
            "projection onto it is measured; the drift and vibration are fitted along it "
            "(add an edge with another normal to measure their directions)"
        )
    kinds = (
        ["drift", "drift+vibration"]
        if vibrations == "auto"
        else (["drift"] if vibrations == 0 else ["drift+vibration"])
    )
    results = {}
    drift_prob = _Problem(edges, exposure, fmax, "drift", jitter, along, static)
    drift_sol = _solve(drift_prob, edges)
    for kind in kinds:
        if kind == "drift":
            prob, sol = drift_prob, drift_sol
        else:
            prob = _Problem(edges, exposure, fmax, kind, jitter, along, static)
            sol = _solve(prob, edges, drift=list(drift_sol.x))
        chi = 2.0 * sol.cost / prob.oversampling  # over the independent data
        results[kind] = (prob, sol, chi + len(prob.names) * math.log(prob.n_eff))
    kind = min(results, key=lambda k: results[k][2])
    if kind != "drift" and "drift" in results and results["drift"][2] - results[kind][2] < 10:
        # a vibration's frequency and phase are searched over a grid, so it fits some
        # noise whatever: take it only on very strong evidence (BIC lower by 10 or more)
        kind = "drift"
    prob, sol, _ = results[kind]
    dof = max(prob.n_eff - len(prob.names), 1.0)
    chi2 = 2.0 * sol.cost / prob.oversampling / dof
    jac = sol.jac
    cov = np.linalg.pinv(jac.T @ jac) * prob.oversampling * max(chi2, 1.0)
    raw_sigma = np.sqrt(np.clip(np.diag(cov), 0, None))
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov / np.outer(raw_sigma, raw_sigma)
    motion = prob.motion(sol.x)
    params, sigma = _physical(prob, sol.x, cov)
    strong = {}
    for i in range(len(prob.names)):
        for j in range(i + 1, len(prob.names)):
            if abs(corr[i, j]) > 0.9:
                strong[f"{prob.names[i]}~{prob.names[j]}"] = float(corr[i, j])
    identifiable = {}
    for k, v in params.items():
        s = sigma.get(k, math.nan)
        identifiable[k] = bool(math.isfinite(s) and (abs(v) == 0 or s <= 0.3 * abs(v)))
    for k in ("drift_deg", "vibration_deg", "vibration_phase_deg"):
        if k in params:
            identifiable[k] = bool(math.isfinite(sigma[k]) and sigma[k] <= 10.0)
    if along is not None:  # fixed by the one normal, not measured
        for k in ("drift_deg", "vibration_deg"):
            if k in params:
                identifiable[k], sigma[k] = False, math.nan
    for pair, rho in strong.items():
        if abs(rho) > 0.98:
            for name in pair.split("~"):
                identifiable[_PHYSICAL.get(name, name)] = False
    if prob.along is None:
        alt = _mirror_drift(prob, sol, edges)
        if alt is not None:
            notes.append(
                f"a drift of {alt[0]:.3g} px at {alt[1]:.1f} deg fits as well: a drift's sign "
                "along each normal is not measured (its LSF is symmetric), and these normals "
                "do not pin it down; an edge at a third angle does"
            )
            identifiable["drift_deg"] = identifiable["drift_px"] = False
    if kind == "drift+vibration":
        rho = corr[prob.names.index("vib_hz"), prob.names.index("vib_phase")]
        notes.append(
            "one exposure sees the distribution of displacements, not the path: the "
            f"vibration's frequency and phase trade against each other (correlation "
            f"{rho:+.2f})"
        )
    if jitter:
        held = "the rest of the optics" if isinstance(static.optics, GaussianOptics) else "both"
        notes.append(
            f"a Gaussian jitter and a Gaussian optic are the same blur: jitter_px holds {held}"
        )
    if static.free_detector and not identifiable.get("fill_factor", True):
        notes.append(
            "the pixel's aperture and the drift are both boxes along a normal: on these edges "
            "their widths trade against each other (fill_factor and the drift not both measured)"
        )
    if static.free_optics and not all(
        identifiable.get(k, True) for k in ("optics_cutoff", "optics_sigma_px")
    ):
        notes.append("the optics' blur is not told apart from the motion's on these edges")
    optics_fit, detector_fit = prob.parts(sol.x)
    if simplify:
        tol = float(np.median(prob.sig))
        simple = motion.simplify(tol=tol, fmax=fmax)
        if simple.changes:
            notes.append(
                f"simplified to the edges' noise ({tol:.2g}): " + "; ".join(simple.changes)
            )
            motion = simple.motion
    bic = {k: float(v[2]) for k, v in results.items()}
    return MotionFit(
        motion,
        kind + ("+jitter" if jitter else ""),
        params,
        sigma,
        identifiable,
        strong,
        tuple(notes),
        chi2,
        bic,
        optics_fit,
        detector_fit,
    )


def _static_parts(optics, detector, free, jitter: bool) -> _Static:
    """The fit's static parts, checked."""
    if optics is not None and not isinstance(optics, DiffractionOptics | GaussianOptics):
        raise ValueError(
            f"optics must be DiffractionOptics, GaussianOptics or None, got {optics!r}"
        )
    if detector is not None and not isinstance(detector, Detector):
        raise ValueError(f"detector must be a Detector or None, got {detector!r}")
    if isinstance(free, str):
        free = (free,)
    try:
        free = tuple(free)
    except TypeError:
        raise ValueError(f"free must be a tuple of 'optics' and 'detector', got {free!r}") from None
    bad = [k for k in free if k not in ("optics", "detector")]
    if bad:
        raise ValueError(f"free must name 'optics' or 'detector', got {bad[0]!r}")
    if "optics" in free and optics is None:
        raise ValueError(
            "free=('optics',) needs optics= (a DiffractionOptics or GaussianOptics to start from)"
        )
    if "optics" in free and jitter and isinstance(optics, GaussianOptics):
        raise ValueError("a free Gaussian optic and jitter=True are the same blur: fit one of them")
    return _Static(optics, detector, "optics" in free, "detector" in free)


def _mirror_drift(prob: _Problem, sol, edges):
    """Another drift that fits as well, ``(length px, angle deg)``, or None: for each pair
    of normals ``n_i, n_j``, the drift ``d'`` with ``d'.n_i = d.n_i`` and
    ``d'.n_j = -d.n_j`` (the same spread along both), tried with the rest of the fit."""
    best = 2.0 * sol.cost / prob.oversampling
    d = np.array(sol.x[:2], dtype=float)
    normals = [np.array([math.cos(e.normal), math.sin(e.normal)]) for e in edges]
    for i in range(len(normals)):
        for j in range(i + 1, len(normals)):
            a = np.vstack([normals[i], normals[j]])
            if abs(np.linalg.det(a)) < math.sin(math.radians(10)):
                continue  # (nearly) one normal
            alt = np.linalg.solve(a, np.array([d @ normals[i], -(d @ normals[j])]))
            if np.allclose(alt, d, atol=1e-3) or np.allclose(alt, -d, atol=1e-3):
                continue
            x = np.array(sol.x, dtype=float)
            x[:2] = alt
            r = prob.residual(x)
            if float(r @ r) / prob.oversampling - best < 1.0:
                return float(np.hypot(*alt)), math.degrees(math.atan2(alt[1], alt[0]))
    return None


_PHYSICAL = {
    "drift_n": "drift_px",
    "vib_n": "vibration_px",
    "vib_hz": "vibration_hz",
    "vib_phase": "vibration_phase_deg",
    "jitter": "jitter_px",
    "optics_cutoff": "optics_cutoff",
    "optics_sigma": "optics_sigma_px",
    "aperture": "fill_factor",
}


def _physical(prob: _Problem, x, cov):
    """Physical parameters and their standard errors (linearised through the map)."""

    def phys(p):
        m = prob.motion(p)
        out = {}
        lin = m.linear
        out["drift_px"] = abs(lin.velocity) * prob.te if lin is not None else 0.0
        out["drift_deg"] = math.degrees(lin.angle) if lin is not None else 0.0
        if prob.kind == "drift+vibration":
            v = m.vibrations[0] if m.vibrations else Vibration(0.0, 0.0)
            out["vibration_px"] = v.amplitude
            out["vibration_hz"] = v.frequency
            out["vibration_phase_deg"] = math.degrees(v.phase)
            out["vibration_deg"] = math.degrees(v.angle)
        if prob.jitter:
            out["jitter_px"] = m.jitter.sigma if m.jitter is not None else 0.0
        q = dict(zip(prob.names, p, strict=True))
        if "optics_cutoff" in q:
            out["optics_cutoff"] = float(q["optics_cutoff"])
            out["f_number"] = prob.parts(p)[0].f_number
        if "optics_sigma" in q:
            out["optics_sigma_px"] = abs(float(q["optics_sigma"]))
        if "aperture" in q:
            out["fill_factor"] = float(q["aperture"]) ** 2
        return out

    base = phys(x)
    keys = list(base)
    jac = np.zeros((len(keys), len(x)))
    for i in range(len(x)):
        h = 1e-6 * max(1.0, abs(x[i]))
        xp = np.array(x, dtype=float)
        xp[i] += h
        q = phys(xp)
        for r, k in enumerate(keys):
            d = q[k] - base[k]
            if k.endswith("_deg"):
                d = (d + 180.0) % 360.0 - 180.0
            jac[r, i] = d / h
    pc = jac @ cov @ jac.T
    return base, {k: float(math.sqrt(max(pc[r, r], 0.0))) for r, k in enumerate(keys)}
