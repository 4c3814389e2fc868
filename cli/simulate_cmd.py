"""``dynmtf simulate``: blur a sharp image with a scene's motion and noise (round trips)."""

from __future__ import annotations

from pathlib import Path

import click
import numpy as np

from .options import scene_options


@click.command()
@click.argument("sharp", type=click.Path(dir_okay=False, path_type=Path))
@click.argument("output", type=click.Path(dir_okay=False, path_type=Path))
@scene_options
@click.option(
    "--oversample",
    type=click.IntRange(1, 16),
    default=2,
    show_default=True,
    help="The input is a fine canvas with N samples per output pixel and axis.",
)
@click.option(
    "--photons",
    type=float,
    default=2000.0,
    show_default=True,
    help="Photo-electrons at full scale (Poisson noise); 0: no shot noise.",
)
@click.option(
    "--read-noise",
    type=float,
    default=0.0,
    show_default=True,
    help="Gaussian read noise, electrons.",
)
@click.option("--seed", type=int, default=0, show_default=True, help="Noise seed.")
@click.option(
    "--reference",
    type=click.Path(dir_okay=False, path_type=Path),
    help="Also write the sharp reference binned to the output grid.",
)
@click.option(
    "--dtype",
    type=click.Choice(["uint8", "uint16", "float32"]),
    help="Output sample type (default: the input's).",
)
@click.option("--overwrite", is_flag=True, help="Replace existing outputs.")
def simulate(
    sharp: Path,
    output: Path,
    scene_source,
    oversample: int,
    photons: float,
    read_noise: float,
    seed: int,
    reference: Path | None,
    dtype: str | None,
    overwrite: bool,
) -> None:
    """Blur SHARP by a scene's motion, as a camera would, and write OUTPUT.

    The trajectory is integrated in time on the fine canvas (with the scene's
    jitter, optics and detector aperture), binned to pixels and cropped to the
    valid part (no wrap-around), then Poisson + read noise is added
    (restore.simulate): data that does not commit the inverse crime.
    Intensities are scaled so that the input's full scale (the integer type's
    maximum, or 1 for float files) receives PHOTONS electrons. The OUTPUT is
    smaller than SHARP/OVERSAMPLE by the blur's extent. Channels are blurred
    alike with seeds SEED, SEED+1, ...

    \b
    Examples:
      dynmtf simulate sharp.tif blurred.tif                 # paper's scene
      dynmtf simulate sharp.png blurred.tif --scene s.toml --reference ref.tif
      dynmtf simulate moon.tif b.tif --velocity 6 --photons 500 --seed 3
    """
    from .. import restore
    from ..io import FrameIOError, read_frame, write_frame

    for p in (output, reference):
        if p is not None and p.exists() and not overwrite:
            raise click.UsageError(f"{p} exists; pass --overwrite to replace it")
    if not (photons >= 0 and np.isfinite(photons)):
        raise click.BadParameter(f"must be >= 0, got {photons}", param_hint="--photons")
    if not (read_noise >= 0 and np.isfinite(read_noise)):
        raise click.BadParameter(f"must be >= 0, got {read_noise}", param_hint="--read-noise")
    try:
        frame = read_frame(sharp)
    except FrameIOError as exc:
        raise click.UsageError(str(exc)) from None
    scene = scene_source.for_frame(str(sharp))
    if scene.random_phase:
        raise click.UsageError(
            "a scene with random vibration phases describes many blurs: give the phases "
            "(phase_deg) to simulate one"
        )
    full = float(np.iinfo(frame.dtype).max) if np.issubdtype(frame.dtype, np.integer) else 1.0
    chans = (
        [frame.pixels]
        if frame.pixels.ndim == 2
        else [frame.pixels[..., c] for c in range(frame.pixels.shape[2])]
    )
    blurred, sharp_ref, sig = [], [], []
    try:
        for c, ch in enumerate(chans):
            sim = restore.simulate(
                ch / full,
                scene.model,  # the motion, and a System's optics and detector
                oversample=oversample,
                photons=photons if photons > 0 else None,
                read_noise=read_noise,
                seed=seed + c,
            )
            blurred.append(sim.blurred * full)
            sharp_ref.append(sim.sharp * full)
            sig.append(sim.noise_sigma * full)
    except ValueError as exc:
        raise click.UsageError(f"{sharp}: {exc}") from None

    def stack(xs):
        return xs[0] if len(xs) == 1 else np.stack(xs, axis=-1)

    prov = {
        "tool": "dynmtf simulate",
        "sharp": str(sharp),
        "scene": scene.provenance(),
        "oversample": oversample,
        "photons": photons,
        "read_noise": read_noise,
        "seed": seed,
        "noise_sigma": float(np.mean(sig)),
    }
    dt = dtype or frame.dtype
    try:
        rep = write_frame(
            output, stack(blurred), dtype=dt, provenance=prov, overwrite=overwrite, protect=[sharp]
        )
        if reference is not None:
            write_frame(
                reference,
                stack(sharp_ref),
                dtype=dt,
                provenance={**prov, "reference": True},
                overwrite=overwrite,
                protect=[sharp, output],
            )
    except FrameIOError as exc:
        raise click.UsageError(str(exc)) from None
    h, w = blurred[0].shape
    click.echo(
        f"wrote {output} ({h}x{w}, {rep.dtype}, noise sigma {np.mean(sig):.4g}, "
        f"{rep.clipped} samples clipped)"
    )
    if reference is not None:
        click.echo(f"wrote {reference}")
