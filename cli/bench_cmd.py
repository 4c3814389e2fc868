"""``dynmtf bench``: speed against error of the OTF and restoration methods, with their peers."""

from __future__ import annotations

import contextlib
import io
import json
import math
import time
from pathlib import Path

import click

from ._files import atomic_write, save_figure

SUITES = ("otf", "restore", "boundary")


def load_suite(name: str):
    """The packaged suite :mod:`dynmtf.bench.<name>` (shipped in the wheel)."""
    import importlib

    return importlib.import_module(f"dynmtf.bench.{name}")


def run_suite(mod, quick: bool) -> tuple[list[dict], str]:
    """Rows from ``mod.run(quick)``; a module with only ``main(argv)`` is run for its text."""
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        if hasattr(mod, "run"):
            rows = list(mod.run(quick=quick))
        else:
            mod.main(["--quick"] if quick else [])
            rows = []
    return rows, buf.getvalue()


def _panels(results: dict[str, list[dict]]) -> list[tuple[str, list[dict]]]:
    """One panel per suite, or per ``row["panel"]`` within a suite that names panels."""
    out: list[tuple[str, list[dict]]] = []
    for suite, rows in results.items():
        groups: dict[str, list[dict]] = {}
        for r in rows:
            groups.setdefault(str(r.get("panel", "")), []).append(r)
        out += [(f"{suite}: {p}" if p else suite, g) for p, g in groups.items() if g]
    return out


def _plot(path: Path, results: dict[str, list[dict]]) -> None:
    """Speed against error: rows with a ``series`` are drawn as lines (one per series, in row
    order), the others as points; each named in the legend."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    panels = _panels(results)
    ncol = min(3, max(1, len(panels)))
    nrow = max(1, math.ceil(len(panels) / ncol))
    fig, axes = plt.subplots(nrow, ncol, figsize=(6 * ncol, 4.5 * nrow), squeeze=False)
    for ax in axes.flat[len(panels) :]:
        ax.set_visible(False)
    for ax, (name, rows) in zip(axes.flat, panels, strict=False):
        ykey = "max_error" if any("max_error" in r for r in rows) else "psnr"

        def ok(r, ykey=ykey):
            x, y = r.get("seconds"), r.get(ykey)
            return x is not None and y is not None and x > 0 and math.isfinite(float(y))

        def yval(r, ykey=ykey):
            return max(float(r[ykey]), 1e-17) if ykey == "max_error" else float(r[ykey])

        series: dict[str, list[dict]] = {}
        for r in rows:
            if ok(r) and r.get("series"):
                series.setdefault(str(r["series"]), []).append(r)
        for label, pts in series.items():  # in the suite's order (e.g. by iteration count)
            ax.plot([r["seconds"] for r in pts], [yval(r) for r in pts], "o-", ms=3, label=label)
        points = [r for r in rows if ok(r) and not r.get("series")]
        for r in points:  # in the legend, not beside the point: near points' labels collide
            ax.scatter([r["seconds"]], [yval(r)], s=30, label=str(r.get("method", "?")))
        if series or points:
            ax.legend(fontsize=7)
        ax.set_xscale("log")
        if ykey == "max_error":
            ax.set_yscale("log")
        ax.set(xlabel="seconds (this machine)", ylabel=ykey, title=f"{name}: speed vs error")
        ax.grid(alpha=0.3)
    if not panels:
        axes[0][0].text(0.5, 0.5, "no rows", ha="center")

    save_figure(fig, path)


@click.command()
@click.option("--quick", is_flag=True, help="Small sizes, few repeats (about 2.5 minutes here).")
@click.option(
    "--suite",
    "suites",
    multiple=True,
    type=click.Choice(SUITES),
    help="Which benchmarks (repeatable; default all present).",
)
@click.option(
    "-o",
    "--out-dir",
    type=click.Path(file_okay=False, path_type=Path),
    default=Path("dynmtf-bench"),
    show_default=True,
)
@click.option("--overwrite", is_flag=True, help="Replace existing outputs.")
def bench(quick: bool, suites, out_dir: Path, overwrite: bool) -> None:
    """Speed against error of the exact OTF and of the restorations, next to their peers.

    Runs the suites of dynmtf.bench: otf (dynmtf series vs Gauss-Legendre vs the
    scipy.special.jv series, against an mpmath reference: needs mpmath, the
    'bench' extra), restore (Wiener and accelerated RL vs scikit-image) and
    boundary (Wiener's boundary treatments in FFT pairs against their PSNR loss), and
    writes OUT_DIR/bench.json,
    OUT_DIR/bench.png and the benchmarks' own text in OUT_DIR/bench.txt.

    \b
    Examples:
      dynmtf bench --quick
      dynmtf bench --suite otf -o results/
      dynmtf bench --suite boundary --quick
    """
    names = suites or SUITES
    out_dir.mkdir(parents=True, exist_ok=True)
    outs = [out_dir / n for n in ("bench.json", "bench.png", "bench.txt")]
    for p in outs:
        if p.exists() and not overwrite:
            raise click.UsageError(f"{p} exists; pass --overwrite to replace it")
    results: dict[str, list[dict]] = {}
    texts: dict[str, str] = {}
    t0 = time.perf_counter()
    for name in names:
        mod = load_suite(name)
        click.echo(f"running {name} ({'quick' if quick else 'full'}) ...", err=True)
        rows, text = run_suite(mod, quick)
        results[name], texts[name] = rows, text
    for name, rows in results.items():
        click.echo(f"\n{name}:")
        if rows:
            keys = [
                k
                for k in ("method", "n", "seconds", "max_error", "psnr")
                if any(k in r for r in rows)
            ]
            click.echo("  ".join(f"{k:>36}" if k == "method" else f"{k:>12}" for k in keys))
            for r in rows:
                cells = []
                for k in keys:
                    v = r.get(k, "")
                    cells.append(
                        f"{v!s:>36}"
                        if k == "method"
                        else (f"{v:>12.4g}" if isinstance(v, float) else f"{v!s:>12}")
                    )
                click.echo("  ".join(cells))
        else:
            click.echo(texts[name].rstrip())
    doc = {
        "tool": "dynmtf bench",
        "quick": quick,
        "seconds": time.perf_counter() - t0,
        "results": results,
    }
    atomic_write(outs[0], lambda t: t.write_text(json.dumps(doc, indent=1, default=str)))
    _plot(outs[1], results)
    atomic_write(
        outs[2], lambda t: t.write_text("\n".join(f"== {k} ==\n{v}" for k, v in texts.items()))
    )
    for p in outs:
        click.echo(f"wrote {p}")
