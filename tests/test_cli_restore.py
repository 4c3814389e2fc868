"""End-to-end tests of ``dynmtf restore`` (and psf, simulate, evaluate) on real files."""

from __future__ import annotations

import json
import os
import signal
import time
from pathlib import Path

import numpy as np
import pytest
import tifffile
from click.testing import CliRunner

from dynmtf import restore
from dynmtf.cli.main import main
from dynmtf.io import probe, read_frame, write_frame
from dynmtf.restore import quality
from tests.cli_helpers import SCENE_ARGS, blurred, spawn
from tests.test_io import GEO_EXTRATAGS, _mosaic, _write_dng

ROOT = Path(__file__).resolve().parents[1]


def run(args, **kw):
    res = CliRunner().invoke(main, [str(a) for a in args], catch_exceptions=False, **kw)
    return res


def report(out):
    return json.loads((out / "report.json").read_text())


def test_uint16_tiff_comes_back_16bit_with_metadata(tmp_path):
    src = tmp_path / "frame.tif"
    write_frame(
        src,
        blurred(96),
        dtype=np.uint16,
        metadata={
            "ImageDescription": "night pass 7",
            "XResolution": 300.0,
            "YResolution": 300.0,
            "ResolutionUnit": "in",
        },
    )
    out = tmp_path / "out"
    res = run(["restore", src, *SCENE_ARGS, "-o", out])
    assert res.exit_code == 0, res.output
    dst = out / "frame_restored.tif"
    f = read_frame(dst)
    assert f.dtype == np.uint16 and f.shape == (96, 96)
    assert f.metadata["ImageDescription"] == "night pass 7"
    assert f.metadata["XResolution"] == pytest.approx(300.0)
    assert f.provenance["method"] == "wiener" and f.provenance["parameters"]["reg"][0] > 0
    assert (out / "frame_before_after.png").exists()
    rec = report(out)["files"][0]
    assert rec["status"] == "ok" and rec["dtype"] == "uint16" and rec["seconds"] > 0
    for k in ("noise_input", "noise_output", "overshoot", "mtf_nyquist_x_before"):
        assert rec[k] is not None
    assert rec["mtf_nyquist_x_before"] < 1.0  # the motion is along x
    csv_text = (out / "report.csv").read_text().splitlines()
    assert csv_text[0].startswith("input,output,status") and len(csv_text) == 2
    # the output is the API's restoration of the same pixels, rounded to 16 bits
    from tests.cli_helpers import motion

    frame = read_frame(src)  # the API on the file's integer samples: the same saturation mask
    api = restore.deconvolve(frame.pixels.astype(frame.dtype), motion())
    expect = np.clip(np.round(api), 0, 65535)
    assert np.max(np.abs(f.pixels.astype(float) - expect)) <= 1.0


def test_dng_is_read_through_rawpy(tmp_path):
    src = tmp_path / "shot.dng"
    m = _mosaic(64, 64)
    m[20:40, 20:40] = 3800
    _write_dng(src, m)
    out = tmp_path / "out"
    res = run(["restore", src, *SCENE_ARGS, "-o", out, "--no-preview"])
    assert res.exit_code == 0, res.output
    f = read_frame(out / "shot_restored.tif")
    assert f.dtype == np.uint16 and f.shape == (64, 64, 3)
    from tests.cli_helpers import motion

    g = read_frame(src)  # the input as rawpy decodes it: the output is its API restoration
    pix = g.pixels.astype(g.dtype)  # uint16, as the API sees an integer frame: saturation
    expect = np.clip(np.round(restore.deconvolve(pix, motion())), 0, 65535)
    assert np.max(np.abs(f.pixels.astype(float) - expect)) <= 1.0
    rec = report(out)["files"][0]
    assert rec["status"] == "ok" and rec["shape"] == [64, 64, 3]
    assert f.provenance["input"].endswith("shot.dng")


@pytest.mark.parametrize(
    ("ext", "dtype"), [(".exr", np.float32), (".png", np.uint16), (".png", np.uint8)]
)
def test_exr_and_png_roundtrip(tmp_path, ext, dtype):
    src = tmp_path / f"f{ext}"
    scale = {np.float32: 1.0, np.uint16: 60000.0, np.uint8: 250.0}[dtype]
    write_frame(src, blurred(64) / 60000.0 * scale, dtype=dtype)
    out = tmp_path / "out"
    res = run(["restore", src, *SCENE_ARGS, "-o", out, "--no-preview"])
    assert res.exit_code == 0, res.output
    f = read_frame(out / f"f_restored{ext}")
    assert f.dtype == np.dtype(dtype) and f.shape == (64, 64)
    assert f.provenance is not None and f.provenance["tool"] == "dynmtf restore"


def test_geotiff_keeps_georeferencing(tmp_path):
    src = tmp_path / "scene.tif"
    tifffile.imwrite(src, blurred(80).astype(np.uint16), extratags=GEO_EXTRATAGS)
    out = tmp_path / "out"
    res = run(["restore", src, *SCENE_ARGS, "-o", out, "--no-preview"])
    assert res.exit_code == 0, res.output
    with tifffile.TiffFile(src) as t0, tifffile.TiffFile(out / "scene_restored.tif") as t1:
        assert t1.geotiff_metadata == t0.geotiff_metadata
        assert t1.geotiff_metadata["ModelTiepoint"] == [0.0, 0.0, 0.0, -105.75, 40.5, 0.0]


def _five(tmp_path, corrupt=2):
    d = tmp_path / "in"
    d.mkdir()
    for i in range(5):
        p = d / f"f{i}.tif"
        if i == corrupt:
            write_frame(p, blurred(64, seed=i), dtype=np.uint16)
            data = p.read_bytes()
            p.write_bytes(data[: len(data) // 3])  # truncated: header fine, pixels missing
        else:
            write_frame(p, blurred(64, seed=i), dtype=np.uint16)
    return d


def test_batch_of_five_with_one_corrupt(tmp_path):
    d = _five(tmp_path)
    out = tmp_path / "out"
    res = run(["restore", d, *SCENE_ARGS, "-o", out, "--jobs", "2"])
    assert res.exit_code == 1, res.output
    outs = sorted(p.name for p in out.glob("*_restored.tif"))
    assert outs == ["f0_restored.tif", "f1_restored.tif", "f3_restored.tif", "f4_restored.tif"]
    rep = report(out)
    assert rep["counts"] == {
        "ok": 4,
        "skipped": 0,
        "failed": 1,
        "cancelled": 0,
        "interrupted": 0,
        "ignored": 0,
    }
    bad = [r for r in rep["files"] if r["status"] == "failed"]
    assert len(bad) == 1 and bad[0]["input"].endswith("f2.tif") and "f2.tif" in bad[0]["error"]
    assert not [p for p in out.iterdir() if ".tmp" in p.name]
    # rerun: the four are skipped (resume), the corrupt one still fails, reports keep all
    res = run(["restore", d, *SCENE_ARGS, "-o", out])
    assert res.exit_code == 1
    rep = report(out)
    assert rep["counts"]["skipped"] == 4 and rep["counts"]["failed"] == 1
    skipped = [r for r in rep["files"] if r["status"] == "skipped"]
    assert all(r["previous"]["status"] == "ok" for r in skipped)


def test_missing_input_and_glob(tmp_path):
    d = _five(tmp_path, corrupt=-1)
    out = tmp_path / "out"
    res = run(
        [
            "restore",
            str(d / "f[01].tif"),
            tmp_path / "nope.tif",
            *SCENE_ARGS,
            "-o",
            out,
            "--no-preview",
        ]
    )
    assert res.exit_code == 1
    rep = report(out)
    assert rep["counts"]["ok"] == 2 and rep["counts"]["failed"] == 1
    assert any("no such file" in r["error"] for r in rep["files"])


def test_usage_errors_exit_2(tmp_path):
    res = CliRunner().invoke(main, ["restore", "x.tif", "--method", "nope"])
    assert res.exit_code == 2
    res = CliRunner().invoke(main, ["restore", "x.tif", "--reg", "1", "--method", "rl"])
    assert res.exit_code == 2 and "--reg" in res.output
    res = CliRunner().invoke(main, ["restore", "x.tif", "--scheduler", "bogus"])
    assert res.exit_code == 2 and "scheduler" in res.output
    res = CliRunner().invoke(main, ["restore", "x.tif", "--exposure", "-1"])
    assert res.exit_code == 2


@pytest.mark.parametrize(
    ("option", "method", "expect"),
    [
        ("iteratons=5", "rl", "did you mean 'iterations'"),
        ("tv=0.1", "wiener", "'tv' is an option of 'rl'"),
        ("iterations=100000000", "rl", "iterations must be <= 100000"),
        ("boundary=zero", "wiener", "boundary must be one of"),
        ("rtol=-1", "rl", "rtol must be > 0"),
        ("unknown_phase=true", "wiener", "scene sets it"),
    ],
)
def test_options_are_checked_once_before_any_file(tmp_path, option, method, expect):
    """A misspelt or out-of-range --option is a usage error at once (exit 2), naming the
    option and the valid ones: no file is read, nothing is written."""
    src = tmp_path / "in"
    src.mkdir()
    for i in range(3):
        write_frame(src / f"f{i}.tif", blurred(48, seed=i), dtype=np.uint16)
    out = tmp_path / "out"
    res = run(["restore", src, *SCENE_ARGS, "--method", method, "--option", option, "-o", out])
    assert res.exit_code == 2, res.output
    assert expect in res.output, res.output
    if "no option" in res.output:
        assert "its options: iterations" in res.output or "its options: reg" in res.output
    assert not out.exists()


def test_random_phase_scene_restores_with_rl(tmp_path):
    """RL restores a scene of unknown vibration phase with the phase-averaged pixel kernel
    (it used to fail every file with a TypeError)."""
    src = tmp_path / "f.tif"
    write_frame(src, blurred(64), dtype=np.uint16)
    out = tmp_path / "out"
    args = ["--exposure", "0.5", "--velocity", "8", "--vibration", "1.5,3,random"]
    res = run(["restore", src, *args, "--method", "rl", "-o", out, "--no-preview"])
    assert res.exit_code == 0, res.output
    rec = report(out)["files"][0]
    assert rec["status"] == "ok" and rec["parameters"]["iterations"][0] >= 1


@pytest.mark.parametrize("cmd", ["restore", "psf", "simulate", "evaluate", "bench", "mtf"])
def test_help_has_examples(cmd):
    res = CliRunner().invoke(main, [cmd, "--help"])
    assert res.exit_code == 0 and "Examples:" in res.output and "dynmtf " + cmd in res.output


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGKILL])
def test_killed_run_leaves_no_partial_output_and_resumes(tmp_path, sig):
    d = tmp_path / "in"
    d.mkdir()
    for i in range(6):
        write_frame(d / f"f{i}.tif", blurred(160, seed=i), dtype=np.uint16)
    out = tmp_path / "out"
    args = ["restore", d, *SCENE_ARGS, "-o", out, "--no-preview", "--method", "rl"]
    proc = spawn(args, tmp_path)
    t0 = time.time()
    while not list(out.glob("*_restored.tif")) and time.time() - t0 < 60:
        time.sleep(0.02)
    proc.send_signal(sig)
    proc.communicate(timeout=30)
    assert proc.returncode != 0
    done = sorted(out.glob("*_restored.tif"))
    assert 1 <= len(done) < 6
    for p in done:  # whatever is there is complete
        assert read_frame(p).shape == (160, 160)
    if sig == signal.SIGTERM:  # cleaned up on the way out, the report written
        assert proc.returncode == 130
        assert not [p for p in out.iterdir() if p.name.startswith(".")], list(out.iterdir())
        rep = report(out)
        assert rep["interrupted"] is True
        by = {Path(r["input"]).name: r["status"] for r in rep["files"]}
        ok = {n for n, s in by.items() if s == "ok"}
        # a file written while its figures were still computed is "interrupted" yet complete
        assert len(by) == 6 and ok <= {p.name.replace("_restored", "") for p in done}
        assert all(s == "interrupted" for n, s in by.items() if n not in ok)
    mtimes = {p.name: p.stat().st_mtime_ns for p in done}
    res = run(args)
    assert res.exit_code == 0, res.output
    rep = report(out)
    assert rep["counts"]["skipped"] == len(done) and rep["counts"]["ok"] == 6 - len(done)
    for r in rep["files"]:  # a resumed record keeps the parameters (from the output itself)
        assert r["status"] == "ok" or r["parameters"]["iterations"], r
    assert len(list(out.glob("*_restored.tif"))) == 6
    assert not [p for p in out.iterdir() if p.name.startswith(".")]  # stale temps removed
    for name, t in mtimes.items():
        assert (out / name).stat().st_mtime_ns == t  # completed outputs untouched


def test_demo_without_arguments(tmp_path):
    cwd = os.getcwd()
    os.chdir(tmp_path)
    try:
        res = CliRunner().invoke(main, ["restore"], catch_exceptions=False)
    finally:
        os.chdir(cwd)
    assert res.exit_code == 0, res.output
    out = tmp_path / "dynmtf-out"
    f = read_frame(out / "moon_blurred_restored.tif")
    assert f.dtype == np.uint16 and f.shape == probe(ROOT / "cli/data/moon_blurred.tif").shape
    assert (out / "moon_blurred_before_after.png").exists()
    assert report(out)["demo"] is True
    sharp = read_frame(ROOT / "cli/data/moon_sharp.tif").pixels
    blur = read_frame(ROOT / "cli/data/moon_blurred.tif").pixels
    err_before = np.mean((blur - sharp) ** 2)
    err_after = np.mean((f.pixels - sharp) ** 2)
    assert err_after < 0.5 * err_before  # the restoration really restores


def test_the_landsat_demo_restores_and_keeps_its_georeferencing(tmp_path):
    out = tmp_path / "o"
    res = CliRunner().invoke(main, ["restore", "--demo", "landsat", "-o", str(out)])
    assert res.exit_code == 0, res.output
    src = read_frame(ROOT / "cli/data/landsat_red_blurred.tif")
    f = read_frame(out / "landsat_red_blurred_restored.tif")
    assert f.dtype == np.uint16 and f.shape == src.shape == (357, 468)
    # pixel scale, tiepoint and GeoKeys carried through, byte for byte
    assert {33550, 33922, 34735} <= set(src.geotiff) and set(f.geotiff) == set(src.geotiff)
    assert all(f.geotiff[k].data == src.geotiff[k].data for k in src.geotiff)
    sharp = read_frame(ROOT / "cli/data/landsat_red_sharp.tif").pixels
    gain = quality.psnr(sharp, f.pixels) - quality.psnr(sharp, src.pixels)
    assert gain > 4.5, gain  # measured +5.16 dB (16.13 -> 21.30)
    rec = report(out)["files"][0]  # the demos bring their sharp frame: the PSNR is reported
    assert rec["psnr"] - rec["psnr_input"] == pytest.approx(gain, abs=0.05)
    bad = CliRunner().invoke(
        main,
        [
            "restore",
            str(ROOT / "cli/data/moon_blurred.tif"),
            "--demo",
            "moon",
            "-o",
            str(tmp_path / "x"),
        ],
    )
    assert bad.exit_code == 2 and "without INPUTS" in bad.output


def test_psf_simulate_evaluate_roundtrip(tmp_path):
    res = run(["psf", *SCENE_ARGS, "-o", tmp_path / "k.npy"])
    assert res.exit_code == 0, res.output
    k = np.load(tmp_path / "k.npy")
    assert k.shape[0] % 2 == 1 and abs(k.sum() - 1) < 1e-9
    # its centroid is the mean displacement over the exposure (drift 8 px/s for 0.5 s + vibration)
    from tests.cli_helpers import motion

    t = (np.arange(20000) + 0.5) / 20000 * 0.5
    mean_x = float(np.mean(motion().position(t)[0]))
    cx = float((k.sum(axis=0) * (np.arange(k.shape[1]) - k.shape[1] // 2)).sum())
    assert abs(cx - mean_x) < 1e-3, (cx, mean_x)  # the pixel kernel's centroid is exact
    res = run(["psf", *SCENE_ARGS, "-o", tmp_path / "k.tif", "--shape", "33x41"])
    assert res.exit_code == 0
    kt = read_frame(tmp_path / "k.tif")
    assert kt.shape == (33, 41) and kt.dtype == np.float32
    assert run(["psf", *SCENE_ARGS, "-o", tmp_path / "k.tif"]).exit_code == 2  # no overwrite

    sharp = tmp_path / "sharp.tif"

    write_frame(sharp, restore.images.moon()[:300, :300] * 60000, dtype=np.uint16)
    res = run(
        [
            "simulate",
            sharp,
            tmp_path / "b.tif",
            *SCENE_ARGS,
            "--reference",
            tmp_path / "ref.tif",
            "--seed",
            "3",
        ]
    )
    assert res.exit_code == 0, res.output
    b = read_frame(tmp_path / "b.tif")
    assert b.dtype == np.uint16 and b.shape == read_frame(tmp_path / "ref.tif").shape
    # the scene's optics are simulated too (they used to be dropped): a Gaussian of 1.5 px
    frames = []
    for extra in ([], ["--optics-sigma", "1.5"]):
        dst = tmp_path / f"clean{len(extra)}.tif"
        res = run(["simulate", sharp, dst, *SCENE_ARGS, *extra, "--photons", "0"])
        assert res.exit_code == 0, res.output
        frames.append(read_frame(dst))
    assert frames[1].provenance["scene"]["scene_table"]["optics"]["sigma_px"] == 1.5
    lap = [float(np.abs(np.diff(f.pixels.astype(float), 2, axis=0)).mean()) for f in frames]
    assert lap[1] < 0.6 * lap[0], lap  # the optics' blur is in the frame
    res = run(["restore", tmp_path / "b.tif", *SCENE_ARGS, "-o", tmp_path / "out"])
    assert res.exit_code == 0, res.output
    res = run(
        [
            "evaluate",
            tmp_path / "out" / "b_restored.tif",
            "--reference",
            tmp_path / "ref.tif",
            "-o",
            tmp_path / "q.json",
        ]
    )
    assert res.exit_code == 0, res.output
    row = json.loads((tmp_path / "q.json").read_text())["files"][0]
    assert row["isnr"] > 1.0 and row["psnr"] > row["psnr_blurred"] and 0 < row["ssim"] <= 1
    # no reference: the no-reference figures, as CSV
    res = run(["evaluate", tmp_path / "out", "-o", tmp_path / "q.csv"])
    assert res.exit_code == 0, res.output
    text = (tmp_path / "q.csv").read_text()
    assert "noise_output" in text.splitlines()[0] and "b_restored.tif" in text
    # a reference of another shape is a per-file failure, exit 1
    res = run(["evaluate", tmp_path / "out" / "b_restored.tif", "--reference", sharp])
    assert res.exit_code == 1


def test_bench_plot_draws_series_as_lines_and_splits_panels(tmp_path, monkeypatch):
    """dynmtf bench's picture: rows with a series become one line each, per named panel, and
    every line and point is named in the panel's legend."""
    from matplotlib.figure import Figure

    from dynmtf.cli import bench_cmd

    rows = [{"method": "wiener", "panel": "Wiener", "seconds": 0.5, "psnr": 40.0}]
    for k in range(1, 4):
        for series, p0 in (("ours", 30.0), ("peer", 25.0)):
            rows.append(
                {
                    "method": f"{series} {k}",
                    "series": series,
                    "panel": "RL",
                    "seconds": 0.1 * k,
                    "psnr": p0 + k,
                }
            )
    rows.append({"method": "bad", "series": "ours", "panel": "RL", "seconds": 0.0, "psnr": 1.0})
    results = {"restore": rows, "otf": [{"method": "s", "seconds": 1.0, "max_error": 1e-15}]}
    panels = bench_cmd._panels(results)
    assert [name for name, _ in panels] == ["restore: Wiener", "restore: RL", "otf"]
    drawn, named = {}, {}
    real_save = bench_cmd.save_figure

    def capture(fig: Figure, path):
        for ax in fig.axes:
            if ax.get_visible():
                drawn[ax.get_title()] = [ln.get_label() for ln in ax.get_lines()]
                named[ax.get_title()] = [t.get_text() for t in ax.get_legend().get_texts()]
        real_save(fig, path)

    monkeypatch.setattr(bench_cmd, "save_figure", capture)
    bench_cmd._plot(tmp_path / "b.png", results)
    assert (tmp_path / "b.png").stat().st_size > 1000
    assert drawn["restore: RL: speed vs error"] == ["ours", "peer"]  # the 0 s row left out
    assert drawn["restore: Wiener: speed vs error"] == []  # a point, not a line
    assert named["restore: Wiener: speed vs error"] == ["wiener"]  # named in the legend
    assert named["restore: RL: speed vs error"] == ["ours", "peer"]


def test_evaluate_reports_the_restorations_own_nyquist_figures(tmp_path):
    """Without scene options, evaluate takes the scene and the prior the restoration
    recorded: its MTF at Nyquist, before and after, equals the restore report's (it used
    the default scene and the power-law prior)."""
    src = tmp_path / "f.tif"
    write_frame(src, blurred(96), dtype=np.uint16)
    out = tmp_path / "o"
    opts = ["--option", "prior=laplacian", "--option", "boundary=reflect", "--no-preview"]
    res = run(["restore", src, *SCENE_ARGS, "-o", out, *opts])
    assert res.exit_code == 0, res.output
    rec = report(out)["files"][0]
    res = run(["evaluate", out / "f_restored.tif", "-o", tmp_path / "q.json"])
    assert res.exit_code == 0, res.output
    row = json.loads((tmp_path / "q.json").read_text())["files"][0]
    for k in ("mtf_nyquist_x_before", "mtf_nyquist_x_after", "mtf_nyquist_y_after"):
        assert row[k] == pytest.approx(rec[k], rel=1e-12), k


def test_evaluate_leaves_out_model_figures_when_the_recorded_scene_is_gone(tmp_path):
    """A recorded scene that cannot be rebuilt (its trajectory file deleted) gives no MTF
    figures, rather than the default scene's figures for another motion."""
    f = tmp_path / "r.tif"
    prov = {"method": "wiener", "scene": {"scene_table": {"trajectory": "gone.csv"}}}
    write_frame(f, blurred(64), dtype=np.uint16, provenance=prov)
    res = run(["evaluate", f, "-o", tmp_path / "q.json"])
    assert res.exit_code == 0, res.output
    row = json.loads((tmp_path / "q.json").read_text())["files"][0]
    assert row.get("mtf_nyquist_x_before") is None and row["noise_output"] > 0


def test_a_fresh_numba_cache_is_told_apart(tmp_path):
    """The first run after an install compiles the kernels (tens of seconds): a TTY user is
    told (cli._jit.FIRST_RUN). The check sees an empty cache as such, and the warm one of
    this test session (the kernels have run) as cached."""
    import os
    import subprocess
    import sys

    code = "from dynmtf.cli._jit import kernels_cached; print(kernels_cached())"
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "empty-cache"))
    fresh = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    assert fresh.stdout.strip() == "False", fresh.stderr
    from dynmtf import mtf
    from dynmtf.cli._jit import kernels_cached
    from dynmtf.restore import wiener

    m = mtf.Motion(1.0, mtf.Linear(6.0, 0.5), [mtf.Vibration(1.0, 2.0)])
    wiener(np.random.default_rng(0).random((40, 40)), m, boundary="reflect")
    m.otf(np.linspace(-0.5, 0.5, 3000), method="series")
    assert kernels_cached() is True


_COUNT_COMPILES = """
import sys
from numba.core import event
compiled = []
class Count(event.Listener):
    def on_start(self, e):
        compiled.append(e.data["dispatcher"].py_func.__qualname__)
    def on_end(self, e):
        pass
event.register("numba:compile", Count())
from dynmtf.cli.main import main
try:
    main(["restore", "--no-preview", "-o", sys.argv[1]])
except SystemExit as stop:
    assert not stop.code, stop.code
print("compiled:", ",".join(compiled))
"""


def test_the_main_job_compiles_nothing_on_a_fresh_install(tmp_path):
    """The README's main job (Wiener, the embedded frame) runs its small-frame kernels in
    numpy (dynmtf.jit): with an empty numba cache it compiles no kernel at all, so a first
    run takes as long as a later one (issue 11, goal 4)."""
    import os
    import subprocess
    import sys

    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "empty-cache"))
    out = subprocess.run(
        [sys.executable, "-c", _COUNT_COMPILES, str(tmp_path / "out")],
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert out.returncode == 0, out.stderr
    assert "compiled: \n" in out.stdout, out.stdout
    assert (tmp_path / "out" / "moon_blurred_restored.tif").exists()


def test_the_command_list_needs_no_command_module_and_matches_them():
    """``dynmtf --help`` lists the commands from cli.main.SHORT_HELP (no command module is
    imported, nor numpy); each line is the start of the command's own help."""
    import importlib
    import subprocess
    import sys

    from dynmtf.cli.main import COMMANDS, SHORT_HELP

    assert set(SHORT_HELP) == set(COMMANDS)
    for name, target in COMMANDS.items():
        module, attr = target.split(":")
        cmd = getattr(importlib.import_module(module), attr)
        assert " ".join(cmd.help.split()).startswith(SHORT_HELP[name]), name
    code = (
        "import sys; from dynmtf.cli.main import main\n"
        "try:\n    main(['--help'])\nexcept SystemExit:\n    pass\n"
        "print(sorted(m for m in sys.modules if m.startswith('dynmtf.cli.') or m == 'numpy'))"
    )
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    assert out.stdout.strip().splitlines()[-1] == "['dynmtf.cli.main']", out.stdout + out.stderr
