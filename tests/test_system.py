"""mtf.system: optics and detector OTFs against independent numerical references."""

from __future__ import annotations

import math

import numpy as np
import pytest

from dynmtf import mtf
from dynmtf.mtf.system import Detector, DiffractionOptics, GaussianOptics, System
from dynmtf.restore import images, quality, simulate, wiener


def test_diffraction_otf_is_the_pupil_autocorrelation():
    """Overlap area of two unit discs, counted on a fine grid, vs the closed form."""
    opt = DiffractionOptics(f_number=4.0, wavelength_um=0.55, pixel_pitch_um=4.4)
    fc = opt.cutoff
    assert fc == pytest.approx(4.4 / (0.55 * 4.0))
    n = 1601
    y, x = np.mgrid[-1 : 1 : n * 1j, -1 : 1 : n * 1j]
    disc = x * x + y * y <= 0.25  # radius 1/2: shifts d = f / fc in units of the diameter
    for rho in (0.1, 0.35, 0.6, 0.9):
        shifted = (x - rho) ** 2 + y * y <= 0.25
        ref = (disc & shifted).sum() / disc.sum()
        assert opt.otf(rho * fc, 0.0) == pytest.approx(ref, abs=3e-3)
        assert opt.otf(0.0, rho * fc) == pytest.approx(ref, abs=3e-3)
    assert opt.otf(1.01 * fc) == 0.0
    assert opt.otf(0.0) == 1.0


def test_gaussian_and_detector_against_dft_of_sampled_kernels():
    g = GaussianOptics(1.3)
    xs = np.arange(-40, 41, 0.05)
    k = np.exp(-0.5 * (xs / 1.3) ** 2)
    for f in (0.1, 0.25, 0.5):
        ref = np.sum(k * np.cos(2 * math.pi * f * xs)) / k.sum()
        assert g.otf(f, 0.0) == pytest.approx(ref, abs=1e-9)
        assert g.otf(f, f) == pytest.approx(ref * ref, abs=1e-9)
    d = Detector(fill_factor=0.64)  # square aperture of side 0.8 px
    u = (np.arange(4000) + 0.5) / 4000 * 0.8 - 0.4  # midpoint rule over the aperture
    for f in (0.2, 0.5):
        ref = np.mean(np.cos(2 * math.pi * f * u))
        assert d.otf(f, 0.0) == pytest.approx(ref, abs=1e-6)
    assert Detector().otf(0.5, 0.0) == pytest.approx(2 / math.pi)


def test_system_composes_and_matches_jitter():
    m = mtf.Motion(1.0, mtf.Linear(12.0), [mtf.Vibration(8.0, 1.0)])
    s = System(m, optics=GaussianOptics(0.9), detector=Detector(0.8))
    fx = np.linspace(-0.5, 0.5, 7)
    fy = np.linspace(0.3, -0.2, 7)
    expect = m.otf(fx, fy) * GaussianOptics(0.9).otf(fx, fy) * Detector(0.8).otf(fx, fy)
    assert np.allclose(s.otf(fx, fy), expect, atol=1e-12)
    grid = s.otf_grid((32, 20))
    assert grid.shape == (32, 11)
    fyg = np.fft.fftfreq(32)[:, None]
    fxg = np.fft.rfftfreq(20)[None, :]
    assert np.allclose(grid, s.otf(*np.broadcast_arrays(fxg, fyg)), atol=1e-9)
    # an isotropic Gaussian jitter is the same transfer as Gaussian optics
    jit = mtf.Motion(1.0, mtf.Linear(12.0), [mtf.Vibration(8.0, 1.0)], jitter=mtf.Jitter(0.9))
    assert np.allclose(
        System(m, optics=GaussianOptics(0.9)).otf(fx, fy), jit.otf(fx, fy), atol=1e-12
    )
    # the path is the motion's; the PSF's support adds the static parts' radii
    assert s.extent() == m.extent()
    r = GaussianOptics(0.9).radius() + Detector(0.8).radius()
    mx0, mx1, my0, my1 = m.extent()
    assert s.support() == pytest.approx((mx0 - r, mx1 + r, my0 - r, my1 + r), abs=1e-12)
    k = s.psf()
    assert k.sum() == pytest.approx(1.0)
    assert System(m).otf_grid((16, 16)) is not None
    e2 = s.otf_second_moment(fx, fy)
    assert np.all(e2 >= np.abs(s.expected_otf(fx, fy)) ** 2 - 1e-12)


def test_system_is_a_restoration_model():
    """A frame blurred by motion + jitter restores better with the System than motion alone."""
    m = mtf.Motion(1.0, mtf.Linear(10.0), jitter=mtf.Jitter(1.2))
    sim = simulate(images.camera(), m, oversample=2, photons=4000, read_noise=2.0, seed=1)
    motion_only = mtf.Motion(1.0, mtf.Linear(10.0))
    with_optics = System(motion_only, optics=GaussianOptics(1.2))
    p_sys = quality.psnr(sim.sharp, wiener(sim.blurred, with_optics), data_range=1)
    p_mot = quality.psnr(sim.sharp, wiener(sim.blurred, motion_only), data_range=1)
    assert p_sys > p_mot + 0.5


@pytest.mark.parametrize(
    ("make", "match"),
    [
        (lambda: DiffractionOptics(0, 0.5, 4), "f_number"),
        (lambda: DiffractionOptics(2, float("nan"), 4), "wavelength_um"),
        (lambda: GaussianOptics(-1), "sigma_px"),
        (lambda: Detector(0), "fill_factor"),
        (lambda: Detector(1.5), "fill_factor"),
        (lambda: System("motion"), "motion"),
        (lambda: System(mtf.Motion(1.0), optics=3), "optics"),
        (lambda: System(mtf.Motion(1.0), detector="d"), "detector"),
    ],
)
def test_system_errors(make, match):
    with pytest.raises(ValueError, match=match):
        make()
