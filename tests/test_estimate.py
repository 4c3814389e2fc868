"""``estimate_motion``: the motion estimated blind from natural frames.

The frames are natural images (scikit-image's bundled camera and astronaut) blurred by
:func:`dynmtf.restore.simulate`, which averages the scene along the path on a 2x canvas
and bins it (no OTF is used), with 1 % Gaussian noise. The references are the true
motion, and the restoration with it: both restorations are scored by their PSNR against
the sharp frame after sub-pixel registration (scikit-image's phase correlation), since
the estimate is centred and the true path starts at 0.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from scipy import ndimage
from skimage import data
from skimage.registration import phase_cross_correlation

from dynmtf import mtf, restore
from dynmtf.io import read_frame
from dynmtf.mtf import estimate as E
from dynmtf.mtf.estimate import estimate_motion
from dynmtf.mtf.scene import load_scene


def _scene(name: str) -> np.ndarray:
    img = getattr(data, name)()
    if img.ndim == 3:
        img = img.mean(axis=2)
    return img.astype(float) / 255.0


def _frame(motion, name="camera", seed=1):
    return restore.simulate(
        _scene(name), motion, oversample=2, photons=None, read_noise=0.01, seed=seed
    )


def registered_psnr(ref, img, crop=16) -> float:
    shift, _, _ = phase_cross_correlation(ref, img, upsample_factor=20, normalization=None)
    moved = ndimage.shift(np.asarray(img, float), shift, order=3, mode="nearest")
    a, b = ref[crop:-crop, crop:-crop], moved[crop:-crop, crop:-crop]
    return 10 * math.log10(1.0 / np.mean((a - b) ** 2))


def _axis_error_deg(estimated_deg: float, true_deg: float) -> float:
    return abs((estimated_deg - true_deg + 90.0) % 180.0 - 90.0)


# Measured on this code (length error %, angle error deg, PSNR loss dB; docs/estimate.md):
# 6@10: 0.42, 1.16, 0.19; 6@-80: 1.24, 0.40, 0.30; 12@33: 0.08, 0.24, 0.25;
# 20@-60: 1.39, 0.21, 0.34; 30@95: 0.72, 0.14, 0.25; 9@150 (astronaut): 0.57, 0.39, 0.27.
# The bounds: the 2 deg for the angle; 2.5 % and 0.6 dB, about twice the worst.
DRIFTS = [
    (6.0, 10.0, "camera"),
    (6.0, -80.0, "camera"),
    (12.0, 33.0, "camera"),
    (20.0, -60.0, "camera"),
    (30.0, 95.0, "camera"),
    (9.0, 150.0, "astronaut"),
]


@pytest.mark.parametrize("length,angle,name", DRIFTS)
def test_a_drift_is_estimated_to_2_5_percent_and_2_degrees(length, angle, name):
    m = mtf.Motion(1.0, mtf.Linear(length, math.radians(angle)))
    sim = _frame(m, name)
    est = estimate_motion(sim.blurred, 1.0)
    assert est.kind == "drift"
    assert abs(est.parameters["drift_px"] / length - 1) < 0.025
    assert _axis_error_deg(est.parameters["drift_deg"], angle) < 2.0
    assert est.support["drift"] > 0
    # the statistical errors (measured 0.016-0.070 px, 0.043-0.21 deg) are no bound on the
    # bias: the angle's error reaches 5.5 of them, the length's 7 (see MotionEstimate)
    assert 0 < est.sigma["drift_px"] < 0.2 and 0 < est.sigma["drift_deg"] < 0.3
    true = registered_psnr(sim.sharp, restore.deconvolve(sim.blurred, m))
    blind = registered_psnr(sim.sharp, restore.deconvolve(sim.blurred, est.motion))
    assert blind > true - 0.6, (blind, true)


def _power_law_frames(count, size=128, length=8.0, angle_deg=25.0, noise=0.03):
    """Frames the estimate's model holds for: a Gaussian field of amplitude spectrum
    ``|f|^-1.2 exp(cos 2(phi - 0.3) / 2)`` (a power law with a second harmonic), blurred by
    a drift made in numpy (the mean of the field's Fourier shifts over 256 points of the
    path), cropped so that it is not periodic, white noise of ``noise`` x 3.3 its sd."""
    big = size + 64
    fy, fx = np.meshgrid(np.fft.fftfreq(big), np.fft.fftfreq(big), indexing="ij")
    f = np.maximum(np.hypot(fx, fy), 1.0 / big)
    shaping = f**-1.2 * np.exp(0.5 * np.cos(2 * (np.arctan2(fy, fx) - 0.3)))
    a = math.radians(angle_deg)
    along = fx * math.cos(a) + fy * math.sin(a)
    path = ((np.arange(256) + 0.5) / 256 - 0.5) * length
    otf = np.mean([np.exp(-2j * math.pi * d * along) for d in path], axis=0)
    for seed in range(count):
        rng = np.random.default_rng(seed)
        g = np.fft.ifft2(np.fft.fft2(rng.normal(size=(big, big))) * shaping * otf).real
        g = g[32:-32, 32:-32]
        yield g + rng.normal(0.0, noise * 3.3 * g.std(), g.shape)


def test_the_standard_errors_are_the_spread_over_noise():
    """On 40 frames of the model's own scene (8 px at 25 deg, 3 % noise) the spread of the
    estimates is what ``sigma`` says: measured, the angle's rms error 0.444 deg against a
    mean sigma of 0.464, the length's sd 0.72 % against 0.66 %. With the scene's and the noise's
    parameters held at their fit (the curvature in the motion's alone) the angle's sigma
    was 0.318 deg, 1.4 times too small."""
    errors, sigmas = [], []
    for g in _power_law_frames(40):
        est = estimate_motion(g)
        assert est.kind == "drift"
        p, s = est.parameters, est.sigma
        errors.append((_axis_error_deg(p["drift_deg"], 25.0), p["drift_px"] / 8.0 - 1))
        sigmas.append((s["drift_deg"], s["drift_px"] / 8.0))
    spread = np.std(errors, axis=0, ddof=1)  # the angle's error is unsigned: its rms then
    spread[0] = math.sqrt(np.mean(np.square(errors)[:, 0]))
    ratio = spread / np.mean(sigmas, axis=0)
    # 40 draws give a spread to ~11 % (1 sd)
    assert 0.75 < ratio[0] < 1.3, ratio
    assert 0.75 < ratio[1] < 1.4, ratio


def test_the_noise_is_the_frames():
    m = mtf.Motion(1.0, mtf.Linear(12.0, 0.6))
    est = estimate_motion(_frame(m).blurred)
    assert est.parameters["noise"] == pytest.approx(0.01, rel=0.05)


def test_the_estimate_is_centred_and_its_scene_file_reads_back():
    m = mtf.Motion(2.0, mtf.Linear(7.0, math.radians(33)))  # 14 px over 2 s
    est = estimate_motion(_frame(m).blurred, exposure=2.0)
    assert est.parameters["drift_px"] == pytest.approx(14.0, rel=0.05)
    assert est.motion.exposure == 2.0
    t = np.linspace(0.0, 2.0, 200001)
    x, y = est.motion.position(t)
    assert abs(x.mean()) < 1e-4 and abs(y.mean()) < 1e-4  # the PSF's centroid at 0
    fx, fy = np.meshgrid(np.linspace(-0.5, 0.5, 21), np.linspace(0.0, 0.5, 11))
    text = est.scene_toml("a test")

    import pathlib
    import tempfile

    with tempfile.TemporaryDirectory() as d:
        p = pathlib.Path(d) / "e.toml"
        p.write_text(text)
        back = load_scene(p).for_frame(None).model
    np.testing.assert_allclose(back.otf(fx, fy), est.motion.otf(fx, fy), atol=1e-12)


def test_a_sharp_frame_gives_no_blur():
    img = _scene("camera")[::2, ::2]
    noisy = img + np.random.default_rng(0).normal(0, 0.01, img.shape)
    est = estimate_motion(noisy)
    assert est.kind == "none"
    assert est.motion.linear is None and not est.motion.vibrations
    assert est.support["drift"] < 0 and est.notes


def test_no_drift_within_max_length_is_said():
    m = mtf.Motion(1.0, mtf.Linear(12.0, 0.6))
    est = estimate_motion(_frame(m).blurred, max_length=3)
    assert est.kind == "none" and any("between 1.5 and 3 px" in n for n in est.notes)


def test_a_narrow_strip_is_said_to_be_short():
    m = mtf.Motion(1.0, mtf.Linear(6.0, 0.3))
    g = _frame(m).blurred[:80, :]  # an 80 px strip of the 256 px frame
    est = estimate_motion(g)
    assert any("shorter side is 80 px" in n and "40 frequencies" in n for n in est.notes)
    wide = estimate_motion(_frame(m).blurred)
    assert not any("shorter side" in n for n in wide.notes)


# Measured (drift px at deg + vibration; the restoration against the true motion's):
# across: 12.08 px at 19.4 + 2.99 px, 0.98 cycles at 107.5 deg, -0.35 dB (the drift alone
# fits worse than no blur, and its cepstral peak is turned to 31 deg); 3 cycles along:
# 14.07 px at -30.4 + 1.89 px, 2.98 cycles at -20.1 deg, -0.32 dB; 2 cycles along: 10.67 px
# (the vibration trades with the drift's length along one axis) + 4.00 px, 2.06 cycles,
# -0.47 dB; across at phase 2 rad: 12.04 px at 20.7 + 2.93 px, 1.03 cycles at 106.8 deg,
# -0.44 dB (the drift's fit and its cepstral peaks lay at 52-72 deg, and before the sweep
# of directions the estimate was 14.5 px at 64 deg, -7.3 dB). Before the tapered polish:
# -0.43, -0.47, -0.58, -0.44; before the phase was refined by the restored frame's
# sparsity: -0.54, -0.63, -0.71, -0.73.
# The bounds: the 5 %, 2 deg and 1 dB.
VIBRATIONS = {
    "across": mtf.Motion(
        1.0, mtf.Linear(12, math.radians(20)), [mtf.Vibration(3.0, 1.0, 0.0, math.radians(110))]
    ),
    "across, phase 2 rad": mtf.Motion(
        1.0, mtf.Linear(12, math.radians(20)), [mtf.Vibration(3.0, 1.0, 2.0, math.radians(110))]
    ),
    "3 cycles along": mtf.Motion(
        1.0, mtf.Linear(14, math.radians(-30)), [mtf.Vibration(2.0, 3.0, 0.0, math.radians(-30))]
    ),
    "2 cycles along": mtf.Motion(
        1.0, mtf.Linear(10, math.radians(60)), [mtf.Vibration(4, 2.0, 1.0, math.radians(60))]
    ),
}


ASTRONAUT_ACROSS = mtf.Motion(
    1.0, mtf.Linear(9.0, math.radians(150)), [mtf.Vibration(2.0, 1.5, 0.0, math.radians(60))]
)


@pytest.mark.parametrize("case", list(VIBRATIONS))
def test_a_vibration_restores_within_1_db(case):
    m = VIBRATIONS[case]
    sim = _frame(m)
    est = estimate_motion(sim.blurred, vibration=True)
    assert est.kind == "drift+vibration"
    deg = math.degrees(m.linear.angle)
    assert _axis_error_deg(est.parameters["drift_deg"], deg) < 2.0
    if case != "2 cycles along":  # there the vibration trades with the drift's length
        assert est.parameters["drift_px"] == pytest.approx(m.linear.velocity, rel=0.05)
    # the axis of a vibration along the drift: within 2 deg for 4 px, 12 deg for 2 px
    # (measured 8.9, 9.9 with the tapered polish: a small amplitude's direction is weakly
    # determined)
    bound = {"3 cycles along": 12.0, "2 cycles along": 2.0}.get(case)
    if bound is not None:
        assert _axis_error_deg(est.parameters["vibration_deg"], deg) < bound
        assert any("trades with the vibration's amplitude" in n for n in est.notes)
    true = registered_psnr(sim.sharp, restore.deconvolve(sim.blurred, m))
    blind = registered_psnr(sim.sharp, restore.deconvolve(sim.blurred, est.motion))
    assert blind > true - 1.0, (blind, true)


def test_a_vibration_across_a_drift_on_a_natural_frame_is_found():
    """The astronaut, 9 px at 150 deg + 2 px, 1.5 cycles across (at 60 deg). The drift alone
    fits worse than no blur here (the vibration fills its zeros), the cepstrum's peaks lie
    at 135 deg, 9.9 and 7.1 px; the grid held at the peak's 9.9 px missed the truth (7.80 px
    at 141 deg, -6.58 dB), at 0.9 x its length it finds it. Measured: 8.90 px at 149.7 deg +
    1.98 px, 1.49 cycles; the restoration -0.56 dB from the true motion's (-0.81 before the
    tapered polish, -1.06 before the phase was refined by the restored frame's sparsity:
    the likelihood left it 0.3 rad off)."""
    sim = _frame(ASTRONAUT_ACROSS, name="astronaut")
    est = estimate_motion(sim.blurred, vibration=True)
    p = est.parameters
    assert est.kind == "drift+vibration"
    assert p["drift_px"] == pytest.approx(9.0, rel=0.05)
    assert _axis_error_deg(p["drift_deg"], 150.0) < 2.0
    assert p["vibration_px"] == pytest.approx(2.0, rel=0.05)
    assert _axis_error_deg(p["vibration_deg"], 60.0) < 2.0
    true = registered_psnr(sim.sharp, restore.deconvolve(sim.blurred, ASTRONAUT_ACROSS))
    blind = registered_psnr(sim.sharp, restore.deconvolve(sim.blurred, est.motion))
    assert blind > true - 1.0, (blind, true)


def test_the_landsat_demo_s_fast_vibration_is_found():
    """A real satellite band (the Landsat demo, 357 x 468: 8 px at 30 deg + 2 px, 5 cycles
    across at 115 deg, by shift and add, Poisson noise). Before the fast vibrations' stage the
    search found 1.59 px of 3 cycles along the drift (-2.75 dB; the truth's fit was 11 750
    better in likelihood). Measured: 7.99 px at 30.0 deg + 2.01 px, 4.995 cycles at 113.4 deg,
    the restoration -0.24 dB from the true motion's."""
    root = Path(__file__).resolve().parents[1] / "cli" / "data"
    sharp = np.asarray(read_frame(root / "landsat_red_sharp.tif").pixels, float)
    blurred = np.asarray(read_frame(root / "landsat_red_blurred.tif").pixels, float)
    blurred, sharp = blurred / sharp.max(), sharp / sharp.max()
    m = load_scene(root / "landsat.toml").for_frame("landsat_red_blurred.tif").motion
    est = estimate_motion(blurred, vibration=True)
    p = est.parameters
    assert est.kind == "drift+vibration"
    assert p["drift_px"] == pytest.approx(8.0, rel=0.05)
    assert _axis_error_deg(p["drift_deg"], 30.0) < 2.0
    assert p["vibration_px"] == pytest.approx(2.0, rel=0.05)
    assert p["vibration_hz"] == pytest.approx(5.0, rel=0.05)
    assert _axis_error_deg(p["vibration_deg"], 115.0) < 4.0  # measured 1.6
    true = registered_psnr(sharp, restore.deconvolve(blurred, m))
    blind = registered_psnr(sharp, restore.deconvolve(blurred, est.motion))
    assert blind > true - 1.0, (blind, true)


def test_a_pure_drift_gets_no_vibration():
    # measured: the search's best vibration (0.9 px, 0.75 cycles) gained 456 of the scaled
    # BIC, under the 0.03 a frequency (~980) a vibration needs; its restoration lost 1.5 dB
    m = mtf.Motion(1.0, mtf.Linear(20.0, math.radians(-60)))
    est = estimate_motion(_frame(m).blurred, vibration=True)
    assert est.kind == "drift"
    assert any("vibration did not improve" in n for n in est.notes)
    assert est.parameters["drift_px"] == pytest.approx(20.0, rel=0.025)


def test_nan_pixels_are_filled_and_said():
    m = mtf.Motion(1.0, mtf.Linear(12.0, 0.4))
    g = _frame(m).blurred.copy()
    g[np.random.default_rng(2).random(g.shape) < 0.05] = np.nan
    est = estimate_motion(g)
    assert est.parameters["drift_px"] == pytest.approx(12.0, rel=0.05)
    assert any("filled from their neighbours" in n for n in est.notes)
    assert est.parameters["noise"] == pytest.approx(0.01, rel=0.1)  # measured 0.0106 at 5 %


@pytest.mark.parametrize("clipped", [0.04, 0.20])
def test_saturated_patches_are_avoided(clipped):
    # the brightest pixels clipped (NaN: saturated), in patches: filled, their sharp edges
    # filled the drift's zeros and no blur was found; avoided, the drift is measured on a
    # 146 x 144 window (measured: 11.98 px at 32.7 deg, both fractions)
    m = mtf.Motion(1.0, mtf.Linear(12.0, math.radians(33)))
    g = _frame(m).blurred
    g = np.where(g >= np.quantile(g, 1 - clipped), np.nan, g)
    est = estimate_motion(g)
    assert est.kind == "drift"
    assert abs(est.parameters["drift_px"] / 12 - 1) < 0.025
    assert _axis_error_deg(est.parameters["drift_deg"], 33) < 2.0
    assert any("were avoided" in n for n in est.notes), est.notes


def test_a_tile_with_a_hole_is_left_out():
    rng = np.random.default_rng(3)
    g = ndimage.uniform_filter1d(rng.normal(size=(600, 1100)), 9, axis=1)  # a 9 px drift
    g[40:60, 30:60] = np.nan  # a hole in the first tile only
    est = estimate_motion(g)
    assert any("tiles were left out" in n for n in est.notes), est.notes
    assert abs(est.parameters["drift_px"] / 9 - 1) < 0.05


def test_a_hole_across_two_tiles_is_one_hole():
    # 8 x 14 px across the first tile's right side (column 512; the tiles start at columns
    # 0, 294, 588 and rows 0, 88): 56 px in the first tile, under 64 alone, yet one patch of
    # 112, so the first tile is left out with the second
    rng = np.random.default_rng(3)
    g = ndimage.uniform_filter1d(rng.normal(size=(600, 1100)), 9, axis=1)
    g[40:48, 505:519] = np.nan
    assert E._tile_starts(1100, 512) == [0, 294, 588] and E._tile_starts(600, 512) == [0, 88]
    est = estimate_motion(g)
    assert any("2 of 6 tiles were left out" in n for n in est.notes), est.notes


def test_a_frame_past_the_window_search_with_every_tile_holed_is_filled_and_said():
    # a 2100 x 2100 frame (beyond the window search's 2048^2), a 10 x 10 hole every 128 px
    rng = np.random.default_rng(4)
    g = ndimage.uniform_filter1d(rng.normal(size=(2100, 2100)).astype(np.float32), 9, axis=1)
    for y in range(60, 2100, 128):
        for x in range(60, 2100, 128):
            g[y : y + 10, x : x + 10] = np.nan
    est = estimate_motion(g)
    assert any("every tile holds patches" in n for n in est.notes), est.notes
    assert abs(est.parameters["drift_px"] / 9 - 1) < 0.05, est.parameters


def test_big_frames_are_measured_in_tiles():
    img = np.tile(_scene("camera"), (1, 2))  # a 512 x 1024 scene: a 256 x 512 frame
    m = mtf.Motion(1.0, mtf.Linear(10.0, 1.0))
    sim = restore.simulate(img, m, oversample=1, photons=None, read_noise=0.01, seed=3)
    est = estimate_motion(sim.blurred[:, :1000])
    assert any("tiles" in n for n in est.notes)
    assert est.parameters["drift_px"] == pytest.approx(10.0, rel=0.05)


def test_the_gradient_is_the_likelihoods():
    rng = np.random.default_rng(0)
    spec = E._Spectrum([np.cumsum(np.cumsum(rng.normal(size=(96, 96)), 0), 1)])
    weights = rng.uniform(-0.3, 0.3, E._NUISANCE - 3)  # the scene's anisotropy
    x = np.array([1.0, 2.5, *weights, -3.0, 7.3, 0.4])
    model = E._Model(spec, "drift", 1.0)
    _, g = model.nll_grad(x)
    h = 1e-5
    num = [(model.nll(x + h * e) - model.nll(x - h * e)) / (2 * h) for e in np.eye(x.size)]
    np.testing.assert_allclose(g, num, rtol=1e-5, atol=1e-3)  # measured: 3e-6


@pytest.mark.parametrize("n", [64, 255, 512])
@pytest.mark.parametrize("alpha", [0.1, 0.5, 1.0])
def test_the_taper_is_scipys_tukey_window(n, alpha):
    from scipy.signal import windows

    np.testing.assert_allclose(E._tukey(n, alpha), windows.tukey(n, alpha), rtol=0, atol=1e-14)


def test_a_taper_s_inflation_is_its_closed_form():
    # Hann's n = N + 1 points sin^2(pi k / N): sum w^2 = 3N/8, sum w^4 = 35N/128 (N >= 5)
    n = 257
    assert E._inflation(E._tukey(n, 1.0)) == pytest.approx(n / (n - 1) * 35 / 18, rel=1e-12)
    assert E._inflation(np.ones(n)) == pytest.approx(1.0, rel=1e-14)


def test_the_tapered_periodogram_keeps_white_noise_s_level():
    # Parseval: the tapered periodogram's mean is sum (t w)^2 / sum w^2, whose expectation
    # is the noise's variance; 16 tiles of 128^2 give it to 0.3 % (1 sd), so 1.5 %
    rng = np.random.default_rng(4)
    tiles = [rng.normal(0.0, 2.0, (128, 128)) for _ in range(16)]
    spec = E._Spectrum(tiles, taper=0.5)
    assert spec.power.mean() == pytest.approx(4.0, rel=0.015)
    assert spec.inflation == pytest.approx(E._inflation(E._tukey(128, 0.5)) ** 2)


def test_the_tapered_likelihood_s_maximum_lies_at_a_vibration_along_a_drift():
    """The astronaut 16 px at 45 deg + 3 px, 2.5 cycles along it: the frame is not periodic,
    and the likelihood of its periodic component's periodogram peaks at 2.65 cycles (the
    fit polished from the true motion); the Tukey-tapered one's (the final polish's) at
    2.51 (measured)."""
    m = mtf.Motion(
        1.0, mtf.Linear(16, math.radians(45)), [mtf.Vibration(3.0, 2.5, 0.0, math.radians(45))]
    )
    tiles, _, _ = E._tiles(_frame(m, name="astronaut").blurred)
    bounds = E._NUISANCE_BOUNDS + E._vibration_bounds(m.linear.angle, 64.0)
    cycles = {}
    for taper in (None, E._POLISH_TAPER):
        model, x = _vibration_x(E._Spectrum(tiles, taper=taper), m)
        x, _ = E._minimise(model, x, bounds, 200)
        cycles[taper] = x[E._NUISANCE + 3]
    assert abs(cycles[None] - 2.5) > 0.1  # the bias the taper removes
    assert abs(cycles[E._POLISH_TAPER] - 2.5) < 0.05


def _vibration_x(spec, motion):
    """The drift + vibration parameter vector of ``motion``, the scene fitted to ``spec``
    with the motion held."""
    v = motion.vibrations[0]
    lin = motion.linear
    held = [lin.velocity, lin.angle, v.amplitude, v.frequency, v.phase, v.angle]
    none = E._Model(spec, "none", 1.0)
    x_none, _ = E._minimise(none, E._nuisance_start(spec), E._NUISANCE_BOUNDS)
    model = E._Model(spec, "drift+vibration", 1.0)
    bounds = E._NUISANCE_BOUNDS + [(a, a) for a in held]
    x, _ = E._minimise(model, [*x_none, *held], bounds)
    return model, x


@pytest.mark.parametrize(
    ("cycles", "per_frequency", "amplitude", "kept"),
    [
        (5.0, 0.02, 2.0, True),  # fast: over 0.01 a frequency
        (2.5, 0.02, 2.0, False),  # slow: under 0.03
        (4.0, 0.02, 2.0, True),  # 4 cycles count as fast
        (3.9, 0.02, 2.0, False),
        (2.5, 0.04, 2.0, True),
        (5.0, 0.005, 2.0, False),
        (-5.0, 0.02, 2.0, True),  # a negative frequency is the same vibration
        (5.0, 0.04, 0.05, False),  # no amplitude: not a vibration
    ],
)
def test_a_vibration_is_kept_by_its_gain_per_frequency(cycles, per_frequency, amplitude, kept):
    # on a 256 px frame's 32768 frequencies the thresholds are 328 (fast) and 983: the pure
    # drifts' best fast vibrations gained -31 and -50, true ones 615 and 781 (module doc)
    spec = E._Spectrum([np.random.default_rng(0).normal(size=(64, 64))])
    x = np.zeros(E._NUISANCE + 6)
    x[E._NUISANCE + 2], x[E._NUISANCE + 3] = amplitude, cycles
    assert E._keeps_vibration(per_frequency * spec.n / spec.m, x, spec) is kept


def test_a_vibration_s_finite_differences_are_the_drift_s_analytic_derivatives():
    # a vibration of 1e-6 px: the drift + vibration model's |H|^2 differenced in the drift's
    # length and angle against the drift's own analytic sinc^2 derivatives (measured 2e-5
    # at most, of rows up to 12)
    spec = E._Spectrum([np.random.default_rng(0).normal(size=(96, 96))])
    x = np.array([0.0, 2.0] + [0.0] * (E._NUISANCE - 2) + [9.0, 0.4, 1e-6, 1.5, 0.4, 1.05])
    vib = E._log_derivatives(E._Model(spec, "drift+vibration", 1.0), x)
    drift = E._log_derivatives(E._Model(spec, "drift", 1.0), x[: E._NUISANCE + 2])
    assert np.abs(drift).max() > 5
    np.testing.assert_allclose(vib[: E._NUISANCE + 2], drift, rtol=0, atol=1e-4)


def test_the_mirror_image_is_the_conjugate_otf():
    # the PSF turned by 180 degrees, p(-r): its OTF is conj(H) (p is real)
    x = np.array([0.0] * E._NUISANCE + [9.0, 2.6, 2.0, 1.5, 0.4, 1.05])
    model = E._Model(
        E._Spectrum([np.random.default_rng(0).normal(size=(64, 64))]), "drift+vibration", 2.0
    )
    fy, fx = np.meshgrid(np.linspace(-0.5, 0.5, 41), np.linspace(0, 0.5, 21), indexing="ij")
    h = model.motion(x).otf(fx, fy)
    hm = model.motion(E._mirrored(x)).otf(fx, fy)
    np.testing.assert_allclose(hm, np.conj(h), rtol=0, atol=1e-13)  # measured: 3.2e-15
    assert np.max(np.abs(h.imag)) > 0.1  # an asymmetric PSF: the two differ


@pytest.mark.parametrize("case", ["astronaut across", "camera 2 cycles along"])
def test_the_true_motion_restores_sparser_than_a_wrong_phase_or_its_mirror(case):
    """The premise of :func:`E._sharpest`: the normalised sparsity of the restored gradients
    is least for the true motion. Measured (true; phase -0.4, +0.4 rad; mirror image): the
    astronaut 9 px at 150 deg + 2 px, 1.5 cycles at 60 deg: 222.6; 226.6, 227.1; 222.2 (at
    phase 0 this PSF is symmetric along the drift, so its mirror image is its reflection
    across the drift, which restores 0.2 dB worse: too close to call, and not asserted);
    the cameraman 10 px + 4 px, 2 cycles along: 210.5; 211.9, 214.8; 222.5."""
    name, m = {
        "astronaut across": ("astronaut", ASTRONAUT_ACROSS),
        "camera 2 cycles along": ("camera", VIBRATIONS["2 cycles along"]),
    }[case]
    tiles, _, _ = E._tiles(_frame(m, name=name).blurred)
    model, x = _vibration_x(E._Spectrum(tiles), m)
    sparsity = E._restored_sparsity(tiles[0], model, x)
    true = sparsity(model.motion(x))
    for dphase in (-0.4, 0.4):
        off = x.copy()
        off[E._NUISANCE + 4] += dphase
        assert true < sparsity(model.motion(off)) - 0.5
    if name == "camera":
        assert true < sparsity(model.motion(E._mirrored(x))) - 5


@pytest.mark.parametrize(
    "frame,kwargs,match",
    [
        (np.zeros((32, 32)), {}, "at least 64"),
        (np.full((80, 80), np.nan), {}, "finite"),
        (np.full((80, 80), 3.0), {}, "constant"),
        (np.zeros((80, 80), complex), {}, "real"),
        (np.zeros((2, 80, 80, 3)), {}, "shape"),
        (np.array([["a"] * 80] * 80), {}, "numeric"),
        (np.random.default_rng(0).random((80, 80)), {"exposure": 0.0}, "exposure"),
        (np.random.default_rng(0).random((80, 80)), {"exposure": math.nan}, "exposure"),
        (np.random.default_rng(0).random((80, 80)), {"max_length": 500}, "max_length"),
        (np.random.default_rng(0).random((80, 80)), {"vibration": "yes"}, "vibration"),
        (
            np.random.default_rng(0).random((80, 80)),
            {"exposure": "abc"},
            "exposure must be a number",
        ),
        (
            np.random.default_rng(0).random((80, 80)),
            {"max_length": "x"},
            "max_length must be a number",
        ),
        (np.random.default_rng(0).random((80, 80)), {"exposure": 1e-310}, "too short"),
        (np.random.default_rng(0).random((80, 80)), {"exposure": True}, "must be a number"),
        (np.random.default_rng(0).random((80, 80)), {"exposure": "1"}, "must be a number"),
    ],
)
def test_bad_input_is_refused_clearly(frame, kwargs, match):
    with pytest.raises(ValueError, match=match):
        estimate_motion(frame, **kwargs)


@pytest.mark.parametrize("scale", [1e-300, 1e-20, 1e20, 1e300])
def test_the_frames_scale_does_not_matter(scale):
    m = mtf.Motion(1.0, mtf.Linear(12.0, math.radians(33)))
    g = _frame(m).blurred
    base = estimate_motion(g)
    with np.errstate(all="raise"):  # no overflow or underflow on the way
        est = estimate_motion(g * scale)
    # equal to the optimiser's stopping tolerance (measured 2e-5): rounding differs by scale
    assert est.parameters["drift_px"] == pytest.approx(base.parameters["drift_px"], rel=1e-4)
    assert est.parameters["noise"] == pytest.approx(base.parameters["noise"] * scale, rel=1e-4)


@pytest.mark.parametrize("border", ["nan", "zero", "saturated"])
def test_an_invalid_or_constant_border_is_trimmed(border):
    m = mtf.Motion(1.0, mtf.Linear(12.0, math.radians(33)))
    g = np.clip(_frame(m).blurred * 60000, 0, 65000)
    if border == "saturated":
        g = g.astype(np.uint16)
        g[:, :10] = 65535  # the type's maximum: saturated
    else:
        g[:8, :] = np.nan if border == "nan" else 0.0
        g[:, -6:] = np.nan if border == "nan" else 0.0
    est = estimate_motion(g)
    assert est.kind == "drift" and abs(est.parameters["drift_px"] / 12 - 1) < 0.025
    assert any("rows" in n and "columns" in n for n in est.notes)


def test_channels_are_averaged_and_alpha_left_out():
    m = mtf.Motion(1.0, mtf.Linear(12.0, math.radians(33)))
    g = _frame(m).blurred
    rgba = np.dstack([g, g, g, np.full_like(g, 7.0)])
    est, grey = estimate_motion(rgba), estimate_motion(g)
    assert est.parameters["noise"] == pytest.approx(grey.parameters["noise"], rel=1e-4)
    with pytest.raises(ValueError, match="channels last"):
        estimate_motion(np.stack([g, g, g]))
