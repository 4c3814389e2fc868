"""The one-vibration series kernel sums 32 frequencies at a time (lanes ordered by their
truncation order, the terms near resonance summed apart): arrays that mix what a lane
block may hold, against the independent mpmath series of ``tests/reference.py``."""

from __future__ import annotations

import math

import mpmath as mp
import numpy as np
import pytest

from dynmtf.mtf import Linear, Motion, Vibration, series

from .reference import otf_series_mp

TOL = 1e-12


def _series(f, te, v, D, nu, phi, tol=TOL, bound=True):
    f = np.asarray(f, dtype=float)
    z = (2 * math.pi * D * f)[None, :]
    return series.otf_series(f, v, te, z, np.array([nu]), np.array([phi]), tol, bound=bound)


def _check(f, te, v, D, nu, phi, sample, tol=TOL):
    h, orders, bounds = _series(f, te, v, D, nu, phi, tol)
    assert np.all(np.isfinite(h))
    assert np.all(bounds <= tol)
    for i in sample:
        ref = otf_series_mp(f[i], te, v, D, nu, phi)
        # within the frequency's own truncation bound, plus rounding of ~1e-15 per
        # sqrt(term) (measured: never above the bound on these arrays)
        rounding = 1e-15 * math.sqrt(2 * orders[0, i] + 1)
        assert abs(h[i] - ref) <= bounds[i] + rounding, (i, f[i], h[i], ref)
    return h, orders


@pytest.mark.usefixtures("both_versions")
def test_a_block_mixing_orders_signs_and_tiny_arguments():
    # |z| from 0 and 1e-12 (the small-argument series) to 500 in one array, both signs,
    # shuffled so that a chunk's counting sort and the lanes' own Miller starts matter
    rng = np.random.default_rng(3)
    f = np.concatenate([[0.0, 1e-12, -1e-12, 3e-10, 0.5, -0.5], rng.uniform(-0.5, 0.5, 91)])
    rng.shuffle(f)
    D = 500 / math.pi  # |z| <= 500
    sample = [int(i) for i in np.argsort(np.abs(f))[[0, 1, 2, 3, 15, 30, 45, 60, 75, 95, 96]]]
    _h, orders = _check(f, 1.0, 12.0, D, 1.3, 0.4, sample)
    assert orders.min() == 0 and orders.max() > 500


@pytest.mark.usefixtures("both_versions")
@pytest.mark.parametrize(
    ("label", "c", "v"),
    [("a cycle", 1.0, 20.0), ("0.013 cycles", 0.013, 20.0), ("1e4 cycles", 1e4, 1e5)],
)
def test_terms_at_and_around_resonance(label, c, v):
    # d = f v te at n c exactly, 1e-12 off it, and either side of the |b| = 0.5 switch
    # between the vector pass and the terms summed apart (|n c - d| = 0.25 / pi)
    near = 0.25 / math.pi
    ds = []
    for n in (1, 2, 3):
        for off in (0.0, 1e-12, -1e-12, near * (1 - 1e-9), near * (1 + 1e-9), -near, 0.3):
            ds.append(n * c + off)
    f = np.array(ds) / v
    _check(f, 1.0, v, 3.0, c, 0.9, range(f.size))


@pytest.mark.usefixtures("both_versions")
def test_every_lane_of_a_short_block_and_across_chunks():
    # 1, 31, 33 frequencies (a short last block repeats its last lane) and 2049 (a second
    # chunk): each value equals the same frequency evaluated alone
    for n in (1, 31, 33, 2049):
        f = np.linspace(-0.47, 0.43, n)
        h, orders, _ = _series(f, 1.0, 12.0, 8.0, 1.0, 0.3)
        for i in sorted({0, n // 2, n - 1}):
            alone, o1, _ = _series(f[i : i + 1], 1.0, 12.0, 8.0, 1.0, 0.3)
            # the same terms, summed in another order of lanes: rounding only
            assert abs(h[i] - alone[0]) <= 2e-15
            assert orders[0, i] == o1[0, 0]
        ref = otf_series_mp(f[-1], 1.0, 12.0, 8.0, 1.0, 0.3)
        assert abs(h[-1] - ref) <= TOL


def test_no_bound_asked_gives_the_same_values():
    f = np.random.default_rng(0).uniform(-0.5, 0.5, 3000)
    h, orders, bounds = _series(f, 1.0, 12.0, 8.0, 1.0, 0.0)
    h2, orders2, none = _series(f, 1.0, 12.0, 8.0, 1.0, 0.0, bound=False)
    assert none is None
    assert np.array_equal(h, h2) and np.array_equal(orders, orders2)
    assert np.all(bounds <= TOL)


def test_sincospi_polynomial_against_mpmath():
    mp.mp.dps = 30
    r = np.concatenate([np.linspace(-0.5, 0.5, 201), [1e-300, -1e-17, 1e-9, 0.4999999999]])
    s, c = series._sincospi_numpy(r)
    ref_s = np.array([float(mp.sin(mp.pi * mp.mpf(float(x)))) for x in r])
    ref_c = np.array([float(mp.cos(mp.pi * mp.mpf(float(x)))) for x in r])
    # relative for sin (its small values feed sin(pi r)/(pi P) near resonance)
    with np.errstate(invalid="ignore"):
        rel = np.where(ref_s != 0, np.abs(s - ref_s) / np.abs(ref_s), np.abs(s))
    assert rel.max() <= 4e-16  # measured 2.5e-16
    assert np.abs(c - ref_c).max() <= 3e-16  # measured 2.3e-16 (on 20001 points)


def test_non_finite_input_is_refused():
    with pytest.raises(ValueError, match="finite"):
        _series(np.array([0.1, np.nan]), 1.0, 12.0, 8.0, 1.0, 0.0)


@pytest.mark.parametrize("case", ["2 pi f D = 1000", "te/T = 1e4 at resonance"])
def test_huge_arguments_go_to_the_general_kernel(case, monkeypatch):
    # past _LANES_MAX_Z (1e5: 32 lanes of orders would need 25 MiB a thread) one vibration
    # is summed by the general kernel; here the threshold is lowered to reach it with the
    # mpmath cases of test_series
    from .test_series import EXTREME_1D

    _, f, te, v, D, nu, phi = next(c for c in EXTREME_1D if c[0] == case)
    called = []
    multi = series._series_multi
    monkeypatch.setattr(series, "_LANES_MAX_Z", 1.0)
    monkeypatch.setattr(series, "_series_multi", lambda *a: called.append(1) or multi(*a))
    h, _orders, bounds = _series([f], te, v, D, nu, phi)
    assert called and bounds[0] <= TOL
    assert abs(h[0] - otf_series_mp(f, te, v, D, nu, phi)) <= TOL


@pytest.mark.usefixtures("both_versions")
def test_a_lane_past_its_order_at_exact_resonance():
    # a tiny z (order 0 or 1) at d = 2 c exactly, in the block of a larger z: past its own
    # order its term is left out, though b = 0 there (it raised ZeroDivisionError / gave NaN)
    f = np.array([2.0 / 12.0, 0.3, 2.0 / 12.0])
    z = np.array([[1e-9, 5.0, -3e-9]])
    h, orders, bounds = series.otf_series(f, 12.0, 1.0, z, np.array([1.0]), np.array([0.2]))
    assert np.all(np.isfinite(h)) and orders[0, 0] < orders[0, 1]
    for i, D in ((0, 1e-9 / (2 * math.pi * f[0])), (2, -3e-9 / (2 * math.pi * f[2]))):
        ref = otf_series_mp(f[i], 1.0, 12.0, D, 1.0, 0.2)
        assert abs(h[i] - ref) <= bounds[i] + 1e-15


@pytest.mark.usefixtures("both_versions")
def test_an_oblique_vibration_on_a_frame_grid_is_finite():
    # cos(pi/4) != sin(pi/4) in floating point: on the grid's diagonal z is ~1e-16 while
    # d = 12 fx is an integer (a resonance past the order 0 of that lane)
    m = Motion(1.0, Linear(12.0), [Vibration(8.0, 1.0, 0.3, math.pi / 4)])
    f = np.fft.fftfreq(256)
    h = m.otf(f[None, :], f[:, None], method="series")
    assert np.all(np.isfinite(h))
    from .reference import otf_quad

    for fx, fy in ((-0.25, 0.25), (0.5, -0.5)):  # two of the resonances that raised
        ref = otf_quad(fx, fy, 1.0, 12.0, 0.0, [(8.0, 1.0, 0.3, math.pi / 4)])
        assert abs(m.otf(fx, fy, method="series") - ref) <= TOL


@pytest.mark.parametrize(
    ("nu", "d"), [(-1.0, -1.0), (-1.0, -1.0 - 1e-12), (-2.5, 3.0), (0.0, 0.37)]
)
def test_negative_and_zero_vibration_frequencies(nu, d):
    # otf_series takes any sign of nu: the lanes' kernel gets (|nu|, -phi), nu = 0 the
    # general kernel (it gave 1.2e-6 near resonance and raised at nu = 0)
    f = d / 12.0
    h, _, bounds = _series([f], 1.0, 12.0, 3.0, nu, 0.4)
    assert abs(h[0] - otf_series_mp(f, 1.0, 12.0, 3.0, nu, 0.4)) <= bounds[0] + 1e-14


def test_a_large_phase_keeps_its_digits():
    # the weights' phases n phi are reduced in double-double: phi = 1e4 + 0.3 at |z| = 200
    # (orders to 260) is as accurate as phi = 0.3 (measured 2.0e-16 for both)
    D = 200 / math.pi
    for phi in (0.3, 1e4 + 0.3):
        h, _, _ = _series([0.5], 1.0, 12.0, D, 1.0, phi)
        assert abs(h[0] - otf_series_mp(0.5, 1.0, 12.0, D, 1.0, phi)) <= 1e-15


@pytest.mark.usefixtures("both_versions")
def test_several_vibrations_from_tables_with_large_phases():
    # the general kernel's terms are products of per-order tables (coefficients with their
    # phases reduced exactly, e^{2 pi i n c}): large phases, a negative z, a resonance
    from .reference import otf_quad

    vibs = [(6.0, 1.3, 1e3 + 0.4, 0.2), (3.0, 7.0, -2e3 + 1.1, 1.9)]
    m = Motion(1.0, Linear(12.0, 0.3), [Vibration(*v) for v in vibs])
    fx = np.array([0.31, -0.42, 0.25 / math.cos(0.3), 0.05])
    fy = np.array([0.12, 0.37, 0.0, -0.49])
    h, info = m.otf(fx, fy, method="series", info=True)
    for i in range(fx.size):
        ref = otf_quad(fx[i], fy[i], 1.0, 12.0, 0.3, vibs)
        # within the frequency's bound plus rounding (measured: 5.9e-16 at most)
        assert abs(h[i] - ref) <= info.error_bound[i] + 1e-15, (i, h[i], ref)
