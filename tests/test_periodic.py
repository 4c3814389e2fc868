"""The periodic-plus-smooth decomposition (dynmtf.mtf.periodic) against Moisan's formula.

The reference solves ``Laplacian(s) = v`` on the whole grid in numpy: ``v`` holds each
edge's jump to the opposite edge, and the periodic discrete Laplacian is diagonal in
Fourier, ``2 cos(2 pi q / M) + 2 cos(2 pi r / N) - 4``. The code builds ``s``'s spectrum
from 1-D transforms of the four edges only.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from dynmtf.mtf.periodic import periodic_component, smooth_component_spectrum


def _reference_periodic(u):
    h, w = u.shape
    v = np.zeros_like(u)
    v[0, :] += u[-1, :] - u[0, :]
    v[-1, :] += u[0, :] - u[-1, :]
    v[:, 0] += u[:, -1] - u[:, 0]
    v[:, -1] += u[:, 0] - u[:, -1]
    cy = np.cos(2 * math.pi * np.arange(h) / h)[:, None]
    cx = np.cos(2 * math.pi * np.arange(w // 2 + 1) / w)[None, :]
    den = 2 * cx + 2 * cy - 4
    den[0, 0] = 1.0
    s = np.fft.rfft2(v) / den
    s[0, 0] = 0.0
    return u - np.fft.irfft2(s, s=u.shape)


@pytest.mark.parametrize("shape", [(64, 64), (63, 80), (17, 5), (2, 9), (256, 256)])
def test_the_periodic_component_is_moisan_s(shape):
    """Measured, relative to the largest value (a ramp plus noise, up to 332): the float64
    component within 1.2e-13 of the reference (256^2; 1e-16 to 6e-15 on the smaller grids),
    the complex64 spectrum's within 1.3e-7 (float32 rounding)."""
    rng = np.random.default_rng(0)
    u = rng.random(shape) + np.add.outer(np.arange(shape[0]), 0.3 * np.arange(shape[1]))
    p = periodic_component(u)
    assert np.abs(p - _reference_periodic(u)).max() < 1e-12 * np.abs(u).max()
    s = np.fft.irfft2(smooth_component_spectrum(u), s=shape)  # complex64: float32 rounding
    assert np.abs(u - s - p).max() < 1e-6 * np.abs(u).max()


def test_a_plane_s_jumps_are_taken_out():
    """A constant frame is its own periodic component; a plane's is far smoother across
    the seams than the plane (measured: a constant unchanged to 0; the largest seam jump, the
    plane's 47 -> 0.98)."""
    assert np.abs(periodic_component(np.full((16, 24), 3.0)) - 3.0).max() < 1e-12
    y, x = np.mgrid[0:32, 0:48].astype(float)
    u = x + 0.5 * y
    p = periodic_component(u)
    jump = max(np.abs(p[:, -1] - p[:, 0]).max(), np.abs(p[-1] - p[0]).max())
    assert jump < 0.1 * np.abs(u[:, -1] - u[:, 0]).max()
