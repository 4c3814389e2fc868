"""Slanted-edge MTF, speed against accuracy: dynmtf.mtf.measure_edge beside quickMTF's SFR.

    python benchmarks/bench_edge.py                   # sizes 64-512, 3 noise seeds (~2.5 min)
    python benchmarks/bench_edge.py --quick           # sizes 64 and 128, one seed (20-35 s)
    python benchmarks/bench_edge.py --sizes 64 128 256  # without 512 (~1.5-2 min)

The edge frames come from the independent simulator in ``tests/edges.py``: a half-plane's
exact pixel coverage averaged over the motion's path (te = 1, 500 path samples), Poisson
noise scaled to the SNR asked for. Two motions (a 15 px drift at 0.3 rad; an 8 px drift at
30 degrees plus a 2 px, 5 Hz vibration at phase 0.7 along 115 degrees), edge normals at 5
and 20 degrees, square frames of 64-512 px (the ROI is the whole frame), noise-free and at
SNR 300 and 60. Each frame size is the centred crop of the largest frame, which is the
simulator's frame of that size exactly.

For each case and each tool it prints:

* ``ms``: the median wall time of one call, over ``--repeat`` calls (the noisy cases' calls
  go through the seeds' frames in turn), after one warm-up call of each tool beforehand;
* ``|dMTF|``: the largest ``|MTF - truth|`` for ``f <= 0.5`` cycles/px, over the seeds
  (the worst one); the truth is ``edges.true_mtf`` at the tool's own measured normal;
* ``d deg``: the largest error of the measured normal, degrees (quickMTF gives the edge's
  angle without its dark-to-bright direction, so its error is taken modulo 180).

measure_edge reports the MTF at 0 to 1 in steps of 0.01 (its default). quickMTF's
``SFR_MTF.sfr_mtfcal().calc_sfr(roi, 4)`` (oversampling 4, as measure_edge; the rest its
defaults) returns its MTF in steps of 0.025 cycles/px: its ``|dMTF|`` is at those
frequencies, and ``interp`` is its MTF interpolated linearly to measure_edge's 0.01 grid,
which adds the interpolation's own error (up to about 0.1 on these motions' sinc-like
MTFs). A case a tool fails prints ``fail [n]``, the reason in the notes below the table.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import math
import os
import statistics
import sys
import time
import warnings
from importlib import metadata
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from tests import edges  # noqa: E402  (the simulator lives beside the tests)

MOTIONS = {
    "drift 15 px": {"drift": 15.0, "drift_angle": 0.3},
    "drift 8 + vib 2 px": {
        "drift": 8.0,
        "drift_angle": math.radians(30),
        "vibrations": [(2.0, 5.0, 0.7, math.radians(115))],
    },
}
NORMALS = (5.0, 20.0)  # degrees
SNRS = (None, 300.0, 60.0)  # None: noise-free
F_MAX = 0.5  # the errors are taken up to Nyquist


class Failed(Exception):
    """A tool gave no MTF for a case."""


def _measure_edge(img):
    from dynmtf.mtf import measure_edge

    h, w = img.shape
    m = measure_edge(img, (0, 0, w, h))
    return m.frequency, m.mtf, m.normal, math.tau


def _quickmtf(img):
    from quickMTF.SFR_MTF import sfr_mtfcal

    with (
        warnings.catch_warnings(),
        np.errstate(all="ignore"),
        contextlib.redirect_stdout(io.StringIO()),
    ):
        warnings.simplefilter("ignore")
        mtf, status = sfr_mtfcal().calc_sfr(img, 4)
    if mtf is False:
        angle = float(status["angle"])
        why = "edge under 0.9 deg from the grid" if abs(angle) < 0.9 else "too few/many ESF bins"
        raise Failed(f"calc_sfr returned False (fitted angle {angle:.2f} deg; {why} or LSF > 350)")
    # its angle is clockwise from the vertical: the normal's angle, rows downwards
    return mtf[:, 0], mtf[:, 1], math.radians(float(status["angle"])), math.pi


def _peer_version() -> str | None:
    try:
        import quickMTF.SFR_MTF  # noqa: F401
    except ImportError:
        return None
    return metadata.version("quickmtf")


def _run(tool, frames, repeat):
    """Call ``tool`` ``max(repeat, len(frames))`` times going through ``frames``: the
    median time and each frame's result (or the exception it raised)."""
    times, results = [], []
    for i in range(max(repeat, len(frames))):
        img = frames[i % len(frames)]
        t0 = time.perf_counter()
        try:
            out = tool(img)
        except Exception as exc:
            out = exc
        times.append(time.perf_counter() - t0)
        if i < len(frames):
            results.append(out)
    return statistics.median(times), results


def _errors(results, rx, ry, normal_deg, grid):
    """Worst ``|dMTF|`` at the tool's frequencies, at ``grid`` by interpolation, and the
    worst angle error in degrees, over the seeds' results."""
    err = err_interp = err_deg = 0.0
    for res in results:
        if isinstance(res, Exception):
            raise res
        f, mtf, normal, period = res
        keep = f <= F_MAX + 1e-9
        err = max(err, float(np.abs(mtf - edges.true_mtf(f, normal, rx, ry))[keep].max()))
        on_grid = np.interp(grid, f, mtf)
        err_interp = max(
            err_interp, float(np.abs(on_grid - edges.true_mtf(grid, normal, rx, ry)).max())
        )
        half = math.degrees(period) / 2
        off = (math.degrees(normal) - normal_deg + half) % (2 * half) - half
        err_deg = max(err_deg, abs(off))
    return err, err_interp, err_deg


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="sizes 64 and 128, one noise seed")
    ap.add_argument("--repeat", type=int, default=3, help="timed calls per case (median)")
    ap.add_argument("--seeds", type=int, default=None, help="noise seeds (default 3; quick 1)")
    ap.add_argument("--sizes", type=int, nargs="+", help="frame sizes, even (default 64-512)")
    args = ap.parse_args(argv)
    sizes = args.sizes or ((64, 128) if args.quick else (64, 128, 256, 512))
    if any(n % 2 for n in sizes):
        ap.error("--sizes must be even (each frame is a centred crop of the largest)")
    seeds = args.seeds or (1 if args.quick else 3)
    peer = _peer_version()
    tools = {"measure_edge": _measure_edge}
    if peer:
        tools["quickMTF"] = _quickmtf
    grid = np.linspace(0.0, F_MAX, 51)

    import dynmtf

    print(
        f"dynmtf {getattr(dynmtf, '__version__', '?')} measure_edge (oversample 4) | "
        + (f"quickMTF {peer} sfr_mtfcal().calc_sfr(roi, 4)" if peer else "peer not installed")
        + f" | numpy {np.__version__}"
    )
    print(
        f"square frames {', '.join(map(str, sizes))} px, the ROI the whole frame; te = 1, "
        f"500 path samples; {seeds} noise seed(s), worst error; median of "
        f"max({args.repeat}, seeds) calls; {os.cpu_count()} cores, load average "
        f"{os.getloadavg()[0]:.1f} at the start"
    )
    t_all = time.perf_counter()
    # the largest frame of each motion and normal; the smaller ones are its centred crops
    paths = {name: edges.path(1.0, 500, **kw) for name, kw in MOTIONS.items()}
    big = max(sizes)
    frames = {
        (name, deg): edges.edge_frame((big, big), math.radians(deg), *paths[name])
        for name in MOTIONS
        for deg in NORMALS
    }
    t_sim = time.perf_counter() - t_all
    warm = frames[next(iter(frames))][: min(sizes), : min(sizes)]
    for tool in tools.values():  # imports, scipy's lazy modules, caches
        with contextlib.suppress(Exception):
            tool(warm)

    notes: dict[str, int] = {}  # a failure's reason -> its number in the notes

    def cell(tool, crops, rx, ry, deg):
        t, results = _run(tool, crops, args.repeat)
        width = 33 if tool is _quickmtf else 24
        try:
            e, ei, ed = _errors(results, rx, ry, deg, grid)
        except Exception as exc:
            k = notes.setdefault(f"{type(exc).__name__}: {exc}", len(notes) + 1)
            return f"{t * 1e3:8.1f} {f'fail [{k}]':<{width - 9}}"
        figs = [e, ei, ed] if tool is _quickmtf else [e, ed]
        return f"{t * 1e3:8.1f} " + " ".join(f"{x:8.4f}" for x in figs[:-1]) + f" {ed:6.3f}"

    head = f"{'motion':<19} {'normal':>6} {'size':>5} {'SNR':>6} | "
    head += f"{'measure_edge':^24} | " + (f"{'quickMTF ' + peer:^33}" if peer else "")
    sub = f"{'':<19} {'deg':>6} {'px':>5} {'':>6} | {'ms':>8} {'|dMTF|':>8} {'d deg':>6} | "
    if peer:
        sub += f"{'ms':>8} {'|dMTF|':>8} {'interp':>8} {'d deg':>6}"
    print(head.rstrip())
    print(sub.rstrip())
    print("-" * len(sub.rstrip()))
    for (name, deg), full in frames.items():
        rx, ry = paths[name]
        for n in sizes:
            o = (big - n) // 2
            clean = full[o : o + n, o : o + n]
            for snr in SNRS:
                if snr is None:
                    crops = [clean]
                else:
                    crops = [edges.poisson(clean, snr, seed) for seed in range(seeds)]
                row = f"{name:<19} {deg:6.0f} {n:5d} {'inf' if snr is None else f'{snr:g}':>6}"
                cells = [cell(tool, crops, rx, ry, deg) for tool in tools.values()]
                if not peer:
                    cells.append("peer not installed")
                print(f"{row} | " + " | ".join(cells))
    if notes:
        print("notes:")
        for note, k in notes.items():
            print(f"  [{k}] {note}")
    print(
        f"total {time.perf_counter() - t_all:.0f} s (of which the simulator's frames {t_sim:.0f} s)"
    )


if __name__ == "__main__":
    main()
