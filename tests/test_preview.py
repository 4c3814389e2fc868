"""The before/after figure: labelled frames, the detail box, the MTF cuts along the drift
and each vibration."""

from __future__ import annotations

import math

import numpy as np

from dynmtf import mtf, restore
from dynmtf.cli.preview import before_after, detail_box
from dynmtf.io import read_frame
from dynmtf.restore.quality import no_reference
from tests.cli_helpers import blurred


def test_the_figure_names_its_panels_and_cuts_along_each_direction(tmp_path):
    # the scene: a 15 px drift at 35 degrees and a 2 px vibration at 125 degrees
    m = mtf.Motion(
        1.0, mtf.Linear(15.0, math.radians(35)), [mtf.Vibration(2.0, 5.0, 0.0, math.radians(125))]
    )
    g = blurred(160).astype(np.float32)
    r = restore.deconvolve(g, m, return_info=True)
    info = r.info
    params = {k: info[k] for k in ("reg", "beta", "work_shape")} | {"prior": "spectrum"}
    figures = no_reference(g, r.image, m, "wiener", info)
    p = tmp_path / "g_before_after.png"
    texts = before_after(
        p,
        g,
        r.image,
        name="g.tif",
        model=m,
        method="wiener",
        params=params,
        figures=figures,
        model_lines=["drift 15 px/s at 35 deg", "vibration 2 px at 5 Hz, 125 deg"],
    )
    h, w = g.shape
    for want in (
        "g.tif: restored by dynmtf (wiener)",
        f"input (blurred), {w} × {h} px",
        f"restored (wiener), {w} × {h} px",
        "model |H|, drift (35°)",
        "model |H|, vibration 0 (125°)",
        "restored |H W|, vibration 0",
        "spatial frequency (cycles/pixel)",
    ):
        assert want in texts, (want, texts)
    panel = next(t for t in texts if t.startswith("model restored with:"))
    assert "vibration 2 px at 5 Hz, 125 deg" in panel and "noise gain" in panel
    assert "no reference: figures from the frames themselves" in panel
    texts = before_after(
        tmp_path / "r.png",
        g,
        r.image,
        name="g.tif",
        model=m,
        method="wiener",
        params=params,
        figures={**figures, "psnr": 30.5, "psnr_input": 25.25},
        model_lines=[],
    )
    panel = next(t for t in texts if t.startswith("model restored with:"))
    assert "PSNR 30.50 dB against the sharp frame" in panel and "25.25 dB" in panel
    png = read_frame(p)
    assert png.shape == (860, 1300, 3) and png.provenance.get("preview") is True


def test_the_detail_box_sits_on_the_edges():
    f = np.zeros((256, 300), np.float32)
    f[180:, 220:] = 1.0
    y0, x0, n = detail_box(f, 64)
    assert n == 64 and y0 <= 180 <= y0 + n and x0 <= 220 <= x0 + n
    assert detail_box(np.ones((40, 30)), 128)[2] == 30  # a small frame: the whole width


def test_dynmtf_mtf_cuts_along_each_vibration_and_detrends_the_phase(tmp_path):
    """A vibration across the drift is invisible in the drift's cut; the command also cuts
    along it, and the phase loses its linear part (a drift's OTF is then real: 0 or pi)."""
    import csv

    from click.testing import CliRunner

    from dynmtf.cli.main import main

    args = ["mtf", "--exposure", "1", "--velocity", "15", "--drift-angle", "35"]
    args += ["--vibration", "2,5,0,125", "-o", str(tmp_path / "m")]
    r = CliRunner().invoke(main, args)
    assert r.exit_code == 0, r.output
    assert "along vibration 0 (125°)" in r.output
    rows = list(csv.DictReader((tmp_path / "m" / "mtf.csv").open()))
    f = np.array([float(x["f_cyc_px"]) for x in rows])
    along = np.array([float(x["mtf"]) for x in rows])
    across = np.array([float(x["mtf_125deg"]) for x in rows])
    want = np.abs(
        mtf.Motion(
            1.0,
            mtf.Linear(15.0, math.radians(35)),
            [mtf.Vibration(2.0, 5.0, 0.0, math.radians(125))],
        ).otf(f * math.cos(math.radians(125)), f * math.sin(math.radians(125)))
    )
    assert np.abs(across - want).max() < 1e-12 and np.abs(across - along).max() > 0.3
    # a pure drift: with the centroid's shift removed its OTF is a real sinc
    r = CliRunner().invoke(
        main, ["mtf", "--exposure", "1", "--velocity", "9", "-o", str(tmp_path / "d")]
    )
    assert r.exit_code == 0, r.output
    rows = list(csv.DictReader((tmp_path / "d" / "mtf.csv").open()))
    ptf = np.array([float(x["ptf_detrended_rad"]) for x in rows])
    amp = np.array([float(x["mtf"]) for x in rows])
    ok = amp > 1e-3  # away from the zeros, where the phase is undefined
    assert np.all(np.minimum(np.abs(ptf[ok]), np.abs(ptf[ok] - math.pi)) < 1e-6)


def test_previews_drawn_from_several_threads_at_once(tmp_path):
    """A batch with --jobs N draws previews concurrently: no pyplot state is shared."""
    import threading

    errors = []

    def work(i):
        try:
            g = np.random.default_rng(i).random((100, 120))
            before_after(
                tmp_path / f"p{i}.png",
                g,
                g,
                name=f"f{i}",
                model=mtf.Motion(1.0, mtf.Linear(5.0)),
                method="rl",
                params={},
                figures={},
                model_lines=[],
            )
        except Exception as exc:  # collected: a thread's exception would not fail the test
            errors.append(repr(exc))

    threads = [threading.Thread(target=work, args=(i,)) for i in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert errors == [] and len(list(tmp_path.glob("p*.png"))) == 4
