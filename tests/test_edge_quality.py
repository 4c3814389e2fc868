"""GIQE-5 and the edge figures before and after a restoration."""

from __future__ import annotations

import math

import numpy as np
import pytest

from dynmtf.restore.quality import edge_quality, giqe5

from . import edges as E

#: (rer_1, rer_2, gsd m, snr, elevation rad) -> (niirs, gsd_w, rer), computed with pyBSM
#: 0.16.1's pybsm.metrics.functional.giqe5 in an environment of its own (it pins numba
#: < 0.63 on Python < 3.13, older than dynmtf's, so it is not a test dependency).
PYBSM = [
    ((0.35, 0.35, 0.52832, 50.0, math.pi / 2), (5.015165370148328, 0.52832, 0.35)),
    (
        (0.2, 0.5, 0.3, 20.0, math.pi / 3),
        (5.492034024973412, 0.3109843948884233, 0.2714417616594907),
    ),
    ((0.9, 0.6, 1.5, 100.0, 1.2), (3.634443744794253, 1.526626257114769, 0.6868285455319991)),
    ((0.1, 0.15, 0.05, 5.0, math.pi / 2), (5.675321328090633, 0.05, 0.1144714242553332)),
    ((0.55, 0.55, 2.0, 300.0, 0.8), (3.134357544018066, 2.173182995373608, 0.55)),
]


@pytest.mark.parametrize(("args", "want"), PYBSM)
def test_giqe5_equals_pybsm(args, want):
    assert giqe5(*args) == pytest.approx(want, rel=1e-12, abs=1e-12)


def test_giqe5_is_the_published_niirs_5_case_and_checks_its_domain():
    """GIQE-5's own example (RER 0.35, GSD 20.8 in, SNR 50, nadir): NIIRS 5.0."""
    assert giqe5(0.35, 0.35, 20.8 * 0.0254, 50.0)[0] == pytest.approx(5.0, abs=0.02)
    for bad in [(0.0, 0.3, 1.0, 50.0), (0.3, 0.3, -1.0, 50.0), (0.3, 0.3, 1.0, math.nan)]:
        with pytest.raises(ValueError, match="positive"):
            giqe5(*bad)
    with pytest.raises(ValueError, match="elevation"):
        giqe5(0.3, 0.3, 1.0, 50.0, elevation=2.0)


def test_edge_figures_before_and_after_against_the_truth():
    """A blurred edge and the same edge less blurred (both made independently): the
    figures rise as they should, and the MTF at Nyquist matches each truth to 0.01."""
    shape, deg = (128, 128), 12.0
    rx, ry = E.path(1.0, 500, drift=12.0, drift_angle=math.radians(deg))
    sx, sy = E.path(1.0, 500, drift=2.0, drift_angle=math.radians(deg))
    before = E.poisson(E.edge_frame(shape, math.radians(deg), rx, ry), 300.0, seed=1)
    after = E.poisson(E.edge_frame(shape, math.radians(deg), sx, sy), 150.0, seed=2)
    q = edge_quality(before, after, rois=[(0, 0, 128, 128)], gsd=0.5)
    assert q["edges"] == 1
    for tag, (px, py) in (("before", (rx, ry)), ("after", (sx, sy))):
        truth = float(E.true_mtf([0.5], math.radians(deg), px, py)[0])
        assert q[f"edge_mtf_nyquist_{tag}"] == pytest.approx(truth, abs=0.01)
    assert q["rer_after"] > q["rer_before"] and q["niirs_after"] > q["niirs_before"]
    assert q["edge_noise_gain"] == pytest.approx(2.0, rel=0.2)  # SNR 300 -> 150
    empty = edge_quality(np.zeros((64, 64)), np.zeros((64, 64)))
    assert empty["edges"] == 0 and empty["rer_before"] is None


def test_the_reports_edge_columns_are_edge_qualitys_figures():
    from dynmtf.cli.options import EDGE_COLUMNS

    q = edge_quality(np.zeros((64, 64)), np.zeros((64, 64)))
    assert set(EDGE_COLUMNS) == set(q) and len(EDGE_COLUMNS) == len(q)


def test_clipped_pixels_of_a_float_copy_are_left_out_with_saturation():
    # a frame read as float32 no longer says where its detector clipped: saturation= does
    y, x = np.mgrid[0:160, 0:160]
    d = x - 79.5 + 0.1 * (y - 79.5)
    clip = 40000.0
    frame = np.minimum(60000.0 * 0.5 * (1 + np.tanh(d / 3.0)), clip).astype(np.float32)
    frame += np.random.default_rng(0).normal(0, 30.0, frame.shape).astype(np.float32)
    frame = np.minimum(frame, clip)  # a clipped bright side: no plateau to measure
    assert edge_quality(frame, frame)["edges"] >= 1  # the clipped plateau read as data
    assert edge_quality(frame, frame, saturation=clip)["edges"] == 0
