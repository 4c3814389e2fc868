"""``dynmtf mtf``: MTF/PTF curves of a scene, with the paper's baselines, as CSV/JSON + PNG."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import click
import numpy as np

from ._files import atomic_write, save_figure
from .options import scene_options


def _curves(model, f: np.ndarray, direction: float, random_phase: bool) -> dict[str, np.ndarray]:
    from ..mtf import Motion
    from ..mtf import baselines as bl

    fx, fy = f * math.cos(direction), f * math.sin(direction)
    out: dict[str, np.ndarray] = {}
    if random_phase and isinstance(model, Motion):
        h = model.expected_otf(fx, fy)
        out["mtf"] = np.abs(h)
        out["ptf_rad"] = np.angle(h)
        out["rms_mtf_random_phase"] = np.sqrt(model.otf_second_moment(fx, fy))
    else:
        h = model.otf(fx, fy)
        out["mtf"] = np.abs(h)
        out["ptf_rad"] = np.angle(h)
    motion = model.motion
    if isinstance(motion, Motion) and not random_phase:
        out["former_method"] = np.abs(bl.former_method_otf(motion, fx, fy))
        if motion.vibrations and motion.linear is not None:
            out["product_of_separate"] = np.abs(bl.product_otf(motion, fx, fy))
        one_axis = (
            len(motion.vibrations) == 1
            and motion.linear is not None
            and motion.vibrations[0].angle == motion.linear.angle == direction
            and motion.vibrations[0].phase == 0.0
        )
        if one_axis:
            v = motion.vibrations[0]
            out["paper_eq14_N20"] = bl.paper_eq14(
                f, motion.linear.velocity, v.amplitude, v.frequency, motion.exposure
            )
            out["j0_eq28"] = bl.j0_mtf(f, v.amplitude)
    return out


def _centroid_along(model, direction: float) -> float:
    """The PSF's centroid along ``direction``, pixels: ``H(f u) ~ exp(-2 pi i f c)`` at
    small ``f`` (the linear part of the PTF, a shift rather than a blur)."""
    eps = 1e-4
    h = complex(np.asarray(model.otf(eps * math.cos(direction), eps * math.sin(direction))))
    return -math.atan2(h.imag, h.real) / (2.0 * math.pi * eps)


def _cut(model, f: np.ndarray, direction: float, random_phase: bool):
    """``(mtf, ptf without its linear part)`` along one direction: the phase in (-pi, pi],
    so a symmetric blur's contrast reversals read as steps between 0 and pi."""
    from ..mtf import Motion

    fx, fy = f * math.cos(direction), f * math.sin(direction)
    motion = getattr(model, "motion", model)
    h = (
        model.expected_otf(fx, fy)
        if random_phase and isinstance(model, Motion) and isinstance(motion, Motion)
        else model.otf(fx, fy)
    )
    h = np.asarray(h) * np.exp(2j * math.pi * f * _centroid_along(model, direction))
    ptf = np.angle(h)
    ptf[ptf <= -math.pi + 1e-6] = math.pi  # -pi and pi are one reversal: draw it at pi
    return np.abs(h), ptf


def _plot(
    path: Path,
    f: np.ndarray,
    curves: dict[str, np.ndarray],
    title: str,
    cuts: list[tuple[str, np.ndarray, np.ndarray]],
) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax, axp) = plt.subplots(1, 2, figsize=(12, 4.6))
    first = cuts[0][0]
    ax.plot(f, curves["mtf"], "k", lw=2, label=f"exact (dynmtf), {first}")
    for k, (name, m, _) in enumerate(cuts[1:]):
        ax.plot(f, m, color=f"C{k + 5}", lw=2, label=f"exact, {name}")
    styles = {
        "former_method": "--",
        "product_of_separate": ":",
        "paper_eq14_N20": "-.",
        "j0_eq28": (0, (1, 3)),
        "rms_mtf_random_phase": "--",
    }
    for name, style in styles.items():
        if name in curves:
            ax.plot(f, curves[name], linestyle=style, label=f"{name.replace('_', ' ')}, {first}")
    ax.set(xlabel="spatial frequency (cycles/pixel)", ylabel="MTF", ylim=(0, 1.05), title=title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    for k, (name, _, ptf) in enumerate(cuts):
        axp.plot(f, ptf, color="k" if k == 0 else f"C{k + 4}", label=name)
    axp.set(
        xlabel="spatial frequency (cycles/pixel)",
        ylabel="PTF (rad)",
        title="phase without its linear part (the centroid's shift)",
    )
    axp.grid(alpha=0.3)
    axp.legend(fontsize=8)

    save_figure(fig, path)


@click.command()
@scene_options
@click.option(
    "-o",
    "--out-dir",
    type=click.Path(file_okay=False, path_type=Path),
    default=Path("dynmtf-mtf"),
    show_default=True,
    help="Output folder.",
)
@click.option(
    "--format",
    "fmt",
    type=click.Choice(["csv", "json"]),
    default="csv",
    show_default=True,
    help="Table format.",
)
@click.option(
    "--fmax", type=float, default=0.5, show_default=True, help="Highest frequency, cycles/pixel."
)
@click.option("--points", type=click.IntRange(2, 1_000_000), default=256, show_default=True)
@click.option(
    "--direction",
    type=float,
    default=None,
    help="Direction of the frequency cut, degrees (default: the drift's, then each vibration's).",
)
@click.option("--overwrite", is_flag=True, help="Replace existing outputs.")
def mtf(
    scene_source,
    out_dir: Path,
    fmt: str,
    fmax: float,
    points: int,
    direction: float | None,
    overwrite: bool,
) -> None:
    """MTF and PTF curves of a scene, with the paper's baselines, and a PNG plot.

    Without a scene the paper's scene is used (drift 12 px/s + vibration 8 px at
    1 Hz, te = 1 s). Writes OUT_DIR/mtf.csv (or .json) and OUT_DIR/mtf.png.

    \b
    Examples:
      dynmtf mtf
      dynmtf mtf --scene samples/scenes/paper.toml -o out/
      dynmtf mtf --exposure 2 --velocity 12 --vibration 8,1 --format json
      dynmtf mtf --trajectory path.csv --fmax 0.25
    """
    if not (math.isfinite(fmax) and fmax > 0):
        raise click.BadParameter(f"must be a positive number, got {fmax!r}", param_hint="--fmax")
    scene = scene_source.for_frame(None)
    model = scene.model
    from .preview import cut_directions

    if direction is None:  # the drift's direction first, then each vibration's
        dirs = cut_directions(model)
    else:
        dirs = [(math.radians(direction), "the cut")]
    theta = dirs[0][0]
    f = np.linspace(0.0, fmax, points)
    curves = _curves(model, f, theta, scene.random_phase)
    cuts = []
    for ang, name in dirs:
        m, ptf = _cut(model, f, ang, scene.random_phase)
        label = f"{name} ({math.degrees(ang):.0f}°)"
        cuts.append((label, m, ptf))
        deg = f"{math.degrees(ang):.0f}deg"
        if ang == theta:
            curves["ptf_detrended_rad"] = ptf
        else:
            curves[f"mtf_{deg}"] = m
            curves[f"ptf_detrended_rad_{deg}"] = ptf

    out_dir.mkdir(parents=True, exist_ok=True)
    table = out_dir / f"mtf.{fmt}"
    png = out_dir / "mtf.png"
    for p in (table, png):
        if p.exists() and not overwrite:
            raise click.UsageError(f"{p} exists; pass --overwrite to replace it")

    columns = {"f_cyc_px": f, **curves}
    if fmt == "csv":

        def write(tmp: Path) -> None:
            with tmp.open("w", newline="") as fh:
                w = csv.writer(fh)
                w.writerow(columns)
                for row in zip(*columns.values(), strict=True):
                    w.writerow([f"{x:.15g}" for x in row])
    else:

        def write(tmp: Path) -> None:
            doc = {
                "scene": scene.provenance(),
                "direction_rad": theta,
                "columns": {k: v.tolist() for k, v in columns.items()},
            }
            tmp.write_text(json.dumps(doc, indent=1, default=str))

    atomic_write(table, write)
    _plot(png, f, curves, title=f"MTF, te = {model.exposure:g} s", cuts=cuts)

    nyq = float(np.interp(0.5, f, curves["mtf"])) if fmax >= 0.5 else float("nan")
    below = np.nonzero(curves["mtf"] < 0.5)[0]
    mtf50 = f"{f[below[0]]:.4f}" if below.size else f"> {fmax:g}"
    click.echo(f"scene: {'paper (default)' if scene_source.is_default else scene.source}")
    click.echo(f"MTF at Nyquist: {nyq:.4f}   MTF50: {mtf50} cycles/px")
    for label, m, _ in cuts[1:]:
        click.echo(f"  along {label}: MTF at Nyquist {float(np.interp(0.5, f, m)):.4f}")
    for name in curves:
        if name not in ("mtf", "ptf_rad", "ptf_detrended_rad") and not name.startswith(
            ("mtf_", "ptf_detrended")
        ):
            err = float(np.max(np.abs(curves[name] - curves["mtf"])))
            click.echo(f"  {name:<24} max |difference| from exact: {err:.3g}")
    click.echo(f"wrote {table}")
    click.echo(f"wrote {png}")
