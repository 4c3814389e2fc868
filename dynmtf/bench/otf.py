"""Speed against error of the exact OTF, next to its peers, in one run.

    python benchmarks/bench_otf.py            # full: 1e6 frequencies, 4096^2 grid
    python benchmarks/bench_otf.py --quick    # 1e5 frequencies, 1024^2 grid

Peers, all at the same accuracy target (1e-12) on the paper's scene
(v = 12 px/s, D = 8 px, 1 Hz, te = 1 s), frequencies uniform in [-0.5, 0.5]:

* dynmtf series: ``Motion.otf`` (method auto -> numba Jacobi–Anger series);
* numpy Gauss–Legendre: ``mtf.quadrature.gauss_legendre_otf``, vectorised
  numpy, nodes from the rigorous Bernstein-ellipse bound;
* scipy.special.jv series: the straightforward sum of 2N+1 terms with
  ``jv(n, z)`` for every (order, frequency) pair, N = 60 (enough for 1e-12
  at 2 pi f D <= 25), timed on a tenth of the frequencies (a hundredth with
  --quick) and scaled.

Errors are max |H - H_ref| on 200 random frequencies, H_ref from mpmath
(30 digits, direct integral). Times are medians of repeats. Also: the OTF
grid of a frame against one Wiener pass (rfft2 + multiply + irfft2,
float32), and the first call in a fresh process (warm numba cache, and cold).
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import subprocess
import sys
import tempfile

import numpy as np
from scipy import fft as sfft
from scipy import special

from dynmtf.bench import median_time
from dynmtf.mtf import Linear, Motion, Vibration, quadrature

SCENE = Motion(1.0, Linear(12.0), [Vibration(8.0, 1.0)])
ANGLED = Motion(1.0, Linear(12.0, math.radians(30)), [Vibration(8.0, 1.0, 0.3, math.radians(120))])


def jv_series(f: np.ndarray, n_max: int = 60) -> np.ndarray:
    """The straightforward series: scipy.special.jv for every (order, frequency)."""
    v, D, nu, te = 12.0, 8.0, 1.0, 1.0
    z = 2 * math.pi * f * D
    out = np.zeros(f.shape, dtype=complex)
    for n in range(-n_max, n_max + 1):
        b = 2 * math.pi * (n * nu * te - f * v * te)
        e = np.exp(0.5j * b) * np.sinc(b / (2 * math.pi))
        out += (-1j) ** n * special.jv(n, z) * e
    return out


def gauss_legendre_128(f: np.ndarray, chunk: int = 4096) -> np.ndarray:
    """The paper's scene by a vectorised numpy Gauss–Legendre rule with a fixed 128 nodes on
    the exposure, in chunks of frequencies: ``H = sum_k w_k exp(-i phi(s_k))``,
    ``phi(s) = 2 pi d s + z cos(2 pi c s)`` (error ~7e-15 at |z| <= 25, one cycle)."""
    v, D, nu, te = 12.0, 8.0, 1.0, 1.0
    s, w = np.polynomial.legendre.leggauss(128)
    s, w = 0.5 * (s + 1.0), 0.5 * w
    cos_s = np.cos(2 * math.pi * nu * te * s)
    out = np.empty(f.shape, dtype=complex)
    for i in range(0, f.size, chunk):
        fc = f[i : i + chunk, None]
        phase = (2 * math.pi * v * te) * fc * s + (2 * math.pi * D) * fc * cos_s
        out[i : i + chunk] = np.exp(-1j * phase) @ w
    return out


def _reference(f: np.ndarray) -> np.ndarray:
    """The paper's scene in mpmath at 30 digits: the Bessel series (the paper's eq. 17) with
    the orders up to ``|z| + 60``, each term exact (an independent reference, not our code)."""
    try:
        import mpmath as mp
    except ImportError:
        raise SystemExit(
            "the OTF benchmark's reference needs mpmath: pip install 'dynmtf[bench]'"
        ) from None
    mp.mp.dps = 30
    v, d_amp, nu, te = 12, 8, 1, 1

    def one(x):
        x = mp.mpf(float(x))
        z = 2 * mp.pi * x * d_amp
        total = mp.mpc(0)
        for n in range(-int(abs(z)) - 60, int(abs(z)) + 61):
            b = 2 * mp.pi * (n * nu * te - x * v * te)
            e = mp.mpf(1) if b == 0 else (mp.expj(b) - 1) / (1j * b)
            total += (1, -1j, -1, 1j)[n % 4] * mp.besselj(n, z) * e
        return complex(total)

    return np.array([one(x) for x in f])


def first_call_seconds(cold: bool) -> float:
    code = (
        "import time; t=time.perf_counter()\n"
        "from dynmtf.mtf import Motion, Linear, Vibration\n"
        "Motion(1.0, Linear(12.0), [Vibration(8.0, 1.0)]).otf(0.1)\n"
        "print(time.perf_counter()-t)\n"
    )
    env = dict(os.environ)
    if cold:
        env["NUMBA_CACHE_DIR"] = tempfile.mkdtemp(prefix="numba-cold-")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    return float(out.stdout.strip().splitlines()[-1])


def run(quick: bool = False) -> list[dict]:
    """Rows {method, n, seconds, max_error, note}; prints a table as it goes."""
    n = 10**5 if quick else 10**6
    rng = np.random.default_rng(0)
    f = rng.uniform(-0.5, 0.5, n)
    probe = rng.choice(n, 50 if quick else 200, replace=False)
    ref = _reference(f[probe])
    rows = []

    SCENE.otf(f[:10], method="series")  # load the numba cache outside the timings
    for tol in (1e-4, 1e-8, 1e-12):
        t, h = median_time(lambda tol=tol: SCENE.otf(f, tol=tol), 3)
        rows.append(
            {
                "method": f"dynmtf series (tol {tol:g})",
                "n": n,
                "seconds": t,
                "max_error": float(np.max(np.abs(h[probe] - ref))),
                "note": "",
            }
        )
    t_series = rows[-1]["seconds"]
    for tol in (1e-8, 1e-12):
        t, (h, _) = median_time(
            lambda tol=tol: quadrature.gauss_legendre_otf(
                f * 12.0,
                (2 * math.pi * 8.0 * f)[None, :],
                np.array([1.0]),
                np.array([0.0]),
                tol=tol,
            ),
            1,
        )
        rows.append(
            {
                "method": f"numpy Gauss-Legendre (tol {tol:g})",
                "n": n,
                "seconds": t,
                "max_error": float(np.max(np.abs(h[probe] - ref))),
                "note": "",
            }
        )
    t_gl = rows[-1]["seconds"]
    t, h = median_time(lambda: gauss_legendre_128(f), 3)
    rows.append(
        {
            "method": "numpy Gauss-Legendre, 128 fixed nodes",
            "n": n,
            "seconds": t,
            "max_error": float(np.max(np.abs(h[probe] - ref))),
            "note": "chunks of 4096 frequencies",
        }
    )
    t_gl128 = rows[-1]["seconds"]
    _, info = SCENE.otf(f[: 10**4], info=True, method="series")
    orders = float(np.mean(info.orders))
    sub = f[: n // (100 if quick else 10)]
    t, _ = median_time(lambda: jv_series(sub), 1)
    err = float(np.max(np.abs(jv_series(f[probe]) - ref)))
    scale = n // sub.size
    rows.append(
        {
            "method": "scipy.special.jv series (N=60)",
            "n": n,
            "seconds": scale * t,
            "max_error": err,
            "note": f"timed on {sub.size} frequencies, x{scale}",
        }
    )
    t_jv = rows[-1]["seconds"]

    print(f"\nOTF of the paper's scene, {n} frequencies (median of repeats)")
    print(f"{'method':<36}{'seconds':>10}{'max error':>12}  note")
    for r in rows:
        print(f"{r['method']:<36}{r['seconds']:>10.3f}{r['max_error']:>12.1e}  {r['note']}")
    print(
        f"speed-up at 1e-12: {t_gl128 / t_series:.1f}x vs numpy Gauss-Legendre with 128 fixed "
        f"nodes (target >= 20x), {t_gl / t_series:.1f}x vs the adaptive one, "
        f"{t_jv / t_series:.0f}x vs scipy jv series (target >= 100x)"
    )
    # the floor, counted from the kernel's vector loops (mtf/series.py): per frequency a
    # Miller step of 4 flops for each of ~N + 8 orders plus the normalisation's half, 32
    # flops per order n (both signs: the two phases, one shared division counted as 4, the
    # four real sums) and ~120 for the lane's set-up (d, e^{-2 pi i d}, the n = 0 term)
    flops = 4.5 * (orders + 8) + 32 * orders + 120
    peak = 2 * 3.0e9 * 4 * 2  # 2 cores, 3 GHz, 4 doubles a vector, 2 vector ops a cycle
    floor_ns = 1e9 * flops / peak
    print(
        f"series at 1e-12: {1e9 * t_series / n:.0f} ns per frequency on this machine's cores, "
        f"mean order N = {orders:.1f}; ~{flops:.0f} flops per frequency, a floor of "
        f"~{floor_ns:.0f} ns at {peak / 1e9:.0f} Gflop/s (2 cores, AVX2: 4 doubles, 2 vector "
        f"ops a cycle at 3 GHz): {t_series / n * 1e9 / floor_ns:.1f}x the floor"
    )

    side = 1024 if quick else 4096
    x = rng.random((side, side), dtype=np.float32)
    g0 = ANGLED.otf_grid((side, side), tol=1e-9)
    wiener = g0.astype(np.complex64)

    def wiener_pass():
        spec = sfft.rfft2(x, workers=-1)
        spec *= wiener
        return sfft.irfft2(spec, s=x.shape, workers=-1)

    t_grid, _ = median_time(lambda: ANGLED.otf_grid((side, side), tol=1e-9), 5)
    t_pass, _ = median_time(wiener_pass, 5)
    rows.append(
        {
            "method": f"otf_grid {side}^2 angled (tol 1e-9)",
            "n": side * side,
            "seconds": t_grid,
            "max_error": float("nan"),
            "note": "",
        }
    )
    rows.append(
        {
            "method": f"Wiener pass {side}^2 float32",
            "n": side * side,
            "seconds": t_pass,
            "max_error": float("nan"),
            "note": "rfft2+multiply+irfft2",
        }
    )
    print(
        f"\nOTF grid {side}x{side}, angled drift + vibration, tol 1e-9: {t_grid:.3f} s; "
        f"one Wiener pass: {t_pass:.3f} s; ratio {t_grid / t_pass:.2f} (target <= 1 at 4096^2)"
    )

    warm = statistics.median(first_call_seconds(False) for _ in range(3))
    cold = float("nan") if quick else first_call_seconds(True)
    rows.append(
        {
            "method": "first call, fresh process (warm cache)",
            "n": 1,
            "seconds": warm,
            "max_error": float("nan"),
            "note": "target <= 1.0 s",
        }
    )
    rows.append(
        {
            "method": "first call, fresh process (cold JIT)",
            "n": 1,
            "seconds": cold,
            "max_error": float("nan"),
            "note": "once per install",
        }
    )
    print(
        f"first call in a fresh process: {warm:.2f} s with the numba cache (target <= 1.0 s), "
        f"{cold:.2f} s when compiling"
    )
    return rows


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="1e5 frequencies, 1024^2 grid")
    run(ap.parse_args(argv).quick)


if __name__ == "__main__":
    main()
