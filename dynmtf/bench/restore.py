"""Time against PSNR: restore's Wiener and Richardson–Lucy vs scikit-image, side by side.

Usage::

    python benchmarks/bench_restore.py            # 4096 x 4096 float32 frame
    python benchmarks/bench_restore.py --quick    # 1024 x 1024, fewer repeats
    python benchmarks/bench_restore.py --rl-cases angled   # one RL race

Frames are simulated with :func:`dynmtf.restore.simulate` (linear 'valid'
convolution with the time-integrated path, Poisson-Gaussian noise; on the
big frame at ``oversample=1`` to keep the simulation itself short), then
restored by every method on the same data with the same PSF (the model's
pixel kernel, ``Motion.psf()``, for scikit-image). Times are medians
of repeats, wall clock, this machine; the model OTF is precomputed once per
working shape and its cost is printed separately.

Wiener is timed on the paper's frame (noisy). RL races on four frames
(``--rl-cases``): on the cameraman enlarged to the frame size, the paper's motion at
4000 and 40000 photons per unit and a 2-D blur (drift at 30 degrees + a fast
vibration across); on a fields-and-roads mosaic with native-size detail, the paper's
motion at 4000 photons. scikit-image's
``richardson_lucy`` runs as it is and reflect-padded (its user's remedy for
the border), swept over ``num_iter``; its best PSNR over both is the target.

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

from dynmtf import mtf
from dynmtf.bench import median_time
from dynmtf.restore import images, otf_for, quality, richardson_lucy, simulate, wiener
from dynmtf.restore.fft import irfft2, rfft2


def _scene(n: int, name: str = "camera") -> np.ndarray:
    """The benchmark scene, ``n x n``: ``"camera"``, the cameraman enlarged to ``n`` (smooth at
    4096, where it is enlarged 8x: its only fine detail is a faint added texture);
    ``"mosaic"``, fields and roads with their features at native pixel size (crop rows of
    5-14 px, roads 1-3 px wide), detail at every scale like a sensor frame of that size."""
    if name == "mosaic":
        return images.mosaic((n, n), scale=1.0)
    base = images.camera()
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


def _rl_curve_median(g, otf, ref, accelerate, iterations, band, runs=3):
    """:func:`_rl_curve` of ``runs`` runs, round-robin with nothing else: per iteration the
    median elapsed time, the PSNRs of the first run (the runs compute the same iterates)."""
    curves = [_rl_curve(g, otf, ref, accelerate, iterations, band) for _ in range(runs)]
    return [
        (statistics.median(c[k][0] for c in curves), *curves[0][k][1:])
        for k in range(len(curves[0]))
    ]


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


_PAPER = mtf.Motion(1.0, mtf.Linear(12.0), [mtf.Vibration(8.0, 1.0)])  # the paper's scene
# a long drift at 30 degrees and a fast vibration across it: a 2-D blur (no row fast path)
_ANGLED = mtf.Motion(
    1.0,
    mtf.Linear(20.0, math.radians(30)),
    [mtf.Vibration(3.0, 37.0, 0.4, math.radians(120))],
)


_RL_CASES = {
    "paper-noisy": ("paper", _PAPER, 4000, "camera"),
    "paper-clean": ("paper", _PAPER, 40000, "camera"),
    "angled": ("angled", _ANGLED, 40000, "camera"),
    "mosaic-noisy": ("paper, mosaic", _PAPER, 4000, "mosaic"),
}


def _rl_cases(names=None):
    """(label, motion, photons per unit scene value, scene) of the RL races: the paper's motion
    at a noisy (SNR ~45 at mid-grey) and a clean (SNR ~140) exposure, a 2-D blur (clean), on
    the enlarged cameraman; the paper's motion, noisy, on the native-detail mosaic."""
    names = list(_RL_CASES) if names is None else names
    unknown = [nm for nm in names if nm not in _RL_CASES]
    if unknown:
        raise SystemExit(f"unknown RL case(s) {unknown}; choose from {list(_RL_CASES)}")
    return [_RL_CASES[nm] for nm in names]


def _frame(n: int, motion, photons: float, scene: str = "camera"):
    """A blurred ``n x n`` float32 frame of a benchmark scene, its sharp reference and the
    interior band (the PSF's extent + 8 px), simulated with :func:`dynmtf.restore.simulate`."""
    x0, x1, y0, y1 = motion.extent()
    span = math.ceil(max(x1 - x0, y1 - y0))
    scene = _scene(n + span + 8, scene)
    sim = simulate(scene, motion, oversample=1, photons=photons, read_noise=2.0, seed=0)
    return sim.blurred[:n, :n].astype(np.float32), sim.sharp[:n, :n], span + 8


def _skimage_rl(g, psf, k, pad):
    """scikit-image's RL, ``num_iter=k``: as it is (``pad=0``: zero boundary) or on the frame
    mirrored by ``pad`` px on every side and cropped back (its user's remedy for the border)."""
    from skimage import restoration

    if pad == 0:
        return restoration.richardson_lucy(g, psf, num_iter=k, clip=False)
    big = np.pad(g, pad, mode="reflect")
    return restoration.richardson_lucy(big, psf, num_iter=k, clip=False)[pad:-pad, pad:-pad]


_SK_ITERS = (1, 2, 3, 4, 6, 8, 11, 16, 23, 32, 45, 64)


def _skimage_sweep(g, ref, band, psf, pad, cap):
    """Each ``num_iter`` of ``_SK_ITERS`` (up to ``cap``) timed from scratch, until both
    PSNRs are two points past their peak. Rows ``(k, seconds, psnr, psnr_interior)``."""
    rows = []
    for k in _SK_ITERS:
        if k > cap:
            break
        tk, xs = median_time(lambda k=k: _skimage_rl(g, psf, k, pad), 1)
        rows.append((k, tk, *_psnrs(ref, xs, band)))
        if len(rows) >= 3 and all(
            max(r[c] for r in rows) > max(rows[-1][c], rows[-2][c]) for c in (2, 3)
        ):
            break
    return rows


def _rl_race(case, motion, title, rl_it, quick, pair):
    """Our RL (accelerated and plain, per iteration) against scikit-image's best RL."""
    g, ref, band, otf = case
    psf = motion.psf()  # the pixel kernel: non-negative, what richardson_lucy expects
    psf /= psf.sum()
    gpos = np.clip(g, 0, None)
    pad = max(psf.shape) // 2 + 1
    # warm up (FFT plans, threads, first touch of the buffers), untimed
    for acc in ("biggs-andrews", "subspace", "none"):
        richardson_lucy(g, otf, accelerate=acc, iterations=2, stop="none")
    _skimage_rl(gpos[:256, :256], psf, 1, pad)
    names = {"biggs-andrews": "biggs-andrews", "subspace": "subspace", "plain": "none"}
    curves = {name: _rl_curve_median(g, otf, ref, acc, rl_it, band) for name, acc in names.items()}
    cap = 32 if quick else 64
    sweeps = {
        "as is": _skimage_sweep(gpos, ref, band, psf, 0, cap),
        f"reflect-padded {pad} px": _skimage_sweep(gpos, ref, band, psf, pad, cap),
    }
    t_pair, _ = median_time(pair, 3)
    p_blur, pi_blur = _psnrs(ref, g, band)
    row_path = " (rows only: 1-D transforms)" if otf.row is not None else ""
    print(
        f"\n== {title}: blurred {p_blur:.2f} dB (interior {pi_blur:.2f}); "
        f"working grid {otf.shape}{row_path}; the pair now {t_pair:.3f} s"
    )
    print(
        f"{'iteration':>9s} " + " ".join(f"{nm[:13]:>13s} {'t':>5s} {'inter.':>6s}" for nm in names)
    )
    for k in sorted({1, 2, 3, 4, 5, 6, 8, 12, 16, 20, 24, 30, rl_it} & set(range(1, rl_it + 1))):
        cells = (curves[nm][k - 1] for nm in names)
        print(f"{k:9d} " + " ".join(f"{c[1]:13.2f} {c[0]:5.2f} {c[2]:6.2f}" for c in cells))
    for name, curve in curves.items():
        per_it = (curve[-1][0] - curve[0][0]) / max(rl_it - 1, 1)
        print(
            f"  {name}: {per_it:.3f} s per iteration = {per_it / t_pair:.2f} pairs; "
            f"first result {curve[0][0]:.3f} s; best {max(r[1] for r in curve):.2f} dB "
            f"(interior {max(r[2] for r in curve):.2f})"
        )
    sk_rows = []
    for variant, sweep in sweeps.items():
        print(
            f"  skimage RL {variant}: "
            + "; ".join(f"{k} it. {tk:.2f} s {pk:.2f}/{pik:.2f}" for k, tk, pk, pik in sweep)
        )
        sk_rows += [(variant, *r) for r in sweep]
    print(
        f"  {'reach skimage best':30s} {'skimage':>34s} "
        + " ".join(f"{nm[:14]:>18s} {'ratio':>6s}" for nm in names)
    )
    verdict = {}
    for col, measure in ((2, "full frame"), (3, "interior")):
        variant, kb, tb, pb = max(
            ((v, r[0], r[1], r[col]) for v, *r in sk_rows), key=lambda r: r[3]
        )
        vpad = 0 if variant == "as is" else pad
        hits = {
            nm: next((i + 1 for i, r in enumerate(curve) if r[col - 1] >= pb), None)
            for nm, curve in curves.items()
        }
        # the ratio of each round (scikit-image's best, then each of ours run to the iteration
        # that reaches it, with nothing else), so a slow spell of the machine cancels; the
        # median over the rounds is the verdict
        rounds = {nm: [] for nm in names}
        t_sk = []
        for _ in range(3):
            t = time.perf_counter()
            _skimage_rl(gpos, psf, kb, vpad)
            t_sk.append(time.perf_counter() - t)
            for nm, acc in names.items():
                if hits[nm] is not None:
                    t = time.perf_counter()
                    richardson_lucy(g, otf, accelerate=acc, stop="none", iterations=hits[nm])
                    rounds[nm].append((time.perf_counter() - t, t_sk[-1]))
        cells = []
        for nm in names:
            if hits[nm] is None:
                cells.append((f"not in {rl_it} it.", math.nan, ""))
                if nm != "plain":
                    verdict[f"{measure}, {nm}"] = (math.nan, f"not reached in {rl_it} it.")
                continue
            t_ours = statistics.median(r[0] for r in rounds[nm])
            ratios = [b / a for a, b in rounds[nm]]
            spread = f"{min(ratios):.1f}-{max(ratios):.1f}"
            cells.append((f"it. {hits[nm]}, {t_ours:.2f} s", statistics.median(ratios), spread))
            if nm != "plain":
                verdict[f"{measure}, {nm}"] = (statistics.median(ratios), spread)
        tb = statistics.median(t_sk)
        print(
            f"  {measure + f' ({pb:.2f} dB)':30s} {f'{variant}, {kb} it., {tb:.2f} s':>34s} "
            + " ".join(f"{c[0]:>18s} {c[1]:6.1f}" for c in cells)
        )
        print(
            f"  {'':30s} {'ratio per round, min-max:':>34s} "
            + " ".join(f"{'':>18s} {c[2]:>6s}" for c in cells)
        )
    return curves, sk_rows, verdict


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--size", type=int, default=4096)
    ap.add_argument("--quick", action="store_true", help="1024 x 1024, fewer repeats")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--rl-iterations", type=int, default=None)
    ap.add_argument(
        "--rl-cases",
        default=",".join(_RL_CASES),
        help=f"RL races to run (comma-separated): {', '.join(_RL_CASES)} (default: all)",
    )
    args = ap.parse_args(argv)
    run(
        args.quick,
        size=args.size,
        repeats=args.repeats,
        rl_iterations=args.rl_iterations,
        rl_cases=args.rl_cases.split(","),
    )


def run(
    quick: bool = False, *, size: int = 4096, repeats: int = 5, rl_iterations=None, rl_cases=None
):
    """Print the report; return rows {method, seconds, psnr, psnr_interior} for ``dynmtf bench``."""
    n = 1024 if quick else size
    reps = 3 if quick else repeats
    rl_it = rl_iterations or (16 if quick else 24)
    model = _PAPER
    t = time.perf_counter()
    g, ref, band = _frame(n, model, 4000)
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
    info = wiener(g, otfs["masked"], boundary="masked", return_info=True).info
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
        tb, xs = median_time(lambda bal=bal: restoration.wiener(g, psf, bal, clip=False), 1)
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

    met = "MET" if rows[0][2] <= 2.5 else "NOT met"
    split = rows[0][2] / res["pair_split"][1]
    print(
        f"target (a): Wiener reflect / pair = {rows[0][2]:.2f} (<= 2.5: {met}; against the split "
        f"pair restore itself uses: {split:.2f}); periodic / pair = {rows[1][2]:.2f}; "
        f"masked / pair = {rows[2][2]:.2f}"
    )

    # ---------------------------------------------------------------- RL
    rows_rl = []
    print(
        f"\nRL against scikit-image's richardson_lucy, {n} x {n}; "
        f"time includes setup; 'interior' leaves out a border band of the PSF's extent + 8 px"
    )
    verdicts = {}
    for label, motion, photons, scene in _rl_cases(rl_cases):
        if motion is model and photons == 4000 and scene == "camera":
            gc, rc, bc = g, ref, band
        else:
            gc, rc, bc = _frame(n, motion, photons, scene)
        # RL's own transfer: the DFT of the model's non-negative pixel kernel
        case = (gc, rc, bc, otf_for(motion, gc.shape, method="rl", boundary="masked"))
        curves, sk_rows, verdict = _rl_race(
            case, motion, f"{label}, photons={photons:g}", rl_it, quick, pair
        )
        verdicts[(label, photons)] = verdict
        panel = f"RL, {label}, {photons:g} ph"
        for name, curve in curves.items():
            for k, (tk, pk, pik) in enumerate(curve, start=1):
                rows_rl.append(
                    {
                        "method": f"restore RL {name} ({label}, {photons:g} ph), {k} it.",
                        "series": f"restore RL {name}",
                        "panel": panel,
                        "seconds": tk,
                        "psnr": pk,
                        "psnr_interior": pik,
                    }
                )
        for variant, k, tk, pk, pik in sk_rows:
            rows_rl.append(
                {
                    "method": f"skimage RL {variant} ({label}, {photons:g} ph), {k} it.",
                    "series": f"skimage RL {variant}",
                    "panel": panel,
                    "seconds": tk,
                    "psnr": pk,
                    "psnr_interior": pik,
                }
            )
    print("\ntarget (b): accelerated RL reaching scikit-image's best RL PSNR >= 5x sooner")
    print("  (the median of three interleaved rounds' ratios; min-max in brackets)")
    for (label, photons), verdict in verdicts.items():
        for measure, (ratio, spread) in verdict.items():
            met = "MET" if ratio >= 5 else "NOT met"  # NaN (never reached): not met
            print(f"  {label}, photons={photons:g}, {measure}: {ratio:.1f}x ({spread}): {met}")
    out = [
        {"method": name, "panel": "Wiener", "seconds": tt, "psnr": pp, "psnr_interior": pi}
        for name, tt, _, pp, pi in rows
    ]
    return out + rows_rl


if __name__ == "__main__":
    main()
