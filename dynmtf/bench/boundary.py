"""Speed against error of Wiener's boundary treatments, in FFT pairs of the frame.

Usage::

    python benchmarks/bench_boundary.py            # 2048^2 and 4096^2, the round-trip matrix
    python benchmarks/bench_boundary.py --quick    # 1024^2, one scene, one noise level
    python benchmarks/bench_boundary.py --size 2048  # one of the sizes
    python benchmarks/bench_boundary.py --long       # long drifts: loss against iterations
    python benchmarks/bench_boundary.py --rule       # the data of the stopping rule
    python benchmarks/bench_boundary.py --fit-cost   # the default with its prior fitted
    python benchmarks/bench_boundary.py --fit-cost --size 4096

Each frame is simulated with :func:`dynmtf.restore.simulate` (time-integrated path,
'valid' convolution, Poisson-Gaussian noise) from the round-trip motions (the paper's
scene; a 20 px drift at 30 degrees with a 3 px vibration across; two vibrations) and a
hard case (a 60 px drift at 35 degrees), then restored with the same Transfer and the same
fitted prior by every approach:

* ``periodic``: no boundary treatment (one pair);
* ``reflect, plain mirror``: the one-shot filter on the mirrored frame (the former
  ``"reflect"``);
* ``reflect``: the one-shot filter on the mirror matched to the blur (today's
  ``"reflect"``, :mod:`dynmtf.restore.boundary`);
* ``masked, plain mirror, rtol 2e-5``: the former default (conjugate gradients from the
  plain mirror to a relative residual of 2e-5);
* ``masked`` (the default): conjugate gradients from the matched mirror, stopped when the
  last step, blurred, changed the frame by at most 0.15 of the noise (RMS), or by at most
  0.22 once its residual is taken (then the doubled preconditioned step on it);
* ``masked (default), as called``: the same with its prior fitted in the call, as a user
  calls it (the same fit as the others are given: its loss is the default's, its time
  holds the fit);
* ``masked, converged``: ``cg_rtol=1e-7`` (the reference of the PSNR loss).

Times are medians of repeats (wall clock, this machine), divided by the median of one
float32 ``scipy.fft`` rfft2 + irfft2 pair of the frame on all cores (``pairs``), measured
before each case and taken as the median of those (a shared machine's speed drifts: one
measurement at the start put the unit anywhere in 33-48 ms at 2048^2). ``loss``
is the PSNR against the converged masked solution (negative: worse). The approaches
rejected while designing the default (filling the extension with the blurred estimate,
EM-style, or with the blurred mirror of the estimate) lost more than the plain mirror and
are not repeated here. The prior is fitted as the default fits it (on the working domain
for these short blurs, on the frame alone for the long one).
"""

from __future__ import annotations

import argparse
import math
import sys
import time

import numpy as np
from scipy import fft as sfft
from scipy import ndimage

from dynmtf import mtf
from dynmtf.bench import median_time
from dynmtf.restore import Transfer, images, otf_for, quality, simulate, wiener
from dynmtf.restore.fft import irfft2, rfft2

MOTIONS = {
    "paper": mtf.Motion(1.0, mtf.Linear(12.0), [mtf.Vibration(8.0, 1.0)]),
    "drift30": mtf.Motion(
        1.0,
        mtf.Linear(20.0, math.radians(30)),
        [mtf.Vibration(3.0, 37.0, 0.4, math.radians(120))],
    ),
    "twovib": mtf.Motion(
        1.0, None, [mtf.Vibration(6.0, 0.3, 1.0, 0.5), mtf.Vibration(2.0, 23.0, 0.2, 2.0)]
    ),
    "long35": mtf.Motion(1.0, mtf.Linear(60.0, math.radians(35))),
}


def _scene(name: str, n: int) -> np.ndarray:
    if name == "mosaic":
        return images.mosaic((n, n), scale=1.0)
    base = images.get(name)
    return np.clip(ndimage.zoom(base, n / base.shape[0], order=1), 0.0, 1.0)


def _pair(x: np.ndarray) -> np.ndarray:
    """The unit of ``pairs``: one float32 ``scipy.fft`` rfft2 + irfft2 of ``x`` on all cores."""
    return sfft.irfft2(sfft.rfft2(x, workers=-1), s=x.shape, workers=-1)


def _plain(tr: Transfer) -> Transfer:
    """The same Transfer with the plain mirror (its matched mirror's skews set to 0)."""
    twin = Transfer(tr.mean, tr.power, tr.shape, tr.frame_shape, tr.kernel)
    twin._cache["skews"] = (0.0, 0.0)
    return twin


#: The label of the default with its prior fitted in the call (as a user calls it).
AS_CALLED = "masked (default), as called"


def _approaches(tr, plain_tr, fit):
    """(label, transfer, keywords): every approach with the prior ``fit`` given, and the
    default as a user calls it (its prior fitted in the call); the reference last."""
    kw = {"reg": fit["reg"], "beta": fit["beta"], "noise_sigma": fit["sigma"]}
    return [
        ("periodic", tr, {"boundary": "periodic", **kw}),
        ("reflect, plain mirror", plain_tr, {"boundary": "reflect", **kw}),
        ("reflect", tr, {"boundary": "reflect", **kw}),
        ("masked, plain mirror, rtol 2e-5", plain_tr, {"cg_rtol": 2e-5, **kw}),
        ("masked (default)", tr, kw),
        (AS_CALLED, tr, {}),
        ("masked, converged", tr, {"cg_rtol": 1e-7, "cg_iterations": 300, **kw}),
    ]


def run(quick: bool = False, size: int | None = None) -> list[dict]:
    """Rows {panel, method, n, seconds, pairs, psnr, loss_db, iterations}; prints a table.
    ``size``: that size only (2048 or 4096), the full matrix of cases."""
    sizes = (1024,) if quick else (2048, 4096) if size is None else (size,)
    # (scene, photons per unit): the mosaic (detail at every scale) at both noise levels, the
    # smooth cameraman at the lower noise (where the boundary must be the most exact)
    cases = (
        [("mosaic", 4000.0)]
        if quick
        else [("mosaic", 4000.0), ("mosaic", 1000.0), ("camera", 4000.0)]
    )
    repeats = 7  # the fast approaches (a shared machine: 3 let one burst set a median)
    rows: list[dict] = []
    print(f"{'case':<34}{'approach':<34}{'s':>8}{'pairs':>7}{'PSNR':>8}{'loss':>7}{'it':>5}")
    for n in sizes:
        x = np.random.default_rng(0).random((n, n), dtype=np.float32)
        units: list[float] = []  # the unit, measured before each panel: the machine drifts

        def unit(units=units, x=x) -> None:
            units.append(median_time(lambda: _pair(x), 7)[0])

        unit()
        t_split, _ = median_time(lambda x=x: irfft2(rfft2(x), x.shape), 7)
        measured = []
        for scene_name, ph in cases:
            if n > 2048 and (scene_name, ph) != ("mosaic", 4000.0):
                continue  # each converged reference takes minutes at 4096^2
            sc = _scene(scene_name, n)
            for name, motion in MOTIONS.items():
                if n > 2048 and name == "long35":
                    continue
                sim = simulate(sc, motion, oversample=1, photons=ph, read_noise=2.0, seed=1)
                g, ref = sim.blurred, sim.sharp
                tr = otf_for(motion, g.shape)
                fitted = wiener(g, tr, boundary="reflect", return_info=True).channels[0]
                plan = _approaches(tr, _plain(tr), fitted)
                panel = f"{name} {scene_name} {n}^2 {ph:g} ph"
                unit()
                results = []
                for label, t, opts in plan:
                    reps = 1 if "converged" in label or "rtol" in label else repeats
                    sec, r = median_time(
                        lambda g=g, t=t, opts=opts: wiener(g, t, return_info=True, **opts),
                        reps,
                    )
                    results.append((label, sec, r))
                p_ref = quality.psnr(ref, results[-1][2].image, data_range=1.0)
                for label, sec, r in results:
                    measured.append(
                        (
                            panel,
                            label,
                            sec,
                            quality.psnr(ref, r.image, data_range=1.0),
                            p_ref,
                            int(r.channels[0]["iterations"]),
                        )
                    )
                print(f"  ({panel}: measured)", file=sys.stderr, flush=True)
        t_pair = float(np.median(units))
        print(
            f"{n}^2: one scipy.fft rfft2 + irfft2 pair {t_pair * 1e3:.1f} ms, the median of "
            f"{len(units)} measurements, one before each case ({min(units) * 1e3:.1f}-"
            f"{max(units) * 1e3:.1f} ms; the unit of 'pairs'); restore's split 1-D transforms "
            f"{t_split * 1e3:.1f} ms",
            flush=True,
        )
        for panel, label, sec, p, p_ref, its in measured:
            row = {
                "panel": panel,
                "method": label,
                "n": n,
                "seconds": sec,
                "pairs": sec / t_pair,
                "psnr": p,
                "loss_db": p - p_ref,
                "iterations": its,
            }
            rows.append(row)
            print(
                f"{panel:<34}{label:<34}{sec:>8.3f}{row['pairs']:>7.1f}{p:>8.2f}"
                f"{row['loss_db']:>+7.2f}{its:>5d}",
                flush=True,
            )
    _summary(rows)
    return rows


def _summary(rows: list[dict]) -> None:
    for method, what in (("masked (default)", "prior given"), (AS_CALLED, "as called")):
        matrix = [r for r in rows if r["method"] == method and not r["panel"].startswith("long")]
        for n in sorted({r["n"] for r in matrix}):
            sel = [r for r in matrix if r["n"] == n]
            print(
                f"default ({what}) at {n}^2, round-trip matrix: at most "
                f"{max(r['pairs'] for r in sel):.1f} pairs (median "
                f"{float(np.median([r['pairs'] for r in sel])):.1f}), loss at worst "
                f"{min(r['loss_db'] for r in sel):+.2f} dB (target <= 6 pairs, >= -0.2 dB)"
            )


def _converged(scene: np.ndarray, motion, photons: float):
    """A frame of ``scene`` blurred by ``motion`` and the loss's reference: ``(g, sharp,
    transfer, prior, psnr)``, the prior fitted once (the keywords every run is given) and
    the PSNR of the converged masked solution (``cg_rtol=1e-7``) with it."""
    sim = simulate(scene, motion, oversample=1, photons=photons, read_noise=2.0, seed=1)
    g, ref = sim.blurred, sim.sharp
    tr = otf_for(motion, g.shape)
    fit = wiener(g, tr, boundary="reflect", return_info=True).channels[0]
    kw = {"reg": fit["reg"], "beta": fit["beta"], "noise_sigma": fit["sigma"]}
    conv = wiener(g, tr, cg_rtol=1e-7, cg_iterations=1000, **kw)
    return g, ref, tr, kw, quality.psnr(ref, conv, data_range=1.0)


#: The long blurs of :func:`run_long`: (length px, angle deg).
LONG_DRIFTS = ((40.0, 35.0), (60.0, 35.0), (60.0, 80.0), (90.0, 20.0))
#: The iteration caps of :func:`run_long`'s curve.
LONG_ITERATIONS = (1, 2, 4, 8, 16, 32, 64, 128, 256)


def run_long(n: int = 1024) -> list[dict]:
    """Long drifts (the default's residual rule): the PSNR loss against the conjugate
    gradients' iterations, each cap timed in FFT pairs, beside the default's. Rows {panel,
    iterations, pairs, loss_db, default}; prints a table. This is the case the noise rule
    does not cover (blurs over 32 px, :data:`dynmtf.restore.wiener._NOISE_RULE_MAX_LENGTH`):
    the curve says how many iterations a given loss costs there."""
    x = np.random.default_rng(0).random((n, n), dtype=np.float32)
    t_pair = median_time(lambda: _pair(x), 7)[0]
    print(f"{n}^2: one scipy.fft rfft2 + irfft2 pair {t_pair * 1e3:.1f} ms (the unit of 'pairs')")
    print(f"{'case':<30}{'iterations':>11}{'pairs':>8}{'loss dB':>9}")
    rows: list[dict] = []
    for scene_name in ("mosaic", "camera"):
        sc = _scene(scene_name, n)
        for length, deg in LONG_DRIFTS:
            motion = mtf.Motion(1.0, mtf.Linear(length, math.radians(deg)))
            g, ref, tr, kw, p_ref = _converged(sc, motion, 4000.0)
            panel = f"{length:g} px at {deg:g} deg, {scene_name}"
            runs = [({"cg_rtol": 1e-12, "cg_iterations": k}, False) for k in LONG_ITERATIONS]
            runs.append(({}, True))
            for opts, default in runs:
                sec, r = median_time(
                    lambda g=g, tr=tr, kw=kw, opts=opts: wiener(
                        g, tr, return_info=True, **kw, **opts
                    ),
                    1,
                )
                its = int(r.channels[0]["iterations"])
                row = {
                    "panel": panel,
                    "iterations": its,
                    "pairs": sec / t_pair,
                    "loss_db": quality.psnr(ref, r.image, data_range=1.0) - p_ref,
                    "default": default,
                }
                rows.append(row)
                label = f"{its} (default)" if default else f"{its}"
                print(f"{panel:<30}{label:>11}{row['pairs']:>8.1f}{row['loss_db']:>+9.2f}")
            print(flush=True)
    return rows


def run_fit_cost(n: int = 2048, repeats: int = 9) -> list[dict]:
    """The default as a user calls it (the prior fitted on the frame) against the table's
    (the prior given), and the one-shot ``reflect`` with its fit, on the cameraman at 4000
    photons: the medians of ``repeats`` interleaved runs, in pairs measured in between.
    ``loss``: the default as called against the converged masked solution with the prior
    fitted on the frame alone at every frequency (the reference fit, :func:`_frame_fit`),
    so that it holds the shortcuts of both the fit (its subset, the working domain's
    periodogram) and the solver. Rows {panel, given, fitted, reflect_fitted,
    loss_db, iterations}; prints a table."""
    x = np.random.default_rng(0).random((n, n), dtype=np.float32)

    def clock(fn) -> float:
        t0 = time.perf_counter()
        fn()
        return time.perf_counter() - t0

    sc = _scene("camera", n)
    rows = []
    print(f"{n}^2, camera, 4000 photons (pairs: the median of one pair timed before each run)")
    print(
        f"{'motion':<10}{'prior given':>13}{'prior fitted':>14}{'reflect, fitted':>17}"
        f"{'loss dB':>9}{'it':>4}"
    )
    for name in ("drift30", "paper", "twovib"):
        motion = MOTIONS[name]
        sim = simulate(sc, motion, oversample=1, photons=4000.0, read_noise=2.0, seed=1)
        g, ref = sim.blurred, sim.sharp
        tr = otf_for(motion, g.shape)
        fit = wiener(g, tr, boundary="reflect", return_info=True).channels[0]
        kw = {"reg": fit["reg"], "beta": fit["beta"], "noise_sigma": fit["sigma"]}
        runs = {
            "given": lambda g=g, tr=tr, kw=kw: wiener(g, tr, **kw),
            "fitted": lambda g=g, tr=tr: wiener(g, tr),
            "reflect_fitted": lambda g=g, tr=tr: wiener(g, tr, boundary="reflect"),
        }
        for fn in runs.values():
            fn()  # warm
        times: dict[str, list[float]] = {k: [] for k in ("pair", *runs)}
        for _ in range(repeats):
            times["pair"].append(clock(lambda: _pair(x)))
            for k, fn in runs.items():
                times[k].append(clock(fn))
        unit = float(np.median(times["pair"]))
        called = wiener(g, tr, return_info=True)
        conv = wiener(g, tr, cg_rtol=1e-7, cg_iterations=1000, **_frame_fit(g, tr))
        loss = quality.psnr(ref, called.image, data_range=1.0) - quality.psnr(
            ref, conv, data_range=1.0
        )
        its = int(called.channels[0]["iterations"])
        row = {
            "panel": name,
            **{k: float(np.median(times[k])) / unit for k in runs},
            "loss_db": loss,
            "iterations": its,
        }
        rows.append(row)
        print(
            f"{name:<10}{row['given']:>13.1f}{row['fitted']:>14.1f}{row['reflect_fitted']:>17.1f}"
            f"{loss:>+9.3f}{its:>4d}",
            flush=True,
        )
    return rows


#: The iteration caps of :func:`run_rule`.
RULE_ITERATIONS = (1, 2, 3)


def run_rule(sizes: tuple[int, ...] = (1024, 2048)) -> list[dict]:
    """The data that sized the masked solver's stopping rule: on the round-trip matrix
    (mosaic at 4000 and 1000 photons, cameraman at 4000), the loss against the converged
    solution after 1, 2 and 3 iterations (each then the last preconditioned step), beside
    the default's iterations and loss; the same fitted prior throughout. Rows {panel, n,
    losses, iterations, loss_db}; prints a table."""
    rows: list[dict] = []
    caps = "".join(f"{f'{k} it.':>9}" for k in RULE_ITERATIONS)
    print(f"{'case':<30}{caps}{'default':>13}")
    for n in sizes:
        for scene_name, ph in (("mosaic", 4000.0), ("camera", 4000.0), ("mosaic", 1000.0)):
            sc = _scene(scene_name, n)
            for name in ("drift30", "paper", "twovib"):
                g, ref, tr, kw, p_ref = _converged(sc, MOTIONS[name], ph)
                losses = [
                    quality.psnr(
                        ref, wiener(g, tr, cg_rtol=1e-12, cg_iterations=k, **kw), data_range=1.0
                    )
                    - p_ref
                    for k in RULE_ITERATIONS
                ]
                r = wiener(g, tr, return_info=True, **kw)
                row = {
                    "panel": f"{name} {scene_name} {n}^2 {ph:g} ph",
                    "n": n,
                    "losses": losses,
                    "iterations": int(r.channels[0]["iterations"]),
                    "loss_db": quality.psnr(ref, r.image, data_range=1.0) - p_ref,
                }
                rows.append(row)
                cells = "".join(f"{v:>+9.3f}" for v in losses)
                print(
                    f"{row['panel']:<30}{cells}{row['loss_db']:>+8.3f} ({row['iterations']})",
                    flush=True,
                )
    worst = min(r["loss_db"] for r in rows)
    its = sorted({r["iterations"] for r in rows})
    print(f"default: {its[0]}-{its[-1]} iterations, loss at worst {worst:+.3f} dB")
    return rows


def _frame_fit(g: np.ndarray, tr: Transfer) -> dict:
    """The prior fitted on the frame alone (its periodic component; the fit of long blurs) at
    every frequency (no subset's variance), as keyword arguments of
    :func:`dynmtf.restore.wiener`."""
    from dynmtf.mtf.periodic import smooth_factors
    from dynmtf.restore.wiener import _power_at, fit_prior

    fr = np.asarray(g, np.float32)
    fit = fit_prior(rfft2(fr), _power_at(tr), fr.shape, smooth=smooth_factors(fr), samples=fr.size)
    return {"reg": fit["reg"], "beta": fit["beta"], "noise_sigma": fit["sigma"]}


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="1024^2, one scene, one noise level")
    ap.add_argument("--size", type=int, choices=(2048, 4096), help="one size only")
    ap.add_argument(
        "--long",
        action="store_true",
        help="long drifts (40-90 px) at 1024^2: the loss against the CG's iterations",
    )
    ap.add_argument(
        "--rule",
        action="store_true",
        help="1024^2 and 2048^2: the loss after 1-3 iterations beside the default's (the rule)",
    )
    ap.add_argument(
        "--fit-cost",
        action="store_true",
        help="the default with the prior fitted (as called) against the prior given "
        "(2048^2, or --size)",
    )
    args = ap.parse_args(argv)
    if args.long:
        run_long()
    elif args.rule:
        run_rule()
    elif args.fit_cost:
        for n in (args.size,) if args.size else (2048,):
            run_fit_cost(n)
    else:
        run(args.quick, args.size)


if __name__ == "__main__":
    main()
