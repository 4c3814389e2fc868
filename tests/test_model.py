"""Motion model: validation, closed forms, random phase, trajectories, simplify."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.special as sp

from dynmtf.mtf import Jitter, Linear, Motion, Trajectory, Vibration, cpp_to_lpmm, lpmm_to_cpp

from .reference import otf_quad


@pytest.mark.parametrize(
    ("build", "field", "value"),
    [
        (lambda: Motion(0.0), "exposure", "0.0"),
        (lambda: Motion(-1.0), "exposure", "-1.0"),
        (lambda: Motion(float("nan")), "exposure", "nan"),
        (lambda: Linear(float("inf")), "velocity", "inf"),
        (lambda: Vibration(-1.0, 1.0), "amplitude", "-1.0"),
        (lambda: Vibration(1.0, -2.0), "frequency", "-2.0"),
        (lambda: Vibration(1.0, 1.0, phase="x"), "phase", "'x'"),
        (lambda: Jitter(-0.1), "sigma", "-0.1"),
        (lambda: Motion(1.0, vibrations=[1.0]), "vibrations[0]", "1.0"),
        (lambda: Motion(1.0, linear=3.0), "linear", "3.0"),
    ],
)
def test_bad_values_name_the_field_and_value(build, field, value):
    with pytest.raises(ValueError) as exc:
        build()
    assert field in str(exc.value) and value in str(exc.value)


def test_motion_is_immutable_and_takes_any_sequence():
    m = Motion(1.0, Linear(2.0), (v for v in [Vibration(1.0, 2.0)]))
    assert isinstance(m.vibrations, tuple) and len(m.vibrations) == 1
    with pytest.raises(AttributeError):
        m.exposure = 2.0  # type: ignore[misc]


def test_non_finite_frequencies_are_rejected():
    with pytest.raises(ValueError, match="finite"):
        Motion(1.0, Linear(1.0)).otf(np.array([0.1, np.nan]))


def test_unit_helpers_round_trip():
    f = np.array([0.1, 0.5])
    assert np.allclose(lpmm_to_cpp(cpp_to_lpmm(f, 3.45), 3.45), f)
    # 0.5 cycles/px at 3.45 um pitch is 144.9 lp/mm
    assert math.isclose(cpp_to_lpmm(0.5, 3.45), 1000 / (2 * 3.45))


def test_closed_forms():
    f = np.linspace(-0.5, 0.5, 101)
    # pure drift: sinc with its linear phase
    h = Motion(2.0, Linear(3.0)).otf(f)
    assert np.allclose(h, np.sinc(6.0 * f) * np.exp(-1j * np.pi * 6.0 * f), atol=1e-15)
    # fast sinusoid with integer te/T: J0
    h = Motion(3.0, None, [Vibration(2.0, 5.0, 0.7)]).otf(f)
    assert np.allclose(h, sp.j0(2 * np.pi * f * 2.0), atol=1e-13)
    # Gaussian jitter
    h = Motion(1.0, jitter=Jitter(0.7)).otf(f, 0.2)
    assert np.allclose(h, np.exp(-2 * np.pi**2 * 0.49 * (f**2 + 0.04)), atol=1e-15)
    h = Motion(1.0, jitter=Jitter(0.7, angle=np.pi / 2)).otf(f, 0.2)
    assert np.allclose(h, np.exp(-2 * np.pi**2 * 0.49 * 0.04), atol=1e-15)
    # static offset (frequency 0) is a pure shift
    h = Motion(1.0, None, [Vibration(1.5, 0.0, 0.0, np.pi / 2)]).otf(0.0, f)
    assert np.allclose(h, np.exp(-2j * np.pi * 1.5 * f), atol=1e-14)


def test_expected_otf_and_second_moment_are_phase_averages():
    m = Motion(
        1.0, Linear(5.0, 0.3), [Vibration(3.0, 0.8, 0.0, 1.0), Vibration(1.0, 2.3, 0.0, 0.1)]
    )
    fx, fy = np.array([0.05, 0.2, 0.37]), np.array([0.0, -0.1, 0.3])
    # averaging over equally spaced phases is exact for |n| < count (trigonometric sums)
    phases = 2 * np.pi * np.arange(48) / 48
    hs = np.array(
        [
            m.with_vibrations([Vibration(3.0, 0.8, a, 1.0), Vibration(1.0, 2.3, b, 0.1)]).otf(
                fx, fy
            )
            for a in phases
            for b in phases
        ]
    )
    assert np.allclose(m.expected_otf(fx, fy), hs.mean(axis=0), atol=1e-12)
    assert np.allclose(m.otf_second_moment(fx, fy), (np.abs(hs) ** 2).mean(axis=0), atol=1e-12)
    # the field notes' finding: averaging the MTF gives a different, larger curve
    assert np.all(np.abs(hs).mean(axis=0)[1:] > np.abs(m.expected_otf(fx, fy))[1:])


def test_trajectory_two_points_is_exact_drift():
    tr = Trajectory([0.0, 2.0], [0.0, 6.0], [0.0, 0.0])
    f = np.linspace(-0.5, 0.5, 51)
    assert np.allclose(tr.otf(f), Motion(2.0, Linear(3.0)).otf(f), atol=1e-14)


def test_trajectory_converges_to_the_motion_at_second_order():
    m = Motion(1.0, Linear(12.0, 0.4), [Vibration(8.0, 1.0, 0.3, 2.0)])
    fx, fy = np.array([0.1, 0.3, 0.5]), np.array([0.2, -0.1, 0.05])
    ref = m.otf(fx, fy)
    errs = []
    for n in (200, 400, 800):
        t = np.linspace(0.0, 1.0, n + 1)
        x, y = m.position(t)
        errs.append(np.max(np.abs(Trajectory(t, x, y).otf(fx, fy) - ref)))
    assert 3.5 < errs[0] / errs[1] < 4.5 and 3.5 < errs[1] / errs[2] < 4.5


def test_trajectory_against_mpmath_for_a_telemetry_like_path():
    t = np.linspace(0.0, 0.5, 6)
    x = np.array([0.0, 1.0, 1.5, 1.2, 2.0, 3.0])
    y = np.array([0.0, -0.5, 0.2, 0.4, 0.1, 0.0])
    tr = Trajectory(t, x, y)
    # the piecewise-linear path integrated segment by segment in 30 digits
    import mpmath as mp

    def ref(fx, fy):
        tot = 0
        for j in range(5):

            def g(s, j=j):
                xs = x[j] + (x[j + 1] - x[j]) * s
                ys = y[j] + (y[j + 1] - y[j]) * s
                return mp.expj(-2 * mp.pi * (fx * xs + fy * ys))

            tot += mp.quad(g, [0, 1]) * (t[j + 1] - t[j])
        return complex(tot / 0.5)

    for fx, fy in [(0.3, 0.1), (-0.45, 0.4)]:
        assert abs(tr.otf(fx, fy) - ref(fx, fy)) < 1e-13


def test_trajectory_csv_loader(tmp_path):
    p = tmp_path / "path.csv"
    p.write_text("# telemetry\nt,x,y\n0,0,0\n0.5,1,0.5\n1,2,0\n")
    tr = Trajectory.from_csv(p)
    assert tr.exposure == 1.0 and tr.x[1] == 1.0
    p.write_text("t,x,y\n0,0,0\n0.5,abc,0.5\n")
    with pytest.raises(ValueError, match=r"line 3.*'x'.*'abc'"):
        Trajectory.from_csv(p)
    p.write_text("t,x,y\n0,0,0\n0,1,1\n")
    with pytest.raises(ValueError, match="strictly increasing"):
        Trajectory.from_csv(p)
    with pytest.raises(ValueError, match="cannot read"):
        Trajectory.from_csv(tmp_path / "missing.csv")


def test_simplify_drops_negligible_and_linearises_slow_vibrations():
    m = Motion(
        0.01,
        Linear(100.0),
        [Vibration(1e-5, 300.0), Vibration(2.0, 0.05, 0.4, 1.0), Vibration(1.0, 500.0, 0.2)],
    )
    res = m.simplify(tol=1e-3, fmax=0.5)
    assert res.error <= res.bound <= 1e-3
    freqs = sorted(v.frequency for v in res.motion.vibrations)
    # the 300 Hz, 1e-5 px vibration is gone; the 0.05 Hz one is drift + static offset
    assert freqs == [0.0, 500.0]
    assert res.motion.linear is not None and res.motion.linear.angle != 0.0
    assert len(res.changes) == 2
    # a vibration that matters is kept
    fast = Motion(1.0, Linear(2.0), [Vibration(1.0, 3.0)])
    res = fast.simplify(1e-3)
    assert res.motion == fast and res.error == 0.0


def test_otf_of_angled_motion_matches_mpmath_on_a_grid():
    m = Motion(0.8, Linear(-7.0, 2.0), [Vibration(3.0, 1.3, 0.2, -0.7)], Jitter(0.3))
    for fx, fy in [(0.1, 0.45), (-0.5, -0.5), (0.33, 0.0)]:
        ref = otf_quad(fx, fy, 0.8, -7.0, 2.0, [(3.0, 1.3, 0.2, -0.7)])
        ref *= math.exp(-2 * math.pi**2 * 0.09 * (fx * fx + fy * fy))
        assert abs(m.otf(fx, fy) - ref) < 1e-12


def test_centroid_is_the_paths_mean_displacement():
    # the reference: the trapezoid mean of Motion.position over a fine grid of instants
    m = Motion(0.7, Linear(9.0, 0.4), [Vibration(3, 2.3, 0.5, 1.1), Vibration(1.0, 0.0, 0.3, 2.0)])
    t = np.linspace(0.0, 0.7, 400001)
    x, y = m.position(t)
    cx, cy = m.centroid()
    assert abs(cx - np.trapezoid(x, t) / 0.7) < 1e-9 and abs(cy - np.trapezoid(y, t) / 0.7) < 1e-9
    assert Motion(1.0).centroid() == (0.0, 0.0)
