"""``dynmtf measure``'s inputs: an integer file's saturated pixels, a GeoTIFF's nodata, its
own plots in a folder given, regions too large to hold in memory."""

from __future__ import annotations

import csv
import math

import numpy as np
import pytest
import tifffile
from click.testing import CliRunner
from scipy.special import erf

from dynmtf.cli.main import main
from dynmtf.io import write_frame
from dynmtf.mtf import measure_edge


def run(args):
    return CliRunner().invoke(main, [str(a) for a in args], catch_exceptions=False)


def rows_of(out):
    with (out / "measure.csv").open(newline="") as fh:
        return list(csv.DictReader(fh))


def _edge(shape, deg, blur=1.0, centre=None):
    """An erf step of ``blur`` px, its normal at ``deg`` degrees through ``centre``
    (``(x, y)``, default the frame's centre)."""
    h, w = shape
    cx, cy = centre if centre is not None else ((w - 1) / 2, (h - 1) / 2)
    y, x = np.mgrid[0:h, 0:w].astype(float)
    a = math.radians(deg)
    d = (x - cx) * math.cos(a) + (y - cy) * math.sin(a)
    return 0.5 * (1 + erf(d / (math.sqrt(2.0) * blur)))


def test_an_integer_file_s_saturated_pixels_are_left_out_as_by_the_api(tmp_path):
    """A uint8 PNG whose edge's bright side is clipped at 255: the file's pixels are read
    as float32, so the API's default (an integer type's maximum) never applied and the
    clipped pixels were measured (MTF at Nyquist 0.104, exit 0). The command now refuses
    the region with the API's own message on the uint8 array."""
    rng = np.random.default_rng(5)
    edge = _edge((128, 128), 5.7, blur=2.0) + rng.normal(0.0, 0.003, (128, 128))
    u8 = np.clip(edge * 400, 0, 255).astype(np.uint8)
    assert 0.3 < np.mean(u8 == 255) < 0.7
    write_frame(tmp_path / "sat.png", u8, dtype=np.uint8)
    with pytest.raises(ValueError) as api:
        measure_edge(u8, (32, 32, 96, 96))
    assert "left out as saturated" in str(api.value)
    out = tmp_path / "m"
    res = run(["measure", tmp_path / "sat.png", "--roi", "32,32,96,96", "-o", out])
    assert res.exit_code == 1, res.output
    assert str(api.value) in res.output
    (row,) = rows_of(out)
    assert row["status"] == "failed" and row["error"] == str(api.value)


def test_a_geotiff_s_nodata_pixels_are_missing(tmp_path):
    """A float GeoTIFF whose data footprint (a slanted square, nodata 0 around it) holds one
    faint edge at 20 degrees: the footprint's border (a step from the data to 0, ten times
    the edge's) was measured as the best edges; now only the edge inside is."""
    n = 256
    y, x = np.mgrid[0:n, 0:n].astype(float)
    a = math.radians(70.0)  # the footprint's sides at 70 and 160 degrees
    u = (x - 127.5) * math.cos(a) + (y - 127.5) * math.sin(a)
    v = -(x - 127.5) * math.sin(a) + (y - 127.5) * math.cos(a)
    inside = (np.abs(u) < 90) & (np.abs(v) < 90)
    # the edge's step a tenth of the border's, which the search ranked first
    frame = 0.5 + 0.05 * _edge((n, n), 20.0, blur=1.2)
    frame += np.random.default_rng(1).normal(0.0, 0.001, (n, n))
    frame = np.where(inside, frame, 0.0).astype(np.float32)
    src = tmp_path / "geo.tif"
    tifffile.imwrite(src, frame, extratags=[(42113, "s", 0, "0", True)])
    out = tmp_path / "m"
    res = run(["measure", src, "--edges", "2", "-o", out])
    ok = [r for r in rows_of(out) if r["status"] == "ok"]
    assert ok, res.output
    for r in ok:  # the edge's normal, never the border's 70 or 160 (+-180) degrees
        assert abs(float(r["normal_deg"]) - 20.0) < 1.0, res.output


def test_a_folder_s_own_plots_are_not_frames(tmp_path):
    """``dynmtf measure FOLDER -o FOLDER`` again: the first run's ``<stem>_edgeN.png`` were
    read as frames (and measured); now they are passed over and counted."""
    write_frame(tmp_path / "e.tif", _edge((128, 128), 5.7).astype(np.float32))
    res = run(["measure", tmp_path, "--edges", "1", "-o", tmp_path])
    assert res.exit_code == 0, res.output
    plots = sorted(p.name for p in tmp_path.glob("*_edge*.png"))
    assert plots == ["e_edge0.png"]
    res = run(["measure", tmp_path, "--edges", "1", "-o", tmp_path, "--overwrite"])
    assert res.exit_code == 0, res.output
    assert {r["file"] for r in rows_of(tmp_path)} == {str(tmp_path / "e.tif")}
    assert "1 ignored (plots of dynmtf measure)" in res.output
    assert sorted(p.name for p in tmp_path.glob("*_edge*.png")) == plots


def test_a_region_too_large_is_refused_before_any_pixel_is_read(tmp_path):
    """An 8000 x 8000 --roi peaked at 10.7 GB; one over --max-roi-pixels (2048^2 by
    default) is now a usage error naming the limit, before any file is read (the file
    here does not even exist)."""
    res = run(["measure", tmp_path / "none.tif", "--roi", "0,0,8000,8000", "-o", tmp_path / "m"])
    assert res.exit_code == 2
    assert "'0,0,8000,8000' holds 8000 x 8000 = 64,000,000 pixels" in res.output
    assert "above the limit of 4,194,304 (--max-roi-pixels" in res.output
    assert not (tmp_path / "m").exists()
    write_frame(tmp_path / "e.tif", _edge((96, 96), 5.7).astype(np.float32))
    args = ["measure", tmp_path / "e.tif", "--roi", "0,0,96,96", "-o", tmp_path / "m"]
    res = run([*args, "--max-roi-pixels", "9000"])
    assert res.exit_code == 2 and "above the limit of 9,000" in res.output
    res = run([*args, "--max-roi-pixels", "9216"])  # 96 x 96: at the limit
    assert res.exit_code == 0, res.output


def test_a_frame_declaring_too_many_pixels_is_refused(tmp_path):
    write_frame(tmp_path / "e.tif", _edge((96, 96), 5.7).astype(np.float32))
    res = run(["measure", tmp_path / "e.tif", "--max-pixels", "9000", "-o", tmp_path / "m"])
    assert res.exit_code == 1
    assert "declares 96 x 96 = 9.22e+03 pixels, above the limit of 9e+03" in res.output
