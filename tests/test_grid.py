"""The OTF on an FFT grid and the PSF."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import fft as sfft

from mtf import Jitter, Linear, Motion, Trajectory, Vibration
from mtf.grid import fft_frequencies, psf_shape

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


def test_psf_is_normalised_centred_and_reproduces_the_blur():
    m = Motion(1.0, Linear(6.0), [Vibration(2.0, 1.0)])
    k = m.psf()
    assert k.shape == psf_shape(m) and k.shape[0] % 2 == 1 and k.shape[1] % 2 == 1
    assert k.sum() == pytest.approx(1.0)
    # centre of mass ~ mean displacement (up to the band-limited kernel's wrapped tails)
    t = np.linspace(0, 1, 20001)
    x, _ = m.position(t)
    _ys, xs = np.indices(k.shape)
    cx = (k * xs).sum() - k.shape[1] // 2
    assert cx == pytest.approx(x.mean(), abs=0.1)
    # the kernel of a frame's own shape is exactly the OTF multiply (circular convolution)
    rng = np.random.default_rng(1)
    img = rng.random((64, 80))
    blurred = sfft.irfft2(sfft.rfft2(img) * m.otf_grid(img.shape), s=img.shape)

    def circular(kernel):
        full = np.zeros_like(img)
        kh, kw = kernel.shape
        full[:kh, :kw] = kernel
        full = np.roll(full, (-(kh // 2), -(kw // 2)), axis=(0, 1))
        return sfft.irfft2(sfft.rfft2(img) * sfft.rfft2(full), s=img.shape)

    assert np.max(np.abs(circular(m.psf(img.shape)) - blurred)) < 1e-9
    # the compact default kernel is close (its band-limited tails wrap on 21 px)
    assert np.max(np.abs(circular(k) - blurred)) < 0.02


@pytest.mark.parametrize("bad", [(0, 5), (3,), "ab", (2.5, -1)])
def test_bad_shapes_are_rejected(bad):
    with pytest.raises(ValueError, match="shape"):
        MODELS["paper scene (flat in y)"].otf_grid(bad)
