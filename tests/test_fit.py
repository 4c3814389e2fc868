"""The motion fitted to edges (dynmtf.mtf.fit_motion) on edges made independently.

Edges from ``tests/edges.py`` (exact coverage averaged over the path written out there,
Poisson noise at SNR 100), measured by ``measure_edge``, then fitted. The issue's bounds:
the drift length within 3 % and a vibration's amplitude within 5 % where the edges
identify them, and a statement where they do not.
"""

from __future__ import annotations

import functools
import math

import numpy as np
import pytest

from dynmtf import mtf
from dynmtf.mtf import fit_motion, load_scene, measure_edge

from . import edges as E

DRIFT, DRIFT_DEG = 10.0, 25.0
VIB = (2.5, 3.0, 0.4, math.radians(100))


@functools.cache
def _edges(normals, vibration=True, snr=100.0):
    vibs = [VIB] if vibration else []
    rx, ry = E.path(1.0, 500, drift=DRIFT, drift_angle=math.radians(DRIFT_DEG), vibrations=vibs)
    out = []
    for k, deg in enumerate(normals):
        frame = E.poisson(E.edge_frame((128, 128), math.radians(deg), rx, ry), snr, seed=k)
        out.append(measure_edge(frame, (0, 0, 128, 128)))
    return out


def test_three_normals_recover_drift_and_vibration(tmp_path):
    """Measured: drift 9.986 px at 24.96 deg, vibration 2.496 px at 3.00 Hz, 100.1 deg."""
    fit = fit_motion(_edges((10, 60, 130)), 1.0)
    p = fit.parameters
    assert fit.kind == "drift+vibration"
    assert p["drift_px"] == pytest.approx(DRIFT, rel=0.03)
    assert p["drift_deg"] == pytest.approx(DRIFT_DEG, abs=1.0)
    assert p["vibration_px"] == pytest.approx(VIB[0], rel=0.05)
    assert p["vibration_deg"] % 180 == pytest.approx(100.0, abs=2.0)
    assert all(fit.identifiable[k] for k in ("drift_px", "vibration_px"))
    assert any("frequency and phase trade" in n for n in fit.notes)
    assert 0.3 < fit.chi2 < 3.0  # measured 0.51 (the method's 0.003 in the weights)
    # the scene file written from the fit is read back to the same motion
    path = tmp_path / "fit.toml"
    path.write_text(fit.scene_toml())
    back = load_scene(path).for_frame(None).model
    f = np.linspace(0, 0.5, 11)
    assert np.allclose(back.otf(f, 0.3 * f), fit.motion.otf(f, 0.3 * f), atol=1e-12)


def test_one_normal_measures_the_projections_and_says_so():
    """An edge at 100 deg: the vibration (along it) and the drift's projection, 10 cos 75 =
    2.59 px (measured 2.603 and 2.505 px); one at 10 deg cannot see the vibration across it:
    the drift alone is fitted (measured 9.64 px of 9.66)."""
    fit = fit_motion(_edges((100,)), 1.0)
    assert fit.kind == "drift+vibration"
    assert fit.parameters["drift_px"] == pytest.approx(DRIFT * math.cos(math.radians(75)), rel=0.03)
    assert fit.parameters["vibration_px"] == pytest.approx(VIB[0], rel=0.05)
    assert any("share one normal" in n for n in fit.notes)
    fit = fit_motion(_edges((10,)), 1.0)
    assert fit.kind == "drift"
    assert fit.parameters["drift_px"] == pytest.approx(DRIFT * math.cos(math.radians(15)), rel=0.03)
    assert any("only the motion's projection" in n for n in fit.notes)


def test_a_drift_alone_is_not_given_a_vibration():
    """Two normals 90 deg apart: the drift and its mirror about the normal at 20 deg (15
    deg) project alike onto both, and the fit says so (measured 10.04 px at 24.9 deg)."""
    fit = fit_motion(_edges((20, 110), vibration=False), 1.0)
    assert fit.kind == "drift" and not fit.motion.vibrations
    assert fit.parameters["drift_px"] == pytest.approx(DRIFT, rel=0.03)
    deg = fit.parameters["drift_deg"]
    assert min(abs(deg - DRIFT_DEG), abs(deg - 15.0)) < 1.0
    assert any("fits as well" in n for n in fit.notes) and not fit.identifiable["drift_deg"]


def _ideal_edge(normal, length=9.0, angle=0.3):
    """A drift's exact OTF along ``normal`` times the pixel, as a measurement."""
    from types import SimpleNamespace

    f = np.linspace(0, 1, 101)
    h = np.sinc(f * length * np.cos(normal - angle))
    h = h * np.sinc(f * np.cos(normal)) * np.sinc(f * np.sin(normal))
    return SimpleNamespace(
        frequency=f,
        mtf=np.abs(h),
        ptf=np.angle(h),
        normal=normal,
        mtf_sigma=np.full(f.size, 1e-3),
        support=(-5.0, 5.0),
    )


def test_two_normals_at_any_angle_leave_the_drift_s_sign_open():
    """Normals 0.2 and 1.4 rad (not perpendicular): 9 px at 0.3 rad and 11.9 px at -29.8
    deg spread alike along both; the fit says so, and a third normal settles it."""
    fit = fit_motion([_ideal_edge(0.2), _ideal_edge(1.4)], vibrations=0)
    assert fit.parameters["drift_px"] == pytest.approx(9.0, rel=1e-3)
    assert not fit.identifiable["drift_deg"] and not fit.identifiable["drift_px"]
    assert any("11.9 px at -29.8 deg fits as well" in n for n in fit.notes)
    fit = fit_motion([_ideal_edge(0.2), _ideal_edge(1.4), _ideal_edge(2.5)], vibrations=0)
    assert fit.identifiable["drift_deg"] and not fit.notes


def test_the_scene_file_quotes_any_description(tmp_path):
    import tomllib

    fit = fit_motion([_ideal_edge(0.2), _ideal_edge(1.4), _ideal_edge(2.5)], vibrations=0)
    for text in ("frame's.tif", 'say "hi".tif', "bell\x07.tif", "back\\slash"):
        assert tomllib.loads(fit.scene_toml(text))["description"] == text


def test_bad_arguments():
    edge = _edges((20, 110), vibration=False)[0]
    with pytest.raises(ValueError, match="at least one edge"):
        fit_motion([])
    with pytest.raises(ValueError, match="exposure"):
        fit_motion(edge, -1.0)
    with pytest.raises(ValueError, match="vibrations"):
        fit_motion(edge, vibrations=2)
    with pytest.raises(ValueError, match="exposure"):
        fit_motion(edge, "one")
    with pytest.raises(ValueError, match="no measured frequency"):
        fit_motion(edge, fmax=0.005)
    assert isinstance(fit_motion(edge, vibrations=0).motion, mtf.Motion)


LENS_DRIFT = 6.0  # px at DRIFT_DEG


@functools.cache
def _system_edges(aperture=1.0, cutoff=None, drift=LENS_DRIFT):
    rx, ry = E.path(1.0, 400, drift=drift, drift_angle=math.radians(DRIFT_DEG))
    out = []
    for k, deg in enumerate((10, 60, 130)):
        frame = E.edge_frame_system(
            (128, 128), math.radians(deg), rx, ry, aperture=aperture, cutoff=cutoff
        )
        out.append(measure_edge(E.poisson(frame, 100.0, seed=k), (0, 0, 128, 128)))
    return out


def _lens(cutoff):  # a diffraction-limited lens of this cut-off, cycles/px
    return mtf.DiffractionOptics(1.0 / (0.5 * cutoff), 0.5, 1.0)


def test_the_system_edges_are_their_formulas():
    """The test's own edges: with the full pixel and no lens they are ``edge_frame``'s
    (measured 2.2e-6, the 1/64 px grid's interpolation); the Airy LSF's transform is the
    circular pupil's OTF ``(2/pi)(acos r - r sqrt(1 - r^2))`` (measured 0.0033 at low
    frequencies: the LSF's tails beyond 64 px, falling as 1/x^2, are cut)."""
    rx, ry = E.path(1.0, 300, drift=6.0, drift_angle=math.radians(25))
    a = E.edge_frame((64, 64), math.radians(10), rx, ry)
    b = E.edge_frame_system((64, 64), math.radians(10), rx, ry)
    assert np.abs(a - b).max() < 1e-5
    step = 1.0 / 64.0
    o = np.arange(-64.0, 64.0 + step / 2, step)
    lsf = E._airy_lsf_grid(0.6, 64.0, step)
    f = np.linspace(0, 0.8, 17)
    rho = np.minimum(f / 0.6, 1.0)
    pupil = (2 / math.pi) * (np.arccos(rho) - rho * np.sqrt(1 - rho**2))
    measured = np.abs(np.exp(-2j * math.pi * np.outer(f, o)) @ lsf)
    assert np.abs(measured - pupil).max() < 0.005
    assert np.abs(_lens(0.6).otf(f) - pupil).max() < 1e-12
    # a Gaussian lens's edge is the half-plane's, convolved with the normal density
    rx0, ry0 = np.zeros(1), np.zeros(1)
    g = E.edge_frame_system((64, 64), 0.0, rx0, ry0, aperture=1e-9, sigma=1.5)
    from scipy.special import ndtr

    x = np.arange(64) - 31.5  # distance of each column's centre to the edge
    assert np.abs(g[10] - (0.2 + 0.6 * ndtr(x / 1.5))).max() < 1e-5  # measured 1.3e-6


def test_edges_through_a_lens_fit_its_cutoff(tmp_path):
    """A 6 px drift through a lens of 0.6 cycles/px cut-off (its long-tailed LSF measured
    through the window the noise allows, +-4.5 px): with the lens fixed the fit explains the
    edges (reduced chi-square measured 0.51; 23 before the model was measured through the
    window), without it it does not (160); fitted free from 1.2 cycles/px the cut-off is
    0.601 +- 0.008 and the drift 5.98 px. The scene file holds the lens."""
    edges = _system_edges(cutoff=0.6)
    blind = fit_motion(edges, 1.0, vibrations=0)
    assert blind.chi2 > 20.0
    fixed = fit_motion(edges, 1.0, vibrations=0, optics=_lens(0.6))
    assert fixed.chi2 < 2.0
    assert fixed.parameters["drift_px"] == pytest.approx(LENS_DRIFT, rel=0.03)
    assert fixed.optics == _lens(0.6) and "optics_cutoff" not in fixed.parameters
    free = fit_motion(edges, 1.0, vibrations=0, optics=_lens(1.2), free=("optics",))
    p, s = free.parameters, free.sigma
    assert p["optics_cutoff"] == pytest.approx(0.6, abs=max(3 * s["optics_cutoff"], 0.01))
    assert s["optics_cutoff"] < 0.02 and free.identifiable["optics_cutoff"]
    assert p["drift_px"] == pytest.approx(LENS_DRIFT, rel=0.03)
    assert p["drift_deg"] == pytest.approx(DRIFT_DEG, abs=1.0)
    assert free.optics.f_number == pytest.approx(p["f_number"])
    path = tmp_path / "fit.toml"
    path.write_text(free.scene_toml())
    back = load_scene(path).for_frame(None).model
    assert isinstance(back, mtf.System) and back.optics == free.optics
    f = np.linspace(0, 0.5, 11)
    assert np.allclose(back.otf(f, 0.3 * f), free.model.otf(f, 0.3 * f), atol=1e-12)


def test_a_free_detector_fits_the_fill_factor():
    """A 5 px drift seen by pixels of 0.6 px aperture (fill factor 0.36): the full pixel
    fits worse (reduced chi-square measured 7.0 against 0.19), and the fill factor fitted
    free is 0.389 +- 0.05, the drift 4.99 px. On edges of one normal the aperture and the
    drift are both boxes along it: the fit says their widths trade."""
    edges = _system_edges(aperture=0.6, drift=5.0)
    full = fit_motion(edges, 1.0, vibrations=0)
    fit = fit_motion(edges, 1.0, vibrations=0, free=("detector",))
    p, s = fit.parameters, fit.sigma
    assert full.chi2 > 3 * fit.chi2
    assert p["fill_factor"] == pytest.approx(0.36, abs=2.5 * s["fill_factor"])
    assert s["fill_factor"] < 0.08
    assert p["drift_px"] == pytest.approx(5.0, rel=0.03)
    assert fit.detector.fill_factor == pytest.approx(p["fill_factor"])
    assert "fill_factor = " in fit.scene_toml()
    one = fit_motion(edges[:1], 1.0, vibrations=0, free=("detector",))
    assert not one.identifiable["fill_factor"]
    assert any("widths trade" in n for n in one.notes)


def test_bad_static_parts():
    edge = _edges((20, 110), vibration=False)[0]
    with pytest.raises(ValueError, match="free must name"):
        fit_motion(edge, vibrations=0, free=("lens",))
    with pytest.raises(ValueError, match="needs optics="):
        fit_motion(edge, vibrations=0, free=("optics",))
    with pytest.raises(ValueError, match="same blur"):
        fit_motion(edge, vibrations=0, jitter=True, optics=mtf.GaussianOptics(0.5), free="optics")
    with pytest.raises(ValueError, match="optics must be"):
        fit_motion(edge, vibrations=0, optics="f/8")
    with pytest.raises(ValueError, match="detector must be"):
        fit_motion(edge, vibrations=0, detector=0.5)


def test_a_free_gaussian_lens_and_a_vibration_with_a_free_detector():
    """Two more paths. A 6 px drift through a Gaussian lens of 0.8 px (its LSF the normal
    density): fitted free from 0.3 px, sigma 0.794 +- 0.007 and the drift 6.01 px. The
    drift and vibration of the first test seen by pixels of 0.7 px aperture (fill 0.49):
    with the detector free the vibration's search runs with it, and finds 10.00 px, 2.495
    px at 3.00 Hz, 100.0 deg and the fill factor 0.44 +- 0.085."""
    rx, ry = E.path(1.0, 400, drift=LENS_DRIFT, drift_angle=math.radians(DRIFT_DEG))
    edges = []
    for k, deg in enumerate((10, 60, 130)):
        frame = E.edge_frame_system((128, 128), math.radians(deg), rx, ry, sigma=0.8)
        edges.append(measure_edge(E.poisson(frame, 100.0, seed=k), (0, 0, 128, 128)))
    fit = fit_motion(edges, 1.0, vibrations=0, optics=mtf.GaussianOptics(0.3), free=("optics",))
    p, s = fit.parameters, fit.sigma
    assert p["optics_sigma_px"] == pytest.approx(0.8, abs=max(3 * s["optics_sigma_px"], 0.02))
    assert p["drift_px"] == pytest.approx(LENS_DRIFT, rel=0.03)
    assert isinstance(fit.optics, mtf.GaussianOptics)
    rx, ry = E.path(1.0, 500, drift=DRIFT, drift_angle=math.radians(DRIFT_DEG), vibrations=[VIB])
    edges = []
    for k, deg in enumerate((10, 60, 130)):
        frame = E.edge_frame_system((128, 128), math.radians(deg), rx, ry, aperture=0.7)
        edges.append(measure_edge(E.poisson(frame, 100.0, seed=k), (0, 0, 128, 128)))
    fit = fit_motion(edges, 1.0, free=("detector",))
    p, s = fit.parameters, fit.sigma
    assert fit.kind == "drift+vibration"
    assert p["drift_px"] == pytest.approx(DRIFT, rel=0.03)
    assert p["vibration_px"] == pytest.approx(VIB[0], rel=0.05)
    assert p["fill_factor"] == pytest.approx(0.49, abs=2.5 * s["fill_factor"])
