"""The hostile-input probe of ``dynmtf restore``, repeatable: one table of what the tool does.

Usage::

    python benchmarks/probe_reliability.py            # every case, ~1 min
    python benchmarks/probe_reliability.py --keep     # keep the scratch folder

Each case runs the installed ``dynmtf`` in a subprocess on small frames made here, and
prints the exit code, the status recorded in ``report.json`` (if any), the wall time and
the first line of the message. The regression tests of each case are in
``tests/test_cli_reliability.py``; the table is in ``docs/reliability.md``.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
import tifffile

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from dynmtf import restore  # noqa: E402
from dynmtf.io import write_frame  # noqa: E402
from tests.cli_helpers import SCENE_ARGS, blurred  # noqa: E402
from tests.test_cli_reliability import _write_bomb  # noqa: E402

DYNMTF = [sys.executable, "-c", "import sys; from dynmtf.cli.main import main; sys.exit(main())"]


def dynmtf(args, cwd, timeout=300, **kw):
    t0 = time.perf_counter()
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    try:
        p = subprocess.run(
            [*DYNMTF, *map(str, args)],
            cwd=cwd,
            env=env,
            capture_output=True,
            text=True,
            timeout=timeout,
            **kw,
        )
        rc, err = p.returncode, (p.stderr.strip() or p.stdout.strip())
    except subprocess.TimeoutExpired:
        rc, err = "timeout", f"no result in {timeout} s"
    return rc, err, time.perf_counter() - t0


def status(out: Path) -> str:
    try:
        files = json.loads((out / "report.json").read_text())["files"]
    except (OSError, ValueError, KeyError):
        return "-"
    return ",".join(sorted({r["status"] for r in files}))


def first_error(out: Path, err: str) -> str:
    try:
        files = json.loads((out / "report.json").read_text())["files"]
        msgs = [r.get("error") or "; ".join(r.get("notes") or []) for r in files]
        msg = next((m for m in msgs if m), "")
    except (OSError, ValueError, KeyError):
        msg = ""
    text = msg or err
    if "Error:" in text:  # a usage error: the message, not click's usage lines
        text = text.split("Error:", 1)[1]
    return " ".join(text.split())[:200]


def cases(tmp: Path):
    img = blurred(96)
    f32 = (img / 60000.0).astype(np.float32)

    def case(name, args, out, make=None, **kw):
        if make is not None:
            make()
        rc, err, t = dynmtf(args, tmp, **kw)
        return name, rc, status(out), t, first_error(out, err)

    # 1. nodata and outliers
    geo = tmp / "nodata.tif"
    a = f32.copy()
    a[:20, :20] = -3.4028235e38
    tifffile.imwrite(geo, a, extratags=[(42113, "s", 0, "-3.4028235e+38", True)])
    o = tmp / "o1"
    yield case("GDAL_NODATA corner", ["restore", geo, *SCENE_ARGS, "-o", o, "--no-preview"], o)
    for method, v in (("wiener", 1e10), ("rl", 1e19)):
        p = tmp / f"outlier_{method}.tif"
        b = f32.copy()
        b[40, 50] = v
        write_frame(p, b, dtype=np.float32)
        o = tmp / f"o1{method}"
        args = ["restore", p, *SCENE_ARGS, "-o", o, "--no-preview", "--method", method]
        yield case(f"one pixel of {v:g}, {method}", args, o)
    # 2. saturation
    s = img * (65535.0 / np.percentile(img, 63))
    p = tmp / "sat.tif"
    write_frame(p, np.clip(s, 0, 65535).astype(np.uint16), dtype=np.uint16)
    o = tmp / "o2"
    yield case("uint16, 37 % saturated", ["restore", p, *SCENE_ARGS, "-o", o, "--no-preview"], o)
    p = tmp / "white.png"
    write_frame(p, np.full((40, 40), 255.0), dtype=np.uint8)
    o = tmp / "o2w"
    yield case("all-255 uint8", ["restore", p, *SCENE_ARGS, "-o", o, "--no-preview"], o)
    # 3. concurrency: B while A holds the folder
    d = tmp / "many"
    d.mkdir()
    for i in range(4):
        write_frame(d / f"f{i}.tif", blurred(384, seed=i), dtype=np.uint16)
    o = tmp / "o3"
    args = ["restore", d, *SCENE_ARGS, "-o", o, "--no-preview", "--method", "rl", "--tile", "96"]
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    a_proc = subprocess.Popen([*DYNMTF, *map(str, args)], cwd=tmp, env=env, text=True,
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE)  # fmt: skip
    while not (o / ".dynmtf.lock").exists() and a_proc.poll() is None:
        time.sleep(0.02)
    rc_b, err_b, t_b = dynmtf(args, tmp)
    a_proc.communicate()
    yield "second run into a busy folder", rc_b, "-", t_b, first_error(tmp / "none", err_b)
    yield "  ... the first run", a_proc.returncode, status(o), 0.0, ""
    # 4. resume
    src = tmp / "r.tif"
    write_frame(src, img, dtype=np.uint16)
    o = tmp / "o4"
    dynmtf(["restore", src, *SCENE_ARGS, "-o", o, "--no-preview"], tmp)
    other = ["--exposure", "0.5", "--velocity", "6", "--vibration", "1.5,3"]
    yield case("resume, another scene", ["restore", src, *other, "-o", o, "--no-preview"], o)
    png = tmp / "r.png"
    write_frame(png, img / 257.0, dtype=np.uint8)
    o = tmp / "o4p"
    dynmtf(["restore", png, *SCENE_ARGS, "-o", o, "--no-preview"], tmp)
    dst = o / "r_restored.png"
    dst.write_bytes(dst.read_bytes()[: dst.stat().st_size // 3])
    yield case("resume, truncated PNG", ["restore", png, *SCENE_ARGS, "-o", o, "--no-preview"], o)
    o = tmp / "o4l"
    o.mkdir()
    os.link(src, o / "r_restored.tif")
    yield case("resume, hard link of input", ["restore", src, *SCENE_ARGS, "-o", o], o)
    # 5, 6. names
    same = tmp / "same"
    same.mkdir()
    write_frame(same / "a.tif", blurred(48), dtype=np.uint16)
    for _ in range(3):
        rc, _, t = dynmtf(["restore", same, *SCENE_ARGS, "-o", same], tmp)
    n = len([q for q in same.iterdir() if "_restored" in q.name])
    yield (
        "restore same -o same, 3 times",
        rc,
        status(same),
        t,
        f"{n} restored file(s) in the folder",
    )
    xs = tmp / "xs"
    xs.mkdir()
    write_frame(xs / "x.tif", blurred(48), dtype=np.uint16)
    write_frame(xs / "x.png", blurred(48) / 257.0, dtype=np.uint8)
    o = tmp / "o6"
    rc, _, t = dynmtf(["restore", xs, *SCENE_ARGS, "-o", o], tmp)
    pv = sorted(q.name for q in o.glob("*before_after.png"))
    yield "x.tif + x.png", rc, status(o), t, " ".join(pv)
    # 7. SIGTERM
    d = tmp / "six"
    d.mkdir()
    for i in range(6):
        write_frame(d / f"f{i}.tif", blurred(160, seed=i), dtype=np.uint16)
    o = tmp / "o7"
    args = ["restore", d, *SCENE_ARGS, "-o", o, "--no-preview", "--method", "rl"]
    proc = subprocess.Popen([*DYNMTF, *map(str, args)], cwd=tmp, env=env, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)  # fmt: skip
    while not list(o.glob("*_restored.tif")) and proc.poll() is None:
        time.sleep(0.02)
    t0 = time.perf_counter()
    proc.send_signal(signal.SIGTERM)
    proc.communicate()
    yield (
        "SIGTERM mid-batch",
        proc.returncode,
        status(o),
        time.perf_counter() - t0,
        "report written",
    )
    # 8-10. limits
    src = tmp / "f512.tif"
    write_frame(src, restore.images.mosaic((512, 512), scale=1) * 60000.0, dtype=np.uint16)
    for margs in (
        ["--velocity", "8000", "--drift-angle", "30"],
        ["--vibration", "1e5,1"],
        ["--velocity", "2000", "--drift-angle", "30"],
        ["--velocity", "1e6"],
    ):
        o = tmp / f"o8{len(margs)}{margs[1]}"
        args = ["restore", src, "--exposure", "1", *margs, "-o", o, "--no-preview"]
        yield case(f"512², {' '.join(margs)}", args, o)
    o = tmp / "o8psf"
    args = ["psf", "--exposure", "1", "--velocity", "1e5", "--drift-angle", "45", "-o", "k.tif"]
    yield case("psf --velocity 1e5 --drift-angle 45", args, o)
    bomb = tmp / "bomb.tif"
    _write_bomb(bomb, 30000)
    o = tmp / "o9"
    yield case("30000² deflate bomb", ["restore", bomb, *SCENE_ARGS, "-o", o], o)
    o = tmp / "o10"
    args = ["restore", src, *SCENE_ARGS, "--method", "rl", "--option", "iterations=100000000"]
    yield case("--option iterations=1e8", [*args, "-o", o], o)
    # 11. output folder
    afile = tmp / "afile"
    afile.write_text("x")
    yield case("-o afile/sub", ["restore", src, *SCENE_ARGS, "-o", afile / "sub"], afile)
    # 12. a scheduler that never answers
    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(4)
    held = []
    threading.Thread(
        target=lambda: [held.append(srv.accept()) for _ in range(4)], daemon=True
    ).start()
    addr = f"tcp://127.0.0.1:{srv.getsockname()[1]}"
    o = tmp / "o12"
    yield case("--scheduler to a mute socket", ["restore", src, *SCENE_ARGS, "-o", o,
                                                 "--scheduler", addr], o, timeout=200)  # fmt: skip
    srv.close()
    # 14, small gaps
    secret = tmp / "passwd"
    secret.write_text("root:x:0:0:root:/root:/bin/bash\n")
    scene = tmp / "s.toml"
    scene.write_text(f'trajectory = "{secret}"\n')
    o = tmp / "o14"
    yield case("trajectory = a passwd file", ["restore", src, "--scene", scene, "-o", o], o)
    bad = tmp / "bad.toml"
    bad.write_bytes(b"exposure_s = 1\n\xff\xfe")
    yield case("scene not UTF-8", ["restore", src, "--scene", bad, "-o", o], o)
    pages = tmp / "pages.tif"
    with tifffile.TiffWriter(pages) as tw:
        for i in range(5):
            tw.write(blurred(48, seed=i).astype(np.uint16))
    o = tmp / "o15"
    yield case("5-page TIFF", ["restore", pages, *SCENE_ARGS, "-o", o, "--no-preview"], o)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--keep", action="store_true", help="keep the scratch folder")
    args = ap.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="dynmtf-probe-"))
    print(f"{'case':38s} {'exit':>5s} {'status':18s} {'s':>6s}  message")
    try:
        for name, rc, st, t, msg in cases(tmp):
            print(f"{name:38s} {rc!s:>5s} {st:18s} {t:6.1f}  {msg}", flush=True)
    finally:
        if args.keep:
            print(f"scratch folder: {tmp}")
        else:
            shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
