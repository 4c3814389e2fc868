"""The design choices of the solvers' FFTs, side by side with scipy's own calls.

``restore.fft.rfft2`` / ``irfft2`` split the 2-D transforms into a real transform of the
rows and a complex transform of the columns in place; this prints their medians next to
``scipy.fft.rfft2`` / ``irfft2`` (all cores both) and the ratio. The masked solver's
operator ``rfft2(M irfft2(X))`` is timed as ``restore.fft.spatial_rows`` (the rows'
transforms and the mask fused block by block) against ``irfft2``, a mask pass and ``rfft2``.
Run: ``python benchmarks/bench_kernels.py [--quick]``.
"""

from __future__ import annotations

import argparse

import numpy as np
from scipy import fft as sfft

from dynmtf.bench import median_time
from dynmtf.restore.fft import WORKERS, irfft2, rfft2, spatial_rows


def _timed(fn, repeats: int) -> float:
    fn()  # warm: the first call pays for plans and page faults
    return median_time(fn, repeats)[0]


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="2048^2 only, 3 repeats")
    args = ap.parse_args(argv)
    sizes, repeats = ((2048,), 3) if args.quick else ((2048, 4096), 7)
    print(f"{'size':>6} {'transform':>10} {'dynmtf s':>10} {'scipy s':>10} {'ratio':>7}")
    for n in sizes:
        x = np.random.default_rng(0).random((n, n)).astype(np.float32)
        spec = sfft.rfft2(x, workers=WORKERS)
        ours = _timed(lambda x=x: rfft2(x), repeats)
        peer = _timed(lambda x=x: sfft.rfft2(x, workers=WORKERS), repeats)
        print(f"{n:>6} {'rfft2':>10} {ours:>10.4f} {peer:>10.4f} {peer / ours:>7.2f}")
        s = (n, n)
        ours = _timed(lambda spec=spec, s=s: irfft2(spec.copy(), s), repeats)
        peer = _timed(
            lambda spec=spec, s=s: sfft.irfft2(spec.copy(), s=s, workers=WORKERS), repeats
        )
        print(f"{n:>6} {'irfft2':>10} {ours:>10.4f} {peer:>10.4f} {peer / ours:>7.2f}")
        mask = np.zeros(s, bool)
        b = n // 64  # a frame inside its extension
        mask[b:-b, b:-b] = True

        def masked(y, i0, i1, b=b):
            y[:, :b] = 0.0
            y[:, -b:] = 0.0

        def three_steps(spec=spec, s=s, mask=mask):
            y = irfft2(spec.copy(), s)
            y *= mask
            return rfft2(y)

        ours = _timed(
            lambda spec=spec, s=s, rows=(b, n - b): spatial_rows(spec.copy(), s, masked, rows),
            repeats,
        )
        peer = _timed(three_steps, repeats)
        print(f"{n:>6} {'masked op':>10} {ours:>10.4f} {peer:>10.4f} {peer / ours:>7.2f}")
    print("ratio = scipy / dynmtf (> 1: the split is faster); both include one spectrum copy")
    print("masked op: spatial_rows against irfft2 + mask + rfft2 (the peer column)")


if __name__ == "__main__":
    main()
