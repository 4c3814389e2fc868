"""The OTF on an FFT grid and the PSF."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import fft as sfft

from dynmtf.mtf import Jitter, Linear, Motion, Trajectory, Vibration
from dynmtf.mtf.grid import fft_frequencies

MODELS = {
    "angled drift + vibration": Motion(
        1.0, Linear(12.0, math.radians(30)), [Vibration(8.0, 1.0, 0.3, math.radians(120))]
    ),
    "paper scene (flat in y)": Motion(1.0, Linear(12.0), [Vibration(8.0, 1.0)]),
    "two vibrations + jitter": Motion(
        0.5,
        Linear(3.0, 1.0),
        [Vibration(2.0, 40.0, 0.0, 0.2), Vibration(1.0, 0.7, 1.0, 2.0)],
        Jitter(0.4),
    ),
    "anisotropic jitter": Motion(1.0, Linear(5.0, -0.4), (), Jitter(0.6, angle=0.9)),
    "trajectory": Trajectory(
        np.linspace(0, 1, 41), 3 * np.sin(np.linspace(0, 4, 41)), np.linspace(0, 5, 41) ** 1.2
    ),
}


@pytest.mark.parametrize("name", list(MODELS))
@pytest.mark.parametrize("shape", [(512, 384), (257, 131)])
def test_grid_equals_direct_evaluation_within_tol(name, shape):
    m = MODELS[name]
    tol = 1e-9
    g = m.otf_grid(shape, tol=tol)
    assert g.shape == (shape[0], shape[1] // 2 + 1) and g.dtype == np.complex128
    fy, fx = fft_frequencies(shape)
    rng = np.random.default_rng(0)
    rows = rng.integers(0, shape[0], 300)
    cols = rng.integers(0, g.shape[1], 300)
    direct = m.otf(fx[0, cols], fy[rows, 0], tol=1e-12)
    assert np.max(np.abs(g[rows, cols] - direct)) <= tol
    assert g[0, 0] == pytest.approx(1.0, abs=tol)


def test_small_frames_are_evaluated_directly_and_still_exact():
    m = MODELS["angled drift + vibration"]
    g = m.otf_grid((8, 5))
    fy, fx = fft_frequencies((8, 5))
    fxb, fyb = np.broadcast_arrays(fx, fy)
    assert np.allclose(g, m.otf(fxb, fyb), atol=1e-12)


PSF_MODELS = {
    **MODELS,
    "long oblique drift + vibration across": Motion(
        1.0, Linear(30.0, math.radians(30)), [Vibration(3.0, 37.0, 0.4, math.radians(120))]
    ),
    "large slow vibration": Motion(1.0, None, [Vibration(12.0, 0.4, 1.1, 2.5)]),
}


@pytest.mark.parametrize("name", list(PSF_MODELS))
def test_default_psf_is_the_shift_and_add_blur(name):
    """The default kernel, convolved with a frame, is the frame shifted along the path with
    bilinear interpolation (scipy.ndimage.shift, order 1) and averaged over the exposure;
    its centroid is the path's mean displacement."""
    from scipy import ndimage

    m = PSF_MODELS[name]
    k = m.psf()
    assert k.shape[0] % 2 == 1 and k.shape[1] % 2 == 1 and k.min() >= 0
    assert k.sum() == pytest.approx(1.0, abs=1e-12)
    n = 4000
    t = (np.arange(n) + 0.5) / n * m.exposure + (m.t[0] if hasattr(m, "t") else 0.0)
    x, y = m.position(t)
    if getattr(m, "jitter", None) is not None:
        return  # jitter is a density, not a path: covered by tests/test_kernels.py
    ys, xs = np.indices(k.shape)
    assert (k * xs).sum() - k.shape[1] // 2 == pytest.approx(x.mean(), abs=1e-3)
    assert (k * ys).sum() - k.shape[0] // 2 == pytest.approx(y.mean(), abs=1e-3)
    rng = np.random.default_rng(1)
    img = rng.random((64, 80))
    ref = np.mean(
        [
            ndimage.shift(img, (yy, xx), order=1, mode="grid-wrap")
            for xx, yy in zip(x, y, strict=True)
        ],
        axis=0,
    )
    full = np.zeros_like(img)
    kh, kw = k.shape
    full[:kh, :kw] = k
    full = np.roll(full, (-(kh // 2), -(kw // 2)), axis=(0, 1))
    got = sfft.irfft2(sfft.rfft2(img) * sfft.rfft2(full), s=img.shape)
    # 4000 instants: the midpoint rule's error, measured 1e-5 .. 3e-4 of the peak
    assert np.max(np.abs(got - ref)) < 1e-3 * np.max(ref)


def test_band_limited_psf_is_the_periodic_kernel_of_its_grid():
    m = MODELS["angled drift + vibration"]
    k = m.psf((64, 80), kind="band-limited")
    assert k.sum() == pytest.approx(1.0)
    assert k.min() < -1e-3 * k.max()  # the band-limited kernel of a sharp path has lobes
    rng = np.random.default_rng(1)
    img = rng.random((64, 80))
    blurred = sfft.irfft2(sfft.rfft2(img) * m.otf_grid(img.shape), s=img.shape)
    full = np.roll(k, (-32, -40), axis=(0, 1))
    assert (
        np.max(np.abs(sfft.irfft2(sfft.rfft2(img) * sfft.rfft2(full), s=img.shape) - blurred))
        < 1e-9
    )
    with pytest.raises(ValueError, match="shape"):
        m.psf(kind="band-limited")
    with pytest.raises(ValueError, match="kind"):
        m.psf(kind="sinc")


def test_system_with_jitter_and_optics_has_a_psf_and_an_exact_grid():
    """Two former bugs: System(Motion(jitter), optics).psf() raised TypeError (dataclass
    replace on a System), and mtf.grid.otf_grid(System with diffraction) interpolated the
    Airy pattern as if it were compact (3.1e-3 off at tol 1e-9)."""
    from dynmtf.mtf import grid
    from dynmtf.mtf.system import DiffractionOptics, GaussianOptics, System

    jit = Motion(1.0, Linear(12.0, 0.5), [Vibration(3.0, 5.0, 0.2, 2.0)], Jitter(0.5))
    k = System(jit, GaussianOptics(1.0)).psf()
    assert k.min() >= 0 and k.sum() == pytest.approx(1.0)
    shape = (256, 200)
    fy, fx = fft_frequencies(shape)
    fxb, fyb = np.broadcast_arrays(fx, fy)
    for opt in (DiffractionOptics(4.0, 0.55, 4.4), GaussianOptics(1.0)):
        s = System(jit, opt)
        direct = s.otf(fxb, fyb, tol=1e-12)
        for g in (grid.otf_grid(s, shape, tol=1e-9), s.otf_grid(shape, tol=1e-9)):
            assert np.max(np.abs(g - direct)) <= 1e-9


@pytest.mark.parametrize("bad", [(0, 5), (3,), "ab", (2.5, -1)])
def test_bad_shapes_are_rejected(bad):
    with pytest.raises(ValueError, match="shape"):
        MODELS["paper scene (flat in y)"].otf_grid(bad)
