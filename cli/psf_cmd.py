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
@click.option(
    "--kind",
    type=click.Choice(["pixel", "band-limited"]),
    default="pixel",
    show_default=True,
    help="pixel: the path integrated over the pixel (non-negative, compact); "
    "band-limited: the periodic kernel of an FFT grid of --shape.",
)
@click.option("--overwrite", is_flag=True, help="Replace an existing output.")
def psf(scene_source, output: Path, shape_text: str | None, kind: str, overwrite: bool) -> None:
    """Export the motion blur kernel of a scene for other tools.

    The kernel is normalised (sums to 1) and centred: element [H//2, W//2] is
    displacement 0; rows are y, columns x. By default (--kind pixel) it is the
    path integrated over the pixel footprint (shift-and-add with bilinear
    interpolation): non-negative, compact, its centroid the mean displacement,
    what deconvolution tools such as scikit-image's expect. --kind band-limited
    gives the kernel whose DFT on a --shape grid is the model's OTF (what an
    FFT filter applies; it has negative lobes and long tails). TIFF/EXR store
    float32, NPY float64; the scene is recorded in the TIFF/EXR provenance.

    \b
    Examples:
      dynmtf psf                                   # the paper's scene -> psf.tif
      dynmtf psf --scene scene.toml -o kernel.npy
      dynmtf psf --velocity 12 --vibration 8,1 --shape 65x65 -o k.tif
      dynmtf psf --velocity 12 --kind band-limited --shape 256x256 -o bl.npy
    """
    shape = _shape(shape_text)
    if kind == "band-limited" and shape is None:
        raise click.UsageError("--kind band-limited needs --shape (the FFT grid of the kernel)")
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
        kernel = np.asarray(model.psf(shape, kind=kind), dtype=np.float64)
    except ValueError as exc:
        raise click.UsageError(str(exc)) from None
    if ext == ".npy":

        def write(tmp: Path) -> None:
            with tmp.open("wb") as fh:
                np.save(fh, kernel)

        atomic_write(output, write)
    else:
        from ..io import write_frame

        write_frame(
            output,
            kernel.astype(np.float32),
            dtype=np.float32,
            provenance={
                "tool": "dynmtf psf",
                "kind": kind,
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
