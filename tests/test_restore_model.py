"""The model matters, and the peers: same frames, same PSF, side by side."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import fft as sfft
from scipy import ndimage
from skimage import restoration

from dynmtf import mtf
from dynmtf.mtf.baselines import former_method_otf, product_otf
from dynmtf.restore import (
    domain,
    images,
    otf_for,
    quality,
    richardson_lucy,
    simulate,
    transfer,
    wiener,
)


def _grid(model, shape):
    work = domain.work_shape_for(model, shape, boundary="masked")
    fy = sfft.fftfreq(work[0])[:, None]
    fx = sfft.rfftfreq(work[1])[None, :]
    return np.broadcast_arrays(fx, fy)


@pytest.mark.parametrize("te", [1.0, 2.0])
@pytest.mark.parametrize("scene", ["moon", "camera"])
def test_exact_model_beats_former_method_and_product(scene, te):
    """Paper's scene (v = 12 px/s, D = 8 px, 1 Hz), exposures of one and two periods."""
    model = mtf.Motion(te, mtf.Linear(12.0), [mtf.Vibration(8.0, 1.0)])
    sim = simulate(images.get(scene), model, oversample=2, photons=4000, read_noise=2.0, seed=3)
    fx, fy = _grid(model, sim.blurred.shape)
    exact = quality.psnr(sim.sharp, wiener(sim.blurred, otf_for(model, sim.blurred.shape)))
    former = quality.psnr(sim.sharp, wiener(sim.blurred, former_method_otf(model, fx, fy)))
    product = quality.psnr(sim.sharp, wiener(sim.blurred, product_otf(model, fx, fy)))
    assert exact > former + 1.0, (exact, former)
    assert exact > product + 1.0, (exact, product)


@pytest.fixture(scope="module")
def peer_case():
    model = mtf.Motion(1.0, mtf.Linear(12.0), [mtf.Vibration(8.0, 1.0)])
    sim = simulate(images.camera(), model, oversample=2, photons=4000, read_noise=2.0, seed=5)
    psf = model.psf()  # the model's pixel kernel: non-negative, as scikit-image's RL needs
    return model, sim, psf, psf


def test_wiener_beats_skimage_wiener_best_balance(peer_case):
    model, sim, psf, _ = peer_case
    ours = quality.psnr(sim.sharp, wiener(sim.blurred, model), data_range=1.0)
    peer = max(
        quality.psnr(sim.sharp, restoration.wiener(sim.blurred, psf, b, clip=False), data_range=1.0)
        for b in np.logspace(-4, 1, 16)
    )
    assert ours > peer + 0.5, (ours, peer)


def test_rl_beats_skimage_rl_best_iterations(peer_case):
    model, sim, _, psf_pos = peer_case
    ours = quality.psnr(sim.sharp, richardson_lucy(sim.blurred, model), data_range=1.0)
    g = np.clip(sim.blurred, 0, None)
    peer = max(
        quality.psnr(
            sim.sharp,
            restoration.richardson_lucy(g, psf_pos, num_iter=n, clip=False),
            data_range=1.0,
        )
        for n in (1, 2, 3, 5, 8, 12, 20, 30)
    )
    assert ours > peer + 0.5, (ours, peer)


def test_rl_more_iterations_do_not_destroy(peer_case):
    model, sim, _, _ = peer_case
    r = richardson_lucy(sim.blurred, model, return_info=True)
    x, info = r.image, r.info
    long = richardson_lucy(sim.blurred, model, iterations=150, stop="none")
    p_stop = quality.psnr(sim.sharp, x, data_range=1.0)
    p_long = quality.psnr(sim.sharp, long, data_range=1.0)
    assert np.all(np.isfinite(long))
    assert info["iterations"][0] < 150
    assert p_long > p_stop - 0.5
    assert p_stop > quality.psnr(sim.sharp, sim.blurred, data_range=1.0) + 3.0
    # without the TV term, plain RL does degrade with iterations (the check can fail)
    curve = []
    richardson_lucy(
        sim.blurred,
        model,
        tv=None,
        accelerate="none",
        stop="none",
        iterations=60,
        callback=lambda k, z: curve.append(quality.psnr(sim.sharp, z, data_range=1)),
    )
    assert curve[-1] < max(curve) - 1.0


def _psnr_curve(sim, model, accelerate, iterations, **psnr_kw):
    """PSNR against the sharp scene after each of ``iterations`` RL iterations (no stop)."""
    curve = []
    richardson_lucy(
        sim.blurred,
        model,
        accelerate=accelerate,
        stop="none",
        iterations=iterations,
        callback=lambda k, z: curve.append(quality.psnr(sim.sharp, z, **psnr_kw)),
    )
    return np.array(curve)


def test_rl_acceleration_needs_fewer_iterations(peer_case):
    model, sim, _, _ = peer_case
    plain, fast = (_psnr_curve(sim, model, acc, 40) for acc in ("none", "biggs-andrews"))
    target = plain[-1] - 0.05
    k_plain = int(np.argmax(plain >= target)) + 1
    k_fast = int(np.argmax(fast >= target)) + 1
    assert fast.max() >= target
    assert k_fast < k_plain, (k_fast, k_plain)


ANGLED = mtf.Motion(  # a 2-D blur: drift at 30 degrees and a fast vibration across it
    1.0, mtf.Linear(20.0, np.radians(30)), [mtf.Vibration(3.0, 37.0, 0.4, np.radians(120))]
)


@pytest.mark.parametrize("motion", ["paper", "angled"])
def test_rl_subspace_needs_fewer_iterations_than_biggs_andrews(motion):
    """The plane search reaches what Biggs-Andrews has after 16 iterations in <= 11."""
    model = (
        ANGLED
        if motion == "angled"
        else mtf.Motion(1.0, mtf.Linear(12.0), [mtf.Vibration(8.0, 1.0)])
    )
    sim = simulate(images.camera()[:256, :256], model, photons=40000, read_noise=2.0, seed=4)
    ba, sub = (
        _psnr_curve(sim, model, acc, 16, data_range=1) for acc in ("biggs-andrews", "subspace")
    )
    k_sub = int(np.argmax(sub >= ba[-1])) + 1
    assert sub.max() >= ba[-1] and k_sub <= 11, (k_sub, ba, sub)


def _poisson_objective(g, otf, x):
    """``sum(Hx - g log Hx)`` of a periodic frame, float64, with numpy's FFT (independent of
    restore's transforms)."""
    hx = np.fft.irfft2(np.fft.rfft2(x.astype(np.float64)) * otf, s=x.shape)
    return float(np.sum(hx - g * np.log(hx)))


def test_rl_subspace_descends_the_likelihood():
    """Each plane step lowers the Poisson objective, and more than an RL step does."""
    model = mtf.Motion(1.0, mtf.Linear(12.0), [mtf.Vibration(8.0, 1.0)])
    # RL's own (non-negative, pixel) kernel on the periodic 128 x 128 frame
    otf = otf_for(model, (128, 128), method="rl", boundary="periodic").mean.astype(np.complex128)
    rng = np.random.default_rng(5)
    src = 0.2 + ndimage.gaussian_filter(rng.uniform(0, 1, (128, 128)), 2.0)
    blurred = np.fft.irfft2(np.fft.rfft2(src) * otf, s=src.shape)
    g = rng.poisson(blurred * 2000.0) / 2000.0
    curves = {}
    for acc in ("none", "subspace"):
        xs = []
        info = richardson_lucy(
            g,
            otf,
            boundary="periodic",
            tv=None,
            accelerate=acc,
            stop="none",
            iterations=25,
            callback=lambda k, z, xs=xs: xs.append(z.copy()),
            return_info=True,
        ).info
        # RL works on data + offset (the positivity shift, restore.lucy): the objective is
        # that of the shifted data
        lo, hi, _ = info["levels"][0]
        off = max(0.0, -lo) + 1e-3 * (hi - lo) + 1e-6 * max(abs(hi), abs(lo))
        curves[acc] = np.array([_poisson_objective(g + off, otf, x + off) for x in xs])
    sub, plain = curves["subspace"], curves["none"]
    assert np.all(np.diff(sub) <= 1e-9 * np.abs(sub[:-1])), np.diff(sub)
    assert np.all(sub[1:] < plain[1:])


def test_unknown_phase_uses_expected_otf():
    """Frames of random vibration phase: E[H], E|H|^2 beat assuming phase 0."""
    # short exposure of a slow vibration: the blur depends strongly on the phase
    base = mtf.Motion(0.2, None, [mtf.Vibration(10.0, 1.0, 0.0)])
    scene = images.moon()
    gains_u, gains_0 = [], []
    for seed, phase in enumerate((0.9, 1.6, 2.3)):
        true = base.with_vibrations([mtf.Vibration(10.0, 1.0, phase)])
        sim = simulate(scene, true, oversample=2, photons=4000, read_noise=2.0, seed=seed)
        gains_u.append(quality.psnr(sim.sharp, wiener(sim.blurred, base, unknown_phase=True)))
        gains_0.append(quality.psnr(sim.sharp, wiener(sim.blurred, base)))
    assert np.mean(gains_u) > np.mean(gains_0) + 1.0, (gains_u, gains_0)


@pytest.mark.parametrize("acc", ["biggs-andrews", "subspace"])
def test_rl_row_blur_fast_path_equals_the_2d_transforms(monkeypatch, acc):
    """Motion along the rows has one OTF row: 1-D transforms give the 2-D result."""
    model = mtf.Motion(1.0, mtf.Linear(12.0), [mtf.Vibration(8.0, 1.0)])
    assert otf_for(model, (96, 96), method="rl").row is not None
    assert otf_for(ANGLED, (96, 96), method="rl").row is None
    sim = simulate(images.camera()[:200, :200], model, photons=4000, read_noise=2.0, seed=6)
    g = sim.blurred.copy()
    g[50:60, 70:90] = np.nan  # a masked patch: the general normaliser path too
    for frame in (sim.blurred, g):
        fast = richardson_lucy(frame, model, accelerate=acc, iterations=20, stop="none")
        with monkeypatch.context() as mp:
            mp.setattr(transfer, "row_otf", lambda h: None)
            full = richardson_lucy(frame, model, accelerate=acc, iterations=20, stop="none")
        assert np.max(np.abs(fast - full)) < 1e-4


@pytest.mark.parametrize("photons", [4000, 40000])
@pytest.mark.parametrize("hole", [False, True])
def test_rl_subspace_converges_to_the_biggs_andrews_restoration(photons, hole):
    """Both accelerations of the same RL + TV iteration end at the same restoration, also
    on a small frame where the pixels that see the border (``H^T M < 1``, where TV is
    weighted down with the data) are most of the frame, with and without a masked hole.
    (The plane search once minimised an unweighted TV there and stalled, 1.5 dB off.)"""
    model = mtf.Motion(1.0, mtf.Linear(12.0), [mtf.Vibration(8.0, 1.0)])
    sim = simulate(images.moon()[100:230, 150:340], model, photons=photons, seed=3)  # 64 x 71
    g = sim.blurred.copy()
    if hole:
        g[20:30, 25:40] = np.nan
    assert min(g.shape) >= 40 and np.isnan(g).any() == hole
    ba, sub = (
        richardson_lucy(g, model, accelerate=acc, iterations=200, stop="none")
        for acc in ("biggs-andrews", "subspace")
    )
    span = float(np.nanmax(g) - np.nanmin(g))
    assert np.sqrt(np.mean((ba - sub) ** 2)) < 3e-3 * span  # measured 3e-4 to 5e-4
    p_ba, p_sub = (quality.psnr(sim.sharp, x, data_range=1) for x in (ba, sub))
    assert abs(p_ba - p_sub) < 0.1, (p_ba, p_sub)  # measured <= 0.016 dB
