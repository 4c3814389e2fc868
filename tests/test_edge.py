"""The slanted-edge MTF (dynmtf.mtf.measure_edge) on edges made independently of the code.

The frames come from ``tests/edges.py``: a half-plane's exact pixel coverage averaged over
the motion's path (drift and vibration written out here, not dynmtf's model), Poisson
noise. The truth is the path's ``|mean exp(-2 pi i f s)|`` times the square pixel's
aperture along the normal. Tolerances: the largest error measured over the matrix below
(noted per test) with a margin.
"""

from __future__ import annotations

import functools
import math

import numpy as np
import pytest
from scipy.special import erf

from dynmtf.mtf import EdgeMeasurement, find_edges, measure_edge

from . import edges as E

MOTIONS = {
    "sharp": {},
    "drift 15 px": {"drift": 15.0, "drift_angle": 0.3},
    "drift + vibration": {
        "drift": 8.0,
        "drift_angle": math.radians(30),
        "vibrations": [(2.0, 5.0, 0.7, math.radians(115))],
    },
}
#: normals 2-20 degrees off either axis, near the diagonal, in every quadrant
ANGLES = [2, 5, 20, 43, 70, 88, 95, 130, -160]


@functools.cache
def _path(name):
    return E.path(1.0, 500, **MOTIONS[name])


@functools.cache
def _frame(name, deg, n=128):
    rx, ry = _path(name)
    return E.edge_frame((n, n), math.radians(deg), rx, ry)


def _errors(m, name):
    """``(max |MTF - truth| up to Nyquist, angle error in degrees)``."""
    rx, ry = _path(name)
    truth = E.true_mtf(m.frequency, m.normal, rx, ry)
    k = m.frequency <= 0.5
    return float(np.abs(m.mtf - truth)[k].max()), m


def _angle_error(m, deg):
    return abs((math.degrees(m.normal) - deg + 180.0) % 360.0 - 180.0)


# ----------------------------------------------------------------- the frames themselves
def test_the_exact_coverage_is_an_8x_canvas_binned():
    """Exact pixel coverage equals an 8x canvas of exact-area sub-pixels binned to pixels,
    and the trapezoid distribution behind both is a numerical integral of the square."""
    for ang in (0.05, 0.4, 1.2, 2.9):
        a = E.canvas_coverage((20, 22), ang, factor=8)
        b = E.edge_frame((20, 22), ang, [0.0], [0.0], dark=0.0, bright=1.0)
        assert np.abs(a - b).max() < 1e-12
    u = (np.arange(2000) + 0.5) / 2000 - 0.5  # a 2000 x 2000 midpoint rule on the square
    c, s = math.cos(0.35), math.sin(0.35)
    proj = (u[:, None] * c + u[None, :] * s).ravel()
    for x in (-0.6, -0.3, 0.0, 0.2, 0.55):
        assert abs(E.trapezoid_cdf(x, c, s) - np.mean(proj <= x)) < 2e-3


# ---------------------------------------------------------------------------- accuracy
@pytest.mark.parametrize("name", list(MOTIONS))
def test_noise_free_mtf_and_normal(name):
    """Measured 0.0023 (MTF, to Nyquist) and 0.014 degrees (normal) at worst."""
    for deg in ANGLES:
        err, m = _errors(measure_edge(_frame(name, deg), (0, 0, 128, 128)), name)
        assert err < 0.004, (deg, err)
        assert _angle_error(m, deg) < 0.03, deg
        assert not m.truncated


@pytest.mark.parametrize("name", list(MOTIONS))
def test_snr_300_within_a_hundredth(name):
    """The issue's bound: 0.01 to Nyquist at SNR 300 (measured 0.0067 at worst); the normal
    within 0.5 degrees (measured 0.012)."""
    for deg in ANGLES:
        frame = E.poisson(_frame(name, deg), 300.0, seed=deg % 97)
        err, m = _errors(measure_edge(frame, (0, 0, 128, 128)), name)
        assert err < 0.01, (deg, err)
        assert _angle_error(m, deg) < 0.1, deg
        assert 250 < m.snr < 450  # contrast / the estimated noise (dark side quieter)


@pytest.mark.parametrize("name", list(MOTIONS))
def test_snr_60_within_three_hundredths(name):
    """0.03 to Nyquist at SNR 60 on 160 px edges (measured 0.023 at worst over 12 seeds of
    the 15 px drift; 128 px edges reach 0.034); the normal within 0.5 degrees (measured 0.020)."""
    for seed, deg in enumerate((5, 20, 70, -160)):
        frame = E.poisson(_frame(name, deg, 160), 60.0, seed=seed)
        err, m = _errors(measure_edge(frame, (0, 0, 160, 160)), name)
        assert err < 0.03, (deg, err)
        assert _angle_error(m, deg) < 0.5, deg


def test_a_wide_lsf_is_not_cut():
    """A 40 px drift across the edge: its LSF is 40 px wide (a fixed +-20 px window would
    cut it); the support found covers it and the MTF is the truth's to 0.004 (measured
    0.0012)."""
    rx, ry = E.path(1.0, 800, drift=40.0, drift_angle=math.radians(7))
    frame = E.edge_frame((128, 192), math.radians(7), rx, ry)
    m = measure_edge(frame)
    truth = E.true_mtf(m.frequency, m.normal, rx, ry)
    assert m.support[1] - m.support[0] > 38
    assert np.abs(m.mtf - truth)[m.frequency <= 0.5].max() < 0.004


def test_ptf_of_a_symmetric_and_an_asymmetric_blur():
    """The PTF referred to the LSF's centroid: 0 or pi for a drift (a symmetric LSF), and
    the truth's phase for a quarter period of vibration (an asymmetric one), within 0.02
    rad where the MTF exceeds 0.1 (measured 0.0019)."""
    for kw in ({"drift": 9.0, "drift_angle": 0.1}, {"vibrations": [(4.0, 0.25, 0.0, 0.2)]}):
        rx, ry = E.path(1.0, 800, **kw)
        deg = 12.0
        m = measure_edge(E.edge_frame((128, 128), math.radians(deg), rx, ry))
        s = rx * math.cos(m.normal) + ry * math.sin(m.normal)
        h = np.exp(-2j * math.pi * np.outer(m.frequency, s - s.mean())).mean(axis=1)
        k = (m.frequency <= 0.5) & (np.abs(h) > 0.1)
        diff = np.angle(np.exp(1j * (m.ptf - np.angle(h))))
        assert np.abs(diff[k]).max() < 0.02
    assert np.abs(np.angle(h[k])).max() > 0.5  # the vibration's phase is not trivial


def test_figures_of_a_gaussian_edge_and_of_a_ringing_one():
    """RER, FWHM and the noise of a point-sampled Gaussian edge against their closed
    forms; the overshoot and undershoot of an edge with ringing against the ESF's
    extremes."""
    y, x = np.mgrid[0:128, 0:128].astype(float)
    a = math.radians(8)
    d = (x - 63.5) * math.cos(a) + (y - 63.5) * math.sin(a)
    sigma = 1.3
    rng = np.random.default_rng(3)
    edge = 0.5 * (1 + erf(d / (math.sqrt(2) * sigma))) + rng.normal(0, 0.005, d.shape)
    m = measure_edge(edge)
    assert m.rer == pytest.approx(erf(0.5 / (math.sqrt(2) * sigma)), abs=0.005)
    assert m.fwhm == pytest.approx(2 * math.sqrt(2 * math.log(2)) * sigma, rel=0.03)
    assert m.noise == pytest.approx(0.005, rel=0.1)
    assert m.mtf_nyquist == pytest.approx(math.exp(-2 * (math.pi * sigma * 0.5) ** 2), abs=0.01)
    assert m.mtf_nyquist == pytest.approx(float(np.interp(0.5, m.frequency, m.mtf)), abs=1e-9)
    assert m.overshoot < 0.01 and m.undershoot < 0.01

    def ringing(t):
        return 0.5 * (1 + erf(t / (math.sqrt(2) * 0.8))) + 0.12 * np.sin(t) * np.exp(
            -0.5 * (t / 2.5) ** 2
        )

    fine = np.linspace(-20, 20, 200001)
    m = measure_edge(ringing(d))
    assert m.overshoot == pytest.approx(ringing(fine).max() - 1.0, abs=0.005)
    assert m.undershoot == pytest.approx(-ringing(fine).min(), abs=0.005)


# ------------------------------------------------------------------- what real edges bring
def test_a_tilted_background_and_missing_pixels():
    """A background plane, NaN pixels and saturated ones (left out) do not move the MTF
    beyond 0.004 of the truth (noise-free)."""
    name, deg = "drift + vibration", 20
    y, x = np.mgrid[0:128, 0:128]
    frame = _frame(name, deg) + 0.0015 * x - 0.002 * y
    rng = np.random.default_rng(4)
    holed = frame.copy()
    holed[rng.random(frame.shape) < 0.01] = np.nan
    holed[rng.random(frame.shape) < 0.01] = np.inf
    assert _errors(measure_edge(holed), name)[0] < 0.004
    frame16 = np.round(frame * 40000).astype(np.uint16)
    frame16[rng.random(frame.shape) < 0.01] = 65535  # hot pixels, read as saturated
    m16 = measure_edge(frame16)  # integer frames: saturation at the type's maximum
    assert _errors(m16, name)[0] < 0.004
    assert m16.pixels < 128 * 128


def test_find_edges_picks_the_straight_edge_among_texture():
    rng = np.random.default_rng(5)
    frame = rng.normal(0.5, 0.02, (192, 256))
    frame[:, :128] += 0.15 * np.sin(np.arange(128) / 3.0)[None, :]  # texture, no edge
    edge = _frame("drift 15 px", 20)[:, :]
    frame[32:160, 128:256] = E.poisson(edge, 200.0, seed=1)
    found = find_edges(frame)
    x0, _y0, _x1, _y1 = found[0].roi
    assert x0 >= 128 - 16 and abs(math.degrees(found[0].normal) - 20) < 3
    m = measure_edge(frame)  # roi=None: the best region found
    assert m.roi == found[0].roi and abs(math.degrees(m.normal) - 20) < 0.5


def test_find_edges_reads_a_large_frame_in_bands():
    """A 2048^2 uint16 frame with one edge and saturated, NaN-free holes: the edge is found,
    and the search's peak memory is a few strips of rows, not the frame's float64 copy and
    its nine integral images (524 MiB measured before on such a frame; 35 MiB now, most of
    it the noise estimate's detail coefficients)."""
    import tracemalloc

    h = w = 2048
    rng = np.random.default_rng(2)
    frame = rng.normal(1000.0, 10.0, (h, w))
    edge = _frame("drift 15 px", 20)
    frame[1200 : 1200 + edge.shape[0], 700 : 700 + edge.shape[1]] += 3000.0 * edge
    frame = frame.astype(np.uint16)
    frame[rng.random(frame.shape) < 0.001] = 65535  # saturated: left out and filled
    tracemalloc.start()
    found = find_edges(frame, count=3)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert peak < 48 * 2**20
    x0, y0, x1, _y1 = found[0].roi
    assert 700 - 32 <= x0 and x1 <= 700 + edge.shape[1] + 32 and 1200 - 32 <= y0
    assert abs(math.degrees(found[0].normal) - 20) < 3


@pytest.mark.parametrize(
    ("make", "message"),
    [
        (lambda: np.random.default_rng(0).normal(0, 1, (64, 64)), "no straight edge"),
        (lambda: np.ones((64, 64)), "no straight edge"),
        (lambda: _frame("sharp", 0.3, 64), "from the pixel grid"),
        (lambda: _frame("sharp", 45.0, 64), "from its diagonal"),
        (lambda: np.full((64, 64), np.nan), "valid pixels"),
        (lambda: np.zeros((64, 64, 3)), "one plane"),
        (lambda: np.zeros((64, 64), complex), "real"),
    ],
)
def test_no_usable_edge_is_a_clear_error(make, message):
    with pytest.raises(ValueError, match=message):
        measure_edge(make(), (0, 0, 64, 64))


def test_bad_arguments_are_clear_errors():
    frame = _frame("sharp", 5)
    for roi, message in [((0, 0, 200, 64), "not inside"), ((0, 0, 8, 8), "too small")]:
        with pytest.raises(ValueError, match=message):
            measure_edge(frame, roi)
    with pytest.raises(ValueError, match="four integers"):
        measure_edge(frame, (0, 0, 64))
    with pytest.raises(ValueError, match="frequency must lie"):
        measure_edge(frame, frequency=[0.0, 3.0])
    with pytest.raises(ValueError, match="oversample"):
        measure_edge(frame, oversample=1)
    with pytest.raises(ValueError, match="no straight edge found"):
        measure_edge(np.random.default_rng(1).normal(size=(40, 40)))


def test_the_result_serialises():
    m = measure_edge(_frame("sharp", 5))
    assert isinstance(m, EdgeMeasurement)
    fig = m.figures()
    assert set(fig) >= {"mtf_nyquist", "rer", "overshoot", "fwhm", "noise", "normal_deg"}
    d = m.as_dict()
    assert len(d["esf"]) == len(d["distance"]) and d["frequency"][0] == 0.0


def test_mtf_sigma_is_the_scatter_over_noise_realisations():
    """The propagated standard error against 40 Poisson realisations of one edge: their
    MTF's standard deviation over the mean reported one, 0.79-1.14 (median 1.01) measured
    where the MTF stands clear of its noise; 0 at f = 0 (the MTF is 1 there by
    construction)."""
    rx, ry = E.path(1.0, 500, drift=8.0, drift_angle=math.radians(30))
    frame = E.edge_frame((96, 96), math.radians(20), rx, ry)
    ms = [measure_edge(E.poisson(frame, 100.0, seed=s), (0, 0, 96, 96)) for s in range(40)]
    mtf = np.array([m.mtf for m in ms])
    sigma = np.mean([m.mtf_sigma for m in ms], axis=0)
    f = ms[0].frequency
    k = (f > 0.02) & (f <= 0.45) & (mtf.mean(axis=0) > 5 * sigma)
    ratio = mtf.std(axis=0)[k] / sigma[k]
    assert 0.65 < np.median(ratio) < 1.35 and ratio.min() > 0.5 and ratio.max() < 1.8
    assert sigma[0] < 1e-12


def test_the_noise_floor_of_a_noise_free_frame_spans_every_row():
    # an odd height's last row holds the frame's extreme: the floor 1e-12 x range (the
    # details are 0) counts it, as the whole frame's range did before the bands
    y, x = np.mgrid[0:121, 0:120].astype(float)
    frame = 0.5 * (1 + erf((x - 60 + 0.2 * (y - 60)) / 2.0))
    frame[-1, 5] = 1e4
    best = find_edges(frame, size=32)[0]
    noise = 1e-12 * (frame.max() - frame.min())
    assert best.score == pytest.approx(best.coherence**2 * best.contrast / noise, rel=1e-9)


def _erf_edge(n, deg, blur=1.0):
    """An erf step of ``blur`` px through the centre of an ``n`` x ``n`` frame, its normal
    at ``deg`` degrees (the frames of the reviewer's probes)."""
    y, x = np.mgrid[0:n, 0:n].astype(float)
    a = math.radians(deg)
    d = (x - (n - 1) / 2) * math.cos(a) + (y - (n - 1) / 2) * math.sin(a)
    return 0.5 * (1 + erf(d / (math.sqrt(2.0) * blur)))


@pytest.mark.parametrize(
    "roi",
    [(0, 0, float("inf"), 50), (0, 0, 1e400, 50), (True, 0, 50, 50), (0, np.True_, 50, 50)],
)
def test_a_roi_of_infinities_or_flags_is_the_usual_error(roi):
    # int(inf) raised OverflowError, and True was taken for pixel 1
    with pytest.raises(ValueError, match=r"roi must be four integers \(x0, y0, x1, y1\)"):
        measure_edge(_erf_edge(96, 5.7), roi)


@pytest.mark.parametrize("saturation", [True, False, np.True_])
def test_a_flag_for_the_saturation_is_refused(saturation):
    with pytest.raises(ValueError, match="saturation must be a number or None"):
        measure_edge(_erf_edge(96, 5.7), (0, 0, 96, 96), saturation=saturation)
    with pytest.raises(ValueError, match="saturation must be a number or None"):
        find_edges(_erf_edge(96, 5.7), saturation=saturation)


@pytest.mark.parametrize("scale", [1e300, 1e-300])
def test_the_search_for_edges_is_the_same_in_any_units(scale):
    """The squared gradients of a frame in units of 1e300 overflowed (1e-300: underflowed)
    and the search found nothing; it now works in units of the frame's noise."""
    import warnings

    frame = _erf_edge(96, 5.7) + np.random.default_rng(3).normal(0.0, 0.01, (96, 96))
    ref = find_edges(frame)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no overflow or underflow warning either
        got = find_edges(frame * scale)
        m = measure_edge(frame * scale)
    assert [c.roi for c in got] == [c.roi for c in ref] and got
    for a, b in zip(got, ref, strict=True):
        assert a.normal == pytest.approx(b.normal, abs=1e-9)
        assert a.coherence == pytest.approx(b.coherence, rel=1e-9)
        assert a.score == pytest.approx(b.score, rel=1e-6)
        assert a.contrast == pytest.approx(b.contrast * scale, rel=1e-6)
    assert m.mtf_nyquist == pytest.approx(measure_edge(frame).mtf_nyquist, abs=1e-9)


@pytest.mark.parametrize("deg", [0.0, 45.0, 90.0])
def test_an_edge_on_the_grid_or_its_diagonal_is_named_as_such(deg):
    """The search skips such edges (too few phases for the ESF's bins); without a roi the
    error said "no straight edge found", as for a frame of noise."""
    with pytest.raises(ValueError, match=r"within 1\.5 degrees of the pixel grid or its diagonal"):
        measure_edge(_erf_edge(128, deg))
    with pytest.raises(ValueError, match="no straight edge found"):  # noise stays as it was
        measure_edge(np.random.default_rng(1).normal(size=(128, 128)))


@pytest.mark.parametrize("n", [40, 63])
def test_a_frame_smaller_than_the_regions_is_searched_whole(n):
    """A 40-63 px frame holding a clear edge: the search's 64 px regions did not fit and it
    found nothing while the roi measured it; it now searches regions of the frame's side."""
    frame = _erf_edge(n, 5.7)
    found = find_edges(frame)
    assert [c.roi for c in found] == [(0, 0, n, n)]
    m = measure_edge(frame)
    assert m.roi == (0, 0, n, n)
    assert m.mtf_nyquist == pytest.approx(measure_edge(frame, (0, 0, n, n)).mtf_nyquist)
    with pytest.raises(ValueError, match="too small to search"):
        measure_edge(_erf_edge(15, 5.7))
