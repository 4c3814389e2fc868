"""Numerical stability, input handling, the simulation and the metrics."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import fft as sfft

from dynmtf import mtf
from dynmtf.restore import deconvolve, images, otf_for, quality, reduce, simulate
from dynmtf.restore.boundary import smooth_component_spectrum

PAPER = mtf.Motion(1.0, mtf.Linear(12.0), [mtf.Vibration(8.0, 1.0)])
DRIFT = mtf.Motion(1.0, mtf.Linear(16.0))
METHODS = ["wiener", "rl", "rl-subspace"]


def _deconvolve(image, model, *, method, **kw):
    """``deconvolve``, with ``"rl-subspace"`` for RL accelerated by the plane search."""
    if method == "rl-subspace":
        return deconvolve(image, model, method="rl", accelerate="subspace", **kw)
    return deconvolve(image, model, method=method, **kw)


@pytest.fixture(scope="module")
def frame():
    return simulate(images.camera(), PAPER, oversample=2, photons=4000, read_noise=2.0, seed=2)


@pytest.mark.parametrize("method", METHODS)
def test_exact_otf_zeros_never_divide(method):
    # 128-wide periodic frame, drift of 16 px: zeros exactly at fx = 8k/128, in the exact OTF
    # and in RL's pixel kernel alike (sum_k sinc(16 (f + k)) sinc^2(f + k) = 0 there)
    if method == "wiener":
        otf = DRIFT.otf_grid((128, 128))
    else:
        otf = otf_for(DRIFT, (128, 128), method="rl", boundary="periodic").mean
    assert np.min(np.abs(otf[0, 1:])) < 1e-6
    rng = np.random.default_rng(0)
    src = rng.uniform(0.2, 0.8, (128, 128))
    img = sfft.irfft2(sfft.rfft2(src) * otf, s=(128, 128))
    x = (
        _deconvolve(img, otf, method=method, reg=1e-3)
        if method == "wiener"
        else _deconvolve(img, otf, method=method)
    )
    assert x.dtype == np.float32 and np.all(np.isfinite(x))
    assert quality.psnr(src, x) > quality.psnr(src, img)  # bounded, and better than blurred


@pytest.mark.parametrize("method", METHODS)
def test_constant_frame_stays_constant(method):
    x = _deconvolve(np.full((60, 70), 123.5), PAPER, method=method)
    assert np.allclose(x, 123.5, rtol=3e-6, atol=0)  # measured <= 6.6e-7 (float32)


@pytest.mark.parametrize("method", METHODS)
def test_nan_and_saturated_pixels_are_missing_data(frame, method):
    g = frame.blurred.copy()
    clean = _deconvolve(g, PAPER, method=method)
    bad = g.copy()
    bad[40:60, 50:80] = np.nan
    bad[120:140, 150:170] = 5.0  # saturated at 5.0
    hole = np.zeros(g.shape, bool)
    hole[30:70, 30:100] = True
    hole[110:150, 130:190] = True
    x = _deconvolve(bad, PAPER, method=method, saturation=5.0)
    assert np.all(np.isfinite(x))
    p_clean = quality.psnr(frame.sharp[~hole], clean[~hole], data_range=1)
    p_masked = quality.psnr(frame.sharp[~hole], x[~hole], data_range=1)
    assert p_masked > p_clean - 1.0
    # the saturated value taken as data would ruin the neighbourhood
    naive = _deconvolve(bad, PAPER, method=method, saturation=10.0)
    margin = 1.0 if method == "wiener" else 0.3
    assert quality.psnr(frame.sharp[~hole], naive[~hole], data_range=1) < p_masked - margin


@pytest.mark.parametrize("shape", [(64, 1), (1, 64), (1, 1)])
@pytest.mark.parametrize("method", METHODS)
def test_one_pixel_wide_frames(shape, method):
    """A one-row frame is restored along its row; a blur (28 px along x) wider than the frame
    is a clear error, not a meaningless result."""
    rng = np.random.default_rng(1)
    if shape[1] == 1:
        with pytest.raises(ValueError, match=r"blur spans 28 px along the columns.*frame's 1 px"):
            _deconvolve(rng.uniform(0.3, 0.6, shape), PAPER, method=method)
        return
    x = _deconvolve(rng.uniform(0.3, 0.6, shape), PAPER, method=method)
    assert x.shape == shape and np.all(np.isfinite(x))
    along_y = mtf.Motion(1.0, mtf.Linear(5.0, math.pi / 2))  # a 1-row frame, blur across it
    with pytest.raises(ValueError, match="rows"):
        _deconvolve(rng.uniform(0.3, 0.6, shape), along_y, method=method)


@pytest.mark.parametrize("method", METHODS)
def test_integer_and_float64_inputs_keep_their_scale(frame, method):
    g = np.clip(frame.blurred, 0, 1)
    ref = _deconvolve(g.astype(np.float64), PAPER, method=method, noise_sigma=0.01)
    for dt, scale in ((np.uint8, 254.0), (np.uint16, 65000.0)):
        x = _deconvolve(
            np.round(g * scale).astype(dt), PAPER, method=method, noise_sigma=0.01 * scale
        )
        assert x.dtype == np.float32
        assert np.all(np.isfinite(x))
        assert quality.psnr(ref, x / scale, data_range=1.0) > 30  # same result, own scale


def test_color_frames_are_restored_per_channel(frame):
    g = np.stack([frame.blurred, 0.5 * frame.blurred], axis=-1)
    x = deconvolve(g, PAPER)
    assert x.shape == g.shape
    x0 = deconvolve(frame.blurred, PAPER)
    assert np.allclose(x[..., 0], x0, atol=1e-4)
    assert np.allclose(x[..., 1], 0.5 * x0, atol=1e-3)


def test_no_silent_clip(frame):
    x = deconvolve(frame.blurred * 1000.0 - 300.0, PAPER)
    assert x.max() > 600 and x.min() < -200


def test_values_beyond_float32_range_are_missing(frame):
    """A float64 value that float32 cannot hold is a missing pixel, exactly like a NaN."""
    big, nan = frame.blurred.copy(), frame.blurred.copy()
    big[30:40, 50:60] = 1e300
    nan[30:40, 50:60] = np.nan
    assert np.array_equal(deconvolve(big, PAPER), deconvolve(nan, PAPER))


@pytest.mark.parametrize("n", [9, 70_001, 1_000_000])
def test_the_noise_median_is_numpys(n):
    """The histogram selection behind estimate_noise returns np.median exactly: continuous
    values, heavy ties, a far outlier (one coarse bin holds the median), negatives (in the
    lowest bin), both dtypes."""
    rng = np.random.default_rng(n)
    cases = [np.abs(rng.standard_normal(n)), rng.integers(0, 4, n).astype(float)]
    far = np.abs(rng.standard_normal(n))
    far[:3] = 1e30
    mixed = rng.standard_normal(n) + 0.5  # negatives share the lowest bin
    for v in (*cases, far, mixed):
        for dtype in (np.float32, np.float64):
            w = v.astype(dtype)
            assert reduce.median_nonneg(w) == np.median(w.astype(np.float64))


def test_values_derived_from_a_precomputed_otf_cannot_go_stale():
    """What RL derives from a Transfer made by otf_for (its one row for a blur along the
    rows) is computed once, and its arrays are read-only, so the cache cannot go stale."""
    t = otf_for(PAPER, (64, 64), boundary="masked")
    row = t.row
    assert row is not None and np.array_equal(row, t.mean[0])
    assert t.derived("row", lambda h: 1 / 0) is row
    with pytest.raises(ValueError, match="read-only"):
        t.mean[3] *= 0.5
    with pytest.raises(ValueError, match="WRITEABLE"):
        t.mean.flags.writeable = True


@pytest.mark.parametrize(
    ("image", "model", "kw", "match"),
    [
        (np.zeros((0, 5)), PAPER, {}, "empty"),
        (np.zeros(5), PAPER, {}, "shape"),
        (np.zeros((2, 3, 4, 5)), PAPER, {}, "shape"),
        (np.full((8, 8), np.nan), PAPER, {}, "no valid pixel"),
        (np.zeros((8, 8)), np.full((8, 5), np.nan), {}, "non-finite"),
        (np.zeros((8, 8)), np.full((8, 5), 3.0), {}, "<= 1"),
        (np.zeros((8, 8)), "motion", {}, "model"),
        (np.zeros((8, 8)), PAPER, {"method": "fft"}, "method"),
        (np.zeros((8, 8)), PAPER, {"reg": 0.0}, "reg"),
        (np.zeros((8, 8)), PAPER, {"reg": float("nan")}, "reg"),
        (np.zeros((8, 8)), PAPER, {"boundary": "zero"}, "boundary"),
        (np.zeros((8, 8)), PAPER, {"method": "rl", "iterations": 0}, "iterations"),
        (np.zeros((8, 8)), PAPER, {"method": "rl", "accelerate": "fast"}, "accelerate.*'fast'"),
        (np.zeros((8, 8)), PAPER, {"method": "rl", "accelerate": 2}, "accelerate"),
        (np.array([["a"]]), PAPER, {}, "numeric"),
        (np.zeros((64, 70)), PAPER, {"pad": 100000}, "working domain of .* GiB"),
        (np.zeros((64, 70)), PAPER, {"method": "rl", "iteratons": 3}, "did you mean 'iterations'"),
        (np.zeros((8, 8)), PAPER, {"method": "rl", "iterations": 10**8}, "<= 100000"),
        (np.zeros((64, 70)), otf_for(PAPER, (64, 70)), {"method": "rl"}, "negative weights"),
    ],
)
def test_clear_errors(image, model, kw, match):
    with pytest.raises(ValueError, match=match):
        deconvolve(image, model, **kw)


@pytest.mark.parametrize("method", METHODS)
def test_the_result_is_a_compact_array(method):
    """The restored frame owns its memory (it was a view keeping the working buffer alive)."""
    x = _deconvolve(np.random.default_rng(0).uniform(0.2, 0.8, (60, 70)), PAPER, method=method)
    assert x.flags.c_contiguous and x.flags.owndata


def test_mosaic_scale_keeps_the_feature_size():
    """scale=1: a bigger canvas is a wider area at the same resolution (the same density of
    edges per pixel); by default it is the same scene sampled more finely (half the density
    at twice the size)."""

    def edge_density(img):
        return float(np.mean(np.abs(np.diff(img, axis=1)) > 0.05))

    base = edge_density(images.mosaic((512, 512)))
    assert edge_density(images.mosaic((1024, 1024), scale=1.0)) == pytest.approx(base, rel=0.3)
    assert edge_density(images.mosaic((1024, 1024))) == pytest.approx(base / 2, rel=0.3)
    with pytest.raises(ValueError, match="scale"):
        images.mosaic((64, 64), scale=0.0)


# ------------------------------------------------------------------ simulation
def test_simulate_is_deterministic_and_noise_is_poisson_gaussian():
    scene = images.moon()
    a = simulate(scene, PAPER, photons=1000, read_noise=3.0, seed=4)
    b = simulate(scene, PAPER, photons=1000, read_noise=3.0, seed=4)
    c = simulate(scene, PAPER, photons=1000, read_noise=3.0, seed=5)
    assert np.array_equal(a.blurred, b.blurred)
    assert not np.array_equal(a.blurred, c.blurred)
    clean = simulate(scene, PAPER, photons=None, seed=4).blurred
    resid = a.blurred - clean
    expected = np.mean(np.maximum(clean, 0) / 1000 + (3.0 / 1000) ** 2)
    assert abs(resid.var() / expected - 1) < 0.05
    assert abs(a.noise_sigma**2 / expected - 1) < 0.01


def test_simulate_is_not_the_periodic_otf_multiply():
    """Noise-free frame vs the circular OTF product of the sharp frame: edges differ."""
    sim = simulate(images.camera(), DRIFT, photons=None, seed=0)
    h, w = sim.sharp.shape
    circ = sfft.irfft2(sfft.rfft2(sim.sharp) * DRIFT.otf_grid((h, w)), s=(h, w))
    err = np.abs(circ - sim.blurred)
    interior = err[:, 24:-24].mean()
    border = err[:, :16].mean()
    assert interior < 0.02  # the same physics inside the frame...
    assert border > 5 * interior  # ...but not periodic at the edges
    assert interior > 1e-4  # and not the same discrete model either


def test_simulate_blur_matches_the_model_otf():
    """Independent check of the simulation: its blur, measured from frames, is the model's."""
    rng = np.random.default_rng(9)
    scene = rng.uniform(0, 1, (1024, 1024))
    sim = simulate(scene, PAPER, oversample=2, photons=None)
    g, f = sim.blurred, sim.sharp
    win = np.outer(np.hanning(g.shape[0]), np.hanning(g.shape[1]))
    cross = sfft.rfft2(g * win) * np.conj(sfft.rfft2(f * win))
    power = np.abs(sfft.rfft2(f * win)) ** 2
    fy = sfft.fftfreq(g.shape[0])[:, None]
    fx = sfft.rfftfreq(g.shape[1])[None, :]
    sel = (np.abs(fy) < 0.01) & (fx > 0.01) & (fx < 0.2)  # along the motion, low frequency
    fxx = np.broadcast_to(fx, sel.shape)[sel]
    h_model = np.abs(PAPER.otf(fxx, 0 * fxx))
    h_meas = np.abs(cross[sel]) / power[sel]
    assert np.median(np.abs(h_meas - h_model)) < 0.05


def test_simulate_angled_jitter_has_its_covariance():
    """Jitter of sigma along 45 degrees: the kernel's x-y covariance is sigma^2 / 2 (it was 0:
    the simulator filtered the axes separately)."""
    from dynmtf.restore.simulate import path_kernel

    sigma = 1.5
    k, (cy, cx) = path_kernel(mtf.Motion(1.0, jitter=mtf.Jitter(sigma, math.pi / 4)), 4)
    ys, xs = np.indices(k.shape)
    dx, dy = (xs - cx) / 4, (ys - cy) / 4  # output pixels
    cov = np.array([[np.sum(k * dx * dx), np.sum(k * dx * dy)], [0, np.sum(k * dy * dy)]])
    assert cov[0, 1] == pytest.approx(sigma**2 / 2, rel=0.02)
    assert cov[0, 0] == pytest.approx(sigma**2 / 2, rel=0.02)


def _binned_transfer(model, fx, fy, os_):
    """What a frame binned from an ``os_``-times finer white canvas shows of ``model``: the
    model's OTF averaged over the fine grid's aliases, weighted by the binning box's power,
    ``sum_j |B(f + j)|^2 H(f + j) / sum_j |B(f + j)|^2`` (the sharp reference holds aliases
    that the blur removes). A closed form: independent of the simulator."""

    def box(nu):
        with np.errstate(invalid="ignore", divide="ignore"):
            v = np.sin(np.pi * nu) / (os_ * np.sin(np.pi * nu / os_))
        return np.where(np.abs(nu) < 1e-12, 1.0, v)

    num = den = 0.0
    for jy in range(1 - os_, os_):
        for jx in range(1 - os_, os_):
            w = (np.abs(fx + jx) < os_ / 2) & (np.abs(fy + jy) < os_ / 2)
            w = w * (box(fx + jx) * box(fy + jy)) ** 2
            num = num + w * np.real(model.otf(fx + jx, fy + jy))
            den = den + w
    return num / den


@pytest.mark.parametrize("part", ["gaussian optics", "detector aperture", "jitter at 40 deg"])
def test_simulate_applies_the_static_parts(part):
    """The blur measured from a simulated white-noise frame (cross-spectrum over radial bands)
    is the model's, optics, aperture and angled jitter included (simulate used to drop a
    System's optics and detector, and to filter angled jitter along the axes)."""
    from dynmtf.mtf.system import Detector, GaussianOptics, System

    still = mtf.Motion(1.0)
    model = {
        "gaussian optics": System(still, GaussianOptics(0.8)),
        "detector aperture": System(still, None, Detector(0.5)),
        "jitter at 40 deg": mtf.Motion(1.0, jitter=mtf.Jitter(0.8, 0.7)),
    }[part]
    os_ = 4
    scene = np.random.default_rng(9).uniform(0, 1, (384 * os_, 384 * os_))
    sim = simulate(scene, model, oversample=os_, photons=None)
    g, f = sfft.rfft2(sim.blurred), sfft.rfft2(sim.sharp)
    fy = np.broadcast_to(sfft.fftfreq(sim.sharp.shape[0])[:, None], g.shape)
    fx = np.broadcast_to(sfft.rfftfreq(sim.sharp.shape[1])[None, :], g.shape)
    r = np.hypot(fx, fy)
    for lo, hi in ((0.05, 0.1), (0.1, 0.2), (0.2, 0.3), (0.3, 0.45)):
        sel = (r > lo) & (r < hi)
        w = np.abs(f[sel]) ** 2
        meas = float(np.real(np.sum(g[sel] * np.conj(f[sel]))) / np.sum(w))
        pred = float(np.sum(_binned_transfer(model, fx[sel], fy[sel], os_) * w) / np.sum(w))
        assert meas == pytest.approx(pred, abs=0.025), (lo, meas, pred)  # measured <= 0.015
    assert pred < 0.8  # the static part does blur near Nyquist: the check can fail


def test_simulate_errors():
    with pytest.raises(ValueError, match="scene"):
        simulate(np.zeros(5), PAPER)
    with pytest.raises(ValueError, match="oversample"):
        simulate(np.zeros((64, 64)), PAPER, oversample=1.5)
    with pytest.raises(ValueError, match="smaller"):
        simulate(np.zeros((20, 20)), PAPER)
    with pytest.raises(ValueError, match="photons"):
        simulate(np.zeros((200, 200)), PAPER, photons=-1)


# -------------------------------------------------------------------- metrics
def test_metrics_against_closed_forms():
    rng = np.random.default_rng(3)
    ref = rng.uniform(0, 1, (64, 64))
    ref[0, 0], ref[-1, -1] = 0.0, 1.0
    noisy = ref + 0.1
    assert quality.psnr(ref, noisy) == pytest.approx(20.0)
    assert quality.isnr(ref, ref + 0.2, ref + 0.1) == pytest.approx(10 * math.log10(4))
    err = ref.copy()
    err[:4] += 0.1
    inner, border = quality.border_interior_psnr(ref, err, 4)
    assert math.isinf(inner) or inner > 200
    frac = (64 * 4) / (64 * 64 - 56 * 56)
    assert border == pytest.approx(20 - 10 * math.log10(frac))
    assert quality.ssim(ref, ref) == pytest.approx(1.0)
    assert quality.ssim(ref, noisy * 0 + 0.5) < 0.2
    assert quality.overshoot([0.2, 0.2, 0.9, 0.8, 0.8], 0.2, 0.8) == pytest.approx(0.1 / 0.6)
    assert quality.noise_gain(np.ones((8, 8))) == pytest.approx(1.0)
    m = quality.mtf_nyquist(DRIFT)["before"]
    assert m[0] == pytest.approx(abs(np.sinc(0.5 * 16.0)), abs=1e-12)
    assert m[1] == pytest.approx(1.0)
    step = images.edge((64, 64))
    assert quality.edge_ringing(step, step) == 0.0
    assert quality.edge_ringing(step, step + 0.06) == pytest.approx(0.1)


def test_periodic_plus_smooth_component():
    """Moisan: p = u - s has the interior Laplacian of u and s solves Lap(s) = boundary jumps."""
    rng = np.random.default_rng(0)
    u = rng.uniform(0, 1, (20, 26)) + np.linspace(0, 3, 26)[None, :]
    s = sfft.irfft2(smooth_component_spectrum(u), s=u.shape)
    p = u - s
    lap = np.roll(p, 1, 0) + np.roll(p, -1, 0) + np.roll(p, 1, 1) + np.roll(p, -1, 1) - 4 * p
    lap_u = u[:-2, 1:-1] + u[2:, 1:-1] + u[1:-1, :-2] + u[1:-1, 2:] - 4 * u[1:-1, 1:-1]
    assert np.allclose(lap[1:-1, 1:-1], lap_u, atol=1e-4)
    # the periodic component has no large wrap-around jump left
    assert np.abs(p[:, 0] - p[:, -1]).mean() < 0.3 * np.abs(u[:, 0] - u[:, -1]).mean()


def test_rl_converged_says_whether_the_stop_rule_was_met():
    """converged: the stop rule met within the cap, also on the last allowed iteration (a
    huge noise sigma meets the discrepancy rule at once); False when the cap cut it short."""
    g = images.mosaic((48, 48))
    met = deconvolve(
        g, DRIFT, "rl", iterations=1, stop="discrepancy", noise_sigma=1e6, return_info=True
    )
    assert met.channels[0]["iterations"] == 1 and met.converged
    cut = deconvolve(g, DRIFT, "rl", iterations=2, stop="change", rtol=1e-12, return_info=True)
    assert cut.channels[0]["iterations"] == 2 and not cut.converged
    fixed = deconvolve(g, DRIFT, "rl", iterations=2, stop="none", return_info=True)
    assert fixed.converged


def test_numpy_integer_pad_is_accepted():
    t = otf_for(PAPER, (40, 40), pad=np.int64(8))
    assert t.shape[0] >= 56
