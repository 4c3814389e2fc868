"""``dynmtf psf``: export the motion kernel (PSF) as TIFF (float32) or NPY."""

from __future__ import annotations

from pathlib import Path

import click
import numpy as np

from ._files import atomic_write
from .options import scene_options


def _shape(text: str | None) -> tuple[int, int] | None:
    if text is None:
        return None
    parts = text.lower().replace("x", ",").split(",")
    try:
        h, w = (int(p) for p in parts)
    except ValueError:
        raise click.BadParameter(
            f"expected HxW (e.g. 65x65), got {text!r}", param_hint="--shape"
        ) from None
    if h < 1 or w < 1 or h > 16384 or w > 16384:
        raise click.BadParameter(f"sizes must be in 1..16384, got {text!r}", param_hint="--shape")
    return h, w


@click.command()
@scene_options
@click.option(
    "-o",
    "--output",
    type=click.Path(dir_okay=False, path_type=Path),
    default=Path("psf.tif"),
    show_default=True,
    help="Output file: .tif/.tiff (float32 TIFF), .exr or .npy (float64).",
)
@click.option(
    "--shape",
    "shape_text",
    metavar="HxW",
    help="Kernel size (default: the smallest odd box that covers the path).",
)
@click.option("--overwrite", is_flag=True, help="Replace an existing output.")
def psf(scene_source, output: Path, shape_text: str | None, overwrite: bool) -> None:
    """Export the motion blur kernel of a scene for other tools.

    The kernel is normalised (sums to 1) and centred: element [H//2, W//2] is
    displacement 0; rows are y, columns x. It is the exact pixel-grid kernel
    whose DFT equals the model's OTF (mtf.Motion.psf), so it may have tiny
    negative lobes. TIFF/EXR store float32, NPY float64; the scene is recorded
    in the TIFF/EXR provenance.

    \b
    Examples:
      dynmtf psf                                   # the paper's scene -> psf.tif
      dynmtf psf --scene scene.toml -o kernel.npy
      dynmtf psf --velocity 12 --vibration 8,1 --shape 65x65 -o k.tif
    """
    shape = _shape(shape_text)
    ext = output.suffix.lower()
    if ext not in (".tif", ".tiff", ".npy", ".exr"):
        raise click.BadParameter(
            f"use a .tif, .exr or .npy file, got {output.name!r}", param_hint="--output"
        )
    if output.exists() and not overwrite:
        raise click.UsageError(f"{output} exists; pass --overwrite to replace it")
    if not output.parent.is_dir():
        raise click.UsageError(f"output folder {output.parent} does not exist")
    scene = scene_source.for_frame(None)
    model = scene.model
    try:
        kernel = np.asarray(model.psf(shape), dtype=np.float64)
    except (AttributeError, TypeError):
        from mtf.grid import psf as grid_psf

        kernel = grid_psf(model, shape)
    if ext == ".npy":

        def write(tmp: Path) -> None:
            with tmp.open("wb") as fh:
                np.save(fh, kernel)

        atomic_write(output, write)
    else:
        from restore.io import write_frame

        write_frame(
            output,
            kernel.astype(np.float32),
            dtype=np.float32,
            provenance={
                "tool": "dynmtf psf",
                "scene": scene.provenance(),
                "centre_row_col": [kernel.shape[0] // 2, kernel.shape[1] // 2],
            },
            overwrite=overwrite,
        )
    h, w = kernel.shape
    click.echo(
        f"kernel {h}x{w}, centre (row {h // 2}, col {w // 2}), sum {kernel.sum():.6f}, "
        f"min {kernel.min():.3g}"
    )
    click.echo(f"wrote {output}")
