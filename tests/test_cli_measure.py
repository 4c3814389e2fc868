"""``dynmtf measure``: edges in frames on disk, found or given, with and without a scene."""

from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest
from click.testing import CliRunner

from dynmtf.cli.main import main
from dynmtf.io import write_frame

from . import edges as E

VIB = (2.0, 5.0, 0.7, math.radians(115))
SCENE = f"""exposure_s = 1.0
[drift]
velocity_px_s = 8.0
angle_deg = 30.0
[[vibrations]]
amplitude_px = {VIB[0]}
frequency_hz = {VIB[1]}
phase_deg = {math.degrees(VIB[2])!r}
angle_deg = 115.0
"""


def run(args):
    return CliRunner().invoke(main, [str(a) for a in args], catch_exceptions=False)


def _edge_file(path, channels=None, deg=20.0):
    """A 256 x 320 uint16 frame: a flat field with one blurred slanted edge in a 128 px
    square (the square's own sides are pixel-aligned: not usable)."""
    rx, ry = E.path(1.0, 500, drift=8.0, drift_angle=math.radians(30), vibrations=[VIB])
    frame = np.full((256, 320), 0.3)
    frame[40:168, 150:278] = E.edge_frame((128, 128), math.radians(deg), rx, ry)
    frame = np.clip(E.poisson(frame, 300.0, seed=2) * 60000, 0, 65535).astype(np.uint16)
    if channels:
        frame = np.stack([frame] * channels, axis=-1)
    write_frame(path, frame)
    return rx, ry


def test_edges_found_measured_and_compared_with_the_scene(tmp_path):
    rx, ry = _edge_file(tmp_path / "edge.tif")
    (tmp_path / "scene.toml").write_text(SCENE)
    out = tmp_path / "m"
    res = run(["measure", tmp_path / "edge.tif", "--scene", tmp_path / "scene.toml", "-o", out])
    assert res.exit_code == 0, res.output
    rows = list(csv.DictReader((out / "measure.csv").open()))
    ok = [r for r in rows if r["status"] == "ok"]
    assert ok and all(r["status"] in ("ok", "skipped") for r in rows)
    doc = json.loads((out / "measure.json").read_text())["edges"]
    assert len(doc) == len(ok)
    for entry in doc:
        f = np.asarray(entry["frequency"])
        truth = E.true_mtf(f, entry["normal"], rx, ry)
        k = f <= 0.5
        # measured and model against the simulation's truth (measured 0.006 and 0.004)
        assert np.abs(np.asarray(entry["mtf"]) - truth)[k].max() < 0.015
        assert np.abs(np.asarray(entry["model_mtf"]) - truth)[k].max() < 0.01
        assert abs(math.degrees(entry["normal"]) - 20.0) < 0.3
    assert all((out / f"edge_edge{r['edge']}.png").stat().st_size > 10_000 for r in ok)
    assert "MTF at Nyquist" in res.output


def test_a_given_region_without_an_edge_fails_with_its_reason(tmp_path):
    _edge_file(tmp_path / "edge.tif")
    res = run(["measure", tmp_path / "edge.tif", "--roi", "0,0,100,100", "-o", tmp_path / "m"])
    assert res.exit_code == 1
    assert "no straight edge" in res.output or "no edge" in res.output
    rows = list(csv.DictReader((tmp_path / "m" / "measure.csv").open()))
    assert rows[0]["status"] == "failed" and rows[0]["x0"] == "0"


def test_channels_outputs_and_bad_arguments(tmp_path):
    _edge_file(tmp_path / "rgb.tif", channels=3)
    res = run(["measure", tmp_path / "rgb.tif", "-o", tmp_path / "m"])
    assert res.exit_code == 1 and "--channel" in res.output
    res = run(["measure", tmp_path / "rgb.tif", "--channel", "1", "-o", tmp_path / "m2"])
    assert res.exit_code == 0, res.output
    res = run(["measure", tmp_path / "rgb.tif", "--channel", "1", "-o", tmp_path / "m2"])
    assert res.exit_code == 2 and "--overwrite" in res.output  # nothing replaced silently
    res = run(["measure", tmp_path / "rgb.tif", "--roi", "1,2,3", "-o", tmp_path / "m3"])
    assert res.exit_code == 2 and "x0,y0,x1,y1" in res.output
    res = run(["measure", tmp_path / "missing.tif", "-o", tmp_path / "m4"])
    assert res.exit_code == 1


def test_fit_writes_a_scene_that_restore_reads(tmp_path):
    """One edge (normal 20 deg): the fit gives the motion's projection onto it and says
    so; the scene file it writes loads as a scene."""
    from dynmtf.mtf import load_scene

    _edge_file(tmp_path / "edge.tif")
    out = tmp_path / "m"
    res = run(["measure", tmp_path / "edge.tif", "--edges", "1", "--fit", "-o", out])
    assert res.exit_code == 0, res.output
    fit = json.loads((out / "measure.json").read_text())["fits"][0]
    assert any("one normal" in n for n in fit["notes"])
    # the drift's and the vibration's projections onto 20 deg: 8 cos 10 = 7.9 px and
    # 2 cos 95 = 0.17 px (too small to need a vibration)
    projection = 8.0 * math.cos(math.radians(10))
    assert fit["parameters"]["drift_px"] == pytest.approx(projection, rel=0.05)
    scene = load_scene(out / "edge_fit.toml").for_frame(None)
    assert scene.model.linear is not None
    assert "note:" in res.output and "wrote" in res.output


def test_evaluate_edges_before_and_after(tmp_path):
    """``dynmtf evaluate --edges --gsd``: the same edges measured in the blurred frame and in
    a sharper one standing for its restoration; the figures rise."""
    _edge_file(tmp_path / "b.tif")
    rx, ry = E.path(1.0, 500, drift=1.2, drift_angle=math.radians(30))  # MTF(0.5) ~ 0.3
    frame = np.full((256, 320), 0.3)
    frame[40:168, 150:278] = E.edge_frame((128, 128), math.radians(20.0), rx, ry)
    write_frame(tmp_path / "r.tif", (E.poisson(frame, 300.0, seed=3) * 60000).astype(np.uint16))
    out = tmp_path / "q.json"
    res = run(
        [
            "evaluate",
            tmp_path / "r.tif",
            "--blurred",
            tmp_path / "b.tif",
            "--edges",
            "--gsd",
            "0.5",
            "-o",
            out,
        ]
    )
    assert res.exit_code == 0, res.output
    row = json.loads(out.read_text())["files"][0]
    assert row["edges"] >= 1
    assert row["rer_after"] > row["rer_before"] and row["niirs_after"] > row["niirs_before"]
    assert row["edge_mtf_nyquist_after"] > row["edge_mtf_nyquist_before"]


def test_frames_of_one_name_keep_their_own_outputs(tmp_path):
    """a/edge.tif and b/edge.tif in one run: their plots and fits get distinct names, and
    --gsd without --edges is a usage error rather than ignored."""
    for sub in ("a", "b"):
        (tmp_path / sub).mkdir()
        _edge_file(tmp_path / sub / "edge.tif", deg=20.0 if sub == "a" else 25.0)
    out = tmp_path / "m"
    res = run(
        [
            "measure",
            tmp_path / "a" / "edge.tif",
            tmp_path / "b" / "edge.tif",
            "--edges",
            "1",
            "-o",
            out,
        ]
    )
    assert res.exit_code == 0, res.output
    rows = [r for r in csv.DictReader((out / "measure.csv").open()) if r["status"] == "ok"]
    assert sorted(r["plot"] for r in rows) == [
        str(out / "edge-2_edge0.png"),
        str(out / "edge_edge0.png"),
    ]
    res = run(["evaluate", tmp_path / "a" / "edge.tif", "--gsd", "0.5"])
    assert res.exit_code == 2 and "--edges" in res.output


def test_the_fitted_motion_s_esf_lies_on_the_measured_one():
    """The figure's fitted ESF (the fitted path moving the pixel's own ESF) against the
    measured ESF of the edge it was fitted to: within 0.01 (measured 0.0032; 0.0008 without
    noise)."""
    from dynmtf.cli.measure_cmd import _model_esf
    from dynmtf.mtf import fit_motion, measure_edge

    rx, ry = E.path(1.0, 500, drift=8.0, drift_angle=math.radians(30), vibrations=[VIB])
    frame = E.poisson(E.edge_frame((128, 128), math.radians(20.0), rx, ry), 300.0, seed=2)
    m = measure_edge(frame, (0, 0, 128, 128))
    esf = _model_esf(fit_motion(m, 1.0).motion, m)
    assert np.abs(esf - m.esf).max() < 0.01


def test_options_that_would_be_ignored_are_refused(tmp_path):
    _edge_file(tmp_path / "edge.tif")
    res = run(
        [
            "measure",
            tmp_path / "edge.tif",
            "--roi",
            "150,40,278,168",
            "--edges",
            "2",
            "-o",
            tmp_path / "a",
        ]
    )
    assert res.exit_code == 2 and "without --roi" in res.output
    res = run(["measure", tmp_path / "edge.tif", "--channel", "1", "-o", tmp_path / "b"])
    assert res.exit_code == 1 and "one channel; --channel 1 is none" in res.output


def test_restore_reports_edge_figures_before_and_after(tmp_path):
    """``dynmtf restore --edges --gsd``: the report holds the edge figures of each frame,
    whole or tiled (then on the central crop), and a frame without an edge says so."""
    _edge_file(tmp_path / "b.tif")
    (tmp_path / "s.toml").write_text(SCENE)
    write_frame(
        tmp_path / "flat.tif",
        (np.random.default_rng(0).normal(0.3, 0.01, (128, 128)) * 60000).astype(np.uint16),
    )
    for extra, out in (([], "whole"), (["--tile", "192"], "tiled")):
        args = [
            "restore",
            tmp_path / "b.tif",
            tmp_path / "flat.tif",
            "--scene",
            tmp_path / "s.toml",
        ]
        res = run([*args, "--edges", "--gsd", "0.5", "--no-preview", "-o", tmp_path / out, *extra])
        assert res.exit_code == 0, res.output
        recs = {
            r["input"].rsplit("/", 1)[-1]: r
            for r in json.loads((tmp_path / out / "report.json").read_text())["files"]
        }
        row = recs["b.tif"]
        assert row["status"] == "ok" and row["edges"] >= 1
        assert row["rer_after"] > row["rer_before"] and row["niirs_after"] > row["niirs_before"]
        assert row["edge_mtf_nyquist_after"] > row["edge_mtf_nyquist_before"]
        assert row["edge_noise_gain"] > 1  # restoration amplifies the noise
        flat = recs["flat.tif"]
        assert flat["edges"] == 0 and any("no straight, slanted edge" in n for n in flat["notes"])
        with open(tmp_path / out / "report.csv", newline="") as fh:
            rows = list(csv.DictReader(fh))
        assert "niirs_after" in rows[0] and any(r["niirs_after"] for r in rows)
    assert "central crop" in " ".join(recs["flat.tif"]["notes"])


@pytest.mark.parametrize(
    ("args", "message"),
    [(["--gsd", "0.5"], "--gsd needs --edges"), (["--edges", "--elevation", "60"], "needs --gsd")],
)
def test_restore_edge_options_that_would_be_ignored_are_refused(tmp_path, args, message):
    _edge_file(tmp_path / "b.tif")
    res = CliRunner().invoke(main, ["restore", str(tmp_path / "b.tif"), *args])
    assert res.exit_code == 2 and message in res.output


def test_restore_edges_never_cost_the_output(tmp_path, monkeypatch):
    """A failure inside the edge measurement is a note; the restored frame is written. A
    non-finite --gsd is a usage error (click's ranges let nan through)."""
    from dynmtf.restore import quality

    _edge_file(tmp_path / "b.tif")
    (tmp_path / "s.toml").write_text(SCENE)

    def broken(*args, **kwargs):
        raise RuntimeError("no luck")

    monkeypatch.setattr(quality, "edge_quality", broken)
    out = tmp_path / "o"
    res = run(
        [
            "restore",
            tmp_path / "b.tif",
            "--scene",
            tmp_path / "s.toml",
            "--edges",
            "--no-preview",
            "-o",
            out,
        ]
    )
    assert res.exit_code == 0, res.output
    rec = json.loads((out / "report.json").read_text())["files"][0]
    assert rec["status"] == "ok" and (out / "b_restored.tif").exists()
    assert any("edge figures failed" in n and "no luck" in n for n in rec["notes"])
    for bad in ("nan", "inf"):
        r = CliRunner().invoke(main, ["restore", str(tmp_path / "b.tif"), "--edges", "--gsd", bad])
        assert r.exit_code == 2 and "finite" in r.output


def test_fit_free_fits_the_scene_s_lens(tmp_path):
    """Three edges of a drift through a lens of 0.6 cycles/px cut-off; the scene gives a
    lens of 1.2: ``--fit --fit-free optics`` fits its cut-off (f-number 1 / (0.5 fc)) and
    writes it to the scene file; --fit-free alone or without a lens is a usage error."""
    from dynmtf.mtf import load_scene

    rx, ry = E.path(1.0, 400, drift=6.0, drift_angle=math.radians(25))
    frame = np.full((160, 480), 0.5)
    for k, deg in enumerate((10, 60, 130)):
        edge = E.edge_frame_system((128, 128), math.radians(deg), rx, ry, cutoff=0.6)
        frame[16:144, 16 + 160 * k : 144 + 160 * k] = E.poisson(edge, 100.0, seed=k)
    write_frame(tmp_path / "lens.tif", (frame * 60000).astype(np.uint16))
    scene = tmp_path / "scene.toml"
    scene.write_text(
        'exposure_s = 1.0\n[optics]\ntype = "diffraction"\nf_number = 1.6666666666666667\n'
        "wavelength_um = 0.5\npixel_pitch_um = 1.0\n"
    )
    rois = [f"{16 + 160 * k},16,{144 + 160 * k},144" for k in range(3)]
    args = ["measure", tmp_path / "lens.tif"] + [a for r in rois for a in ("--roi", r)]
    out = tmp_path / "m"
    res = run([*args, "--fit", "--fit-free", "optics", "--scene", scene, "-o", out])
    assert res.exit_code == 0, res.output
    fit = json.loads((out / "measure.json").read_text())["fits"][0]
    assert fit["parameters"]["optics_cutoff"] == pytest.approx(0.6, abs=0.02)
    assert fit["parameters"]["drift_px"] == pytest.approx(6.0, rel=0.03)
    back = load_scene(out / "lens_fit.toml").for_frame(None).model
    assert back.optics.f_number == pytest.approx(fit["parameters"]["f_number"])
    res = run([*args, "--fit-free", "optics", "-o", tmp_path / "u1"])
    assert res.exit_code == 2 and "give it with --fit" in res.output
    res = run([*args, "--fit", "--fit-free", "optics", "-o", tmp_path / "u2"])
    assert res.exit_code == 2 and "[optics]" in res.output


def _erf_file(path, shape=(128, 128), deg=5.7):
    """A noise-free float32 erf edge of 1 px through the frame's centre (as the reviewer's
    ``edge_f32.tif``)."""
    from scipy.special import erf

    h, w = shape
    y, x = np.mgrid[0:h, 0:w].astype(float)
    a = math.radians(deg)
    d = (x - (w - 1) / 2) * math.cos(a) + (y - (h - 1) / 2) * math.sin(a)
    write_frame(path, (0.5 * (1 + erf(d / math.sqrt(2.0)))).astype(np.float32))


def test_an_output_folder_under_a_file_is_a_usage_error(tmp_path):
    """``-o out/ofile/sub`` with ``out/ofile`` a file: a NotADirectoryError traceback at
    the folder's mkdir; now restore's usage error."""
    _erf_file(tmp_path / "e.tif")
    (tmp_path / "ofile").write_text("")
    res = CliRunner().invoke(
        main, ["measure", str(tmp_path / "e.tif"), "-o", str(tmp_path / "ofile" / "sub")]
    )
    assert res.exit_code == 2, res.output
    assert f"-o {tmp_path / 'ofile' / 'sub'}: cannot write there: Not a directory" in res.output


def test_a_parameter_without_a_standard_error_is_null_in_the_json(tmp_path, monkeypatch):
    """A fitted parameter whose standard error is NaN (not identified: one normal does not
    give the drift's direction) was written as NaN (invalid JSON) and printed as "± nan";
    it is null and "no standard error" now. (The fit is the one --fit gets on such a
    frame, made here so that the test is fast.)"""
    from dynmtf.mtf import Linear, Motion
    from dynmtf.mtf import fit as fit_module

    fitted = fit_module.MotionFit(
        Motion(1.0, Linear(2.2, math.radians(5.7))),
        "drift",
        {"drift_px": 2.2, "drift_deg": 5.7},
        {"drift_px": 0.09, "drift_deg": math.nan},
        {"drift_px": True, "drift_deg": False},
        {},
        (),
        0.5,
    )
    monkeypatch.setattr(fit_module, "fit_motion", lambda *args, **kwargs: fitted)
    _erf_file(tmp_path / "e.tif")
    out = tmp_path / "m"
    res = run(["measure", tmp_path / "e.tif", "--edges", "1", "--fit", "-o", out])
    assert res.exit_code == 0, res.output

    def refuse(token):
        raise AssertionError(f"{token} in measure.json")

    doc = json.loads((out / "measure.json").read_text(), parse_constant=refuse)
    assert doc["fits"][0]["sigma"] == {"drift_px": 0.09, "drift_deg": None}
    assert "nan" not in res.output
    assert "drift_px 2.2 ± 0.09, drift_deg 5.7 (not identified: no standard error)" in res.output


def test_plots_of_an_earlier_run_are_refused_up_front(tmp_path):
    """An earlier run's plots, its table and report deleted: both regions failed with
    "edge0.png exists" (the counter never moved on) and the summary said no region held
    a usable edge. Every output is now checked before any work."""
    _erf_file(tmp_path / "e.tif", shape=(192, 128))  # two regions of 64 px apart
    out = tmp_path / "m"
    res = run(["measure", tmp_path / "e.tif", "--edges", "2", "-o", out])
    assert res.exit_code == 0, res.output
    (out / "measure.csv").unlink()
    (out / "measure.json").unlink()
    res = run(["measure", tmp_path / "e.tif", "--edges", "2", "-o", out])
    assert res.exit_code == 2, res.output
    assert f"{out / 'e_edge0.png'} exists" in res.output and "--overwrite" in res.output
    assert not (out / "measure.csv").exists()
    res = run(["measure", tmp_path / "e.tif", "--edges", "2", "-o", out, "--overwrite"])
    assert res.exit_code == 0, res.output
    rows = list(csv.DictReader((out / "measure.csv").open()))
    assert [r["edge"] for r in rows if r["status"] == "ok"] == ["0", "1"]


def test_found_edges_on_the_grid_and_small_frames(tmp_path):
    """Without --roi: an edge at 0 degrees was "no straight edge found ... try another
    --size"; it is named as an edge too near the pixel grid. A 48 px frame (smaller than
    the 64 px regions) was "no straight edge found"; it is searched whole."""
    _erf_file(tmp_path / "flat.tif", deg=0.0)
    res = run(["measure", tmp_path / "flat.tif", "-o", tmp_path / "a"])
    assert res.exit_code == 1
    assert "an edge was found" in res.output
    assert "within 1.5 degrees of the pixel grid or its diagonal" in res.output
    assert "--size" not in res.output
    _erf_file(tmp_path / "small.tif", shape=(48, 48))
    res = run(["measure", tmp_path / "small.tif", "-o", tmp_path / "b"])
    assert res.exit_code == 0, res.output
    assert "small.tif edge 0 (0,0,48,48)" in res.output
