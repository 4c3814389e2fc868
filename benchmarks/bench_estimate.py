"""Blind motion estimates, speed against accuracy: dynmtf.mtf.estimate_motion beside the
cepstral method alone.

    python benchmarks/bench_estimate.py            # 3 sizes x 3 noises x 4 drifts (~3 min)
    python benchmarks/bench_estimate.py --quick    # 256 px, 1 % noise, 4 drifts (~20 s)
    python benchmarks/bench_estimate.py --vibration  # 16 frames, vibration=True (~10 min)
    python benchmarks/bench_estimate.py --beyond     # 6 motions the search was not sized on
    python benchmarks/bench_estimate.py --clipped    # bright patches invalid (~2 min)

The frames are scikit-image's camera and astronaut (grey), blurred by
``dynmtf.restore.simulate`` (the scene averaged along the path on a fine canvas and binned;
no OTF is used), with Gaussian noise of 0.3, 1 and 3 % of the scene's range. Frame sizes:
128 and 256 are crops of the 2x-oversampled simulation; 512 is the same simulation of the
scene upsampled 2x (cubic). A simulation at 1x is not used: a 6 px drift splatted on the
pixel grid itself is a staircase whose spectrum is not a camera's, and it moved the
measured angle by 4-6 degrees.

For each case it prints the drift's length error (%) and its axis error (degrees) of

* ``whittle``: :func:`dynmtf.mtf.estimate_motion` (drift only, its default), and
* ``cepstrum``: the peer, the classical cepstral estimate (the most negative value of
  ``IFFT(log |G|^2)`` off the origin, at ``+-L u`` for a drift of length ``L`` along
  ``u``; Cannon 1976, Moghaddam & Jamzad 2007) on the same periodogram, which is where
  estimate_motion's search starts;

with the estimate's own standard errors (``sL%``, ``sdeg``: ``MotionEstimate.sigma``, which
leaves out the scene model's bias) and the wall time of one call of estimate_motion (the
cepstrum costs a few ms). ``none`` is printed where estimate_motion finds no blur.

``--vibration``: ``estimate_motion(frame, vibration=True)`` on the frames of
``tests/test_estimate.py`` (the whole camera and astronaut, 1 % noise) blurred by a drift
and one vibration, each motion at two phases, and two pure drifts; it prints the estimate,
the restoration's PSNR against the true motion's (``restore.deconvolve`` with each, both
after sub-pixel registration, a 16 px border left out) and the time.

``--beyond``: the same table for motions outside what the estimate models or was sized on:
vibrations of 6 px and of 5-6 cycles in the exposure (the search's grid reaches 5 px and 4
cycles; the polish that follows is not bounded there), and two vibrations at once (it
estimates one).

``--clipped``: 4 drifts on the tests' 256 px frames (1 % noise) with their brightest 2, 4,
10 and 20 % of pixels invalid (NaN: a sensor that clips), estimated with the patches
avoided (the default) and, for the peer, filled like isolated pixels.
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np
from scipy import ndimage
from skimage import data, transform
from skimage.registration import phase_cross_correlation

from dynmtf import mtf, restore
from dynmtf.mtf import estimate as E

DRIFTS = [
    (6.0, 10.0, "camera"),
    (12.0, 33.0, "camera"),
    (20.0, -60.0, "astronaut"),
    (9.0, 150.0, "astronaut"),
]


def _scene(name):
    img = getattr(data, name)()
    if img.ndim == 3:
        img = img.mean(axis=2)
    return img.astype(float) / 255.0


def _frame(length, angle, name, size, noise, seed=1):
    m = mtf.Motion(1.0, mtf.Linear(length, math.radians(angle)))
    scene = _scene(name)
    if size == 512:  # the scene at 2x (cubic), so that the blur is made on a 2x canvas
        scene = transform.rescale(scene, 2, order=3, anti_aliasing=False)
    sim = restore.simulate(scene, m, oversample=2, photons=None, read_noise=noise, seed=seed)
    g = sim.blurred
    if size < 512:
        y0, x0 = (g.shape[0] - size) // 2, (g.shape[1] - size) // 2
        g = g[max(y0, 0) : max(y0, 0) + size, max(x0, 0) : max(x0, 0) + size]
    return g


def _axis_err(est_deg, true_deg):
    return abs((est_deg - true_deg + 90.0) % 180.0 - 90.0)


def _cepstrum(g):
    tiles, _, _ = E._tiles(g)
    spec = E._Spectrum(tiles)
    length, angle = E._cepstral_peaks(spec, 0.25 * min(spec.shape), 1)[0]
    return length, math.degrees(angle)


#: Motions beyond the search's model or range: scene, drift (px, deg), vibrations.
BEYOND = [
    ("camera", (12, 20), [(6.0, 1.0, 0.5, 110)]),
    ("astronaut", (10, 60), [(6.0, 2.0, 1.0, 150)]),
    ("camera", (14, -30), [(2.0, 5.0, 1.0, -30)]),
    ("astronaut", (9, 150), [(1.5, 6.0, 0.5, 60)]),
    ("camera", (12, 20), [(2.0, 1.0, 0.0, 110), (1.5, 4.0, 1.0, 20)]),
    ("astronaut", (12, 45), [(2.5, 1.5, 0.5, 135), (1.0, 5.0, 2.0, 45)]),
]


def _motions(cases):
    """(label, scene, motion) from (scene, (px, deg), [(px, cycles, phase rad, deg)] or None)."""
    for name, (length, deg), vibs in cases:
        label = f"{length}px@{deg}"
        parts = []
        for a, c, ph, vdeg in vibs or []:
            parts.append(mtf.Vibration(a, c, ph, math.radians(vdeg)))
            label += f" + {a}px {c}c ph{ph} @{vdeg}"
        yield f"{name} {label}", name, mtf.Motion(1.0, mtf.Linear(length, math.radians(deg)), parts)


def _vibrations():
    """(label, scene, motion): drift (px, deg) + vibration (px, cycles, phase rad, deg)."""
    cases = [
        ("camera", (12, 20), (1.5, 1.0, 0.0, 110)),
        ("camera", (12, 20), (1.5, 1.0, 1.0, 110)),
        ("camera", (12, 20), (3.0, 1.0, 0.0, 110)),
        ("camera", (12, 20), (3.0, 1.0, 2.0, 110)),
        ("camera", (14, -30), (2.0, 3.0, 0.0, -30)),
        ("camera", (14, -30), (2.0, 3.0, 2.0, -30)),
        ("camera", (10, 60), (4.0, 2.0, 1.0, 60)),
        ("camera", (10, 60), (4.0, 2.0, 2.5, 60)),
        ("astronaut", (9, 150), (2.0, 1.5, 0.0, 60)),
        ("astronaut", (9, 150), (2.0, 1.5, 1.0, 60)),
        ("astronaut", (9, 150), (2.0, 1.5, 2.0, 60)),
        ("astronaut", (16, 45), (3.0, 2.5, 0.0, 45)),
        ("astronaut", (16, 45), (3.0, 2.5, 1.5, 45)),
        ("astronaut", (8, -70), (2.5, 2.0, 0.5, 20)),
        ("camera", (12, 33), None),
        ("camera", (20, -60), None),
    ]
    yield from _motions([(n, d, None if v is None else [v]) for n, d, v in cases])


def _registered_psnr(ref, img, crop=16):
    shift, _, _ = phase_cross_correlation(ref, img, upsample_factor=20, normalization=None)
    moved = ndimage.shift(np.asarray(img, float), shift, order=3, mode="nearest")
    a, b = ref[crop:-crop, crop:-crop], moved[crop:-crop, crop:-crop]
    return 10 * math.log10(1.0 / np.mean((a - b) ** 2))


def vibration_table(motions=None):
    """The vibration search on the tests' frames (or ``motions``, from :func:`_motions`): the
    estimate and the restoration's loss."""
    print(f"{'frame':<44} {'estimate':<50} {'loss dB':>8} {'s':>6}")
    losses = []
    for label, name, m in _vibrations() if motions is None else motions:
        sim = restore.simulate(_scene(name), m, oversample=2, photons=None, read_noise=0.01, seed=1)
        t0 = time.perf_counter()
        est = E.estimate_motion(sim.blurred, vibration=True)
        dt = time.perf_counter() - t0
        true = _registered_psnr(sim.sharp, restore.deconvolve(sim.blurred, m))
        blind = _registered_psnr(sim.sharp, restore.deconvolve(sim.blurred, est.motion))
        p = est.parameters
        desc = f"{est.kind}: {p.get('drift_px', 0):.2f}px@{p.get('drift_deg', 0):.1f}"
        if "vibration_px" in p:
            desc += (
                f" + {p['vibration_px']:.2f}px {p['vibration_hz']:.2f}c @{p['vibration_deg']:.1f}"
            )
        losses.append(blind - true)
        print(f"{label:<44} {desc:<50} {blind - true:>+8.2f} {dt:>6.1f}", flush=True)
    inside = sum(x > -1.0 for x in losses)
    print(f"\n{inside} of {len(losses)} frames restore within 1 dB of the true motion")


CLIPPED = [
    (12.0, 33.0, "camera"),
    (6.0, 10.0, "camera"),
    (9.0, 150.0, "astronaut"),
    (20.0, -60.0, "astronaut"),
]


def clipped_table():
    """Drifts with their brightest pixels invalid: the estimate with the patches avoided and
    with them filled (``_HOLE`` out of reach), length error %, angle error deg."""
    print(
        f"{'frame':<22} {'clipped':>7} | {'avoided dL%':>11} {'d deg':>6} | {'filled dL%':>10} "
        f"{'d deg':>6}"
    )
    found = {"avoided": 0, "filled": 0}
    for length, angle, name in CLIPPED:
        m = mtf.Motion(1.0, mtf.Linear(length, math.radians(angle)))
        sim = restore.simulate(_scene(name), m, oversample=2, photons=None, read_noise=0.01, seed=1)
        g = sim.blurred
        for q in (0.02, 0.04, 0.10, 0.20):
            frame = np.where(g >= np.quantile(g, 1 - q), np.nan, g)
            cells = []
            for how, hole in (("avoided", E._HOLE), ("filled", 10**12)):
                saved, E._HOLE = E._HOLE, hole
                try:
                    est = E.estimate_motion(frame)
                finally:
                    E._HOLE = saved
                w = 11 if how == "avoided" else 10
                if est.kind == "none":
                    cells.append(f"{'none':>{w}} {'':>6}")
                    continue
                found[how] += 1
                dl = 100 * (est.parameters["drift_px"] / length - 1)
                da = _axis_err(est.parameters["drift_deg"], angle)
                cells.append(f"{dl:{w}.2f} {da:6.2f}")
            print(f"{name + f' {length:g}px@{angle:g}':<22} {q:7.0%} | {cells[0]} | {cells[1]}")
    n = 4 * len(CLIPPED)
    print(f"\ndrift found: avoided {found['avoided']} of {n}, filled {found['filled']} of {n}")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--vibration", action="store_true", help="the vibration search's table")
    ap.add_argument("--beyond", action="store_true", help="motions beyond the search's model")
    ap.add_argument("--clipped", action="store_true", help="bright patches invalid")
    args = ap.parse_args(argv)
    if args.vibration:
        vibration_table()
        return
    if args.clipped:
        clipped_table()
        return
    if args.beyond:
        vibration_table(_motions(BEYOND))
        return
    sizes = [256] if args.quick else [128, 256, 512]
    noises = [0.01] if args.quick else [0.003, 0.01, 0.03]
    head = (
        f"{'size':>5} {'noise':>6} {'drift':>12} | {'whittle dL%':>11} {'d deg':>6} "
        f"{'sL%':>5} {'sdeg':>5} {'s':>5}"
    )
    print(f"{head} | {'cepstrum dL%':>12} {'d deg':>6}")
    worst = {}
    for size in sizes:
        for noise in noises:
            for length, angle, name in DRIFTS:
                g = _frame(length, angle, name, size, noise)
                t0 = time.perf_counter()
                est = E.estimate_motion(g)
                dt = time.perf_counter() - t0
                cl, ca = _cepstrum(g)
                c_dl, c_da = 100 * (cl / length - 1), _axis_err(ca, angle)
                label = f"{length:g}px@{angle:g}"
                if est.kind == "none":
                    w = "none".rjust(11) + " " * 19
                    key_w = (math.inf, math.inf)
                else:
                    dl = 100 * (est.parameters["drift_px"] / length - 1)
                    da = _axis_err(est.parameters["drift_deg"], angle)
                    sl = 100 * est.sigma["drift_px"] / length
                    w = f"{dl:11.2f} {da:6.2f} {sl:5.2f} {est.sigma['drift_deg']:5.2f}"
                    key_w = (abs(dl), da)
                print(
                    f"{size:5d} {noise:6.3f} {label:>12} | {w} {dt:5.1f} | {c_dl:12.2f} {c_da:6.2f}"
                )
                k = (size, noise)
                old = worst.get(k, ((0, 0), (0, 0)))
                worst[k] = (
                    (max(old[0][0], key_w[0]), max(old[0][1], key_w[1])),
                    (max(old[1][0], abs(c_dl)), max(old[1][1], c_da)),
                )
    print("\nworst per size and noise: whittle |dL| %, d deg; cepstrum |dL| %, d deg")
    for (size, noise), (w, c) in worst.items():
        print(f"{size:5d} {noise:6.3f}   {w[0]:6.2f} {w[1]:6.2f}   {c[0]:6.2f} {c[1]:6.2f}")


if __name__ == "__main__":
    main()
