"""The paper's formulas, their errata, its simulation, and its findings."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.special as sp

from dynmtf.mtf import Linear, Motion, Vibration, paper, simulation
from dynmtf.mtf import baselines as bl

from .reference import otf_quad


def test_eq14_as_printed_lacks_one_over_te():
    exact = abs(otf_quad(0.05, 0.0, 2.0, 12.0, 0.0, [(8.0, 1.0, 0.0, 0.0)]))
    printed = bl.paper_eq14(0.05, 12.0, 8.0, 1.0, 2.0, as_printed=True)
    fixed = bl.paper_eq14(0.05, 12.0, 8.0, 1.0, 2.0)
    assert math.isclose(exact, 0.0840, abs_tol=5e-5)
    assert math.isclose(printed, 0.169, abs_tol=5e-4)
    assert abs(fixed - exact) < 1e-12


def test_eq14_as_printed_is_nan_at_resonance_and_corrected_is_not():
    assert np.isnan(bl.paper_eq14(0.5, 12.0, 8.0, 1.0, 1.0, as_printed=True))
    exact = abs(otf_quad(0.5, 0.0, 1.0, 12.0, 0.0, [(8.0, 1.0, 0.0, 0.0)]))
    assert abs(bl.paper_eq14(0.5, 12.0, 8.0, 1.0, 1.0) - exact) < 1e-12


def test_eq26_correct_form_is_the_drift_mtf_and_printed_is_not():
    f = np.linspace(0.01, 0.5, 50)
    exact = Motion(1.5, Linear(4.0)).mtf(f)
    assert np.allclose(bl.linear_mtf(f, 4.0, 1.5), exact, atol=1e-15)
    assert not np.allclose(bl.linear_mtf(f, 4.0, 1.5, as_printed=True), exact, atol=1e-2)


def test_eq28_j0_is_exact_only_for_integer_periods():
    f = np.linspace(0.0, 0.5, 40)
    assert np.allclose(
        bl.j0_mtf(f, 2.0), Motion(2.0, None, [Vibration(2.0, 3.0)]).mtf(f), atol=1e-13
    )
    assert not np.allclose(
        bl.j0_mtf(f, 2.0), Motion(1.0, None, [Vibration(2.0, 0.3)]).mtf(f), atol=1e-2
    )


def test_former_and_product_are_the_documented_approximations():
    m = Motion(0.5, Linear(12.0), [Vibration(8.0, 1.0, 0.5)])
    f = np.linspace(0.0, 0.5, 21)
    v0 = 12.0 - 2 * math.pi * 8.0 * math.sin(0.5)
    assert np.allclose(
        np.abs(bl.former_method_otf(m, f)), np.abs(np.sinc(f * v0 * 0.5)), atol=1e-15
    )
    prod = bl.product_otf(m, f)
    sep = Motion(0.5, Linear(12.0)).otf(f) * Motion(0.5, None, [Vibration(8.0, 1.0, 0.5)]).otf(f)
    assert np.allclose(prod, sep, atol=1e-14)
    assert np.max(np.abs(prod - m.otf(f))) > 0.05  # mixed motion is not a product


def test_simulation_converges_to_the_exact_model():
    m = Motion(1.0, Linear(12.0), [Vibration(8.0, 1.0, 0.3)])
    f = np.linspace(0.01, 0.3, 15)
    errs = []
    for samples in (1000, 4000):
        sim = simulation.simulate_otf(m, f, optics="gaussian", width=0.6, samples=samples)
        errs.append(np.max(np.abs(sim - m.otf(f))))
    assert errs[1] < 1e-7 and 12 < errs[0] / errs[1] < 20  # midpoint rule: O(dt^2)
    # the Airy pattern's slowly decaying tails are truncated by the finite canvas
    sim = simulation.simulate_otf(m, f, optics="airy", width=0.6, samples=4000)
    assert np.max(np.abs(sim - m.otf(f))) < 1e-3


def test_average_relative_error_is_eq27():
    assert simulation.average_relative_error([1.1, 0.9], [1.0, 1.0]) == pytest.approx(10.0)
    with pytest.raises(ValueError):
        simulation.average_relative_error([1.0], [1.0, 2.0])


def test_table1_findings_hold():
    # the paper: its method within 5% of the simulation, the former method far off. Ours:
    # 1.8e-4 .. 5.4e-4 % with the default sampling, 0.39 % (2.34 % at te = 0.5 s) with the
    # paper's 12 samples per period
    for rows, limit in ((paper.table1(), 2e-3), (paper.table1(samples_per_period=12), 0.6)):
        for r in rows:
            lim = 3.5 if (limit == 0.6 and r["exposure_s"] == 0.5) else limit
            assert r["exact_error_pct"] < lim, r
            assert r["former_error_pct"] > 10 * r["exact_error_pct"]
            if r["exposure_s"] >= 1.0:
                assert r["former_error_pct"] > 100.0
                assert r["product_error_pct"] > 100.0


def test_figure2_findings_hold():
    f, curves = paper.figure2(np.array([0.15, 0.3]))
    # high-frequency vibration degrades more than low-frequency vibration of the same
    # amplitude, and the curves tend to one limit as te/T grows
    low = min(curves[0.25].min(), curves[0.5].min())
    assert all(np.all(curves[r] < low) for r in (1.0, 2.0, 4.0, 8.0))
    assert np.all(np.diff([curves[r][1] for r in (1.0, 2.0, 4.0, 8.0)]) < 0)
    limit = np.sinc(2.0 * f) * sp.j0(2 * np.pi * f * 1.0)  # te/T -> inf: drift x J0
    assert np.max(np.abs(curves[8.0] - np.abs(limit))) < 0.05


def test_figure3_findings_hold():
    blur, amp, maps = paper.figure3(n=9)
    # integer ratios te/T = 1 and 2 give similar maps; a quarter cycle differs
    d12 = np.mean(np.abs(maps[1.0] - maps[2.0]))
    d14 = np.mean(np.abs(maps[0.25] - maps[1.0]))
    assert d12 < 0.5 * d14

    # a quarter cycle is close to linear motion (the former method), one period is not
    def former_err(ratio):
        errs = []
        for i, a in enumerate(amp):
            for j, b in enumerate(blur):
                Motion(1.0, Linear(b), [Vibration(a, ratio)])
                mid = Motion(1.0, Linear(b - a), [])  # chord of a quarter cycle
                errs.append(abs(maps[ratio][i, j] - mid.mtf(0.5)[()]))
        return np.mean(errs)

    assert former_err(0.25) < former_err(1.0)
