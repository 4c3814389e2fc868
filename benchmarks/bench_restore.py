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


def _rl_curve(g, otf, ref, accelerate, iterations):
    """Per-iteration (elapsed seconds, PSNR), the PSNR bookkeeping excluded from the time."""
    rows = []
    spent = [0.0]
    t0 = time.perf_counter()

    def cb(k, x):
        t = time.perf_counter()
        rows.append((t - t0 - spent[0], quality.psnr(ref, x, data_range=1.0)))
        spent[0] += time.perf_counter() - t

    richardson_lucy(g, otf, accelerate=accelerate, stop="none", iterations=iterations, callback=cb)
    return rows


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
    n = 1024 if args.quick else args.size
    reps = 3 if args.quick else args.repeats
    rl_it = args.rl_iterations or (12 if args.quick else 20)
    model = mtf.Motion(1.0, mtf.Linear(12.0), [mtf.Vibration(8.0, 1.0)])  # the paper's scene
    t = time.perf_counter()
    x0, x1, y0, y1 = model.extent()
    scene = _scene(n + math.ceil(max(x1 - x0, y1 - y0)) + 8)
    sim = simulate(scene, model, oversample=1, photons=4000, read_noise=2.0, seed=0)
    g = sim.blurred[:n, :n].astype(np.float32)
    ref = sim.sharp[:n, :n]
    p_blur = quality.psnr(ref, g, data_range=1.0)
    print(
        f"frame {g.shape} float32, paper's motion (v=12 px/s, D=8 px, 1 Hz, te=1 s); "
        f"simulated in {time.perf_counter() - t:.1f} s; blurred PSNR {p_blur:.2f} dB"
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

    res = _side_by_side(
        {
            "pair": pair,
            "reflect": lambda: wiener(g, otfs["reflect"], boundary="reflect"),
            "periodic": lambda: wiener(g, otfs["periodic"], boundary="periodic"),
        },
        reps,
    )
    t_pair = res["pair"][0]
    print(f"one rfft2 + irfft2 pair of the {n} x {n} frame (scipy.fft, all cores): {t_pair:.3f} s")
    rows = []
    for b in ("reflect", "periodic"):
        tt, ratio, xw = res[b]
        rows.append(
            (
                f"restore.wiener boundary={b} (one-shot)",
                tt,
                ratio,
                quality.psnr(ref, xw, data_range=1.0),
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
            quality.psnr(ref, xw, data_range=1.0),
        )
    )

    from skimage import restoration

    psf = model.psf()
    best = (-1.0, None, None)
    for bal in (1e-3, 1e-2, 3e-2, 1e-1, 3e-1, 1.0):
        tb, xs = _median_time(lambda bal=bal: restoration.wiener(g, psf, bal, clip=False), 1)
        pb = quality.psnr(ref, xs, data_range=1.0)
        if pb > best[0]:
            best = (pb, bal, tb)
    rows.append((f"skimage wiener, best balance={best[1]:g}", best[2], best[2] / t_pair, best[0]))

    print(f"\n{'method':48s} {'time s':>9s} {'x pair':>8s} {'PSNR dB':>8s}")
    for name, tt, ratio, pp in rows:
        print(f"{name:48s} {tt:9.3f} {ratio:8.2f} {pp:8.2f}")
    print("(x pair: median over rounds of the time / the pair's time in the same round)")

    # ---------------------------------------------------------------- RL
    otf = otfs["masked"]
    richardson_lucy(g[:64, :64], otf_for(model, (64, 64), boundary="masked"), iterations=3)
    acc = _rl_curve(g, otf, ref, True, rl_it)
    plain = _rl_curve(g, otf, ref, False, rl_it)
    psf_pos = np.clip(psf, 0, None)
    psf_pos /= psf_pos.sum()
    gpos = np.clip(g, 0, None)
    sk = []
    for k in (1, 2, 4, 8) if args.quick else (1, 2, 4, 8, 12):
        tk, xs = _median_time(
            lambda k=k: restoration.richardson_lucy(gpos, psf_pos, num_iter=k, clip=False), 1
        )
        sk.append((k, tk, quality.psnr(ref, xs, data_range=1.0)))
    t_pair_rl, _ = _median_time(pair, reps)
    print(f"\nRL, boundary=masked, tv=auto (the pair now: {t_pair_rl:.3f} s)")
    print(f"{'iteration':>9s} {'RL acc t':>9s} {'PSNR':>7s} {'RL plain t':>10s} {'PSNR':>7s}")
    for k in sorted({1, 2, 3, 5, 8, 12, 16, 20, 25, rl_it} & set(range(1, rl_it + 1))):
        print(
            f"{k:9d} {acc[k - 1][0]:9.2f} {acc[k - 1][1]:7.2f} "
            f"{plain[k - 1][0]:10.2f} {plain[k - 1][1]:7.2f}"
        )
    per_it = (plain[-1][0] - plain[0][0]) / max(rl_it - 1, 1)
    print(
        f"plain RL: {per_it:.3f} s per iteration = {per_it / t_pair_rl:.2f} pairs "
        f"(first iteration incl. setup {plain[0][0]:.3f} s)"
    )
    print(f"\n{'skimage RL num_iter':>19s} {'time s':>8s} {'PSNR':>7s}")
    for k, tk, pk in sk:
        print(f"{k:19d} {tk:8.2f} {pk:7.2f}")
    kb, tb, pb = max(sk, key=lambda r: r[2])
    reach = next(((i + 1, tt) for i, (tt, pp) in enumerate(acc) if pp >= pb), None)
    reach_p = next(((i + 1, tt) for i, (tt, pp) in enumerate(plain) if pp >= pb), None)
    print(f"\nskimage RL best: {pb:.2f} dB at num_iter={kb} in {tb:.2f} s")
    if p_blur >= pb:
        print(
            f"  (below the blurred frame's own {p_blur:.2f} dB, which is RL's starting point; "
            f"the earliest RL result is after iteration 1)"
        )
    if reach:
        print(
            f"restore RL accelerated reaches it at iteration {reach[0]} in {reach[1]:.2f} s: "
            f"{tb / reach[1]:.1f}x sooner (target >= 5x)"
        )
    if reach_p:
        print(
            f"restore RL plain reaches it at iteration {reach_p[0]} in {reach_p[1]:.2f} s: "
            f"{tb / reach_p[1]:.1f}x sooner"
        )
    print(
        f"restore RL best: accelerated {max(p for _, p in acc):.2f} dB, "
        f"plain {max(p for _, p in plain):.2f} dB; Wiener (masked) {rows[2][3]:.2f} dB"
    )
    print(
        f"Wiener reflect / pair = {rows[0][2]:.2f}, periodic / pair = {rows[1][2]:.2f} "
        f"(target <= 2.5); masked / pair = {rows[2][2]:.2f}"
    )


if __name__ == "__main__":
    main()
