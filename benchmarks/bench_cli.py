"""Peak memory of a tiled restoration of a large frame, and batch throughput, via the CLI.

    python benchmarks/bench_cli.py               # 16384 x 16384 uint16 frame (512 MB file)
    python benchmarks/bench_cli.py --quick       # 4096 x 4096
    python benchmarks/bench_cli.py --size 8192 --tile 2048 --jobs 2

1. A large uint16 TIFF is written band by band (never held in memory) under
   a temporary folder (``--tmp``, default /tmp): the bundled demo frame tiled
   over the canvas, plus Poisson-like noise.
2. ``dynmtf restore BIG --tile T --jobs J`` runs in a child process; its peak
   resident memory (``ru_maxrss`` of the child) is compared with the frame's
   size as uint16 and as float32.
3. Batch throughput: ``--batch`` frames of 512 x 512 restored with ``--jobs 1``
   and ``--jobs 2`` (threads), frames per second.

The scene is the paper's (drift 12 px/s + vibration 8 px at 1 Hz, te = 1 s).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def _cli(args: list[str], cwd: Path) -> tuple[float, float, int]:
    """Run ``dynmtf ARGS`` in a child; (seconds, peak RSS MiB of the child, return code)."""
    code = (
        "import resource, sys; from dynmtf.cli.main import main\n"
        "try:\n    main()\nexcept SystemExit as e:\n    rc = e.code or 0\nelse:\n    rc = 0\n"
        "sys.stderr.write('MAXRSS %d\\n' % resource.getrusage(resource.RUSAGE_SELF)"
        ".ru_maxrss)\nsys.exit(rc)\n"
    )
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    t0 = time.perf_counter()
    p = subprocess.run(
        [sys.executable, "-c", code, *args], cwd=cwd, env=env, capture_output=True, text=True
    )
    dt = time.perf_counter() - t0
    rss = [int(line.split()[1]) for line in p.stderr.splitlines() if line.startswith("MAXRSS")]
    if p.returncode not in (0,):
        sys.stderr.write(p.stdout[-2000:] + p.stderr[-2000:])
    return dt, (rss[0] / 1024 if rss else float("nan")), p.returncode


def write_big(path: Path, size: int, seed: int = 0) -> None:
    from dynmtf.io import StreamingWriter, read_frame

    demo = read_frame(ROOT / "cli/data/moon_blurred.tif").pixels
    rng = np.random.default_rng(seed)
    band = 512
    with StreamingWriter(path, (size, size), dtype=np.uint16, bigtiff=True) as w:
        for y0 in range(0, size, band):
            n = min(band, size - y0)
            rows = np.arange(y0, y0 + n) % demo.shape[0]
            cols = np.arange(size) % demo.shape[1]
            b = demo[rows][:, cols] + rng.normal(0, 200.0, (n, size)).astype(np.float32)
            w.write_rows(b, y0=y0)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="4096 x 4096 instead of 16384")
    ap.add_argument("--size", type=int, default=16384)
    ap.add_argument("--tile", type=int, default=2048)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--batch", type=int, default=8, help="frames in the throughput run")
    ap.add_argument("--tmp", default="/tmp", help="where the big frame is written")
    ap.add_argument("--json", help="also write the figures to this JSON file")
    args = ap.parse_args(argv)
    size = 4096 if args.quick else args.size
    work = Path(tempfile.mkdtemp(prefix="dynmtf-bench-", dir=args.tmp))
    scene = ROOT / "samples/scenes/paper.toml"
    out: dict = {"size": size, "tile": args.tile, "jobs": args.jobs}
    try:
        big = work / "big.tif"
        t0 = time.perf_counter()
        write_big(big, size)
        out["write_seconds"] = time.perf_counter() - t0
        dt, rss, rc = _cli(
            [
                "restore",
                str(big),
                "--scene",
                str(scene),
                "-o",
                str(work / "o"),
                "--tile",
                str(args.tile),
                "--jobs",
                str(args.jobs),
                "--no-preview",
            ],
            work,
        )
        rep = json.loads((work / "o" / "report.json").read_text())["files"][0] if rc == 0 else {}
        out["timing"] = rep.get("timing")
        out.update(
            tiled_seconds=dt,
            tiled_peak_rss_mib=rss,
            rc=rc,
            frame_uint16_mib=size * size * 2 / 2**20,
            frame_float32_mib=size * size * 4 / 2**20,
            halo=rep.get("halo"),
            ntiles=rep.get("ntiles"),
        )
        print(
            f"{size}x{size} uint16 ({out['frame_uint16_mib']:.0f} MiB; float32 "
            f"{out['frame_float32_mib']:.0f} MiB), tiles {args.tile} halo {rep.get('halo')} "
            f"({rep.get('ntiles')} tiles), --jobs {args.jobs}: {dt:.1f} s, "
            f"peak RSS {rss:.0f} MiB (rc {rc})"
        )
        t = rep.get("timing") or {}
        if t:
            print(
                f"  time split: read {t['read']:.1f} s and write {t['write']:.1f} s (background "
                f"threads), restore {t['restore']:.1f} s over the tiles ({t['threads']} "
                f"thread(s) each), of which transforms {t['transforms']:.1f} s; "
                f"the tiled part {t['wall']:.1f} s of {dt:.1f} s"
            )
        (work / "o" / "big_restored.tif").unlink(missing_ok=True)
        big.unlink()

        from dynmtf.io import read_frame, write_frame

        demo = read_frame(ROOT / "cli/data/moon_blurred.tif").pixels
        bdir = work / "batch"
        bdir.mkdir()
        rng = np.random.default_rng(1)
        for i in range(args.batch):
            tile = np.tile(demo, (3, 3))[:512, :512]
            write_frame(
                bdir / f"b{i:02d}.tif", tile + rng.normal(0, 200, tile.shape), dtype=np.uint16
            )
        for j in (1, 2):
            dt, rss, rc = _cli(
                [
                    "restore",
                    str(bdir),
                    "--scene",
                    str(scene),
                    "-o",
                    str(work / f"ob{j}"),
                    "--jobs",
                    str(j),
                    "--no-preview",
                ],
                work,
            )
            out[f"batch_jobs{j}_seconds"] = dt
            out[f"batch_jobs{j}_frames_per_s"] = args.batch / dt
            print(
                f"batch of {args.batch} x 512^2, --jobs {j}: {dt:.2f} s "
                f"({args.batch / dt:.2f} frames/s, incl. ~1 s start-up), peak RSS "
                f"{rss:.0f} MiB (rc {rc})"
            )
    finally:
        shutil.rmtree(work, ignore_errors=True)
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
