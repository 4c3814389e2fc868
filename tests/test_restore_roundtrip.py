"""Round trip: physical simulation -> automatic Wiener, against a sweep of fixed weights,
and automatic Richardson-Lucy against the automatic Wiener.

3 scenes x 3 motions x 2 noise levels. Frames come from :func:`dynmtf.restore.simulate`
(oversampled canvas, time-integrated path, linear 'valid' convolution, binning,
Poisson-Gaussian noise), never from the OTF multiply the filter inverts.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from dynmtf import mtf
from dynmtf.restore import images, otf_for, quality, richardson_lucy, simulate, wiener

MOTIONS = {
    # the paper's scene: v = 12 px/s, D = 8 px, 1 Hz, te = 1 s
    "paper": mtf.Motion(1.0, mtf.Linear(12.0), [mtf.Vibration(8.0, 1.0)]),
    # a long drift at 30 degrees plus a fast vibration across it
    "drift30": mtf.Motion(
        1.0,
        mtf.Linear(20.0, math.radians(30)),
        [mtf.Vibration(3.0, 37.0, 0.4, math.radians(120))],
    ),
    # two vibrations, one slow, one fast
    "twovib": mtf.Motion(
        1.0, None, [mtf.Vibration(6.0, 0.3, 1.0, 0.5), mtf.Vibration(2.0, 23.0, 0.2, 2.0)]
    ),
}
# photo-electrons per unit scene value (read noise 2 e-): noise ~1 % and ~2 % of the range
NOISE = {"low": 4000.0, "high": 1000.0}
SCENES = ("moon", "mosaic", "camera")
SWEEP = np.logspace(-1.0, 1.0, 9)  # factors on the automatic weight


@pytest.fixture(scope="module")
def scene_data():
    return {name: images.get(name) for name in SCENES}


def _border(model):
    x0, x1, y0, y1 = model.extent()
    return max(4, math.ceil(y1 - y0)), max(4, math.ceil(x1 - x0))


@pytest.mark.parametrize("noise", sorted(NOISE))
@pytest.mark.parametrize("motion", sorted(MOTIONS))
@pytest.mark.parametrize("scene", SCENES)
def test_auto_wiener_round_trip(scene_data, scene, motion, noise):
    model = MOTIONS[motion]
    sim = simulate(
        scene_data[scene], model, oversample=2, photons=NOISE[noise], read_noise=2.0, seed=11
    )
    ref, g = sim.sharp, sim.blurred
    otf = otf_for(model, g.shape)
    r = wiener(g, otf, return_info=True)
    x, info = r.image, r.info
    assert x.dtype == np.float32 and x.shape == g.shape
    p_auto = quality.psnr(ref, x, data_range=1.0)
    gain = quality.isnr(ref, g, x)
    assert gain >= 3.0, f"ISNR {gain:.2f} dB"
    reg, beta = info["reg"][0], info["beta"][0]
    sweep = [
        quality.psnr(ref, wiener(g, otf, reg=reg * f, beta=beta), data_range=1.0) for f in SWEEP
    ]
    best = max(sweep)
    # the optimum is inside the sweep, not at its ends (otherwise the sweep is too narrow)
    assert 0 < int(np.argmax(sweep)) < len(SWEEP) - 1
    assert p_auto >= best - 0.5, f"auto {p_auto:.2f} dB vs best fixed {best:.2f} dB"
    inner, border = quality.border_interior_psnr(ref, x, _border(model), data_range=1.0)
    assert border >= inner - 1.0, f"border {border:.2f} dB vs interior {inner:.2f} dB"
    # automatic RL: an improvement, within 2 dB of automatic Wiener (measured -1.81 .. +1.07)
    y = richardson_lucy(g, model)
    assert np.all(np.isfinite(y)) and y.min() >= -2e-3 * np.ptp(g)
    assert quality.isnr(ref, g, y) >= 3.0
    assert abs(quality.psnr(ref, y, data_range=1.0) - p_auto) <= 2.0


def test_periodic_boundary_rings(scene_data):
    """The check above can fail: the frame taken as periodic rings at the border."""
    model = MOTIONS["drift30"]
    sim = simulate(scene_data["camera"], model, oversample=2, photons=4000, read_noise=2.0, seed=11)
    x = wiener(sim.blurred, model, boundary="periodic")
    inner, border = quality.border_interior_psnr(sim.sharp, x, _border(model), data_range=1.0)
    assert border < inner - 1.0
    y = wiener(sim.blurred, model)
    assert quality.psnr(sim.sharp, y) > quality.psnr(sim.sharp, x) + 1.0
