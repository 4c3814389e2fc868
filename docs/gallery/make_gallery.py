"""Write the gallery (``docs/gallery/``): four scenes, each with its motion, its MTF, the
blurred and restored frames and their figures.

    python docs/gallery/make_gallery.py              # the committed gallery (~1 min)
    python docs/gallery/make_gallery.py --quick --out /tmp/g   # small frames (CI)

Each case is blurred independently of the OTF model (:func:`dynmtf.restore.simulate`:
the path integrated on an oversampled canvas; the Landsat case is the bundled demo, made
by shift and add), restored by the automatic Wiener filter
(:func:`dynmtf.restore.deconvolve`, the model simplified to what the frame can see), and
drawn as one PNG: the path, the MTF cut along the drift and each vibration with the
restoration's effective transfer, and the blurred and restored frames with their PSNR
against the sharp one. ``index.md`` lists them. ``tests/test_gallery.py`` runs the quick
mode and checks that the committed index names the same cases and figures.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]


def cases():
    """``{slug: (title, model or None, scene name or None)}``; None: the Landsat demo."""
    from dynmtf import mtf

    return {
        "paper": (
            "The paper's scene: drift 12 px/s and a vibration of 8 px at 1 Hz along it",
            mtf.Motion(1.0, mtf.Linear(12.0), [mtf.Vibration(8.0, 1.0)]),
            "moon",
        ),
        "oblique-drift": (
            "A long oblique drift: 20 px at 30 degrees, and a 3 px vibration at 37 Hz across it",
            mtf.Motion(
                1.0,
                mtf.Linear(20.0, math.radians(30)),
                [mtf.Vibration(3.0, 37.0, 0.4, math.radians(120))],
            ),
            "mosaic",
        ),
        "two-vibrations": (
            "Two vibrations, no drift: 6 px at 0.3 Hz and 2 px at 23 Hz, crossed",
            mtf.Motion(
                1.0, None, [mtf.Vibration(6.0, 0.3, 1.0, 0.5), mtf.Vibration(2.0, 23.0, 0.2, 2.0)]
            ),
            "camera",
        ),
        "landsat": (
            "A Landsat band (the bundled demo): drift 8 px at 30 degrees, 2 px at 5 Hz across",
            None,
            None,
        ),
    }


def _frames(slug, model, scene, quick):
    """``(model, blurred, sharp)`` of one case."""
    from dynmtf import restore
    from dynmtf.io import read_frame
    from dynmtf.mtf.scene import load_scene

    if model is None:
        data = ROOT / "cli/data"
        model = load_scene(data / "landsat.toml").for_frame().model
        g = read_frame(data / "landsat_red_blurred.tif").pixels
        s = read_frame(data / "landsat_red_sharp.tif").pixels
        if quick:
            g, s = g[:160, :200], s[:160, :200]
        return model, g.astype(np.float64), s.astype(np.float64)
    canvas = restore.images.get(scene)
    if quick:
        canvas = canvas[:256, :256]
    sim = restore.simulate(canvas, model, oversample=2, photons=2000.0, read_noise=2.0, seed=3)
    return model, sim.blurred, sim.sharp


def draw(path: Path, title: str, model, blurred, restored, sharp, info, report) -> list[str]:
    """One case's figure; returns its texts (for the tests)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from dynmtf.cli.preview import cut_directions
    from dynmtf.restore import quality
    from dynmtf.restore.prior import prior_values

    fig = plt.figure(figsize=(12, 7.5), dpi=90)
    grid = fig.add_gridspec(2, 3)
    ax = fig.add_subplot(grid[0, 0])
    t = np.linspace(0.0, model.exposure, 2000)
    x, y = (np.asarray(v) for v in model.position(t))
    ax.plot(x, y, "k", lw=1)
    ax.plot(x[0], y[0], "go", label="start")
    ax.plot(x[-1], y[-1], "rs", label="end")
    ax.set(xlabel="x (px)", ylabel="y (px, down)", title="the path in the exposure")
    ax.invert_yaxis()
    ax.set_aspect("equal", adjustable="datalim")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    ax = fig.add_subplot(grid[0, 1])
    f = np.linspace(0.0, 0.5, 256)
    reg, beta = float(info["reg"][0]), float(info["beta"][0])
    for k, (ang, name) in enumerate(cut_directions(model)):
        fx, fy = f * math.cos(ang), f * math.sin(ang)
        h = np.abs(np.asarray(model.otf(fx, fy)))
        q = prior_values(fx, fy, tuple(info["work_shape"]), "spectrum", beta)
        ax.plot(f, h, color=f"C{k}", label=f"|H|, {name} ({math.degrees(ang):.0f}°)")
        ax.plot(f, h**2 / (h**2 + reg * q), color=f"C{k}", ls="--", label=f"|H W|, {name}")
    ax.set(xlabel="cycles/pixel", ylabel="MTF", ylim=(0, 1.05), xlim=(0, 0.5))
    ax.set_title("MTF (solid), restored transfer (dashed)")
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    ax = fig.add_subplot(grid[0, 2])
    ax.set_axis_off()
    pb, pa = quality.psnr(sharp, blurred), quality.psnr(sharp, restored)
    lines = [
        f"frame {blurred.shape[1]} x {blurred.shape[0]} px",
        f"PSNR blurred  {pb:6.2f} dB",
        f"PSNR restored {pa:6.2f} dB  (+{pa - pb:.2f})",
        f"Wiener: reg {reg:.3g}, beta {beta:.2f}, CG iterations {info['iterations'][0]}",
        "model restored with:",
        *[f"  {m}" for m in report["kept"]],
    ]
    if report["dropped"]:
        lines += ["dropped (the noise cannot resolve it):", *[f"  {d}" for d in report["dropped"]]]
    ax.text(0, 1, "\n".join(lines), va="top", family="monospace", fontsize=9)
    lo, hi = np.percentile(sharp, [0.5, 99.5])
    panels = ((blurred, "blurred"), (restored, "restored"), (sharp, "sharp"))
    for col, (img, name) in enumerate(panels):
        ax = fig.add_subplot(grid[1, col])
        ax.imshow(np.clip((img - lo) / (hi - lo), 0, 1), cmap="gray", vmin=0, vmax=1)
        ax.set_title(name)
        ax.set_axis_off()
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path)
    texts = [t.get_text() for t in fig.findobj(matplotlib.text.Text) if t.get_text()]
    plt.close(fig)
    return texts


def main(argv=None) -> dict[str, list[str]]:
    from dynmtf import restore

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="small frames, for CI")
    ap.add_argument("--out", type=Path, default=HERE, help="where to write (default: here)")
    args = ap.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    index = ["# Gallery", "", "Written by `python docs/gallery/make_gallery.py`.", ""]
    texts = {}
    for slug, (title, model, scene) in cases().items():
        model, g, s = _frames(slug, model, scene, args.quick)
        r = restore.deconvolve(g, model, simplify=True, return_info=True)
        png = args.out / f"{slug}.png"
        texts[slug] = draw(png, title, model, g, r.image, s, r.info, r.model)
        index += [f"## {title}", "", f"![{slug}]({png.name})", ""]
        print(f"wrote {png}")
    (args.out / "index.md").write_text("\n".join(index))
    return texts


if __name__ == "__main__":
    main()
