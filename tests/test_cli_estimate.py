"""``dynmtf estimate`` and ``dynmtf restore --estimate``: frames on disk, no scene."""

from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest
from click.testing import CliRunner
from skimage import data

from dynmtf import mtf, restore
from dynmtf.cli.main import main
from dynmtf.io import write_frame
from dynmtf.mtf.scene import load_scene


def run(args):
    return CliRunner().invoke(main, [str(a) for a in args], catch_exceptions=False)


@pytest.fixture(scope="module")
def frames(tmp_path_factory):
    """A 12 px drift at 33 deg on the camera (uint16), and the sharp camera."""
    d = tmp_path_factory.mktemp("frames")
    scene = data.camera().astype(float) / 255
    m = mtf.Motion(1.0, mtf.Linear(12.0, math.radians(33)))
    sim = restore.simulate(scene, m, oversample=2, photons=None, read_noise=0.01, seed=1)
    write_frame(d / "blur.tif", np.clip(sim.blurred * 60000, 0, 65535).astype(np.uint16))
    sharp = scene[::2, ::2] + np.random.default_rng(0).normal(0, 0.01, (256, 256))
    write_frame(d / "sharp.tif", np.clip(sharp * 60000, 0, 65535).astype(np.uint16))
    return d


def test_estimate_writes_a_table_and_scene_files(frames, tmp_path):
    out = tmp_path / "e"
    res = run(
        ["estimate", frames / "blur.tif", frames / "sharp.tif", "--exposure", "0.5", "-o", out]
    )
    assert res.exit_code == 0, res.output
    rows = {r["file"].split("/")[-1]: r for r in csv.DictReader((out / "estimate.csv").open())}
    assert rows["blur.tif"]["kind"] == "drift" and rows["sharp.tif"]["kind"] == "none"
    assert float(rows["blur.tif"]["drift_px"]) == pytest.approx(12.0, rel=0.05)
    doc = json.loads((out / "estimate.json").read_text())["estimates"]
    assert {e["kind"] for e in doc} == {"drift", "none"}
    m = load_scene(out / "blur_estimate.toml").for_frame(None).model
    assert m.exposure == 0.5
    assert m.linear.velocity * 0.5 == pytest.approx(12.0, rel=0.05)  # px/s over 0.5 s
    assert "no measurable blur" in res.output
    again = run(["estimate", frames / "blur.tif", "-o", out])
    assert again.exit_code == 2 and "--overwrite" in again.output


def test_estimate_refuses_what_it_cannot_read(tmp_path):
    bad = tmp_path / "bad.tif"
    bad.write_bytes(b"not a tiff")
    small = tmp_path / "small.tif"
    write_frame(small, np.zeros((20, 20), np.uint16))
    res = run(["estimate", bad, small, "-o", tmp_path / "e"])
    assert res.exit_code == 1
    assert "bad.tif" in res.output and "at least 64" in res.output
    res = run(["estimate", small, "--channel", "2", "-o", tmp_path / "e2"])
    assert res.exit_code == 1 and "channel" in res.output


def test_estimate_leaves_out_an_integer_files_saturated_pixels(frames, tmp_path):
    # the file's pixels are read as floats: the estimate sees the clipped ones only through
    # the file's type, as NaN; the patch is avoided and the drift still measured
    from dynmtf.io import read_frame

    pixels = read_frame(frames / "blur.tif").pixels.astype(np.uint16)
    pixels[100:140, 90:150] = 65535  # a clipped patch (inside: no border to trim)
    write_frame(tmp_path / "clipped.tif", pixels, dtype="uint16")
    res = run(["estimate", tmp_path / "clipped.tif", "-o", tmp_path / "e"])
    assert res.exit_code == 0, res.output
    record = json.loads((tmp_path / "e" / "estimate.json").read_text())["estimates"][0]
    assert any("were avoided" in n for n in record["notes"]), record["notes"]
    assert record["parameters"]["drift_px"] == pytest.approx(12.0, rel=0.05)


@pytest.mark.parametrize(
    "option,value", [("--exposure", "inf"), ("--exposure", "nan"), ("--max-length", "nan")]
)
def test_estimate_refuses_a_number_that_is_not_finite_before_any_work(frames, option, value):
    res = run(["estimate", frames / "blur.tif", option, value, "-o", "never-written"])
    assert res.exit_code == 2 and "finite" in res.output, res.output


def test_estimate_refuses_an_output_folder_under_a_file(frames, tmp_path):
    (tmp_path / "file").write_text("")
    res = run(["estimate", frames / "blur.tif", "-o", tmp_path / "file" / "sub"])
    assert res.exit_code == 2 and "cannot write there" in res.output, res.output


@pytest.mark.parametrize("value", ["0", "nan"])
def test_restore_estimate_refuses_a_bad_exposure_before_any_work(frames, tmp_path, value):
    res = run(["restore", frames / "blur.tif", "--estimate", "--exposure", value, "-o", tmp_path])
    assert res.exit_code == 2 and "--exposure" in res.output, res.output


def test_an_empty_input_name_is_not_the_current_folder(frames, tmp_path, monkeypatch):
    monkeypatch.chdir(frames)  # it holds two frames, which "" must not name
    res = run(["estimate", "", "-o", tmp_path / "e"])
    assert res.exit_code == 1 and "empty input name" in res.output, res.output
    assert not (tmp_path / "e" / "blur_estimate.toml").exists()


def test_restore_estimate_restores_reports_and_resumes(frames, tmp_path):
    out = tmp_path / "r"
    res = run(["restore", frames / "blur.tif", frames / "sharp.tif", "--estimate", "-o", out])
    assert res.exit_code == 1, res.output  # the sharp frame has no blur to restore
    report = json.loads((out / "report.json").read_text())
    by = {f["input"].split("/")[-1]: f for f in report["files"]}
    assert by["blur.tif"]["status"] == "ok"
    assert any("motion estimated blind" in n for n in by["blur.tif"]["notes"])
    from dynmtf.io import read_header

    meta = read_header(out / "blur_restored.tif").provenance  # the output's own record
    assert meta["scene"]["estimated"] is True
    assert meta["scene"]["scene_table"]["drift"]["velocity_px_s"] == pytest.approx(12, rel=0.05)
    assert "no measurable blur" in by["sharp.tif"]["error"]
    assert (out / "blur_estimate.toml").exists() and (out / "blur_restored.tif").exists()
    again = run(["restore", frames / "blur.tif", "--estimate", "-o", out])
    assert again.exit_code == 0, again.output
    report = json.loads((out / "report.json").read_text())
    assert report["files"][0]["status"] == "skipped"  # the estimate read back: same scene


def test_restore_estimate_never_reuses_another_inputs_estimate(frames, tmp_path):
    out = tmp_path / "r"
    assert run(["restore", frames / "blur.tif", "--estimate", "-o", out]).exit_code == 0
    (out / "blur_restored.tif").unlink()
    other = tmp_path / "o" / "blur.tif"  # another frame of the same name
    other.parent.mkdir()
    other.write_bytes((frames / "sharp.tif").read_bytes())
    res = run(["restore", other, "--estimate", "-o", out])
    assert res.exit_code == 1 and "was not estimated from" in res.output
    res = run(["restore", frames / "blur.tif", "--estimate", "--exposure", "2", "-o", out])
    assert res.exit_code == 1 and "--exposure 2" in res.output
    res = run(
        ["restore", frames / "blur.tif", "--estimate", "--max-pixels", "1000", "-o", tmp_path / "m"]
    )
    assert res.exit_code == 1 and "--max-pixels" in res.output
    assert not (tmp_path / "m" / "blur_estimate.toml").exists()  # refused before estimating


def test_restore_estimate_excludes_a_scene(frames, tmp_path):
    (tmp_path / "s.toml").write_text("exposure_s = 1.0\n[drift]\nvelocity_px_s = 5.0\n")
    res = run(
        [
            "restore",
            frames / "blur.tif",
            "--estimate",
            "--scene",
            tmp_path / "s.toml",
            "-o",
            tmp_path / "o",
        ]
    )
    assert res.exit_code == 2 and "--estimate replaces the scene" in res.output
    res = run(
        ["restore", frames / "blur.tif", "--estimate", "--velocity", "5", "-o", tmp_path / "o"]
    )
    assert res.exit_code == 2 and "--velocity" in res.output
