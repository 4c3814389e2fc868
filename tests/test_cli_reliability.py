"""Hostile but realistic use of ``dynmtf restore``: each case below was garbage reported as
``ok``, a lost record, a hang or a traceback before (issue: reliability)."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import tifffile
from click.testing import CliRunner

from dynmtf import restore
from dynmtf.cli import batch
from dynmtf.cli.main import main
from dynmtf.io import read_frame, write_frame
from dynmtf.restore.result import Restoration
from tests.cli_helpers import SCENE_ARGS, blurred, motion, spawn
from tests.test_io import GEO_EXTRATAGS

ROOT = Path(__file__).resolve().parents[1]
NODATA = -3.4028235e38


def run(args, **kw):
    return CliRunner().invoke(main, [str(a) for a in args], catch_exceptions=False, **kw)


def report(out):
    return json.loads((out / "report.json").read_text())


def psnr(a, b, peak):
    return 10 * np.log10(peak**2 / np.mean((np.asarray(a, float) - b) ** 2))


# --------------------------------------------------------------------------- 1. nodata, outliers
def test_gdal_nodata_corner_is_missing_data_and_stays_nodata(tmp_path):
    from dynmtf.io import read_header

    img = (blurred(96) / 60000.0).astype(np.float32)
    frame = img.copy()
    frame[:20, :20] = NODATA
    src = tmp_path / "geo.tif"
    tags = [t for t in GEO_EXTRATAGS if t[0] != 42113] + [(42113, "s", 0, f"{NODATA!r}", True)]
    tifffile.imwrite(src, frame, extratags=tags)
    assert read_header(src).nodata == pytest.approx(NODATA, rel=1e-7)
    out = tmp_path / "out"
    res = run(["restore", src, *SCENE_ARGS, "-o", out, "--no-preview"])
    assert res.exit_code == 0, res.output
    got = read_frame(out / "geo_restored.tif").pixels
    assert np.all(got[:20, :20] == np.float32(NODATA))  # the tag copied across stays true
    # the rest is the API's restoration of the frame with the corner missing
    api = restore.deconvolve(np.where(frame == np.float32(NODATA), np.nan, frame), motion())
    rest = np.ones(got.shape, bool)
    rest[:20, :20] = False
    assert np.max(np.abs(got[rest] - api[rest])) < 1e-5
    assert 0.2 < got[rest].mean() < 0.8  # not a frame of zeros (the old result)
    rec = report(out)["files"][0]
    assert rec["status"] == "ok" and any("nodata" in n for n in rec["notes"])
    assert rec["overshoot"] < 1.0  # figures of the restored pixels, not of the fill value


@pytest.mark.parametrize(("method", "value"), [("wiener", 1e10), ("rl", 1e19)])
def test_one_non_physical_pixel_is_missing_data(tmp_path, method, value):
    img = (blurred(96) / 60000.0).astype(np.float32)
    bad = img.copy()
    bad[40, 50] = value
    src = tmp_path / "f.tif"
    write_frame(src, bad, dtype=np.float32)
    out = tmp_path / "out"
    res = run(["restore", src, *SCENE_ARGS, "-o", out, "--no-preview", "--method", method])
    assert res.exit_code == 0, res.output
    got = read_frame(out / "f_restored.tif").pixels
    hole = img.copy()
    hole[40, 50] = np.nan
    api = restore.deconvolve(hole, motion(), method=method)
    assert np.max(np.abs(got - api)) < 1e-4
    assert np.ptp(got) > 0.3  # old: all zeros (RL) or a constant 4.01e4 (Wiener)
    rec = report(out)["files"][0]
    assert any("outlier" in n for n in rec["notes"]), rec["notes"]


def test_screen_input_limits():
    from dynmtf.cli.screen import screen_input

    a = np.linspace(0, 1, 10000, dtype=np.float32).reshape(100, 100)
    same, notes, _ = screen_input(a)
    assert same is a and notes == []  # nothing found: no copy
    b = a.copy()
    b[3, 3] = 2e6  # beyond 1e6 spans of the 0.1-99.9 % range
    b[4, 4] = 1e5  # an HDR sun over a sky of ~1 stays
    got, notes, (_, hi) = screen_input(b)
    assert np.isnan(got[3, 3]) and got[4, 4] == 1e5 and len(notes) == 1
    assert hi == pytest.approx(1e6 + 1.0, rel=1e-3)
    assert screen_input(b, outliers=False)[1] == []  # integer frames: bounded by their type
    rgb = np.stack([a, a, a, a], axis=-1)  # the sample spans every channel
    rgb[5, 5, 3] = 1e9
    assert np.isnan(screen_input(rgb)[0][5, 5, 3])
    one = np.zeros((50, 50), np.float32)
    one[25, 25] = 1.0  # a single bright pixel is data, not an outlier
    assert screen_input(one)[1] == []


def test_degenerate_outputs_are_named():
    from dynmtf.cli.screen import degenerate_output

    before = np.random.default_rng(0).random((40, 40)).astype(np.float32)
    assert degenerate_output(before, before * 1.1) is None
    assert "all zero" in degenerate_output(before, np.zeros_like(before))
    assert "constant" in degenerate_output(before, np.full_like(before, 4.01e4))
    assert "far outside" in degenerate_output(before, before * 50)
    assert "no finite" in degenerate_output(before, np.full_like(before, np.nan))


def test_degenerate_restoration_is_failed_and_not_written(tmp_path, monkeypatch):
    src = tmp_path / "f.tif"
    write_frame(src, blurred(64), dtype=np.uint16)
    monkeypatch.setattr(
        restore,
        "deconvolve",
        lambda image, model, method="wiener", **kw: (
            Restoration(np.zeros(np.shape(image), np.float32), method, None, (1, 1), ({},))
            if kw.get("return_info")
            else np.zeros(np.shape(image), np.float32)
        ),
    )
    out = tmp_path / "out"
    res = run(["restore", src, *SCENE_ARGS, "-o", out, "--no-preview"])
    assert res.exit_code == 1
    rec = report(out)["files"][0]
    assert rec["status"] == "failed" and "all zero" in rec["error"]
    assert not (out / "f_restored.tif").exists()


# --------------------------------------------------------------------------- 2. saturation
def test_cli_masks_saturation_of_integer_files_like_the_api(tmp_path):
    img = blurred(96)
    img *= 65535.0 / np.percentile(img, 63)  # 37 % of the pixels beyond 65535, as reported
    sat = np.clip(img, 0, 65535).astype(np.uint16)
    assert 0.2 < np.mean(sat == 65535) < 0.6
    src = tmp_path / "s.tif"
    write_frame(src, sat, dtype=np.uint16)
    out = tmp_path / "out"
    res = run(["restore", src, *SCENE_ARGS, "-o", out, "--no-preview"])
    assert res.exit_code == 0, res.output
    got = read_frame(out / "s_restored.tif").pixels
    api = np.clip(np.round(restore.deconvolve(sat, motion())), 0, 65535)
    assert np.max(np.abs(got - api)) <= 1.0


def test_all_saturated_file_fails_with_the_api_message(tmp_path):
    src = tmp_path / "white.png"
    write_frame(src, np.full((40, 40), 255.0), dtype=np.uint8)
    out = tmp_path / "out"
    res = run(["restore", src, *SCENE_ARGS, "-o", out, "--no-preview"])
    assert res.exit_code == 1
    rec = report(out)["files"][0]
    assert rec["status"] == "failed" and "no valid pixel" in rec["error"]


# --------------------------------------------------------------------------- 3. concurrency
def test_folder_lock_is_exclusive_and_released(tmp_path):
    from dynmtf.cli.lock import FolderBusy, FolderLock

    with FolderLock(tmp_path):
        with pytest.raises(FolderBusy, match=rf"pid {os.getpid()}"):
            FolderLock(tmp_path).acquire()
    assert not (tmp_path / ".dynmtf.lock").exists()
    with FolderLock(tmp_path):  # free again
        pass


def test_second_run_into_a_busy_folder_is_refused_and_the_first_completes(tmp_path):
    d = tmp_path / "in"
    d.mkdir()
    for i in range(4):
        write_frame(d / f"f{i}.tif", blurred(384, seed=i), dtype=np.uint16)
    out = tmp_path / "out"
    args = ["restore", d, *SCENE_ARGS, "-o", out, "--no-preview", "--method", "rl"]
    # B imports first, then starts the moment A holds the folder (A works for seconds)
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    code = (
        "import sys, time, pathlib; import dynmtf.cli.restore_cmd, dynmtf.restore, dynmtf.mtf; "
        "from dynmtf.cli.main import main; lock = pathlib.Path(sys.argv[1]); "
        "[time.sleep(0.01) for _ in range(6000) if not lock.exists()]; "
        "sys.exit(main(sys.argv[2:]))"
    )
    b = subprocess.Popen(
        [sys.executable, "-c", code, str(out / ".dynmtf.lock"), *map(str, args)],
        cwd=tmp_path,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    time.sleep(3.0)  # B's imports done
    a = spawn([*args, "--tile", "96"], tmp_path)
    _, err_b = b.communicate(timeout=120)
    _, err_a = a.communicate(timeout=300)
    assert a.returncode == 0, err_a
    assert b.returncode == 2 and f"pid {a.pid}" in err_b, err_b
    rec = report(out)["files"]
    assert [r["status"] for r in rec] == ["ok"] * 4 and all(r["tiled"] for r in rec)
    assert len(list(out.glob("*_restored.tif"))) == 4
    assert not [p for p in out.iterdir() if p.name.startswith(".")]


def test_records_of_earlier_runs_are_kept(tmp_path):
    d = tmp_path / "in"
    d.mkdir()
    for name in ("a", "b", "c"):
        write_frame(d / f"{name}.tif", blurred(48), dtype=np.uint16)
    out = tmp_path / "out"
    assert run(["restore", d / "a.tif", d / "b.tif", *SCENE_ARGS, "-o", out]).exit_code == 0
    assert run(["restore", d / "c.tif", *SCENE_ARGS, "-o", out]).exit_code == 0
    rep = report(out)
    assert [Path(r["input"]).name for r in rep["files"]] == ["c.tif"]
    assert sorted(Path(r["input"]).name for r in rep["earlier"]) == ["a.tif", "b.tif"]
    assert all(r["status"] == "ok" and r["parameters"] for r in rep["earlier"])
    # a file back from "earlier" and skipped keeps its earlier record
    assert run(["restore", d, *SCENE_ARGS, "-o", out]).exit_code == 0
    rep = report(out)
    assert rep["earlier"] == [] and len(rep["files"]) == 3
    for r in rep["files"]:
        if Path(r["input"]).name != "c.tif" or r["status"] == "skipped":
            assert r["status"] == "skipped" and r["previous"]["parameters"], r


# --------------------------------------------------------------------------- 4. resume
def _done(tmp_path, ext=".tif"):
    src = tmp_path / f"a{ext}"
    if ext == ".tif":
        write_frame(src, blurred(96), dtype=np.uint16)
    else:
        write_frame(src, blurred(96) / 257.0, dtype=np.uint8)
    out = tmp_path / "out"
    assert run(["restore", src, *SCENE_ARGS, "-o", out, "--no-preview"]).exit_code == 0
    return src, out


def test_resume_skips_only_a_matching_output(tmp_path):
    src, out = _done(tmp_path)
    res = run(["restore", src, *SCENE_ARGS, "-o", out, "--no-preview"])
    assert res.exit_code == 0 and report(out)["files"][0]["status"] == "skipped"


def test_resume_with_another_scene_does_not_skip_the_stale_output(tmp_path):
    src, out = _done(tmp_path)
    other = ["--exposure", "0.5", "--velocity", "6", "--vibration", "1.5,3"]
    res = run(["restore", src, *other, "-o", out, "--no-preview"])
    assert res.exit_code == 1
    rec = report(out)["files"][0]
    assert rec["status"] == "failed" and "different scene" in rec["error"]
    assert "--overwrite" in rec["error"]
    res = run(["restore", src, *other, "-o", out, "--no-preview", "--option", "prior=laplacian"])
    assert "different scene, options" in report(out)["files"][0]["error"]
    res = run(["restore", src, *other, "-o", out, "--no-preview", "--overwrite"])
    assert res.exit_code == 0 and report(out)["files"][0]["status"] == "ok"


def test_resume_after_the_input_changed_redoes_nothing_silently(tmp_path):
    src, out = _done(tmp_path)
    write_frame(src, blurred(96, seed=5), dtype=np.uint16, overwrite=True)
    res = run(["restore", src, *SCENE_ARGS, "-o", out, "--no-preview"])
    assert res.exit_code == 1 and "input_identity" in report(out)["files"][0]["error"]


def test_resume_does_not_skip_a_truncated_png(tmp_path):
    src, out = _done(tmp_path, ".png")
    dst = out / "a_restored.png"
    data = dst.read_bytes()
    dst.write_bytes(data[: len(data) // 3])
    res = run(["restore", src, *SCENE_ARGS, "-o", out, "--no-preview"])
    assert res.exit_code == 1
    err = report(out)["files"][0]["error"]
    assert "a_restored.png" in err and ("truncated" in err or "cannot be read" in err), err


def test_resume_does_not_take_a_hard_link_of_the_input(tmp_path):
    src = tmp_path / "a.tif"
    write_frame(src, blurred(64), dtype=np.uint16)
    out = tmp_path / "out"
    out.mkdir()
    os.link(src, out / "a_restored.tif")
    res = run(["restore", src, *SCENE_ARGS, "-o", out, "--no-preview"])
    assert res.exit_code == 1
    assert "the input itself" in report(out)["files"][0]["error"]


# --------------------------------------------------------------------------- 5, 6. names
def test_outputs_are_never_inputs(tmp_path):
    d = tmp_path / "same"
    d.mkdir()
    for name in ("a", "b"):
        write_frame(d / f"{name}.tif", blurred(48), dtype=np.uint16)
    for _ in range(3):
        res = run(["restore", d, *SCENE_ARGS, "-o", d])
        assert res.exit_code == 0, res.output
    names = sorted(p.name for p in d.iterdir() if not p.name.startswith("report."))
    assert names == [
        "a.tif",
        "a_before_after.png",
        "a_restored.tif",
        "b.tif",
        "b_before_after.png",
        "b_restored.tif",
    ]
    statuses = sorted(r["status"] for r in report(d)["files"])
    assert statuses == ["ignored"] * 4 + ["skipped"] * 2


def test_inputs_sharing_a_stem_get_their_own_previews(tmp_path):
    d = tmp_path / "in"
    d.mkdir()
    write_frame(d / "x.tif", blurred(48), dtype=np.uint16)
    write_frame(d / "x.png", blurred(48) / 257.0, dtype=np.uint8)
    out = tmp_path / "out"
    for extra in ([], ["--overwrite"]):
        res = run(["restore", d, *SCENE_ARGS, "-o", out, *extra])
        assert res.exit_code == 0, res.output
        recs = report(out)["files"]
        assert [r["status"] for r in recs] == ["ok", "ok"]
        previews = {r["preview"] for r in recs}
        assert {Path(p).name for p in previews} == {
            "x_png_before_after.png",
            "x_tif_before_after.png",
        }


# --------------------------------------------------------------------------- 7. interruption
# SIGTERM mid-batch: tests/test_cli_restore.py::test_killed_run_leaves_no_partial_output_and_resumes
# checks the report written on the way out and the resumed records' parameters.


# --------------------------------------------------------------------------- 8-10. limits
@pytest.mark.parametrize(
    "motion_args",
    [
        ["--velocity", "8000", "--drift-angle", "30"],
        ["--velocity", "2000", "--drift-angle", "30"],
        ["--vibration", "1e5,1"],
        ["--velocity", "1e6"],
    ],
)
def test_blur_larger_than_the_frame_is_refused_before_any_work(tmp_path, motion_args):
    src = tmp_path / "f.tif"
    write_frame(src, blurred(128), dtype=np.uint16)
    out = tmp_path / "out"
    res = run(["restore", src, "--exposure", "1", *motion_args, "-o", out, "--no-preview"])
    assert res.exit_code == 1
    rec = report(out)["files"][0]
    assert "the blur spans" in rec["error"] and "128 x 128 frame" in rec["error"]
    assert "tiles" not in rec["error"] and rec["seconds"] == 0.0  # refused while planning


def test_psf_of_a_huge_blur_is_a_usage_error(tmp_path):
    res = CliRunner().invoke(
        main,
        ["psf", "--exposure", "1", "--velocity", "1e5", "--drift-angle", "45", "-o", "k.tif"],
    )
    assert res.exit_code == 2 and "cells" in res.output and "MemoryError" not in res.output


def test_decompression_bomb_is_refused_from_its_header(tmp_path):
    src = tmp_path / "bomb.tif"
    # 30000 x 30000 declared, every strip pointing at one small block of data
    _write_bomb(src, 30000)
    assert src.stat().st_size < 1_000_000
    out = tmp_path / "out"
    res = run(["restore", src, *SCENE_ARGS, "-o", out, "--no-preview"])
    assert res.exit_code == 1
    err = report(out)["files"][0]["error"]
    assert "9e+08 pixels" in err and "--max-pixels" in err
    assert not list(out.glob("bomb_restored*"))


def _write_bomb(path: Path, n: int) -> None:
    """A deflate TIFF declaring n x n uint8 whose every strip is the same compressed block."""
    import struct
    import zlib

    rows = 64
    block = zlib.compress(bytes(n * rows), 9)
    nstrips = -(-n // rows)
    entries = 9
    ifd_off = 8
    data_off = ifd_off + 2 + entries * 12 + 4
    offs_off = data_off + len(block)
    counts_off = offs_off + 4 * nstrips
    tags = [
        (256, 4, 1, n),  # width
        (257, 4, 1, n),  # height
        (258, 3, 1, 8),  # bits per sample
        (259, 3, 1, 8),  # deflate
        (262, 3, 1, 1),  # min-is-black
        (273, 4, nstrips, offs_off),  # strip offsets
        (277, 3, 1, 1),  # samples per pixel
        (278, 4, 1, rows),  # rows per strip
        (279, 4, nstrips, counts_off),  # strip byte counts
    ]
    head = b"II*\x00" + struct.pack("<I", ifd_off) + struct.pack("<H", entries)
    for code, typ, count, value in tags:
        packed = struct.pack("<I", value) if typ == 4 else struct.pack("<HH", value, 0)
        head += struct.pack("<HHI", code, typ, count) + packed
    head += struct.pack("<I", 0)
    body = block + struct.pack(f"<{nstrips}I", *([data_off] * nstrips))
    body += struct.pack(f"<{nstrips}I", *([len(block)] * nstrips))
    path.write_bytes(head + body)


def test_options_share_the_ranges_of_their_flags(tmp_path):
    src = tmp_path / "f.tif"
    write_frame(src, blurred(48), dtype=np.uint16)
    res = CliRunner().invoke(
        main,
        ["restore", str(src), *SCENE_ARGS, "--method", "rl", "--option", "iterations=100000000"],
    )
    assert res.exit_code == 2 and "iterations must be <= 100000" in res.output


# --------------------------------------------------------------------------- 11. output folder
def test_output_folder_problems_are_usage_errors_before_any_work(tmp_path):
    src = tmp_path / "f.tif"
    write_frame(src, blurred(48), dtype=np.uint16)
    afile = tmp_path / "afile"
    afile.write_text("x")
    for target in (afile, afile / "sub"):
        res = CliRunner().invoke(main, ["restore", str(src), *SCENE_ARGS, "-o", str(target)])
        assert res.exit_code == 2, res.output
        assert str(target) in res.output and "Traceback" not in res.output


def test_unwritable_output_folder_is_a_usage_error(tmp_path, monkeypatch):
    import tempfile

    src = tmp_path / "f.tif"
    write_frame(src, blurred(48), dtype=np.uint16)

    def denied(*a, **k):  # the tests run as root, for whom chmod does not deny
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(tempfile, "mkstemp", denied)
    res = CliRunner().invoke(main, ["restore", str(src), *SCENE_ARGS, "-o", str(tmp_path / "o")])
    assert res.exit_code == 2 and "cannot write there: Permission denied" in res.output


def test_full_disk_for_the_report_is_a_message(tmp_path, monkeypatch):
    src = tmp_path / "f.tif"
    write_frame(src, blurred(48), dtype=np.uint16)

    def full(*a, **k):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(batch, "atomic_text", full)
    res = CliRunner().invoke(
        main, ["restore", str(src), *SCENE_ARGS, "-o", str(tmp_path / "o"), "--no-preview"]
    )
    assert res.exit_code == 1 and "No space left on device" in res.output
    assert res.exception is None or isinstance(res.exception, SystemExit)


# --------------------------------------------------------------------------- 12, 13. schedulers
def test_scheduler_that_never_answers_times_out(tmp_path, monkeypatch):
    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(4)
    held = []
    stop = threading.Event()

    def accept():
        srv.settimeout(0.2)
        while not stop.is_set():
            try:
                held.append(srv.accept()[0])  # accept, never answer
            except OSError:
                pass

    th = threading.Thread(target=accept, daemon=True)
    th.start()
    monkeypatch.setattr(batch, "CONNECT_TIMEOUT", 1.0)
    src = tmp_path / "f.tif"
    write_frame(src, blurred(48), dtype=np.uint16)
    addr = f"tcp://127.0.0.1:{srv.getsockname()[1]}"
    t0 = time.perf_counter()
    try:
        res = CliRunner().invoke(
            main, ["restore", str(src), *SCENE_ARGS, "-o", str(tmp_path / "o"), "--scheduler", addr]
        )
    finally:
        stop.set()
        th.join()
        srv.close()
    assert res.exit_code == 2 and "no answer from the scheduler" in res.output
    assert time.perf_counter() - t0 < 30  # the old client hung past 120 s


def test_local_cluster_speaks_tls_only():
    client, close = batch.open_scheduler("local", 1)
    try:
        addr = client.scheduler.address
        assert addr.startswith("tls://127.0.0.1:"), addr
        assert client.submit(sum, [1, 2]).result() == 3
    finally:
        close()


# --------------------------------------------------------------------------- 14, small gaps
def test_trajectory_error_does_not_echo_the_file(tmp_path):
    secret = tmp_path / "passwd"
    secret.write_text("root:x:0:0:root:/root:/bin/bash\ndaemon:x:1:1\n")
    scene = tmp_path / "s.toml"
    scene.write_text(f'trajectory = "{secret}"\n')
    src = tmp_path / "f.tif"
    write_frame(src, blurred(48), dtype=np.uint16)
    res = CliRunner().invoke(main, ["restore", str(src), "--scene", str(scene)])
    assert res.exit_code == 2
    assert "/bin/bash" not in res.output and "root:x:0:0:r" in res.output


def test_scene_file_that_is_not_utf8_is_a_usage_error(tmp_path):
    scene = tmp_path / "s.toml"
    scene.write_bytes(b"exposure_s = 1\n\xff\xfe\x00garbage")
    src = tmp_path / "f.tif"
    write_frame(src, blurred(48), dtype=np.uint16)
    res = CliRunner().invoke(main, ["restore", str(src), "--scene", str(scene)])
    assert res.exit_code == 2 and "not UTF-8" in res.output


def test_multipage_tiff_says_only_the_first_page_is_restored(tmp_path):
    src = tmp_path / "pages.tif"
    with tifffile.TiffWriter(src) as tw:
        for i in range(5):
            tw.write(blurred(48, seed=i).astype(np.uint16))
    out = tmp_path / "out"
    res = run(["restore", src, *SCENE_ARGS, "-o", out, "--no-preview"])
    assert res.exit_code == 0
    assert any("5 pages" in n for n in report(out)["files"][0]["notes"])


def test_tiny_frames_get_an_error_not_an_index_error():
    from dynmtf import mtf

    short = mtf.Motion(1.0, mtf.Linear(0.5))
    for boundary in ("periodic", "reflect", "masked"):
        for shape in ((1, 1), (3, 3)):
            with pytest.raises(ValueError, match="too small to fit"):
                restore.deconvolve(np.ones(shape), short, boundary=boundary)
        assert restore.deconvolve(np.ones((1, 1)), short, boundary=boundary, reg=0.1).shape == (
            1,
            1,
        )


def test_long_decoder_messages_are_cut():
    msg = "\n".join(["TIFFFillStrip: Read error on strip 7"] * 10000)
    cut = batch._short(msg)
    assert len(cut) < 1000 and cut.startswith("TIFFFillStrip") and "10000 lines" in cut


def test_border_ringing_of_a_cheap_boundary_is_flagged(tmp_path):
    sharp = restore.images.mosaic((300, 300), scale=1)
    from dynmtf import mtf

    m = mtf.Motion(1.0, mtf.Linear(30.0, angle=np.deg2rad(30)))
    sim = restore.simulate(sharp, m, photons=5000, seed=1)
    src = tmp_path / "m.tif"
    write_frame(src, sim.blurred, dtype=np.float32)
    scene = ["--exposure", "1", "--velocity", "30", "--drift-angle", "30"]
    notes = {}
    for boundary in ("masked", "periodic"):
        out = tmp_path / boundary
        res = run(["restore", src, *scene, "-o", out, "--no-preview", "--boundary", boundary])
        assert res.exit_code == 0, res.output
        notes[boundary] = report(out)["files"][0]["notes"]
    assert not any("ringing" in n for n in notes["masked"])
    assert any("ringing" in n and "boundary=periodic" in n for n in notes["periodic"])


def test_tiled_run_treats_nodata_and_outliers_as_missing(tmp_path):
    img = (blurred(96) / 60000.0).astype(np.float32)
    frame = img.copy()
    frame[:20, :20] = NODATA
    frame[60, 70] = 1e19
    src = tmp_path / "geo.tif"
    tifffile.imwrite(src, frame, extratags=[(42113, "s", 0, f"{NODATA!r}", True)])
    out = tmp_path / "out"
    res = run(["restore", src, *SCENE_ARGS, "-o", out, "--no-preview", "--tile", "64"])
    assert res.exit_code == 0, res.output
    rec = report(out)["files"][0]
    assert rec["tiled"] and any("treated as missing" in n for n in rec["notes"]), rec["notes"]
    got = read_frame(out / "geo_restored.tif").pixels
    inner = got[30:, 30:]
    assert np.all(np.isfinite(inner)) and 0.2 < inner.mean() < 0.8 and inner.max() < 2.0


def test_sigterm_inside_a_long_kernel_is_honoured_at_once(tmp_path):
    # a 400 px vibration on a 1024^2 frame: the OTF grid alone is one numba call of seconds,
    # during which Python cannot run a signal handler in the thread that makes the call
    src = tmp_path / "big.tif"
    write_frame(src, restore.images.mosaic((1024, 1024), scale=1), dtype=np.float32)
    out = tmp_path / "out"
    args = ["restore", src, "--exposure", "1", "--vibration", "400,3,20,30", "-o", out]
    proc = spawn([*args, "--no-preview"], tmp_path)
    t0 = time.time()
    while not (out / ".dynmtf.lock").exists() and time.time() - t0 < 60:
        time.sleep(0.02)
    time.sleep(1.5)  # inside the work
    t_sig = time.perf_counter()
    proc.send_signal(signal.SIGTERM)
    proc.communicate(timeout=60)
    waited = time.perf_counter() - t_sig
    assert proc.returncode == 130
    assert waited < 5.0, waited  # the whole job takes tens of seconds
    assert report(out)["files"][0]["status"] == "interrupted"
    assert not list(out.glob("big_restored*")) and not (out / ".dynmtf.lock").exists()
