"""Model only what the frame can see (dynmtf.restore.visible): what is dropped and kept,
the error criterion against a simulation of the estimator, and the 0.05 dB bound on the
round-trip motions."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from click.testing import CliRunner

from dynmtf import mtf, restore
from dynmtf.cli.main import main
from dynmtf.io import write_frame
from dynmtf.restore import images, quality
from dynmtf.restore.visible import added_error, visible_model
from tests.cli_helpers import blurred

# the round-trip motions (tests/test_restore_roundtrip.py), each with a component added that
# a noisy frame cannot see (a fast 0.05 px vibration across, or 0.15 px of jitter), and one
# with a component it can (a 2 px vibration across the drift)
PAPER = mtf.Motion(1.0, mtf.Linear(12.0), [mtf.Vibration(8.0, 1.0)])
DRIFT30 = mtf.Motion(
    1.0, mtf.Linear(20.0, math.radians(30)), [mtf.Vibration(3.0, 37.0, 0.4, math.radians(120))]
)
TWOVIB = mtf.Motion(
    1.0, None, [mtf.Vibration(6.0, 0.3, 1.0, 0.5), mtf.Vibration(2.0, 23.0, 0.2, 2.0)]
)
TINY = mtf.Vibration(0.05, 31.0, 0.3, math.radians(90))
ROUND_TRIP = {
    "paper + tiny vibration": PAPER.with_vibrations([*PAPER.vibrations, TINY]),
    "drift30 + jitter": mtf.Motion(1.0, DRIFT30.linear, DRIFT30.vibrations, mtf.Jitter(0.15)),
    "twovib + tiny vibration": TWOVIB.with_vibrations([*TWOVIB.vibrations, TINY]),
}


SCENES = ("moon", "mosaic", "camera")
NOISE = {"low": 4000.0, "high": 1000.0}  # photo-electrons per unit, as the round trip's


@pytest.fixture(scope="module")
def frames():
    """The round-trip matrix: 3 scenes x 3 motions x 2 noise levels."""
    return {
        (scene, name, noise): restore.simulate(
            images.get(scene)[:320, :320], m, oversample=2, photons=ph, read_noise=2.0, seed=5
        )
        for scene in SCENES
        for name, m in ROUND_TRIP.items()
        for noise, ph in NOISE.items()
    }


def test_a_tiny_vibration_is_dropped_and_a_large_one_kept():
    g = blurred(192)
    tiny = mtf.Motion(0.5, mtf.Linear(8.0), [mtf.Vibration(1.5, 3.0), TINY])
    simple, rep = visible_model(g, tiny)
    assert rep["simplified"] and simple.vibrations == (mtf.Vibration(1.5, 3.0),)
    assert rep["kept"] == ["drift 8 px/s at 0 deg", "vibration 1.5 px at 3 Hz, 0 deg"]
    assert len(rep["dropped"]) == 1 and "D=0.05 px" in rep["dropped"][0]
    assert 0 <= rep["loss_db"] <= rep["max_loss_db"] and "cannot resolve" in rep["why"]
    # a 2 px vibration across a 15 px drift is what the frame shows: kept
    seen = mtf.Motion(1.0, mtf.Linear(15.0, 0.61), [mtf.Vibration(2.0, 5.0, 0.0, 2.18)])
    same, rep = visible_model(g, seen)
    assert same is seen and not rep["simplified"] and rep["dropped"] == []
    assert "costs more than" in rep["why"]


def test_what_is_not_a_motion_or_of_unknown_phase_is_kept():
    g = blurred(128)
    m = mtf.Motion(0.5, mtf.Linear(8.0), [TINY])
    assert visible_model(g, m, unknown_phase=True)[0] is m
    t = mtf.Trajectory(np.linspace(0, 0.5, 50), np.linspace(0, 4, 50))
    kept, rep = visible_model(g, t)
    assert kept is t and not rep["simplified"] and "only a Motion" in rep["why"]
    sysm = mtf.System(m, mtf.GaussianOptics(0.7))
    simple, rep = visible_model(g, sysm)  # a System's motion is simplified, its optics kept
    assert rep["simplified"] and simple.optics == sysm.optics and simple.motion.vibrations == ()
    with pytest.raises(ValueError, match="max_loss_db"):
        visible_model(g, m, max_loss_db=0.0)


def test_the_added_error_is_what_a_simulation_of_the_estimator_measures():
    """rho predicts the extra MSE of filtering with H' against H, relative to the Wiener
    error, for scenes of the prior's spectrum and white noise: measured here on periodic
    frames made in the Fourier domain (no code under test but the criterion)."""
    n, reg, beta, sigma = 128, 0.02, 2.4, 1.0
    fy, fx = np.fft.fftfreq(n)[:, None], np.fft.fftfreq(n)[None, :]
    f2 = fx**2 + fy**2
    rq = np.where(f2 > 0, reg * np.maximum(f2, 1.0 / n**2) ** (beta / 2), 0.0)
    full = mtf.Motion(1.0, mtf.Linear(9.0, 0.4), [mtf.Vibration(0.6, 7.0, 0.0, 2.0)])
    h = full.otf(np.broadcast_to(fx, f2.shape), np.broadcast_to(fy, f2.shape))
    hs = full.with_vibrations([]).otf(np.broadcast_to(fx, f2.shape), np.broadcast_to(fy, f2.shape))
    rho = added_error(h, hs, rq)
    s_img = np.where(rq > 0, sigma**2 / np.where(rq > 0, rq, 1.0), 0.0)
    w = np.conj(h) / (np.abs(h) ** 2 + rq)
    ws = np.conj(hs) / (np.abs(hs) ** 2 + rq)
    rng = np.random.default_rng(0)
    own = extra = 0.0
    for _ in range(40):
        f = np.fft.fft2(rng.standard_normal((n, n))) * np.sqrt(s_img)
        g = h * f + np.fft.fft2(sigma * rng.standard_normal((n, n)))
        e, es = w * g - f, ws * g - f
        ok = rq > 0
        own += np.sum(np.abs(e[ok]) ** 2)
        extra += np.sum(np.abs(es[ok]) ** 2) - np.sum(np.abs(e[ok]) ** 2)
    measured = extra / own
    assert 0.02 < rho < 2.0  # a case the criterion must see
    assert measured == pytest.approx(rho, rel=0.1), (measured, rho)


@pytest.mark.parametrize("noise", sorted(NOISE))
@pytest.mark.parametrize("name", sorted(ROUND_TRIP))
@pytest.mark.parametrize("scene", SCENES)
def test_the_simplified_restoration_is_within_005_db_of_the_full_one(frames, scene, name, noise):
    sim = frames[scene, name, noise]
    full = ROUND_TRIP[name]
    _, rep = visible_model(sim.blurred, full)
    assert rep["simplified"], rep  # each case has a component the frame cannot see
    a = restore.deconvolve(sim.blurred, full)
    b = restore.deconvolve(sim.blurred, full, simplify=True, return_info=True)
    assert b.model == rep
    border = 24
    crop = (slice(border, -border), slice(border, -border))
    pa = quality.psnr(sim.sharp[crop], a[crop])
    pb = quality.psnr(sim.sharp[crop], b.image[crop])
    assert abs(pb - pa) <= 0.05, (pa, pb, rep)


@pytest.mark.parametrize("name", sorted(ROUND_TRIP))
def test_rl_with_the_simplified_model_is_within_005_db(frames, name):
    sim, full = frames["mosaic", name, "high"], ROUND_TRIP[name]
    a = restore.deconvolve(sim.blurred, full, "rl")
    b = restore.deconvolve(sim.blurred, full, "rl", simplify=True)
    crop = (slice(24, -24), slice(24, -24))
    d = quality.psnr(sim.sharp[crop], b[crop]) - quality.psnr(sim.sharp[crop], a[crop])
    assert abs(d) <= 0.05, d


def test_the_command_line_simplifies_unless_exact(tmp_path):
    src = tmp_path / "g.tif"
    write_frame(src, blurred(128), dtype=np.uint16)
    scene = ["--exposure", "0.5", "--velocity", "8", "--vibration", "1.5,3"]
    scene += ["--vibration", "0.05,31,17,90"]
    r1 = CliRunner().invoke(main, ["restore", str(src), *scene, "-o", str(tmp_path / "a")])
    r2 = CliRunner().invoke(
        main, ["restore", str(src), *scene, "-o", str(tmp_path / "b"), "--exact"]
    )
    assert r1.exit_code == 0 and r2.exit_code == 0, r1.output + r2.output
    rec = json.loads((tmp_path / "a" / "report.json").read_text())["files"][0]
    assert rec["model"]["simplified"] and "D=0.05 px" in rec["model"]["dropped"][0]
    assert any(n.startswith("model simplified") for n in rec["notes"])
    assert "model: kept drift 8 px/s" in r1.output
    rec = json.loads((tmp_path / "b" / "report.json").read_text())["files"][0]
    assert rec["model"] is None and "model:" not in r2.output
