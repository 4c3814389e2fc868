"""One thread budget: tiled workers with and without it, against one worker.

    python benchmarks/bench_budget.py            # a 4096 x 4096 frame in 1024 tiles
    python benchmarks/bench_budget.py --size 2048 --repeat 3

A tiled restoration (:func:`dynmtf.restore.tiles.restore_tiled`, the Wiener filter with
its parameters fitted once) runs three ways on the same frame, in this process:

* one worker, all cores for its FFTs and numba kernels;
* one worker per core, each with ``cores // workers`` threads (the budget, the default);
* one worker per core, each with all cores (what the code did before the budget:
  ``workers x cores`` threads on ``cores`` cores).

With ``--cluster`` also on a ``distributed.LocalCluster`` of ``cores`` single-threaded
worker processes, with each worker's budget (:func:`dynmtf.restore.tiles.worker_budgets`)
and with the workers' defaults (every worker's FFTs and numba kernels on all cores).

It prints the median of ``--repeat`` runs of each and the ratios to one worker. The
batch side (``--jobs 1`` against ``--jobs 2`` on many small frames, through the command
line) is in ``benchmarks/bench_cli.py``.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def main(argv=None) -> None:
    from dynmtf.io import read_frame
    from dynmtf.mtf.scene import load_scene
    from dynmtf.restore import tiles

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--size", type=int, default=4096)
    ap.add_argument("--tile", type=int, default=1024)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--cluster", action="store_true", help="also on a LocalCluster")
    args = ap.parse_args(argv)
    cores = os.cpu_count() or 1
    demo = read_frame(ROOT / "cli/data/moon_blurred.tif").pixels
    rng = np.random.default_rng(0)
    reps = (-(-args.size // demo.shape[0]), -(-args.size // demo.shape[1]))
    frame = np.tile(demo, reps)[: args.size, : args.size]
    frame = frame + rng.normal(0, 200.0, frame.shape).astype(np.float32)
    model = load_scene(ROOT / "samples/scenes/paper.toml").for_frame().model
    src = tiles.ArraySource(frame)
    per, _ = tiles.fixed_options(src, model, "wiener", {})
    halo = tiles.halo_for(model, "wiener", options=per[0])
    ways = {
        f"1 worker x {cores} threads": (1, cores),
        f"{cores} workers x {max(1, cores // cores)} thread (budget)": (cores, None),
        f"{cores} workers x {cores} threads (no budget)": (cores, cores),
    }
    print(
        f"{args.size}^2 frame, tiles {args.tile}, halo {halo}, {cores} cores; "
        f"median of {args.repeat}"
    )
    base = None
    for name, (workers, threads) in ways.items():
        times = []
        for _ in range(args.repeat):
            t0 = time.perf_counter()
            tiles.restore_tiled(
                src,
                model,
                per_channel=per,
                tile=args.tile,
                halo=halo,
                num_workers=workers,
                threads=threads,
            )
            times.append(time.perf_counter() - t0)
        med = statistics.median(times)
        base = base or med
        print(f"  {name:<34} {med:7.2f} s   {med / base:5.2f}x one worker")
    if args.cluster:
        from distributed import Client, LocalCluster

        budgets = tiles.worker_budgets
        with (
            LocalCluster(
                n_workers=cores, threads_per_worker=1, processes=True, dashboard_address=None
            ) as cluster,
            Client(cluster) as client,
        ):
            for name, fn in (
                (f"LocalCluster {cores} x 1 (budget)", budgets),
                (f"LocalCluster {cores} x 1 (no budget)", lambda client: {}),
            ):
                tiles.worker_budgets = fn
                times = []
                for _ in range(args.repeat):
                    t0 = time.perf_counter()
                    tiles.restore_tiled(
                        src, model, per_channel=per, tile=args.tile, halo=halo, scheduler=client
                    )
                    times.append(time.perf_counter() - t0)
                med = statistics.median(times)
                print(f"  {name:<34} {med:7.2f} s   {med / base:5.2f}x one worker")
        tiles.worker_budgets = budgets


if __name__ == "__main__":
    main()
