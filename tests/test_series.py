"""The exact OTF against independent mpmath references on hard cases."""

from __future__ import annotations

import math

import mpmath as mp
import numpy as np
import pytest
import scipy.special as sp
from hypothesis import given, settings
from hypothesis import strategies as st

from dynmtf import jit
from dynmtf.mtf import Linear, Motion, Vibration, series
from dynmtf.mtf import baselines as bl

from .reference import otf_quad, otf_series_mp

TOL = 1e-12

# (label, f, te, v, D, nu, phi): one vibration along the drift (x) axis
HARD_1D = [
    ("paper scene", 0.37, 1.0, 12.0, 8.0, 1.0, 0.0),
    ("f = 0", 0.0, 1.0, 12.0, 8.0, 1.0, 0.4),
    ("v = 0", 0.31, 1.0, 0.0, 8.0, 1.7, 0.2),
    ("D = 0", 0.31, 1.0, 12.0, 0.0, 1.0, 0.0),
    ("nu = 0 (static offset)", 0.31, 1.0, 12.0, 8.0, 0.0, 0.7),
    ("exact resonance f v = 3 nu", 0.25, 1.0, 12.0, 8.0, 1.0, 0.0),
    ("1e-12 off resonance", 0.25 + 1e-12, 1.0, 12.0, 8.0, 1.0, 0.0),
    ("resonance paper eq. 14 NaN", 0.5, 1.0, 12.0, 8.0, 1.0, 0.0),
    ("te/T = 1e-3", 0.4, 1.0, 5.0, 8.0, 1e-3, 0.3),
    ("te/T = 0.25", 0.45, 1.0, 2.0, 3.0, 0.25, 0.0),
    ("te = 1e-6 s", 0.41, 1e-6, 3e6, 2.0, 2.5e5, 1.1),
    ("negative velocity", 0.29, 2.0, -12.0, 8.0, 1.0, 0.0),
    ("negative frequency", -0.29, 2.0, 12.0, 8.0, 1.0, 0.0),
    ("phase != 0", 0.33, 0.7, 7.0, 4.0, 2.3, 2.1),
    ("2 pi f D = 46 (paper truncation fails)", 0.5, 1.0, 3.0, 46 / math.pi, 1.3, 0.0),
]

# cases too oscillatory for the direct integral: 30-digit mpmath series
EXTREME_1D = [
    ("2 pi f D = 300", 0.5, 1.0, 12.0, 300 / math.pi, 1.0, 0.3),
    ("2 pi f D = 1000", 0.5, 1.0, 12.0, 1000 / math.pi, 1.0, 0.3),
    ("2 pi f D = 1000 at resonance", 0.5, 1.0, 12.0, 1000 / math.pi, 2.0, 0.0),
    ("te/T = 1e4", 0.43, 1.0, 12.0, 8.0, 1e4, 0.5),
    ("te/T = 1e4 at resonance", 0.5, 1.0, 2e4, 3.0, 1e4, 0.0),
    ("te/T = 1e4, 1e-12 off resonance", 0.5 + 1e-12, 1.0, 2e4, 3.0, 1e4, 0.0),
]


def _motion(te, v, D, nu, phi):
    return Motion(te, Linear(v), [Vibration(D, nu, phi)])


@pytest.mark.parametrize("case", HARD_1D, ids=[c[0] for c in HARD_1D])
@pytest.mark.parametrize("method", ["auto", "series", "quadrature"])
def test_hard_cases_against_mpmath_integral(case, method):
    _, f, te, v, D, nu, phi = case
    ref = otf_quad(f, 0.0, te, v, 0.0, [(D, nu, phi, 0.0)])
    got = _motion(te, v, D, nu, phi).otf(f, method=method)
    assert np.isfinite(got)
    assert abs(got - ref) <= TOL, (got, ref)


@pytest.mark.usefixtures("both_versions")
@pytest.mark.parametrize("case", EXTREME_1D, ids=[c[0] for c in EXTREME_1D])
def test_extreme_cases_against_mpmath_series(case):
    _, f, te, v, D, nu, phi = case
    ref = otf_series_mp(f, te, v, D, nu, phi)
    got, info = _motion(te, v, D, nu, phi).otf(f, info=True)
    assert np.isfinite(got)
    assert abs(got - ref) <= TOL, (got, ref)
    assert info.error_bound <= TOL


@pytest.mark.parametrize("tol", [1e-4, 1e-8])
def test_looser_tolerances_are_met_with_a_lower_miller_start(tol):
    """Miller's recurrence starts where Kapteyn's bound puts J_M below 1e-3 tol: a looser
    tol costs fewer orders and still meets itself, on the hard, extreme and multi-vibration
    cases (the same mpmath references as above)."""
    for _, f, te, v, D, nu, phi in HARD_1D:
        ref = otf_quad(f, 0.0, te, v, 0.0, [(D, nu, phi, 0.0)])
        got, info = _motion(te, v, D, nu, phi).otf(f, tol=tol, method="series", info=True)
        assert abs(got - ref) <= tol and info.error_bound <= tol
    for _, f, te, v, D, nu, phi in EXTREME_1D[:3]:
        ref = otf_series_mp(f, te, v, D, nu, phi)
        assert abs(_motion(te, v, D, nu, phi).otf(f, tol=tol) - ref) <= tol
    for _, (fx, fy), te, v, ang, vibs in ANGLED:
        m = Motion(te, Linear(v, ang), [Vibration(*vb) for vb in vibs])
        assert (
            abs(m.otf(fx, fy, tol=tol, method="series") - otf_quad(fx, fy, te, v, ang, vibs)) <= tol
        )
    # the order needed falls with tol: the paper's scene at |z| = 25
    z = 2 * math.pi * 0.5 * 8.0
    assert series.truncation_order(z, tol) < series.truncation_order(z, 1e-12)


def test_mpmath_series_reference_agrees_with_integral():
    # the second reference is itself checked against the definition
    for _, f, te, v, D, nu, phi in HARD_1D[:8]:
        a = otf_series_mp(f, te, v, D, nu, phi)
        b = otf_quad(f, 0.0, te, v, 0.0, [(D, nu, phi, 0.0)])
        assert abs(a - b) < 1e-20 + 1e-14


ANGLED = [
    (
        "drift 30 deg + vibration across",
        (0.21, -0.33),
        1.0,
        12.0,
        math.radians(30),
        [(8.0, 1.0, 0.3, math.radians(120))],
    ),
    (
        "two vibrations, slow and fast",
        (0.4, 0.1),
        1.0,
        3.0,
        0.0,
        [(2.0, 0.3, 0.0, 0.0), (1.0, 37.0, 1.0, math.radians(90))],
    ),
    (
        "two vibrations same axis near resonance",
        (0.25, 0.0),
        1.0,
        12.0,
        0.0,
        [(3.0, 1.0, 0.0, 0.0), (2.0, 2.0, 0.5, 0.0)],
    ),
    (
        "three vibrations",
        (-0.3, 0.2),
        0.5,
        4.0,
        1.0,
        [(1.5, 0.4, 0.0, 0.2), (1.0, 3.0, 1.0, 2.0), (0.5, 11.0, 2.0, 1.0)],
    ),
]


@pytest.mark.parametrize("case", ANGLED, ids=[c[0] for c in ANGLED])
@pytest.mark.parametrize("method", ["auto", "series", "quadrature"])
def test_angled_and_multi_vibration_against_mpmath(case, method):
    _, (fx, fy), te, v, ang, vibs = case
    m = Motion(te, Linear(v, ang), [Vibration(*vb) for vb in vibs])
    ref = otf_quad(fx, fy, te, v, ang, vibs)
    got = m.otf(fx, fy, method=method)
    assert abs(got - ref) <= TOL, (got, ref)


def test_parallel_compilation_on_the_hard_cases(monkeypatch):
    """The series' parallel compilation (frequency counts from ``dynmtf.jit.PARALLEL_FROM``
    on; the cases above run the serial one) against the same mpmath references."""
    monkeypatch.setattr(jit, "PARALLEL_FROM", 0)
    for _, f, te, v, D, nu, phi in HARD_1D:
        ref = otf_quad(f, 0.0, te, v, 0.0, [(D, nu, phi, 0.0)])
        assert abs(_motion(te, v, D, nu, phi).otf(f, method="series") - ref) <= TOL
    for _, (fx, fy), te, v, ang, vibs in ANGLED:
        m = Motion(te, Linear(v, ang), [Vibration(*vb) for vb in vibs])
        assert abs(m.otf(fx, fy, method="series") - otf_quad(fx, fy, te, v, ang, vibs)) <= TOL


@pytest.mark.usefixtures("both_versions")
def test_array_of_frequencies_is_never_nan_and_meets_tol():
    m = _motion(1.0, 12.0, 8.0, 1.0, 0.0)
    f = np.linspace(-0.5, 0.5, 4001)  # includes every resonance n nu = f v
    h = m.otf(f)
    assert np.all(np.isfinite(h))
    for fi in f[::250]:
        assert abs(m.otf(fi) - otf_quad(fi, 0.0, 1.0, 12.0, 0.0, [(8.0, 1.0, 0.0, 0.0)])) <= TOL


def test_info_reports_order_and_bound():
    m = _motion(1.0, 12.0, 8.0, 1.0, 0.0)
    _h, info = m.otf(np.array([0.0, 0.1, 0.5]), info=True, method="series")
    assert list(info.method) == ["closed", "series", "series"]
    z = 2 * math.pi * 0.5 * 8.0
    n = info.orders[0, 2]
    # the order is the smallest meeting tol by the bound, and the true tail is below it
    assert series.tail_bound(n, z) <= TOL < series.tail_bound(n - 1, z)
    true_tail = 2 * sum(abs(float(mp.besselj(k, z))) for k in range(n + 1, n + 40))
    assert true_tail <= info.error_bound[2] <= TOL


@pytest.mark.parametrize("z", [0.5, 5.0, 46.0, 200.0, 1000.0])
def test_kapteyn_bound_is_rigorous_and_tight(z):
    n = np.arange(int(z) + 1, int(z) + 80)
    exact = np.array([abs(float(mp.besselj(int(k), z))) for k in n])
    bound = series.bessel_bound(n, z)
    assert np.all(exact <= bound)
    assert np.all(bound <= 3.0 * np.sqrt(2 * np.pi * n) * exact + 1e-300)  # near-sharp


def test_order_beats_paper_truncation_and_bound():
    # the paper's N = 20 (orders <= 40) loses accuracy once 2 pi f D > ~40
    # (here te/T = 0.5: 3.7e-4 absolute error at 2 pi f D = 46)
    f, v, D, nu, te = 0.5, 12.0, 46 / math.pi, 0.5, 1.0
    exact = abs(otf_quad(f, 0.0, te, v, 0.0, [(D, nu, 0.0, 0.0)]))
    paper = bl.paper_eq14(f, v, D, nu, te, order=20)
    assert abs(paper - exact) > 1e-4
    assert abs(_motion(te, v, D, nu, 0.0).mtf(f) - exact) <= TOL
    # eq. 24's bound grows like exp((pi f D)^2); ours stays below tol at order ~|z|
    pfd = math.pi * f * D
    eq24 = 8 * math.exp(pfd**2 + pfd) * pfd**41 / math.factorial(41)
    assert eq24 > 1.0
    assert series.tail_bound(series.truncation_order(2 * pfd), 2 * pfd) <= TOL


def test_miller_bessel_against_scipy_and_mpmath():
    for x in (1e-9, 0.3, 7.0, 46.0, 1000.0):
        j = series.miller_bessel(x, int(x) + 30)
        ks = list(range(0, len(j), max(1, len(j) // 12)))
        ref = np.array([float(mp.besselj(k, x)) for k in ks])
        assert np.max(np.abs(j[ks] - ref)) < 1e-15
        assert np.max(np.abs(j[:50] - sp.jv(np.arange(min(50, len(j))), x))) < 5e-14
    assert np.allclose(series.miller_bessel(-3.0, 5), sp.jv(np.arange(6), -3.0), atol=1e-15)


def test_auto_picks_series_for_many_cycles_and_quadrature_for_several_slow_vibrations():
    m = _motion(1.0, 12.0, 8.0, 50.0, 0.0)
    f = np.full(4000, 0.4)  # enough work that loading the series' kernels pays
    _, info = m.otf(f, info=True)
    assert set(info.method) == {"series"}
    _, info = m.otf(0.4, info=True)  # the series is loaded now: the cost model decides
    assert info.method == "series"
    slow3 = Motion(
        1.0,
        Linear(1.0),
        [Vibration(20.0, 0.05), Vibration(15.0, 0.07, 1.0, 1.0), Vibration(10.0, 0.1, 2.0, 2.0)],
    )
    h, info = slow3.otf(0.4, 0.1, info=True)
    assert info.method == "quadrature"
    ref = otf_quad(
        0.4, 0.1, 1.0, 1.0, 0.0, [(20.0, 0.05, 0, 0), (15.0, 0.07, 1, 1), (10.0, 0.1, 2, 2)]
    )
    assert abs(h - ref) <= TOL


@pytest.mark.parametrize("c", [0.01, 0.05, 0.1, 0.3, 1.0, 50.0])
@pytest.mark.parametrize("tol", [1e-4, 1e-12])
def test_the_series_everywhere_shortcut_agrees_with_the_per_frequency_choice(c, tol, monkeypatch):
    """Where one vibration's cost model is said to favour the series at every |z| and d,
    the per-frequency decision on a wide grid never picks quadrature; where it is not, the
    grid has frequencies that go to quadrature (the shortcut is not simply always on)."""
    from dynmtf.mtf import evaluate

    a, d = np.meshgrid(
        np.geomspace(1e-3, 1e4, 300), np.concatenate([[0.0], np.geomspace(1e-3, 1e3, 40)])
    )
    z = a.ravel()[None, :]
    d = d.ravel()
    spread = math.log10(1.0 / tol) ** (2.0 / 3.0)
    margin = 0.5 * math.log(1.0 / tol) + 4.0
    everywhere = evaluate._series_everywhere(c, spread, margin)
    monkeypatch.setattr(evaluate, "_series_everywhere", lambda *args: False)
    monkeypatch.setattr(evaluate, "_series_ready", lambda k: True)
    per_frequency, _ = evaluate._choose("auto", d, z, np.array([c]), tol)
    assert per_frequency.all() == everywhere
    assert everywhere == (c >= 0.3)  # the paper's scene (c = 1) takes the shortcut


def test_a_fresh_process_integrates_small_inputs_rather_than_load_the_series():
    """Before the series' kernels are loaded (about a second), a small input goes to
    quadrature; once they are, the cost model decides, and the two agree to 1e-12."""
    import subprocess
    import sys

    code = (
        "from dynmtf.mtf import Motion, Linear, Vibration; import numpy as np\n"
        "m = Motion(1.0, Linear(10.0, 0.44), [Vibration(2.5, 3.0, 0.4, 1.75)])\n"
        "f = np.linspace(0.01, 0.5, 150)\n"
        "a, i = m.otf(f, 0.4 * f, info=True); m.otf(f, method='series')\n"
        "b, j = m.otf(f, 0.4 * f, info=True)\n"
        "names = lambda x: ','.join(sorted(map(str, set(x.method))))\n"
        "print(names(i), names(j), float(np.abs(a - b).max()))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    first, then, diff = out.stdout.split()
    assert first == "closed,quadrature" or first == "quadrature", out.stdout
    assert "quadrature" not in then and "series" in then, out.stdout
    assert float(diff) <= 1e-12


freq = st.floats(-0.7, 0.7, allow_nan=False)
motions = st.builds(
    lambda te, v, a, vibs: Motion(te, Linear(v, a), vibs),
    st.floats(1e-3, 10.0),
    st.floats(-30.0, 30.0),
    st.floats(-math.pi, math.pi),
    st.lists(
        st.builds(
            Vibration,
            st.floats(0.0, 10.0),
            st.floats(0.0, 50.0),
            st.floats(-math.pi, math.pi),
            st.floats(-math.pi, math.pi),
        ),
        max_size=2,
    ),
)


@settings(max_examples=60, deadline=None)
@given(motions, freq, freq)
def test_properties(m, fx, fy):
    h = m.otf(np.array([fx, -fx, 0.0]), np.array([fy, -fy, 0.0]))
    assert np.all(np.isfinite(h))
    assert h[2] == 1.0
    assert abs(h[0]) <= 1.0 + 1e-12
    assert abs(h[1] - np.conj(h[0])) <= 1e-12
