"""BLAS on one thread during the fits (:mod:`dynmtf.blas`), against the BLAS's own threads.

    python benchmarks/bench_blas.py            # about two minutes here

Each measurement runs in a fresh process, twice: as dynmtf runs (its fits limit BLAS to one
thread) and with ``DYNMTF_BLAS_THREADS=all`` (BLAS on all cores, as before), alternating,
each the median of its repeats:

* a fitted one-shot Wiener filter (``boundary="reflect"``) of a 512 x 512 frame, and the
  default masked one of a 2048 x 2048 frame, the prior fitted each time (20 px drift);
* a blind estimate of a 12 px drift on a 256 x 256 frame, alone and two processes at once
  on the machine's cores.

Times are wall clock (this machine is shared: compare the two columns of one run).
"""

from __future__ import annotations

import os
import statistics
import subprocess
import sys

_RESTORE = """
import math, statistics, sys, time
import numpy as np
from dynmtf import mtf
from dynmtf.restore import simulate, wiener, images
n, boundary, repeats = int(sys.argv[1]), sys.argv[2], int(sys.argv[3])
m = mtf.Motion(1.0, mtf.Linear(20.0, math.radians(30)))
g = simulate(images.mosaic((n, n)), m, oversample=1, photons=4000.0, seed=1).blurred
wiener(g, m, boundary=boundary)
ts = []
for _ in range(repeats):
    t0 = time.perf_counter()
    wiener(g, m, boundary=boundary)
    ts.append(time.perf_counter() - t0)
print(statistics.median(ts))
"""

_ESTIMATE = """
import math, statistics, time
import numpy as np
from dynmtf import mtf
from dynmtf.mtf import estimate_motion
from dynmtf.restore import simulate, images
m = mtf.Motion(1.0, mtf.Linear(12.0, math.radians(20)))
g = simulate(images.get("camera"), m, oversample=2, photons=None, read_noise=0.01, seed=1)
estimate_motion(g.blurred)
ts = []
for _ in range(3):
    t0 = time.perf_counter()
    estimate_motion(g.blurred)
    ts.append(time.perf_counter() - t0)
print(statistics.median(ts))
"""


def _env(limited: bool) -> dict:
    env = dict(os.environ)
    env.pop("DYNMTF_BLAS_THREADS", None)
    if not limited:
        env["DYNMTF_BLAS_THREADS"] = "all"
    return env


def _run(code: str, args: list[str], limited: bool, together: int = 1) -> list[float]:
    procs = [
        subprocess.Popen(
            [sys.executable, "-c", code, *args],
            env=_env(limited),
            stdout=subprocess.PIPE,
            text=True,
        )
        for _ in range(together)
    ]
    out = []
    for p in procs:
        stdout, _ = p.communicate()
        if p.returncode != 0:
            raise RuntimeError(f"benchmark process failed ({p.returncode})")
        out.append(float(stdout.strip().splitlines()[-1]))
    return out


def main() -> None:
    print(f"{'case':<58}{'one BLAS thread':>16}{'BLAS threads':>14}{'ratio':>8}")
    cases = [
        ("fitted Wiener, reflect, 512^2 (ms)", _RESTORE, ["512", "reflect", "15"], 1, 1e3),
        ("fitted Wiener, masked default, 2048^2 (ms)", _RESTORE, ["2048", "masked", "5"], 1, 1e3),
        ("blind drift estimate, 256^2, alone (s)", _ESTIMATE, [], 1, 1.0),
        ("blind drift estimate, 256^2, two processes at once (s)", _ESTIMATE, [], 2, 1.0),
    ]
    for label, code, args, together, scale in cases:
        runs: dict[bool, list[float]] = {True: [], False: []}
        for _ in range(2):  # alternate, so that a drift of the machine hits both
            for limited in (True, False):
                runs[limited] += _run(code, args, limited, together)
        a = statistics.median(runs[True]) * scale
        b = statistics.median(runs[False]) * scale
        print(f"{label:<58}{a:>16.3g}{b:>14.3g}{b / a:>7.2f}x", flush=True)


if __name__ == "__main__":
    main()
