"""Reproduce the paper's Figures 2, 3 and Table 1 with the exact model.

Run ``python -m dynmtf.mtf.paper [OUTDIR]`` (default ``samples/paper``) to write
CSVs and PNGs. The functions return plain arrays so tests can check the
findings without reading files.

Choices the paper leaves open (stated, not guessed silently):

* Figure 2: drift blur ``v te = 2 px``, vibration amplitude 1 px, phase 0,
  te = 1 s and te/T in {0.25, 0.5, 1, 2, 4, 8}.
* Figure 3: MTF at Nyquist (0.5 cycles/px) over drift blur 0..2 px and
  amplitude 0..2 px, te = 1 s.
* Table 1: v = 12 px/s, D = 8 px, 1 Hz, phase 0; frequencies are 50
  midpoints of (0, 0.1] cycles/px (the paper's frequency axis is not
  recoverable from its text); simulation by shift-and-add of a Gaussian PSF
  (sigma 0.5 px) with 64 instants per vibration period, and the paper's 12.

A finding the paper's Table 1 does not show: for phase 0 and an integer
number of vibration periods, the path over n periods is n copies of one
period shifted by ``v T``, so exact and former-method OTFs both gain the
same factor ``sin(n pi f v T)/(n sin(pi f v T))``; their ratio, and so the
eq. 27 error of the former method, is identical for te = 1, 2 and 4 s on any
frequency grid. The paper's rising 65% -> 892% must come from its own
simulation and sampling, not from the models.
"""

from __future__ import annotations

import csv
import sys
import time
from pathlib import Path

import numpy as np

from . import baselines, simulation
from .model import Linear, Motion, Vibration

RATIOS_FIG2 = (0.25, 0.5, 1.0, 2.0, 4.0, 8.0)
RATIOS_FIG3 = (0.25, 0.5, 1.0, 2.0)
EXPOSURES_TABLE1 = (0.5, 1.0, 2.0, 4.0)
TABLE1_FREQUENCIES = (np.arange(50) + 0.5) / 500.0


def figure2(f: np.ndarray | None = None) -> tuple[np.ndarray, dict[float, np.ndarray]]:
    """MTF against f for several te/T, drift fixed (2 px blur), D = 1 px."""
    f = np.linspace(0.0, 0.5, 201) if f is None else np.asarray(f, float)
    curves = {}
    for ratio in RATIOS_FIG2:
        m = Motion(1.0, Linear(2.0), [Vibration(1.0, ratio)])
        curves[ratio] = m.mtf(f)
    return f, curves


def figure3(n: int = 41) -> tuple[np.ndarray, np.ndarray, dict[float, np.ndarray]]:
    """MTF at Nyquist over (drift blur L, amplitude D) grids for te/T in RATIOS_FIG3."""
    blur = np.linspace(0.0, 2.0, n)
    amp = np.linspace(0.0, 2.0, n)
    maps = {}
    for ratio in RATIOS_FIG3:
        out = np.empty((n, n))
        for i, a in enumerate(amp):
            for j, b in enumerate(blur):
                out[i, j] = Motion(1.0, Linear(b), [Vibration(a, ratio)]).mtf(0.5)[()]
        maps[ratio] = out
    return blur, amp, maps


def table1(samples_per_period: int | None = None) -> list[dict[str, float]]:
    """Average relative errors (eq. 27, %) against the simulation, and run times."""
    f = TABLE1_FREQUENCIES
    rows = []
    for te in EXPOSURES_TABLE1:
        m = Motion(te, Linear(12.0), [Vibration(8.0, 1.0)])
        n = None if samples_per_period is None else max(2, int(samples_per_period * te))
        sim = simulation.simulate_mtf(m, f, samples=n)
        t0 = time.perf_counter()
        exact = m.mtf(f)
        t_exact = time.perf_counter() - t0
        t0 = time.perf_counter()
        former = np.abs(baselines.former_method_otf(m, f))
        t_former = time.perf_counter() - t0
        rows.append(
            {
                "exposure_s": te,
                "exact_error_pct": simulation.average_relative_error(sim, exact),
                "former_error_pct": simulation.average_relative_error(sim, former),
                "product_error_pct": simulation.average_relative_error(
                    sim, np.abs(baselines.product_otf(m, f))
                ),
                "exact_time_s": t_exact,
                "former_time_s": t_former,
            }
        )
    return rows


def _write_csv(path: Path, header: list[str], rows) -> None:
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(header)
        w.writerows(rows)


def write_all(outdir: str | Path = "samples/paper") -> list[Path]:
    """Write the CSVs and PNGs; returns the paths written."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(outdir)
    out.mkdir(parents=True, exist_ok=True)
    written = []

    f, curves = figure2()
    p = out / "figure2.csv"
    _write_csv(
        p,
        ["f_cyc_px"] + [f"te_over_T_{r:g}" for r in curves],
        np.column_stack([f, *curves.values()]),
    )
    written.append(p)
    fig, ax = plt.subplots(figsize=(6, 4))
    for r, c in curves.items():
        ax.plot(f, c, label=f"te/T = {r:g}")
    ax.set(
        xlabel="spatial frequency (cycles/pixel)",
        ylabel="MTF",
        title="Figure 2: drift 2 px + D = 1 px",
    )
    ax.legend()
    ax.grid(alpha=0.3)
    p = out / "figure2.png"
    fig.savefig(p, dpi=120, bbox_inches="tight")
    plt.close(fig)
    written.append(p)

    blur, amp, maps = figure3()
    p = out / "figure3.csv"
    rows = [
        [r, b, a, maps[r][i, j]]
        for r in maps
        for i, a in enumerate(amp)
        for j, b in enumerate(blur)
    ]
    _write_csv(p, ["te_over_T", "drift_blur_px", "amplitude_px", "mtf_nyquist"], rows)
    written.append(p)
    fig, axes = plt.subplots(1, 4, figsize=(16, 4), sharey=True)
    for ax, (r, mp) in zip(axes, maps.items(), strict=True):
        cs = ax.contourf(blur, amp, mp, levels=np.linspace(0, 1, 21), cmap="viridis")
        ax.set(title=f"te/T = {r:g}", xlabel="drift blur v te (px)")
    axes[0].set_ylabel("vibration amplitude D (px)")
    fig.colorbar(cs, ax=axes, label="MTF at Nyquist")
    p = out / "figure3.png"
    fig.savefig(p, dpi=110, bbox_inches="tight")
    plt.close(fig)
    written.append(p)

    fine = table1()
    coarse = table1(samples_per_period=12)
    p = out / "table1.csv"
    header = ["exposure_s", "simulation", *[k for k in fine[0] if k != "exposure_s"]]
    rows = [[r["exposure_s"], "64/period", *[r[k] for k in header[2:]]] for r in fine]
    rows += [[r["exposure_s"], "12/period", *[r[k] for k in header[2:]]] for r in coarse]
    _write_csv(p, header, rows)
    written.append(p)
    fig, axes = plt.subplots(1, 4, figsize=(16, 3.6))
    ff = np.linspace(0.0, 0.1, 400)
    for ax, te in zip(axes, EXPOSURES_TABLE1, strict=True):
        m = Motion(te, Linear(12.0), [Vibration(8.0, 1.0)])
        ax.plot(ff, m.mtf(ff), label="exact")
        ax.plot(
            TABLE1_FREQUENCIES,
            simulation.simulate_mtf(m, TABLE1_FREQUENCIES),
            ".",
            label="simulation",
        )
        ax.plot(ff, np.abs(baselines.former_method_otf(m, ff)), "--", label="former method")
        ax.set(title=f"te = {te:g} s", xlabel="cycles/pixel")
    axes[0].set_ylabel("MTF")
    axes[0].legend()
    p = out / "table1.png"
    fig.savefig(p, dpi=110, bbox_inches="tight")
    plt.close(fig)
    written.append(p)
    return written


if __name__ == "__main__":  # pragma: no cover
    for path in write_all(sys.argv[1] if len(sys.argv) > 1 else "samples/paper"):
        print(path)
