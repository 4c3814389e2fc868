"""Time against PSNR: restore's Wiener and Richardson–Lucy vs scikit-image, side by side.

Usage::

    python benchmarks/bench_restore.py            # 4096 x 4096 float32 frame
    python benchmarks/bench_restore.py --quick    # 1024 x 1024, fewer repeats

One frame is simulated with :func:`restore.simulate` (linear 'valid'
convolution with the time-integrated path, Poisson-Gaussian noise; on the
big frame at ``oversample=1`` to keep the simulation itself short), then
restored by every method on the same data with the same PSF (the model's
kernel for scikit-image, clipped non-negative for its RL). Times are medians
of repeats, wall clock, this machine; the model OTF is precomputed once per
working shape and its cost is printed separately.

Targets (issue 3): Wiener within 2.5x of one rfft2 + irfft2 pair of the frame;
accelerated RL reaching scikit-image's best RL PSNR at least 5x sooner.
"""

from __future__ import annotations

import argparse
import math
import statistics
import time

import numpy as np
from scipy import fft as sfft
from scipy import ndimage

import mtf
from restore import otf_for, quality, richardson_lucy, scenes, simulate, wiener
from restore._common import irfft2, rfft2


def _median_time(fn, repeats):
    ts = []
    out = None
    for _ in range(repeats):
        t = time.perf_counter()
        out = fn()
        ts.append(time.perf_counter() - t)
    return statistics.median(ts), out


def _scene(n: int) -> np.ndarray:
    base = scenes.camera()
    big = ndimage.zoom(base, n / base.shape[0], order=1)
    rng = np.random.default_rng(0)
    return np.clip(big + 0.03 * ndimage.gaussian_filter(rng.standard_normal(big.shape), 1.0), 0, 1)


def _rl_curve(g, otf, ref, accelerate, iterations, band):
    """Per-iteration (elapsed seconds incl. setup, full-frame PSNR, interior PSNR); the PSNR
    bookkeeping is excluded from the time."""
    rows = []
    spent = [0.0]
    t0 = time.perf_counter()

    def cb(k, x):
        t = time.perf_counter()
        rows.append((t - t0 - spent[0], *_psnrs(ref, x, band)))
        spent[0] += time.perf_counter() - t

    richardson_lucy(g, otf, accelerate=accelerate, stop="none", iterations=iterations, callback=cb)
    return rows


def _psnrs(ref, x, band):
    """PSNR on the full frame and on its interior (a border ``band`` excluded on each side)."""
    inner = (slice(band, -band), slice(band, -band))
    return (
        quality.psnr(ref, x, data_range=1.0),
        quality.psnr(ref[inner], x[inner], data_range=1.0),
    )


def _side_by_side(fns, repeats):
    """Run ``fns`` (name -> callable) round-robin ``repeats`` times.

    Returns ``{name: (median seconds, median ratio to the first entry, last result)}``;
    the ratio is taken within each round, so a slow spell of a loaded machine cancels.
    """
    names = list(fns)
    times = {k: [] for k in names}
    outs = {}
    for _ in range(repeats):
        for k in names:
            t = time.perf_counter()
            outs[k] = fns[k]()
            times[k].append(time.perf_counter() - t)
    ref = times[names[0]]
    return {
        k: (
            statistics.median(times[k]),
            statistics.median(a / b for a, b in zip(times[k], ref, strict=True)),
            outs[k],
        )
        for k in names
    }


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--size", type=int, default=4096)
    ap.add_argument("--quick", action="store_true", help="1024 x 1024, fewer repeats")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--rl-iterations", type=int, default=None)
    args = ap.parse_args(argv)
    run(args.quick, size=args.size, repeats=args.repeats, rl_iterations=args.rl_iterations)


def run(quick: bool = False, *, size: int = 4096, repeats: int = 5, rl_iterations=None):
    """Print the report; return rows {method, seconds, psnr, psnr_interior} for ``dynmtf bench``."""
    n = 1024 if quick else size
    reps = 3 if quick else repeats
    rl_it = rl_iterations or (16 if quick else 24)
    model = mtf.Motion(1.0, mtf.Linear(12.0), [mtf.Vibration(8.0, 1.0)])  # the paper's scene
    t = time.perf_counter()
    x0, x1, y0, y1 = model.extent()
    scene = _scene(n + math.ceil(max(x1 - x0, y1 - y0)) + 8)
    sim = simulate(scene, model, oversample=1, photons=4000, read_noise=2.0, seed=0)
    g = sim.blurred[:n, :n].astype(np.float32)
    ref = sim.sharp[:n, :n]
    # interior: a border band of the PSF's extent + a margin excluded on each side
    band = math.ceil(max(x1 - x0, y1 - y0)) + 8
    p_blur, pi_blur = _psnrs(ref, g, band)
    print(
        f"frame {g.shape} float32, paper's motion (v=12 px/s, D=8 px, 1 Hz, te=1 s); "
        f"simulated in {time.perf_counter() - t:.1f} s; blurred PSNR {p_blur:.2f} dB "
        f"(interior, {band} px border band excluded: {pi_blur:.2f} dB)"
    )

    otfs = {}
    for boundary in ("reflect", "periodic", "masked"):
        t = time.perf_counter()
        otfs[boundary] = otf_for(model, g.shape, boundary=boundary)
        t_otf = time.perf_counter() - t
        print(
            f"  OTF on the {boundary} working grid {otfs[boundary].shape}: {t_otf:.2f} s "
            f"(once per shape and motion, not in the times below)"
        )
    for b in ("reflect", "periodic"):  # compile / warm up outside the timings
        wiener(g[:64, :64], otf_for(model, (64, 64), boundary=b), boundary=b)

    def pair():
        sfft.irfft2(sfft.rfft2(g, workers=-1), s=g.shape, workers=-1)

    def pair_split():  # the same transforms as restore runs them (1-D steps, in place)
        irfft2(rfft2(g), g.shape)

    res = _side_by_side(
        {
            "pair": pair,
            "pair_split": pair_split,
            "reflect": lambda: wiener(g, otfs["reflect"], boundary="reflect"),
            "periodic": lambda: wiener(g, otfs["periodic"], boundary="periodic"),
        },
        reps,
    )
    t_pair = res["pair"][0]
    print(f"one rfft2 + irfft2 pair of the {n} x {n} frame (scipy.fft, all cores): {t_pair:.3f} s")
    print(
        f"  the same pair as restore computes it (rfft + in-place fft; in-place ifft + irfft): "
        f"{res['pair_split'][0]:.3f} s = {res['pair_split'][1]:.2f} x the scipy pair"
    )
    rows = []
    for b in ("reflect", "periodic"):
        tt, ratio, xw = res[b]
        rows.append(
            (
                f"restore.wiener boundary={b} (one-shot)",
                tt,
                ratio,
                *_psnrs(ref, xw, band),
            )
        )
    mreps = max(1, reps // 2)
    resm = _side_by_side(
        {"pair": pair, "masked": lambda: wiener(g, otfs["masked"], boundary="masked")}, mreps
    )
    _, info = wiener(g, otfs["masked"], boundary="masked", return_info=True)
    n_it = info["iterations"][0]
    tt, ratio, xw = resm["masked"]
    rows.append(
        (
            f"restore.wiener boundary=masked ({n_it} CG it.)",
            tt,
            ratio,
            *_psnrs(ref, xw, band),
        )
    )

    from skimage import restoration

    psf = model.psf()
    best = {}
    for bal in (1e-3, 1e-2, 3e-2, 1e-1, 3e-1, 1.0):
        tb, xs = _median_time(lambda bal=bal: restoration.wiener(g, psf, bal, clip=False), 1)
        for which, pb in enumerate(_psnrs(ref, xs, band)):
            if pb > best.get(which, (-1.0,))[0]:
                best[which] = (pb, bal, tb)
    for which, label in ((0, "full"), (1, "interior")):
        pb, bal, tb = best[which]
        pp = _psnrs(ref, restoration.wiener(g, psf, bal, clip=False), band)
        rows.append((f"skimage wiener, best {label} balance={bal:g}", tb, tb / t_pair, *pp))

    print(f"\n{'method':48s} {'time s':>9s} {'x pair':>8s} {'PSNR dB':>8s} {'interior':>8s}")
    for name, tt, ratio, pp, pi in rows:
        print(f"{name:48s} {tt:9.3f} {ratio:8.2f} {pp:8.2f} {pi:8.2f}")
    print(
        "(x pair: median over rounds of the time / the pair's time in the same round; "
        f"interior: PSNR without a {band} px border band)"
    )

    # ---------------------------------------------------------------- RL
    otf = otfs["masked"]
    # warm up both RLs at full size, untimed (FFT plans, threads, first-touch of the buffers):
    # the timed runs then compare steady state to steady state
    richardson_lucy(g, otf, iterations=1)
    acc = _rl_curve(g, otf, ref, True, rl_it, band)
    plain = _rl_curve(g, otf, ref, False, rl_it, band)
    psf_pos = np.clip(psf, 0, None)
    psf_pos /= psf_pos.sum()
    gpos = np.clip(g, 0, None)
    restoration.richardson_lucy(gpos, psf_pos, num_iter=1, clip=False)
    sk = []  # the sweep; each entry is one timed run of num_iter=k from scratch
    for k in (1, 2, 4, 8, 16) if quick else (1, 2, 4, 8, 16, 32, 64):
        tk, xs = _median_time(
            lambda k=k: restoration.richardson_lucy(gpos, psf_pos, num_iter=k, clip=False), 1
        )
        sk.append((k, tk, *_psnrs(ref, xs, band)))
    t_pair_rl, _ = _median_time(pair, reps)
    print(f"\nRL, boundary=masked, tv=auto (the pair now: {t_pair_rl:.3f} s); time incl. setup")
    print(
        f"{'iteration':>9s} {'acc t':>7s} {'PSNR':>6s} {'inter.':>6s} "
        f"{'plain t':>7s} {'PSNR':>6s} {'inter.':>6s}"
    )
    for k in sorted({1, 2, 3, 5, 8, 12, 16, 20, 24, 30, rl_it} & set(range(1, rl_it + 1))):
        a, p = acc[k - 1], plain[k - 1]
        print(f"{k:9d} {a[0]:7.2f} {a[1]:6.2f} {a[2]:6.2f} {p[0]:7.2f} {p[1]:6.2f} {p[2]:6.2f}")
    per_it = (plain[-1][0] - plain[0][0]) / max(rl_it - 1, 1)
    per_it_a = (acc[-1][0] - acc[0][0]) / max(rl_it - 1, 1)
    print(
        f"plain RL: {per_it:.3f} s per iteration = {per_it / t_pair_rl:.2f} pairs; accelerated "
        f"{per_it_a:.3f} s = {per_it_a / t_pair_rl:.2f} pairs "
        f"(first result incl. setup: plain {plain[0][0]:.3f} s, accelerated {acc[0][0]:.3f} s)"
    )
    print(f"\n{'skimage RL num_iter':>19s} {'time s':>8s} {'PSNR':>7s} {'inter.':>7s}")
    for k, tk, pk, pik in sk:
        print(f"{k:19d} {tk:8.2f} {pk:7.2f} {pik:7.2f}")
    print(
        f"\n{'RL: time to reach skimage best':34s} {'skimage':>20s} {'restore acc.':>20s} "
        f"{'ratio':>7s} {'restore plain':>20s} {'ratio':>7s}"
    )
    verdict = {}
    for col, label in ((2, "full frame"), (3, "interior")):
        kb, tb, pb = max(((r[0], r[1], r[col]) for r in sk), key=lambda r: r[2])
        cells = []
        for curve in (acc, plain):
            hit = next(((i + 1, r[0]) for i, r in enumerate(curve) if r[col - 1] >= pb), None)
            if hit is None:
                cells.append((f"not in {rl_it} it.", math.nan))
            else:
                cells.append((f"it. {hit[0]}, {hit[1]:.2f} s", tb / hit[1]))
        verdict[label] = cells[0][1]
        print(
            f"{label + f' ({pb:.2f} dB)':34s} {f'num_iter={kb}, {tb:.2f} s':>20s} "
            f"{cells[0][0]:>20s} {cells[0][1]:7.1f} {cells[1][0]:>20s} {cells[1][1]:7.1f}"
        )
    if p_blur >= max(r[2] for r in sk):
        print(
            f"  full frame: skimage's best is below the blurred frame's own {p_blur:.2f} dB "
            f"(its zero boundary wrecks the border); the earliest RL result is after iteration 1"
        )
    for label, ratio in verdict.items():
        met = "MET" if ratio >= 5 else "NOT met"
        print(f"target (b), {label}: accelerated RL {ratio:.1f}x sooner than skimage: {met}")
    print(
        f"restore RL best: accelerated {max(r[1] for r in acc):.2f} dB "
        f"(interior {max(r[2] for r in acc):.2f}), plain {max(r[1] for r in plain):.2f} dB "
        f"(interior {max(r[2] for r in plain):.2f}); Wiener (masked) {rows[2][3]:.2f} dB "
        f"(interior {rows[2][4]:.2f})"
    )
    met = "MET" if rows[0][2] <= 2.5 else "NOT met"
    split = rows[0][2] / res["pair_split"][1]
    print(
        f"target (a): Wiener reflect / pair = {rows[0][2]:.2f} (<= 2.5: {met}; against the split "
        f"pair restore itself uses: {split:.2f}); periodic / pair = {rows[1][2]:.2f}; "
        f"masked / pair = {rows[2][2]:.2f}"
    )

    out = [
        {"method": name, "seconds": tt, "psnr": pp, "psnr_interior": pi}
        for name, tt, _, pp, pi in rows
    ]
    for label, curve in (("restore RL accelerated", acc), ("restore RL plain", plain)):
        for k in (1, 3, 8, rl_it):
            tk, pk, pik = curve[k - 1][:3]
            out.append(
                {"method": f"{label}, {k} it.", "seconds": tk, "psnr": pk, "psnr_interior": pik}
            )
    for k, tk, pk, pik in sk:
        out.append(
            {"method": f"skimage RL, {k} it.", "seconds": tk, "psnr": pk, "psnr_interior": pik}
        )
    return out


if __name__ == "__main__":
    main()
