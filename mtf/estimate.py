"""The motion estimated from the frame alone (blind), by the Whittle likelihood.

Model
-----
A frame ``g = h * f + n`` blurred by the motion's PSF ``h`` has, at each frequency, the
expected periodogram

    ``E |G(f)|^2 / (H W) = |H(f)|^2 S(f) + sigma^2``

with ``S`` the scene's power spectrum and ``sigma^2`` the (white) noise's variance. The
scene's spectrum is modelled as in the Wiener filter's prior, a power law
``S(f) = A (|f|^2 + f0^2)^(-beta/2)``, times ``exp(sum_k c_k cos k phi + s_k sin k phi)``
(``phi`` the frequency's direction, ``k = 2, 4``, each weight a level plus a slope in
``log |f|``) for the scene's own anisotropy (a city grid, furrows); the blur is
:class:`~dynmtf.mtf.Motion`'s exact OTF. The periodogram of the frame's periodic
component [2]_ (which has no cross of wrap-around jumps) is averaged over up to 16 tiles
of at most 512 px (Welch) and, on 512 px tiles, in 2 x 2 bins; each mean ``P`` of ``m``
periodogram values is, to first order, ``M Gamma(m, 1/m)`` with ``M`` the model
(Whittle [1]_): the negative log-likelihood is

    ``m sum( log M + P / M )``

over the half plane, ``|f| >= 2 / N``. It is minimised (L-BFGS-B, analytic gradients)
over the scene's ten parameters, the noise and the motion's: the drift's length ``L``
(px over the exposure) and angle, then, when asked, one vibration's amplitude,
frequency, phase and angle.

The motion the search keeps is polished, with the scene and the noise, by the same
likelihood of the tiles' periodogram under a Tukey window (a cosine over a quarter of
each side at each end) [5]_. The periodic component is not the periodic blur of a scene:
a frame that is not periodic leaks power into the zeros of ``|H|`` and moves the
likelihood's maximum (a 2.5-cycle vibration along a 16 px drift: 2.65 cycles on the
periodic component, 2.51 on the tapered periodogram). The window correlates neighbouring
frequencies, so its curvature overstates the information by ``n sum(w^4) / sum(w^2)^2``
on each axis (1.83 in all), and the standard errors are scaled by that.

Where the estimate comes from
-----------------------------
A drift's OTF ``sinc(L f.u)`` has zeros on lines ``f.u = k / L``; the periodogram dips
there to the noise floor, which pins ``L`` and the angle (the spectrum's smooth fall-off
also depends on them, but trades with the scene's own anisotropy). The starts come from
the cepstrum ``IFFT(log P)``, whose most negative values lie at ``+-L u`` for a drift of
length ``L`` [3]_: the three strongest minima, the strongest also at ``L +- 0.5``. At
each start the scene is fitted with the drift held, then everything together (from the
no-blur fit's scene, whose slope steepened to absorb the blur, the first steps in the
angle overshoot). The likelihood is multimodal in ``L`` (``L`` against ``2 L`` put every
other zero in place), which is why the starts come from the cepstrum.

What one frame cannot tell
--------------------------
The periodogram holds ``|H|`` only: a PSF and its mirror image (the drift's sign, a
vibration's phase against the drift's direction) give the same data. The estimate is
therefore **centred**, the PSF's centroid at 0 (a static offset is added to the path), so
the frame restored with it keeps the blurred frame's geolocation. A vibration's
frequency and phase trade against each other over one exposure; a vibration of many
periods is seen only through its amplitude (``|J0(2 pi D f.u)|``).

The restored frame tells more. With a vibration, the estimate keeps whichever of the PSF
and its mirror image restores the frame with the sparser gradients, ``||grad r||_1 /
||grad r||_2`` [4]_ (ghost edges and ringing spread them; ``r`` the Wiener restoration,
under the fitted scene and noise, of the periodic component of the first tile's centre, at
most 256 px), then moves the motion by Nelder-Mead to lower that ratio, on a leash to the
likelihood: a penalty ``(dnll / tau)^2``, ``tau = 0.003 n / m`` (about 95 on a 256 px
frame). On the 14 frames with a vibration of ``benchmarks/bench_estimate.py --vibration``
it raised the restoration by 0.0-0.29 dB, never lowered it (the astronaut's vibration
across its drift from -1.06 to -0.81 dB), in 2-7 s (200-600 restorations); in the trials
it moved the likelihood by 0.1-2.2, inside the fit's own uncertainty (about 3 for six
parameters). The same ratio without the leash, choosing among distant candidates, lost up
to 1.3 dB, and fitting the vibration to it alone up to 5 dB (``docs/estimate.md``).

Model choice and confidence
---------------------------
Natural scenes are not Gaussian, so the likelihood's curvature overstates the
information; every log-likelihood difference and standard error is scaled by the
dispersion ``phi = mean((P / M - 1)^2) m`` of the fit (1 for a Gaussian scene). A drift
is kept when it lowers the scaled ``2 nll`` by more than ``log(n)`` per parameter plus 25
(the BIC, with a margin for the prior's misfit), a vibration likewise against the drift;
otherwise the simpler model is returned with a note. ``sigma`` holds each parameter's
standard error from the scaled expected Fisher information ``m sum (d log M)(d log M)^T``
over every parameter (the scene's and the noise's profiled out: the drift's angle trades
with the scene's anisotropy), ``support`` the scaled BIC gain of each richer model.

Units: pixels, seconds, radians (the result also in degrees). Accuracy (natural frames
of 256 px at 1 % noise, drifts of 6-30 px, ``tests/test_estimate.py``; other sizes and
noises in ``docs/estimate.md``): drift length within 1.4 %, angle within 1.2 deg, the
restoration with the estimate 0.19-0.34 dB below the one with the true motion. With one
vibration (drifts of 8-16 px with 1.5-4 px across or along, 1-3 cycles, at several phases,
on the cameraman and the astronaut): the restoration 0.19-0.56 dB below the true motion's in
13 of 14 cases, and pure drifts get no vibration. The 14th is on the astronaut: a 3 px
vibration of 2.5 cycles along a 16 px drift restores 1.4 dB below, its phase 0.28 rad off
(along a drift ``|H|`` barely sets the phase, and the scene's model puts the likelihood's
maximum there: ``docs/estimate.md``). A weak vibration across a drift can turn the drift's
angle (3.0 deg for 1.5 px at 1 cycle), where it trades with the vibration's frequency and
phase.

The vibration's search
----------------------
The likelihood is many-valleyed in a vibration's frequency and phase, and a scene fitted
under one blur judges another one badly (the scene fitted to a drift alone absorbs much
of a vibration). Two searches run and the better likelihood wins: local fits from 18
starts on a binned spectrum, and the profile likelihood over a grid of 800 vibrations
(4 directions, 5 amplitudes, 8 frequencies, 5 phases), the scene and the noise refitted
at every point, for the drifts that rank best on a coarse grid (each drift also turned by
+-0.2 rad and its length scaled by 0.9 and 1.1, and the fitted drift's length held at 12
directions: a vibration across a drift bends its cepstral peaks, as far as 40 deg, and
blurs their length). At the fitted drift, fast vibrations (5 cycles, whose ``|H|`` is
close to ``|J0(2 pi a f.w)|`` whatever the phase) are also scanned over 12 directions, their
amplitude refined to 0.01 px: their zeros lie ``1 / (2a)`` apart, finer than the grid's
steps. The best points are polished by the joint fit. A vibration under 3/4 of a cycle is
not searched (a curved drift), and one is kept only when its scaled BIC gain exceeds 0.03
per frequency (0.01 for 4 cycles or more, which the smooth scene cannot mimic).

References
----------
.. [1] Whittle, P. "Curve and periodogram smoothing." J. R. Stat. Soc. B 19 (1957):
   38-63.
.. [2] Moisan, L. "Periodic plus smooth image decomposition." J. Math. Imaging Vis. 39
   (2011): 161-179.
.. [3] Cannon, M. "Blind deconvolution of spatially invariant image blurs with phase."
   IEEE Trans. Acoust. Speech Signal Process. 24 (1976): 58-63; Moghaddam, M. E.,
   Jamzad, M. "Motion blur identification in noisy images using mathematical models and
   statistical measures." Pattern Recognit. 40 (2007): 1946-1957.
.. [4] Krishnan, D., Tay, T., Fergus, R. "Blind deconvolution using a normalized sparsity
   measure." Proc. IEEE CVPR (2011): 233-240.
.. [5] Harris, F. J. "On the use of windows for harmonic analysis with the discrete
   Fourier transform." Proc. IEEE 66 (1978): 51-83; Percival, D. B., Walden, A. T.
   Spectral Analysis for Physical Applications. Cambridge (1993), sec. 6.7.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..blas import single_threaded
from .model import Linear, Motion, Vibration
from .periodic import periodic_component

__all__ = ["MotionEstimate", "estimate_motion"]


def _fft():
    """scipy.fft, imported on first use: ``import dynmtf.mtf`` stays quick."""
    from scipy import fft

    return fft


@dataclass(frozen=True)
class MotionEstimate:
    """What :func:`estimate_motion` found.

    Attributes
    ----------
    motion : Motion
        The estimated motion, centred (its PSF's centroid at 0).
    kind : str
        ``"none"``, ``"drift"`` or ``"drift+vibration"``.
    parameters, sigma : dict
        Each parameter and its statistical standard error: ``drift_px`` (length over the
        exposure), ``drift_deg`` (a drift alone: its axis, in ``[0, 180)``, its sign is not
        seen; with a vibration: its direction in ``[0, 360)``, as the mirror test chose),
        ``vibration_px``, ``vibration_hz``, ``vibration_phase_deg``, ``vibration_deg``;
        ``noise`` (the frame's noise, its units) and ``beta`` (the scene's spectral slope).
        ``sigma`` is the likelihood's own error (on frames of the model's own scene, within
        4-45 % of the spread over noise) and leaves out the bias of the scene's model: on
        natural frames the angle's error was up to 5.5 sigma (1.2 deg at 6 px), the
        length's up to 7 sigma (``docs/estimate.md``).
    support : dict
        The scaled BIC gain of each richer model over the simpler one (``"drift"``
        against no blur, ``"vibration"`` against the drift): above 0 the data prefer it.
    notes : tuple of str
        What the frame cannot tell and what was left out.
    dispersion : float
        ``phi``, the fit's dispersion (1 for a Gaussian scene; see the module doc).
    starts : int
        The local fits the search ran.

    Examples
    --------
    >>> e = MotionEstimate(Motion(1.0, Linear(6.0)), "drift", {"drift_px": 6.0}, {}, {}, ())
    >>> e.motion.linear.velocity, e.kind
    (6.0, 'drift')
    """

    motion: Motion
    kind: str
    parameters: dict[str, float]
    sigma: dict[str, float]
    support: dict[str, float]
    notes: tuple[str, ...]
    dispersion: float = 1.0
    starts: int = field(default=0, compare=False)

    def scene_toml(self, description: str = "estimated blind by dynmtf estimate") -> str:
        """The estimate as a scene file for ``dynmtf restore --scene``.

        Parameters
        ----------
        description : str

        Returns
        -------
        str

        Examples
        --------
        >>> e = MotionEstimate(Motion(1.0, Linear(6.0)), "drift", {}, {}, {}, ())
        >>> print(e.scene_toml().splitlines()[1])
        exposure_s = 1.0
        """
        from .fit import scene_toml

        return scene_toml(self.motion, description)


# ------------------------------------------------------------------------ the data
#: The side of the tiles whose periodograms are averaged (Welch), px.
TILE = 512
#: Frames with a side shorter than this get a note: the estimate is weak across it (a
#: 2552 x 68 strip blurred by 12 px at 33 degrees gave no blur).
_SHORT_SIDE = 128
#: At most this many tiles along each axis (16 in all), spread over the frame.
_TILES_PER_AXIS = 4


def _tile_starts(n: int, t: int) -> list[int]:
    k = min(_TILES_PER_AXIS, -(-n // t))  # overlapping where the side is not a multiple
    if k <= 1:
        return [(n - t) // 2]
    return [round(i * (n - t) / (k - 1)) for i in range(k)]


def _plane(frame) -> tuple[np.ndarray, int]:
    """The checked frame (not converted) and the number of its colour channels averaged
    (an alpha channel is left out)."""
    a = np.asarray(frame)
    if a.dtype == object or not (
        np.issubdtype(a.dtype, np.number) or np.issubdtype(a.dtype, np.bool_)
    ):
        raise ValueError(f"frame must be a numeric array, got dtype {a.dtype}")
    if np.iscomplexobj(a):
        raise ValueError("frame must be real, got a complex array")
    colour = 0
    if a.ndim == 3:
        c = a.shape[-1]
        if not 1 <= c <= 4:
            raise ValueError(
                f"frame must be (H, W) or (H, W, C) with 1-4 channels last, got shape "
                f"{a.shape} (channels first? move them last)"
            )
        colour = {1: 1, 2: 1, 3: 3, 4: 3}[c]  # grey + alpha, RGB + alpha: alpha left out
    elif a.ndim != 2:
        raise ValueError(f"frame must be (H, W) or (H, W, C), got shape {a.shape}")
    if min(a.shape[:2]) < 64:
        raise ValueError(
            f"frame must be at least 64 x 64 pixels to estimate a blur, got {a.shape[:2]}"
        )
    return a, colour


def _valid_mask(a: np.ndarray, colour: int) -> np.ndarray:
    """Finite and, in an integer frame, below the type's maximum (saturated)."""
    planes = a[..., :colour] if colour else a[..., None]
    if np.issubdtype(a.dtype, np.integer):
        return np.all(planes < np.iinfo(a.dtype).max, axis=-1)
    if np.issubdtype(a.dtype, np.bool_):
        return np.ones(a.shape[:2], bool)
    return np.all(np.isfinite(planes), axis=-1)


def _trimmed(valid: np.ndarray, plane: np.ndarray) -> tuple[slice, slice]:
    """The rows and columns left after trimming, from each side, those less than half
    valid (a nodata border, a strip of saturated sky) or constant (a black frame)."""

    def varies(axis):  # fmax/fmin pass over NaN
        return np.fmax.reduce(plane, axis=axis) > np.fmin.reduce(plane, axis=axis)

    rows = (valid.mean(axis=1) >= 0.5) & varies(1)
    cols = (valid.mean(axis=0) >= 0.5) & varies(0)
    if not rows.any() or not cols.any():
        return slice(0, 0), slice(0, 0)
    r = np.flatnonzero(rows)
    c = np.flatnonzero(cols)
    return slice(r[0], r[-1] + 1), slice(c[0], c[-1] + 1)


def _filled(t: np.ndarray, ok: np.ndarray) -> np.ndarray:
    """``t`` with its invalid pixels filled by their neighbours' weighted mean (normalised
    Gaussian convolution, 2 px), the rest by the tile's mean: a hole filled with a
    constant would add white power to the periodogram."""
    if ok.all():
        return t
    from scipy import ndimage

    base = np.where(ok, t, 0.0)
    w = ndimage.gaussian_filter(ok.astype(np.float64), 2.0)
    num = ndimage.gaussian_filter(base, 2.0)
    fill = np.where(w > 1e-3, num / np.maximum(w, 1e-3), t[ok].mean())
    return np.where(ok, t, fill)


#: An invalid patch of this many pixels or more (a clipped bright roof, a cloud's
#: saturated core, a nodata hole) is a hole, avoided by the tiles: filled, its edges are
#: sharp where the frame's are blurred, and they fill the blur's zeros. (The camera, 12 px,
#: its brightest 4 % clipped: no blur found with the hole filled, 11.9 px with it avoided.)
_HOLE = 64


def _holes(valid: np.ndarray) -> np.ndarray:
    """The invalid pixels that belong to holes (connected patches of :data:`_HOLE` pixels or
    more); isolated ones are filled (:func:`_filled`)."""
    if valid.all():
        return np.zeros(valid.shape, bool)
    from scipy import ndimage

    labels, n = ndimage.label(~valid)
    sizes = np.bincount(labels.ravel(), minlength=n + 1)
    big = sizes >= _HOLE
    big[0] = False
    return big[labels]


def _clean_window(holes: np.ndarray, th: int, tw: int) -> tuple[int, int, int, int] | None:
    """``(y0, x0, h, w)``: the largest window of ``holes``'s frame, of the shape ``th x tw``
    scaled (sides down to 64 px), that holds no hole pixel, the one nearest the centre;
    None when none does."""
    area = np.pad(np.cumsum(np.cumsum(holes, 0, dtype=np.int64), 1), ((1, 0), (1, 0)))
    H, W = holes.shape
    k = 1.0
    while min(th, tw) * k >= 64:
        wh, ww = int(th * k), int(tw * k)
        count = area[wh:, ww:] - area[:-wh, ww:] - area[wh:, :-ww] + area[:-wh, :-ww]
        ys, xs = np.nonzero(count == 0)
        if ys.size:
            i = np.argmin(np.hypot(ys - (H - wh) / 2, xs - (W - ww) / 2))
            return int(ys[i]), int(xs[i]), wh, ww
        k *= 0.9
    return None


def _tiles(frame, tile: int = TILE):
    """The frame's tiles (at most 16 of ``tile`` px) as float64 luminance scaled to unit
    standard deviation, with invalid pixels filled: ``(tiles, scale, notes)``. Only the
    tiles are converted, never the whole frame."""
    a, colour = _plane(frame)
    valid = _valid_mask(a, colour)
    rs, cs = _trimmed(valid, a[..., 0] if colour else a)
    notes = []
    h, w = rs.stop - rs.start, cs.stop - cs.start
    if min(h, w) < 64:
        if valid.mean() >= 0.5:
            raise ValueError(
                "frame is constant, or varies over less than 64 x 64 pixels: it holds no "
                "structure to measure a blur from"
            )
        raise ValueError(
            f"only {valid.mean():.0%} of the frame's pixels are valid (finite, not "
            f"saturated), and they leave no 64 x 64 region; need at least half"
        )
    if (h, w) != valid.shape:
        notes.append(
            f"rows {rs.start}-{rs.stop - 1} and columns {cs.start}-{cs.stop - 1} used: "
            "the border beyond them is mostly invalid or constant"
        )
    inner = valid[rs, cs]
    frac = float(inner.mean())
    if frac < 0.5:
        raise ValueError(
            f"only {frac:.0%} of the frame's pixels are valid (finite, not saturated); "
            "need at least half"
        )
    if frac < 1.0:
        notes.append(
            f"{1 - frac:.1%} of the pixels were invalid (not finite or saturated) and were "
            "filled from their neighbours"
            + ("; with more than 5 % filled the estimate is less sure" if frac < 0.95 else "")
        )
    th, tw = min(h, tile), min(w, tile)
    boxes = [
        (rs.start + y0, cs.start + x0, th, tw)
        for y0 in _tile_starts(h, th)
        for x0 in _tile_starts(w, tw)
    ]
    boxes, note = _hole_free(boxes, valid, rs, cs)
    if note:
        notes.append(note)
    tiles = []
    for y0, x0, bh, bw in boxes:
        ys, xs = slice(y0, y0 + bh), slice(x0, x0 + bw)
        t = np.asarray(a[ys, xs], dtype=np.float64)
        if colour:
            t = t[..., :colour].mean(axis=-1)
        tiles.append(_filled(t, valid[ys, xs]))
    # scaled by the largest value first: the deviation of values near 1e300 (or 1e-300)
    # would overflow (underflow) in float64
    big = max(float(np.max(np.abs(t))) for t in tiles)
    if big > 0:
        tiles = [t / big for t in tiles]
    dev = float(np.std(np.concatenate([t.ravel() for t in tiles])))
    if not dev > 0:
        raise ValueError("frame is constant: it holds no structure to measure a blur from")
    tiles = [t / dev for t in tiles]
    scale = big * dev
    return tiles, scale, notes


#: The largest frame (pixels) searched for a window free of holes when every tile holds one
#: (its labels and summed-area table take 12 bytes a pixel).
_WINDOW_SEARCH_PIXELS = 2048 * 2048


def _hole_free(boxes, valid: np.ndarray, rs: slice, cs: slice):
    """``(boxes, note)``: the tiles ``(y0, x0, h, w)`` without the holes (:func:`_holes`):
    those of ``boxes`` that hold none, or, when every one does, the largest window of
    the trimmed frame ``valid[rs, cs]`` that holds none (one tile: a frame of one tile, or
    all of them holed); ``boxes`` as they are when no window of 64 px is free. The holes are
    found once over the trimmed frame (a patch across two tiles is one patch), over each
    tile alone in a frame beyond :data:`_WINDOW_SEARCH_PIXELS`."""
    whole = (rs.stop - rs.start) * (cs.stop - cs.start) <= _WINDOW_SEARCH_PIXELS
    holes = _holes(valid[rs, cs]) if whole else None

    def holed(y0, x0, h, w) -> bool:
        if holes is None:
            return bool(_holes(valid[y0 : y0 + h, x0 : x0 + w]).any())
        return bool(
            holes[y0 - rs.start : y0 - rs.start + h, x0 - cs.start : x0 - cs.start + w].any()
        )

    bad = [holed(*b) for b in boxes]
    if not any(bad):
        return boxes, None
    if not all(bad):
        kept = [b for b, out in zip(boxes, bad, strict=True) if not out]
        return kept, (
            f"{len(boxes) - len(kept)} of {len(boxes)} tiles were left out: they hold patches "
            f"of {_HOLE} or more invalid pixels (saturated or missing)"
        )
    if holes is None:
        return boxes, (
            "every tile holds patches of invalid pixels (saturated or missing): they were "
            "filled, and the blur's zeros are shallower for it"
        )
    window = _clean_window(holes, boxes[0][2], boxes[0][3])
    if window is None:
        return boxes, (
            "the frame holds patches of invalid pixels (saturated or missing) everywhere: "
            "they were filled, and the blur's zeros are shallower for it"
        )
    y0, x0, h, w = window
    return [(rs.start + y0, cs.start + x0, h, w)], (
        f"patches of {_HOLE} or more invalid pixels (saturated or missing) were avoided: the "
        f"spectrum was measured on the {h} x {w} window at row {rs.start + y0}, column "
        f"{cs.start + x0}"
    )


def _tukey(n: int, alpha: float) -> np.ndarray:
    """The Tukey (tapered cosine) window of ``n`` points, a cosine over ``alpha n / 2`` at
    each end (Harris 1978)."""
    x = np.arange(n) / (n - 1)
    edge = 0.5 * alpha
    w = np.ones(n)
    lo, hi = x < edge, x > 1 - edge
    w[lo] = 0.5 * (1 - np.cos(math.pi * x[lo] / edge))
    w[hi] = 0.5 * (1 - np.cos(math.pi * (1 - x[hi]) / edge))
    return w


def _inflation(w: np.ndarray) -> float:
    """``n sum(w^4) / sum(w^2)^2``: how much a taper ``w`` inflates the variance of a
    periodogram's smoothed values (Percival & Walden 1993, sec. 6.7), so how far a tapered
    periodogram's Whittle curvature overstates the information (1 untapered)."""
    return float(w.size * np.sum(w**4) / np.sum(w**2) ** 2)


class _Spectrum:
    """The frame's periodogram on the half plane: the mean over up to 16 tiles of their
    periodic components' periodograms, averaged in ``block x block`` bins."""

    def __init__(self, tiles, block: int = 1, taper: float | None = None):
        th, tw = tiles[0].shape
        power = np.zeros((th, tw))
        if taper is None:
            window, norm, self.inflation = None, th * tw, 1.0
        else:
            wy, wx = _tukey(th, taper), _tukey(tw, taper)
            window = np.outer(wy, wx)
            norm = float(np.sum(window * window))
            self.inflation = _inflation(wy) * _inflation(wx)
        for t in tiles:
            t = t - t.mean()
            p = periodic_component(t) if window is None else t * window
            power += np.abs(_fft().fft2(p)) ** 2 / norm
        self.power = power / len(tiles)  # full plane, for the cepstrum
        self.tiles = len(tiles)
        self.shape = (th, tw)
        self._bin(block)

    def _bin(self, b: int) -> None:
        self.block = b
        h, w = self.shape
        hb, wb = h // b * b, w // b * b
        fy, fx = _fft().fftfreq(h), _fft().fftfreq(w)
        order_y, order_x = np.argsort(fy)[:hb], np.argsort(fx)[:wb]
        pw = self.power[np.ix_(order_y, order_x)]
        self.m = b * b * self.tiles
        pb = pw.reshape(hb // b, b, wb // b, b).mean(axis=(1, 3))
        gy = fy[order_y].reshape(-1, b).mean(axis=1)
        gx = fx[order_x].reshape(-1, b).mean(axis=1)
        gy, gx = np.meshgrid(gy, gx, indexing="ij")
        f = np.hypot(gx, gy)
        keep = (f >= 2.0 / min(h, w)) & ((gy > 0) | ((gy == 0) & (gx > 0)))
        keep &= (np.abs(gx) < 0.5 - 0.5 * b / w) & (np.abs(gy) < 0.5 - 0.5 * b / h)
        self.fx, self.fy, self.p = gx[keep], gy[keep], pb[keep]
        self.f0 = 1.0 / max(h, w)
        self.logf2 = np.log(self.fx**2 + self.fy**2 + self.f0**2)
        self.harmonics = _harmonics(self.fx, self.fy, self.logf2)
        self.n = self.p.size * self.m

    def binned(self, b: int) -> _Spectrum:
        """A copy averaged in ``b x b`` bins (fewer frequencies: a quicker search)."""
        other = object.__new__(_Spectrum)
        other.power, other.tiles, other.shape = self.power, self.tiles, self.shape
        other.inflation = self.inflation
        other._bin(b)
        return other


# ------------------------------------------------------------------------ the model
#: The scene's anisotropy: harmonics 2 and 4 of the direction, each with a level and a
#: slope in ``log |f|`` (about 0.1 cycles/px). Measured on 6 px drifts on the camera, the
#: angle's error was 2.4 deg with harmonic 2 alone, 1.7 with 2 and 4, 1.2 with slopes.
_ORDERS = (2, 4)
_K = 4 * len(_ORDERS)


def _harmonics(fx, fy, logf2) -> np.ndarray:
    phi = np.arctan2(fy, fx)
    rows = []
    for k in _ORDERS:
        rows += [np.cos(k * phi), np.sin(k * phi)]
    t = 0.5 * logf2 - math.log(0.1)
    return np.stack(rows + [r * t for r in rows])


_NUISANCE = 3 + _K  # log A, beta, the harmonics' weights, log sigma^2


def _scene_power(x, logf2, harmonics) -> np.ndarray:
    """``S(f)``, the scene's power spectrum of the parameters ``x`` (see the module doc),
    from ``log(|f|^2 + f0^2)`` and the direction's harmonics at the same frequencies."""
    weights = np.asarray(x[2 : _NUISANCE - 1])
    return np.exp(x[0] - 0.5 * x[1] * logf2 + np.tensordot(weights, harmonics, 1))


class _Model:
    """A parameter vector -> the expected periodogram, for one kind of motion."""

    def __init__(self, spec: _Spectrum, kind: str, exposure: float):
        self.spec, self.kind, self.te = spec, kind, exposure
        self._cache = None

    def _drift_h2(self, length: float, angle: float):
        """``sinc^2(L f.u)`` and its derivatives in ``L`` and the angle."""
        s = self.spec
        c, sn = math.cos(angle), math.sin(angle)
        q = s.fx * c + s.fy * sn
        z = length * q
        pz = math.pi * z
        zero = z == 0
        safe = np.where(zero, 1.0, z)
        sinc = np.where(zero, 1.0, np.sin(pz) / (math.pi * safe))
        dsinc = np.where(zero, 0.0, (np.cos(pz) - sinc) / safe)
        common = 2.0 * sinc * dsinc
        dq = -s.fx * sn + s.fy * c
        return sinc * sinc, (common * q, common * length * dq)

    def motion(self, x) -> Motion | None:
        if self.kind == "none":
            return None
        length, angle = x[_NUISANCE], x[_NUISANCE + 1]
        lin = Linear(length / self.te, angle)
        if self.kind == "drift":
            return Motion(self.te, lin)
        amp, cycles, phase, vangle = x[_NUISANCE + 2 : _NUISANCE + 6]
        vib = Vibration(abs(amp), abs(cycles) / self.te, phase, vangle)
        return Motion(self.te, lin, [vib])

    def h2(self, x, grad: bool = False):
        """``|H|^2`` at the spectrum's frequencies (and, for a drift, its derivatives in
        the length and the angle)."""
        s = self.spec
        if self.kind == "none":
            return (1.0, ()) if grad else 1.0
        if self.kind == "drift":
            key = (x[_NUISANCE], x[_NUISANCE + 1])
            if self._cache is None or self._cache[0] != key:  # the scene's steps reuse it
                self._cache = (key, self._drift_h2(*key))
            h2, dh2 = self._cache[1]
            return (h2, dh2) if grad else h2
        h = self.motion(x).otf(s.fx, s.fy, tol=1e-6)
        h2 = h.real**2 + h.imag**2
        return (h2, None) if grad else h2

    def expected(self, x) -> np.ndarray:
        return self._parts(x)[0]

    def _parts(self, x, grad: bool = False):
        s = self.spec
        lnoise = x[_NUISANCE - 1]
        scene = _scene_power(x, s.logf2, s.harmonics)
        h2 = self.h2(x, grad)
        if grad:
            h2, dh2 = h2
            return h2 * scene + math.exp(lnoise), scene, h2, dh2
        return h2 * scene + math.exp(lnoise), scene, h2, None

    def nll(self, x) -> float:
        m = self.expected(x)
        return float(self.spec.m * np.sum(np.log(m) + self.spec.p / m))

    def nll_grad(self, x):
        """The negative log-likelihood and its gradient (analytic in the scene, the noise
        and a drift; by forward differences in a vibration's parameters)."""
        s = self.spec
        x = np.asarray(x, float)
        model, scene, h2, dh2 = self._parts(x, grad=True)
        value = float(s.m * np.sum(np.log(model) + s.p / model))
        w = s.m * (model - s.p) / (model * model)
        hs = h2 * scene
        g = np.empty(x.size)
        g[0] = np.sum(w * hs)
        g[1] = -0.5 * np.sum(w * hs * s.logf2)
        g[2 : _NUISANCE - 1] = s.harmonics @ (w * hs)
        g[_NUISANCE - 1] = np.sum(w) * math.exp(x[_NUISANCE - 1])
        if dh2 is not None:
            for i, d in enumerate(dh2):
                g[_NUISANCE + i] = np.sum(w * scene * d)
        else:
            for i in range(_NUISANCE, x.size):  # forward differences: half the OTFs
                step = _STEPS[i - _NUISANCE]
                up = x.copy()
                up[i] += step
                g[i] = (self.nll(up) - value) / step
        return value, g

    def dispersion(self, x) -> float:
        r = self.spec.p / self.expected(x) - 1.0
        return float(np.mean(r * r) * self.spec.m)


#: Finite-difference steps of a vibration model's motion parameters (length px, angle
#: rad, amplitude px, cycles, phase rad, angle rad): with central differences 1e-4
#: agreed with 1e-5 to 1e-4 of the gradient, where 1e-3 was 13 % off in the amplitude.
_STEPS = (1e-4,) * 6


#: L-BFGS-B's relative stop on the mean negative log-likelihood per datum. Its default,
#: 2.2e-9, is relative to a value that depends on the frame's scale; on unit-scaled tiles
#: it doubled the iterations. 1e-8 is a change of ~1e-8 n in the likelihood (n ~ 3e4
#: data: far below its 0.5 per parameter's standard error).
_FTOL = 1e-8


def _minimise(model: _Model, x0, bounds, maxiter: int = 15000):
    scale = 1.0 / model.spec.n

    def fun(x):
        value, grad = model.nll_grad(x)
        return value * scale, grad * scale

    from scipy import optimize  # ~0.3 s to import: only when estimating

    res = optimize.minimize(
        fun,
        np.asarray(x0, float),
        jac=True,
        method="L-BFGS-B",
        bounds=bounds,
        options={"maxiter": maxiter, "ftol": _FTOL},
    )
    return res.x, res.fun / scale


def _nuisance_start(spec: _Spectrum) -> list[float]:
    hi = spec.p[np.hypot(spec.fx, spec.fy) > 0.4]
    noise = float(np.median(hi)) if hi.size else float(np.median(spec.p)) * 1e-3
    lo = np.hypot(spec.fx, spec.fy) < 0.05
    a = float(np.log(np.median(spec.p[lo]))) + 0.5 * 2.0 * float(np.median(spec.logf2[lo]))
    return [a, 2.0, *([0.0] * _K), math.log(max(noise, 1e-30))]


_NUISANCE_BOUNDS = [(-80, 80), (0.0, 6.0), *([(-3, 3)] * _K), (-80, 80)]


def _cepstral_peaks(spec: _Spectrum, max_length: float, count: int) -> list[tuple[float, float]]:
    """(length, angle) at the cepstrum's most negative local minima, one per +-pair."""
    c = np.real(_fft().ifft2(np.log(spec.power + 1e-12 * spec.power.mean())))
    c = _fft().fftshift(c)
    h, w = c.shape
    yy, xx = np.mgrid[:h, :w]
    yy, xx = yy - h // 2, xx - w // 2
    r = np.hypot(xx, yy)
    ok = (r >= 2.5) & (r <= max_length) & ((yy > 0) | ((yy == 0) & (xx > 0)))
    from scipy import ndimage

    local = c == ndimage.minimum_filter(c, size=3)
    idx = np.flatnonzero((ok & local).ravel())
    idx = idx[np.argsort(c.ravel()[idx])][:count]
    return [(float(r.flat[i]), math.atan2(yy.flat[i], xx.flat[i])) for i in idx]


# ---------------------------------------------------------------------- the search
#: A drift shorter than this (px) puts its first zero past the corner of the spectrum.
MIN_DRIFT = 1.5
#: The scaled BIC gain a richer model needs to be kept (a margin for the prior's misfit).
MARGIN = 25.0
_DRIFT_BOUNDS = 0.3  # rad either side of a start's angle


def _drift_bounds(angle: float, max_length: float) -> list[tuple[float, float]]:
    """A drift's bounds: its length (px) and its angle about ``angle`` (rad)."""
    return [(1.0, max_length), (angle - _DRIFT_BOUNDS, angle + _DRIFT_BOUNDS)]


#: A vibration is kept when its scaled BIC gain over the drift exceeds this much per
#: frequency of the spectrum, not only the margin: a power-law scene's misfit is structured,
#: and on two pure drifts (12 and 20 px, 256 px frames of 32768 frequencies) a small
#: vibration found by the search gained 60 and 456, and its restoration lost 0.3 and 1.5 dB
#: against the drift alone's; four true vibrations gained 1804-10006 (0.055-0.3 a
#: frequency). 0.03 a frequency is about 980 on those frames.
_VIBRATION_GAIN = 0.03
#: The same for a fast vibration (at least :data:`_FAST_FROM` cycles): its ``J0`` zeros are
#: no trade of the smooth scene's, and the best fast vibration on those two pure drifts gained
#: -31 and -50, where true ones of 1.5-2 px, 5-6 cycles gained 615 and 781 (restored with
#: them -0.29 and -0.26 dB; with the drift alone -1.37 and -1.11).
_FAST_VIBRATION_GAIN = 0.01
_FAST_FROM = 4.0


def _keeps_vibration(support: float, x, spec: _Spectrum) -> bool:
    """Whether a vibration of scaled BIC gain ``support`` over the simpler model is kept:
    over :data:`_VIBRATION_GAIN` (:data:`_FAST_VIBRATION_GAIN` from :data:`_FAST_FROM`
    cycles) per frequency of ``spec``, its amplitude over 0.1 px."""
    fast = abs(x[_NUISANCE + 3]) >= _FAST_FROM
    needed = (_FAST_VIBRATION_GAIN if fast else _VIBRATION_GAIN) * spec.n / spec.m
    return bool(support > needed and abs(x[_NUISANCE + 2]) > 0.1)


def _support(nll_simple: float, nll_rich: float, extra: int, spec: _Spectrum, phi: float):
    """The scaled BIC gain of the richer model (see the module doc)."""
    return 2.0 * (nll_simple - nll_rich) / phi - extra * math.log(spec.n / spec.m) - MARGIN


#: Central-difference steps of ``|H|^2``'s derivatives in a vibration model's motion
#: parameters (length px, angle rad, amplitude px, cycles, phase rad, angle rad), the OTF
#: to 1e-9: its error over the step is ~1e-6, the truncation ~1e-7 of the derivative.
_FISHER_STEPS = (1e-3, 1e-4, 1e-3, 1e-3, 1e-3, 1e-4)


def _log_derivatives(model: _Model, x) -> np.ndarray:
    """``d log M / d x``, one row a parameter, one column a frequency of the spectrum: the
    expected periodogram's derivatives in every parameter (the scene's, the noise's and the
    motion's: analytic for a drift, by central differences of ``|H|^2`` for a vibration)."""
    s = model.spec
    x = np.asarray(x, float)
    expected, scene, h2, dh2 = model._parts(x, grad=True)
    hs = h2 * scene
    rows = [hs, -0.5 * s.logf2 * hs, *(s.harmonics * hs)]
    rows.append(np.full_like(expected, math.exp(x[_NUISANCE - 1])))
    if dh2 is None:  # a vibration's |H|^2 has no analytic derivative here
        dh2 = []
        for i in range(_NUISANCE, x.size):
            up, down = x.copy(), x.copy()
            step = _FISHER_STEPS[i - _NUISANCE]
            up[i] += step
            down[i] -= step
            h_up = model.motion(up).otf(s.fx, s.fy, tol=1e-9)
            h_down = model.motion(down).otf(s.fx, s.fy, tol=1e-9)
            dh2.append((np.abs(h_up) ** 2 - np.abs(h_down) ** 2) / (2 * step))
    rows += [scene * d for d in dh2]
    return np.array(rows) / expected


def _motion_sigma(model: _Model, x, phi: float) -> np.ndarray:
    """Standard errors of the motion's parameters: the inverse of the Whittle likelihood's
    expected Fisher information ``m sum (d log M)(d log M)^T / phi`` over all parameters,
    so the scene's and the noise's are profiled out (the drift's angle trades with the
    scene's anisotropy: held at their fit, the 6 px drift's angle error on a camera frame
    at 3 % noise was 0.36 deg, the spread over noise seeds 0.80, marginal 0.65)."""
    d = _log_derivatives(model, x)
    info = model.spec.m * (d @ d.T) / phi
    try:
        cov = np.linalg.inv(info)
    except np.linalg.LinAlgError:
        return np.full(len(x) - _NUISANCE, math.inf)
    var = np.diag(cov)[_NUISANCE:]
    return np.where(var > 0, np.sqrt(np.abs(var)), math.inf)


def _centred(m: Motion) -> Motion:
    """``m`` with a static offset that puts its PSF's centroid at 0."""
    cx, cy = m.centroid()
    r = math.hypot(cx, cy)
    if r == 0.0:
        return m
    offset = Vibration(r, 0.0, 0.0, math.atan2(-cy, -cx))
    return Motion(m.exposure, m.linear, (*m.vibrations, offset), m.jitter)


def _mirrored(x) -> np.ndarray:
    """The parameters of the drift + vibration ``x``'s mirror image: the path ``-r(t)``, the
    PSF turned by 180 degrees, whose OTF is the conjugate (the same ``|H|``)."""
    z = np.array(x, float)
    z[_NUISANCE + 1] += math.pi  # the drift's direction
    z[_NUISANCE + 4] += math.pi  # the vibration's phase
    return z


def _restored_sparsity(u: np.ndarray, model: _Model, x):
    """``motion -> ||grad r||_1 / ||grad r||_2``, the normalised sparsity of the gradients
    of ``r``, ``u``'s periodic component Wiener-filtered under the motion with ``x``'s scene
    and noise (computed once). A wrong PSF leaves ghost edges and ringing, which spread the
    gradients; the ratio does not reward a blurred ``r`` as the total variation does
    (Krishnan, Tay & Fergus 2011)."""
    h, w = u.shape
    spectrum = _fft().rfft2(periodic_component(u - u.mean()))
    fy, fx = np.broadcast_arrays(_fft().fftfreq(h)[:, None], _fft().rfftfreq(w)[None, :])
    logf2 = np.log(fx**2 + fy**2 + model.spec.f0**2)
    ratio = math.exp(x[_NUISANCE - 1]) / _scene_power(x, logf2, _harmonics(fx, fy, logf2))

    def sparsity(m: Motion) -> float:
        otf = m.otf(fx, fy, tol=1e-6)
        r = _fft().irfft2(spectrum * np.conj(otf) / (np.abs(otf) ** 2 + ratio), s=(h, w))
        dx, dy = np.diff(r, axis=1), np.diff(r, axis=0)
        l1 = np.abs(dx).sum() + np.abs(dy).sum()
        return float(l1 / math.sqrt(np.square(dx).sum() + np.square(dy).sum()))

    return sparsity


#: The sparsity refinement's leash: the penalty ``(dnll / tau)^2`` on a rise ``dnll`` of the
#: likelihood (the scene and noise held), ``tau = _LEASH n / m`` (95 on a 256 px frame). In
#: the trials on the 14 vibration frames the refinement moved the likelihood by 0.1-2.2,
#: inside the fit's own uncertainty (about 3 for six parameters); a leash 3x longer moved
#: it by 1-12 and cost two frames 0.03 and 0.12 dB.
_LEASH = 0.01 / math.sqrt(10.0)
#: The side of the tile's centre that :func:`_sharpest` restores, px.
_SHARPEST_SIDE = 256
#: Nelder-Mead's first steps in the drift + vibration's parameters: length (px), angle
#: (rad), amplitude (px), cycles, phase (rad), angle (rad).
_SIMPLEX = (0.5, 0.03, 0.3, 0.1, 0.3, 0.03)


def _sharpest(u: np.ndarray, model: _Model, x) -> np.ndarray:
    """The drift + vibration ``x`` (or its mirror image) refined to the sharpest restoration of
    ``u``'s centre (:data:`_SHARPEST_SIDE`) within the likelihood's reach.

    ``|H|`` cannot tell a PSF from its mirror image, and sets a vibration's phase against
    its frequency only weakly; the restored frame can. Whichever of ``x`` and its mirror
    image restores ``u`` with the sparser gradients (:func:`_restored_sparsity`) is kept, then
    its motion moved by Nelder-Mead to lower that ratio plus the leash :data:`_LEASH` on the
    likelihood.
    Measured on the 14 frames with a vibration of ``benchmarks/bench_estimate.py
    --vibration``: 0.0-0.29 dB gained on the restoration, never lost, 2-7 s (200-600
    restorations of 256 px); the astronaut's vibration across its drift went from
    -1.06 to -0.81 dB."""
    from scipy import optimize

    # u's centre: the size the refinement was measured on (a 512 px tile's whole: 14 s, not 5)
    y0, x0 = (max(n - _SHARPEST_SIDE, 0) // 2 for n in u.shape)
    u = u[y0 : y0 + _SHARPEST_SIDE, x0 : x0 + _SHARPEST_SIDE]
    sparsity = _restored_sparsity(u, model, x)
    x = np.asarray(x, float)
    s0, s_mirror = sparsity(model.motion(x)), sparsity(model.motion(_mirrored(x)))
    if s_mirror < s0:
        x, s0 = _mirrored(x), s_mirror
    k = _NUISANCE
    nll0 = model.nll(x)
    tau = _LEASH * model.spec.n / model.spec.m

    def objective(p):
        z = np.concatenate([x[:k], p])
        rise = max(0.0, model.nll(z) - nll0)
        return sparsity(model.motion(z)) / s0 + (rise / tau) ** 2

    p0 = x[k:]
    simplex = np.vstack([p0, p0 + np.diag(_SIMPLEX)])
    res = optimize.minimize(
        objective,
        p0,
        method="Nelder-Mead",
        options={"initial_simplex": simplex, "xatol": 1e-3, "fatol": 1e-5, "maxfev": 600},
    )
    return np.concatenate([x[:k], res.x]) if res.fun < 1.0 else x


def _fit_drift(spec: _Spectrum, x_none, te: float, max_length: float):
    """The best drift over the cepstrum's starts: (x, nll, starts tried, the peaks)."""
    model = _Model(spec, "drift", te)
    peaks = _cepstral_peaks(spec, max_length, 3)
    best, tried = None, 0
    for i, (length, angle) in enumerate(peaks):
        # the cepstrum's grid puts the strongest peak within half a pixel
        for start in (length - 0.5, length, length + 0.5) if i == 0 else (length,):
            start = min(max(start, MIN_DRIFT), max_length)
            bounds = _NUISANCE_BOUNDS + _drift_bounds(angle, max_length)
            # the scene first, the drift held: from no blur's scene (a slope steepened to
            # absorb the blur) the first steps in the angle overshoot to a bound
            held = [*_NUISANCE_BOUNDS, (start, start), (angle, angle)]
            x, _ = _minimise(model, [*x_none, start, angle], held)
            x, f = _minimise(model, x, bounds)
            tried += 1
            if best is None or f < best[1]:
                best = (x, f)
    if best is None:
        return None, math.inf, tried, peaks
    return (*best, tried, peaks)


def _vibration_starts(drifts):
    for length, angle in drifts:
        # along the drift, the cycles' valleys lie closer together than across it
        for vangle, cycles_tried in (
            (angle, (0.75, 1.5, 2.25, 3.0)),
            (angle + 0.5 * math.pi, (1.0, 2.5)),
        ):
            for cycles in cycles_tried:
                yield length, angle, [0.25 * length, cycles, 0.5 * math.pi, vangle]


def _fit_vibration(spec: _Spectrum, x_scene, drifts, te: float, max_length: float):
    """The best drift + one vibration: (x, nll, points tried), the better of two searches
    by the full spectrum's likelihood: local fits from a few starts
    (:func:`_fit_vibration_starts`) and the profile likelihood over a grid
    (:func:`_fit_vibration_profile`). Each found cases the other missed (``docs/estimate.md``):
    the starts a 4 px vibration along a drift, whose valley in the frequency and the phase
    is narrower than the grid's steps; the grid a vibration across a drift (the starts'
    scene, fitted to the drift alone, had absorbed the blur) and one of 3 cycles along it."""
    x_a, nll_a, n_a = _fit_vibration_starts(spec, x_scene, drifts, te, max_length)
    x_b, nll_b, n_b = _fit_vibration_profile(spec, x_scene, drifts, te, max_length)
    return (x_a, nll_a, n_a + n_b) if nll_a <= nll_b else (x_b, nll_b, n_a + n_b)


def _fit_vibration_starts(spec: _Spectrum, x_scene, drifts, te: float, max_length: float):
    """The best drift + one vibration from a few starts: (x, nll, starts tried). Each start
    is fitted on the spectrum binned 4 x 4; the best three (ranked on the 2 x 2 binning) are
    refined on the 2 x 2 binning; the likelihood returned is the full spectrum's."""
    coarse = _Model(spec.binned(4), "drift+vibration", te)
    found = []
    for length, angle, vib in _vibration_starts(drifts):
        bounds = _NUISANCE_BOUNDS + _vibration_bounds(angle, max_length)
        x, _ = _minimise(coarse, [*x_scene[:_NUISANCE], length, angle, *vib], bounds, 30)
        found.append((x, angle))
    half = _Model(spec.binned(2), "drift+vibration", te)
    model = _Model(spec, "drift+vibration", te)
    # ranked on the finer spectrum: the coarse one blurs the valleys together
    found.sort(key=lambda t: half.nll(t[0]))
    best = None
    for x0, angle in found[:3]:
        x, _ = _minimise(half, x0, _NUISANCE_BOUNDS + _vibration_bounds(angle, max_length), 100)
        f = model.nll(x)
        if best is None or f < best[1]:
            best = (x, f)
    return (*best, len(found))


class _Held(_Model):
    """The scene and the noise under a motion held fixed: ``|H|^2`` given, the parameter
    vector the nuisances alone (a profile likelihood's inner fit, analytic gradient)."""

    def __init__(self, spec: _Spectrum, h2: np.ndarray):
        super().__init__(spec, "none", 1.0)
        self._h2 = h2

    def h2(self, x, grad: bool = False):
        return (self._h2, ()) if grad else self._h2


#: The profile likelihood's grid of one vibration, relative to a drift: amplitudes (px),
#: cycles over the exposure, phases (0 to pi: a phase and its negative are mirror images
#: of one another, with the same |H|) and directions from the drift's.
_GRID_AMPLITUDE = (1.0, 1.5, 2.25, 3.4, 5.0)
_GRID_CYCLES = (0.75, 1.0, 1.25, 1.5, 2.0, 2.5, 3.0, 4.0)
_GRID_PHASE = tuple(k * math.pi / 4 for k in range(5))
_GRID_ANGLE = tuple(k * math.pi / 4 for k in range(4))
#: Grid points polished by the joint fit (all parameters), best profile likelihood first.
_POLISHED = 4
#: L-BFGS iterations of a grid point's scene (from the drift's: a few suffice to rank; on
#: 96 grid points the ranking was that of the converged fits, each within 8.7 of its
#: likelihood). Fisher scoring to convergence (within 1.3) ranked them alike and changed
#: none of the 16 vibration frames, but cost as much (17 iterations, each a solve).
_HELD_ITERATIONS = 20


#: The coarse grid that ranks the drifts before the fine one: along and across, two
#: amplitudes, three frequencies, two phases.
_SCREEN = ((0.0, 0.5 * math.pi), (1.5, 3.4), (0.75, 1.5, 3.0), (0.0, 0.5 * math.pi))
_FINE = (_GRID_ANGLE, _GRID_AMPLITUDE, _GRID_CYCLES, _GRID_PHASE)
#: Offsets of a drift's angle tried (rad): a vibration across a drift bends its cepstral
#: peak by ~10 deg (12 px at 20 deg + 3 px across: the peak at 31 deg).
_DRIFT_OFFSETS = (-0.2, 0.0, 0.2)
#: Scales of a drift's length tried: the cepstrum's peak is blurred by the vibration too,
#: and the fine grid held at a length 10 % long misses the truth (astronaut, 9 px at 150 deg
#: + 2 px, 1.5 cycles across: from the peak's 9.9 px every polished point stayed in a
#: valley 2200 worse; from 9.0 px all four reached the truth).
_DRIFT_SCALES = (0.9, 1.0, 1.1)
#: Directions of the drift's sweep (rad), held at the drift's fitted length: a vibration
#: across a drift can turn every cepstral peak and the drift's own fit far from the drift
#: (camera, 12 px at 20 deg + 3 px, 1 cycle at 110 deg, phase 2 rad: the fit and the peaks
#: at 52-72 deg, the offsets' reach 11 deg short; at 15 deg the screen's best point beat
#: every held drift's by 460).
_DRIFT_SWEEP = tuple(k * math.pi / 12 for k in range(12))
#: Drifts searched on the fine grid, the best of the coarse one first.
_DRIFTS_FINE = 3


def _held_fit(spec: _Spectrum, x_scene, motion: Motion):
    """``(x, nll)``: the scene and the noise refitted (from ``x_scene``'s) to the frame
    blurred by ``motion`` held fixed, a few L-BFGS iterations (enough to rank motions)."""
    h = motion.otf(spec.fx, spec.fy, tol=1e-6)
    held = _Held(spec, h.real**2 + h.imag**2)
    return _minimise(held, x_scene[:_NUISANCE], _NUISANCE_BOUNDS, _HELD_ITERATIONS)


def _profile_grid(spec: _Spectrum, x_scene, length, angle, te, top, grid=_FINE):
    """The profile likelihood of a drift + one vibration over ``grid`` (angles from the
    drift's, amplitudes, cycles, phases), the drift held at (``length``, ``angle``): at
    each point the scene and the noise are refitted to the motion (from ``x_scene``'s), so
    that no point is judged by a scene fitted to another blur. Returns the ``top[0]`` best
    (nll, parameter vector), amplitudes up to ``top[1]``, and the number of points tried."""
    lin = Linear(length / te, angle)
    found = []
    angles, amplitudes, cycles_tried, phases = grid
    amplitudes = [a for a in amplitudes if a <= top[1]] or [top[1]]
    for dth in angles:
        for amp in amplitudes:
            for cycles in cycles_tried:
                for phase in phases:
                    vib = Vibration(amp, cycles / te, phase, angle + dth)
                    xs, f = _held_fit(spec, x_scene, Motion(te, lin, [vib]))
                    found.append((f, [*xs, length, angle, amp, cycles, phase, angle + dth]))
    found.sort(key=lambda t: t[0])
    return found[: top[0]], len(found)


#: The fast vibrations' stage: many cycles over the exposure, whose ``|H|`` is close to
#: ``|J0(2 pi a f.w)|`` whatever the phase, at the fitted drift. Its zeros lie ``1 / (2a)``
#: apart, so the amplitude must be found to ~0.1 px: a scan, then Brent's method about the
#: best. (The Landsat demo's 2 px, 5 cycles across: at 2.25 px the likelihood was 10 800
#: worse than at 2.0, and the fine grid's amplitudes missed it.)
_FAST_CYCLES = 5.0
_FAST_ANGLES = tuple(k * math.pi / 12 for k in range(12))
_FAST_STEP = 0.25  # px, the scan's
#: The scan's amplitudes, px: up to the largest of the benchmarks' vibrations (a scan to the
#: grid's half of the longest drift, 32 px on a 256 px frame, took 12 s of a 51 s estimate).
_FAST_AMPLITUDE = (1.0, 6.0)
_FAST_REFINED = 2  # scan points refined in the amplitude


def _fast_vibrations(spec: _Spectrum, x_scene, length, angle, te, amp_max):
    """The best fast vibrations at the drift held at (``length``, ``angle``): (nll,
    parameter vector) of the :data:`_FAST_REFINED` best directions, the amplitude refined."""
    from scipy import optimize

    lo, hi = _FAST_AMPLITUDE
    amps = tuple(np.arange(lo, max(min(hi, amp_max), lo) + 1e-9, _FAST_STEP))
    grid = (_FAST_ANGLES, amps, (_FAST_CYCLES,), (0.0,))
    top, tried = _profile_grid(spec, x_scene, length, angle, te, (_FAST_REFINED, amp_max), grid)
    lin = Linear(length / te, angle)
    out = []
    for f0, x0 in top:
        a0, vangle = x0[_NUISANCE + 2], x0[_NUISANCE + 5]

        def profile(a, vangle=vangle):
            vib = Vibration(a, _FAST_CYCLES / te, 0.0, vangle)
            return _held_fit(spec, x_scene, Motion(te, lin, [vib]))

        res = optimize.minimize_scalar(
            lambda a: profile(a)[1],
            bounds=(max(a0 - _FAST_STEP, 0.5), a0 + _FAST_STEP),
            method="bounded",
            options={"xatol": 0.01},
        )
        xs, f = profile(res.x)
        if f < f0:
            out.append((f, [*xs, length, angle, res.x, _FAST_CYCLES, 0.0, vangle]))
        else:
            out.append((f0, x0))
        tried += res.nfev + 1
    return out, tried


def _fit_vibration_profile(spec: _Spectrum, x_scene, drifts, te: float, max_length: float):
    """The best drift + one vibration by the profile likelihood: (x, nll, grid points
    tried). Each drift (duplicates dropped), scaled by each of :data:`_DRIFT_SCALES` and
    turned by each of :data:`_DRIFT_OFFSETS`, and the first drift's length at each direction
    of :data:`_DRIFT_SWEEP`, is ranked by its best point of the coarse grid
    :data:`_SCREEN`; the best
    :data:`_DRIFTS_FINE` are searched on the fine grid (:func:`_profile_grid`), and the first
    drift also for fast vibrations (:func:`_fast_vibrations`), all on the
    spectrum binned 2 x 2; the best :data:`_POLISHED` points of those are polished by the
    joint fit of every parameter there, and the likelihood returned is the full
    spectrum's."""
    half = _Model(spec.binned(2), "drift+vibration", te)
    model = _Model(spec, "drift+vibration", te)
    seen: list[tuple[float, float]] = []
    for length, angle in drifts:
        if any(
            abs(length - l0) < 1.0 and abs(math.remainder(angle - a0, math.pi)) < 0.1
            for l0, a0 in seen
        ):
            continue  # the same drift as one searched already
        seen.append((length, angle))
    amp_max = 0.5 * max_length
    held_drifts = [
        (min(max(scale * length, 1.0), max_length), angle + d)
        for length, angle in seen
        for scale in _DRIFT_SCALES
        for d in _DRIFT_OFFSETS
    ]
    held_drifts += [(seen[0][0], angle) for angle in _DRIFT_SWEEP]
    screened, tried = [], 0
    for held, angle in held_drifts:
        top, n = _profile_grid(half.spec, x_scene, held, angle, te, (1, amp_max), _SCREEN)
        screened.append((top[0][0], held, angle))
        tried += n
    screened.sort(key=lambda t: t[0])
    found = []
    for _, length, angle in screened[:_DRIFTS_FINE]:
        top, n = _profile_grid(half.spec, x_scene, length, angle, te, (_POLISHED, amp_max))
        tried += n
        found += [(f, x, angle) for f, x in top]
    top, n = _fast_vibrations(half.spec, x_scene, *seen[0], te, amp_max)
    tried += n
    found += [(f, x, seen[0][1]) for f, x in top]
    found.sort(key=lambda t: t[0])
    best = None
    for _, x0, angle in found[:_POLISHED]:
        bounds = _NUISANCE_BOUNDS + _vibration_bounds(angle, max_length)
        x, _ = _minimise(half, x0, bounds, 100)
        f = model.nll(x)
        if best is None or f < best[1]:
            best = (x, f)
    return (*best, tried)


#: The fewest cycles over the exposure a vibration is searched with: under 3/4 of a cycle
#: a sinusoid is a curved drift, which one frame does not tell from the scene's own
#: anisotropy (on pure drifts, 12 and 20 px, the search found 0.2-0.6 cycle "vibrations"
#: that raised the likelihood and turned the drift by up to 5 deg).
_MIN_CYCLES = 0.75


def _vibration_bounds(angle: float, max_length: float):
    return [
        *_drift_bounds(angle, max_length),
        (0.0, 0.5 * max_length),
        (_MIN_CYCLES, 20.0),
        (-2 * math.pi, 2 * math.pi),
        (-2 * math.pi, 2 * math.pi),
    ]


def estimate_motion(
    frame,
    exposure: float = 1.0,
    *,
    vibration: bool = False,
    max_length: float | None = None,
) -> MotionEstimate:
    """Estimate the motion that blurred ``frame`` from the frame alone (blind).

    The Whittle likelihood of the frame's periodogram under a power-law scene, white
    noise and the motion's exact OTF is maximised over a drift's length and angle and,
    when ``vibration`` is true and the data support it, over one vibration's amplitude,
    frequency, phase and angle (see :mod:`dynmtf.mtf.estimate`). The estimate is centred
    (its PSF's centroid at 0), so the frame restored with it keeps its geolocation.

    Parameters
    ----------
    frame : (H, W) or (H, W, C) array_like
        The blurred frame, at least 64 x 64 pixels, any real dtype and scale; 1-4
        channels last are averaged (an alpha channel left out). NaN and inf pixels, and
        an integer frame's saturated ones (its type's maximum), are invalid: rows and
        columns less than half valid are trimmed from the borders, patches of 64 or more
        avoided (the tiles that hold one left out, or the largest window that holds none
        used), the rest filled from their neighbours (at least half must be valid).
        Frames over 512 pixels are measured in up to 16 tiles of 512 (only those are
        converted to float64), whose periodograms are averaged.
    exposure : float
        The exposure time, s (> 0): it scales the velocity and the vibration's frequency,
        not the blur.
    vibration : bool
        Also try a drift with one vibration (~40 s more on a 256 x 256 frame, hence off
        by default); kept only when the data support it, its mirror image and phase then
        chosen by the sparsity of the frame each restores [3]_ (see the module doc and
        ``docs/estimate.md``: within 1 dB of the true motion's restoration in 13 of 14
        cases on the cameraman and the astronaut, 1.4 dB below in one on the astronaut (a
        vibration along the drift, its phase off); on the Landsat demo, a 5-cycle
        vibration across a drift, within 0.3 dB).
    max_length : float, optional
        The longest drift searched, px (default a quarter of the tile's smaller side).

    Returns
    -------
    MotionEstimate
        ``kind`` ``"none"`` when the frame shows no blur it can measure (a drift under
        1.5 px, or no gain in the likelihood), with a note.

    Notes
    -----
    Accuracy, measured on natural frames of 256 px blurred by a camera simulation at 1 %
    noise (``tests/test_estimate.py``): drift lengths 6-30 px within 1.4 %, angles within
    1.2 deg, the restoration 0.19-0.34 dB below the true motion's. Cost (this 2-core machine):
    about 1.2 s for a drift on a 256 x 256 frame, 1.0 s on a 512 x 512 one (2 x 2 bins), ~40 s
    with the vibration.

    Examples
    --------
    >>> import numpy as np
    >>> from dynmtf import mtf
    >>> rng = np.random.default_rng(0)
    >>> fy, fx = np.meshgrid(np.fft.fftfreq(160), np.fft.fftfreq(200), indexing="ij")
    >>> shaping = np.maximum(np.hypot(fx, fy), 1 / 200) ** -1.4  # a power-law scene
    >>> sharp = np.fft.ifft2(np.fft.fft2(rng.normal(size=(160, 200))) * shaping).real
    >>> k = np.ones(9) / 9  # a 9 px horizontal drift, made with numpy
    >>> blurred = np.apply_along_axis(np.convolve, 1, sharp, k, "valid")
    >>> blurred += rng.normal(0, 0.01 * blurred.std(), blurred.shape)
    >>> e = estimate_motion(blurred)
    >>> e.kind, round(e.parameters["drift_px"]), round(e.parameters["drift_deg"]) % 180
    ('drift', 9, 0)

    References
    ----------
    .. [1] Whittle, P. "Curve and periodogram smoothing." J. R. Stat. Soc. B 19 (1957):
       38-63.
    .. [2] Moghaddam, M. E., Jamzad, M. "Motion blur identification in noisy images using
       mathematical models and statistical measures." Pattern Recognit. 40 (2007):
       1946-1957.
    .. [3] Krishnan, D., Tay, T., Fergus, R. "Blind deconvolution using a normalized
       sparsity measure." Proc. IEEE CVPR (2011): 233-240.
    """
    with single_threaded():
        return _estimate_motion(frame, exposure, vibration, max_length)


def _estimate_motion(frame, exposure, vibration, max_length) -> MotionEstimate:
    te = _number("exposure", exposure)
    if not (math.isfinite(te) and te > 0):
        raise ValueError(f"exposure must be a positive number of seconds, got {exposure!r}")
    if not math.isfinite(_MAX_CYCLES_SPEED / te):
        raise ValueError(
            f"exposure {te:g} s is too short: the motion's velocity (px/s) and frequency (Hz) "
            "would overflow"
        )
    if not isinstance(vibration, (bool, np.bool_)):
        raise ValueError(f"vibration must be True or False, got {vibration!r}")
    tiles, scale, notes = _tiles(frame)
    spec = _Spectrum(tiles)
    if min(spec.shape) > 320:  # 2 x 2 bins: a 512 px tile at a 256 px tile's cost
        spec = spec.binned(2)
    longest = 0.25 * min(spec.shape)
    if max_length is None:
        max_length = longest
    else:
        max_length = _number("max_length", max_length)
        if not (math.isfinite(max_length) and 2 * MIN_DRIFT <= max_length <= longest):
            raise ValueError(
                f"max_length must be in [{2 * MIN_DRIFT}, {longest:g}] px for this frame "
                f"(a quarter of its {min(spec.shape)} px tile), got {max_length!r}"
            )
    if spec.tiles > 1:
        notes.append(f"the periodograms of {spec.tiles} tiles of {spec.shape} were averaged")
    if min(spec.shape) < _SHORT_SIDE:
        notes.append(
            f"the frame's shorter side is {min(spec.shape)} px: across it the spectrum has "
            f"only {min(spec.shape) // 2} frequencies, and a blur's zeros there are hard to "
            f"resolve (drifts up to {longest:g} px are searched; a side of {_SHORT_SIDE} px "
            "or more is advised)"
        )

    none = _Model(spec, "none", te)
    x_none, nll_none = _minimise(none, _nuisance_start(spec), _NUISANCE_BOUNDS)
    x_drift, nll_drift, tried, peaks = _fit_drift(spec, x_none, te, max_length)
    drift_model = _Model(spec, "drift", te)
    support: dict[str, float] = {}
    x, kind, model = x_none, "none", none
    why_none = None
    if x_drift is None:
        why_none = f"the cepstrum shows no drift between {MIN_DRIFT} and {max_length:g} px"
    else:
        phi = drift_model.dispersion(x_drift)
        support["drift"] = _support(nll_none, nll_drift, 2, spec, phi)
        if support["drift"] > 0 and x_drift[_NUISANCE] >= MIN_DRIFT:
            x, kind, model = x_drift, "drift", drift_model
        elif x_drift[_NUISANCE] < MIN_DRIFT:
            why_none = (
                f"the best drift, {x_drift[_NUISANCE]:.2f} px, is under {MIN_DRIFT} px: "
                "its spectrum cannot be told from a sharp frame's"
            )
        else:
            why_none = "the spectrum shows no drift's zeros: no blur estimated"
    if vibration and peaks and x_drift is not None:
        # a vibration across the drift fills the drift's zeros, so a drift alone may fit
        # worse than no blur: the search starts from the cepstrum's peaks as well
        drifts = [(x_drift[_NUISANCE], x_drift[_NUISANCE + 1]), *peaks[:2]]
        x_scene = x_drift  # its scene: no blur's absorbs the blur in a steep slope
        x_vib, nll_vib, n_vib = _fit_vibration(spec, x_scene, drifts, te, max_length)
        tried += n_vib
        vib_model = _Model(spec, "drift+vibration", te)
        phi_v = vib_model.dispersion(x_vib)
        simpler = nll_drift if kind == "drift" else nll_none
        support["vibration"] = _support(simpler, nll_vib, 4 + 2 * (kind == "none"), spec, phi_v)
        if _keeps_vibration(support["vibration"], x_vib, spec):
            x, kind, model, why_none = x_vib, "drift+vibration", vib_model, None
        else:
            notes.append("a vibration did not improve the fit enough")
    if why_none is not None:
        notes.append(why_none)
    if kind != "none" and _POLISH_TAPER is not None:
        model, x = _tapered_polish(tiles, spec, model, x, max_length)
    phi = model.dispersion(x)
    if kind == "drift+vibration":
        # |H| cannot tell the PSF from its mirror image, nor set the phase well; the
        # restored frame can
        x = _sharpest(tiles[0], model, x)
    est = _result(model, x, kind, phi, support, notes, tried)
    est.parameters["noise"] *= scale  # the tiles were scaled to unit deviation
    return est


#: The final polish's Tukey window: the fraction of each side in its cosine ends (None: no
#: polish). Chosen by the fit polished from the true motion on the 14 vibration frames
#: (``docs/estimate.md``): the mean loss -0.51 dB on the periodic component, -0.60 / -0.31 /
#: -0.26 / -0.25 with 0.1 / 0.25 / 0.5 / 1; the worst -3.05, -3.32 / -1.72 / -1.24 / -0.94.
#: Hann's (1) inflates the variance 3.8 times against 1.83.
_POLISH_TAPER = 0.5


def _tapered_polish(tiles, spec: _Spectrum, model: _Model, x, max_length: float):
    """``(model, x)``: ``x`` (its scene, noise and motion) polished by the likelihood of the
    tiles' Tukey-tapered periodogram, binned as ``spec``, within the search's bounds about
    its angle. Measured against the periodic component alone (``docs/estimate.md``): on 14
    vibration frames 11 restored 0.03-1.66 dB better, two 0.03 and 0.08 dB worse; on 36
    drifts the mean length and angle errors fell by a third at 0.3-1 % noise, the length's
    rose from 1.06 to 1.26 % at 3 %."""
    tapered = _Spectrum(tiles, spec.block, taper=_POLISH_TAPER)
    polish = _Model(tapered, model.kind, model.te)
    angle = x[_NUISANCE + 1]
    if model.kind == "drift":
        bounds = _NUISANCE_BOUNDS + _drift_bounds(angle, max_length)
    else:
        bounds = _NUISANCE_BOUNDS + _vibration_bounds(angle, max_length)
    x, _ = _minimise(polish, x, bounds, 200)
    return polish, x


#: The largest drift (px) or vibration cycles over an exposure that the estimate can reach,
#: with a margin: an exposure must leave ``this / exposure`` finite.
_MAX_CYCLES_SPEED = 1e6


def _number(name: str, value) -> float:
    if isinstance(value, (bool, np.bool_, str, bytes)):
        raise ValueError(f"{name} must be a number, got {value!r}")
    try:
        return float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number, got {value!r}") from None


#: A vibration within this of the drift's axis (rad) is "along" it (the note on what trades):
#: a weak one's direction is weakly determined (2 px, 3 cycles along a 14 px drift: fitted
#: 9.9-10.3 deg off it).
_ALONG = math.radians(15.0)


def _result(model: _Model, x, kind, phi, support, notes, tried) -> MotionEstimate:
    params = {"noise": math.exp(0.5 * x[_NUISANCE - 1]), "beta": float(x[1])}
    sigma: dict[str, float] = {}
    te = model.te
    if kind == "none":
        motion = Motion(te)
    else:
        errs = _motion_sigma(model, x, phi * model.spec.inflation)
        motion = model.motion(x)
        if kind == "drift":  # its sign is not seen: the axis in [0, 180)
            motion = Motion(te, Linear(abs(motion.linear.velocity), motion.linear.angle % math.pi))
        lin = motion.linear
        params["drift_px"] = abs(lin.velocity) * te
        params["drift_deg"] = math.degrees(lin.angle) % 360.0
        sigma["drift_px"] = float(errs[0])
        sigma["drift_deg"] = math.degrees(float(errs[1]))
        if kind == "drift+vibration":
            v = motion.vibrations[0]
            params.update(
                vibration_px=v.amplitude,
                vibration_hz=v.frequency,
                vibration_phase_deg=math.degrees(math.remainder(v.phase, 2 * math.pi)),
                vibration_deg=math.degrees(v.angle) % 360.0,
            )
            sigma.update(
                vibration_px=float(errs[2]),
                vibration_hz=float(errs[3]) / te,
                vibration_phase_deg=math.degrees(float(errs[4])),
                vibration_deg=math.degrees(float(errs[5])),
            )
            notes.append(
                "one exposure sees the distribution of displacements, not the path: the "
                "vibration's frequency and phase trade against each other"
            )
            if abs(math.remainder(v.angle - lin.angle, math.pi)) < _ALONG:
                notes.append(
                    "the vibration is along the drift: the motion is then seen only through "
                    "the distribution of its displacements along that axis, and the drift's "
                    "length trades with the vibration's amplitude and frequency (a 10 px "
                    "drift with 4 px at 2 cycles was estimated 11.6 px with 3.9 px at 2.15)"
                )
        notes.append(
            "the spectrum holds |H| only: the PSF and its mirror image fit alike, so the "
            "drift's sign is not known (its axis is) and the estimate is centred"
        )
        motion = _centred(motion)
    return MotionEstimate(motion, kind, params, sigma, support, tuple(notes), phi, tried)
