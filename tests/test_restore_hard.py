"""Round trips on hard motions: drifts of 5 to 60 px at 0, 30, 45 and 120 degrees, with and
without a vibration across them, on a fields-and-roads mosaic with native-size detail and low noise;
both methods (and RL's plane search), every boundary.

Frames come from :func:`dynmtf.restore.simulate` (a 2x canvas, the path integrated in time, a
linear 'valid' convolution, binning, Poisson + read noise): never from the OTF multiply
the solvers invert. A 60 px drift on a 160 px frame is the hard class: the blur covers
more than a third of the frame. Every case asserts finiteness, the output's range, the
ISNR against the blurred frame and the margins between methods and boundaries. The figures
the margins are sized to (ISNR, dB; measured on this machine) are in ``docs/restore.md``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from dynmtf import mtf
from dynmtf.restore import deconvolve, images, quality, simulate

N = 160
LENGTHS = (5, 12, 60)  # short oblique drifts made the old RL diverge (5 px at 30 deg: -139 dB)
ANGLES = (0, 30, 45, 120)
CASES = [(length, ang, vib) for length in LENGTHS for ang in ANGLES for vib in (False, True)]
CONFIGS = {
    "wiener-masked": dict(method="wiener"),
    "rl-masked": dict(method="rl"),
    "rl-subspace-masked": dict(method="rl", accelerate="subspace"),
    "wiener-reflect": dict(method="wiener", boundary="reflect"),
    "rl-reflect": dict(method="rl", boundary="reflect"),
    "wiener-periodic": dict(method="wiener", boundary="periodic"),
    "rl-periodic": dict(method="rl", boundary="periodic"),
}
_CACHE: dict = {}


def _motion(length, ang, vib):
    vibs = [mtf.Vibration(3.0, 37.0, 0.4, math.radians(ang + 90))] if vib else []
    return mtf.Motion(1.0, mtf.Linear(float(length), math.radians(ang)), vibs)


@pytest.fixture(scope="module")
def canvas():
    return images.mosaic((2 * (N + 70), 2 * (N + 70)), scale=2.0)


def _results(canvas, case):
    """ISNR (dB) and the output's range per configuration, computed once per case."""
    if case not in _CACHE:
        model = _motion(*case)
        sim = simulate(canvas, model, oversample=2, photons=20000, read_noise=2.0, seed=3)
        g, ref = sim.blurred[:N, :N], sim.sharp[:N, :N]
        out = {}
        for name, kw in CONFIGS.items():
            x = deconvolve(g, model, **kw)
            assert x.shape == g.shape and x.dtype == np.float32
            assert np.all(np.isfinite(x)), name
            out[name] = (quality.isnr(ref, g, x), float(x.min()), float(x.max()))
        _CACHE[case] = (out, float(g.min()), float(g.max()))
    return _CACHE[case]


def _id(case):
    length, ang, vib = case
    return f"{length}px-{ang}deg" + ("-vib" if vib else "")


@pytest.mark.parametrize("case", CASES, ids=_id)
def test_masked_restorations_improve_and_agree(canvas, case):
    out, lo, hi = _results(canvas, case)
    rng = hi - lo
    for name in ("wiener-masked", "rl-masked", "rl-subspace-masked"):
        isnr, xmin, xmax = out[name]
        assert isnr >= 2.5, f"{name}: ISNR {isnr:.2f} dB"  # measured >= 3.4 dB
        assert lo - 1.5 * rng <= xmin and xmax <= hi + 2.0 * rng, (name, xmin, xmax)
    # automatic RL within 2 dB of automatic Wiener, or better (measured -1.7 .. +4.1 dB: on
    # short oblique drifts over this piecewise-constant scene RL's TV prior wins)
    assert out["rl-masked"][0] >= out["wiener-masked"][0] - 2.0, out


@pytest.mark.parametrize("case", CASES, ids=_id)
def test_rl_is_non_negative_and_bounded_on_every_boundary(canvas, case):
    """The pixel kernel is non-negative, so RL's estimate stays >= 0 (the data are >= 0: up
    to the shift of 1e-3 of the range that RL applies) and bounded on every boundary."""
    out, lo, hi = _results(canvas, case)
    rng = hi - lo
    for name in ("rl-masked", "rl-subspace-masked", "rl-reflect", "rl-periodic"):
        _, xmin, xmax = out[name]
        assert xmin >= -2e-3 * rng, (name, xmin)
        assert xmax <= hi + 10.0 * rng, (name, xmax)  # measured <= hi + 7.6 range (periodic)


@pytest.mark.parametrize("case", CASES, ids=_id)
def test_the_masked_boundary_is_what_makes_it_right(canvas, case):
    """Periodic and reflect boundaries lose to the masked one: by >= 6.1 dB (periodic) and
    >= 2.2 dB (reflect; 0.7 dB for the 5 px drifts) measured; on oblique drifts the one-shot
    reflect Wiener is worse than the blurred frame (to -17 dB), which the docs and
    ``dynmtf restore`` say."""
    out, lo, hi = _results(canvas, case)
    rng = hi - lo
    length, ang, _ = case
    for method in ("wiener", "rl"):
        masked = out[f"{method}-masked"][0]
        assert masked >= out[f"{method}-periodic"][0] + 3.0, (method, out)
        assert masked >= out[f"{method}-reflect"][0] + (0.3 if length < 12 else 1.0), (method, out)
        for b in ("reflect", "periodic"):
            _, xmin, xmax = out[f"{method}-{b}"]
            assert lo - 12 * rng <= xmin and xmax <= hi + 12 * rng, (method, b, xmin, xmax)
    if ang == 0:  # along the rows the mirror is consistent with the blur: reflect helps
        assert out["wiener-reflect"][0] > 1.0 and out["rl-reflect"][0] > 0.0, out


def test_a_single_bright_pixel_stays_non_negative():
    """A frame holding one bright pixel (the band-limited kernel's negative lobes made RL
    return -7961 on it)."""
    img = np.zeros((64, 64))
    img[32, 32] = 1.0
    for ang in (0, 30, 45, 120):
        model = mtf.Motion(1.0, mtf.Linear(10.0, math.radians(ang)))
        for acc in ("biggs-andrews", "subspace", "none"):
            x = deconvolve(img, model, method="rl", accelerate=acc)
            assert np.all(np.isfinite(x)) and x.min() >= -2e-3 and x.max() <= 50.0, (ang, acc)
