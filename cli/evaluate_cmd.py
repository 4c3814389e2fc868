"""``dynmtf evaluate``: quality of restored frames, with or without a sharp reference."""

from __future__ import annotations

import csv
import io
import json
import math
import sys
from pathlib import Path

import click

from .options import EDGE_COLUMNS, gsd_options, scene_options

COLUMNS = (
    "file",
    "status",
    "psnr",
    "ssim",
    "isnr",
    "psnr_blurred",
    "noise_output",
    "noise_input",
    "noise_ratio",
    "overshoot",
    "mtf_nyquist_x_before",
    "mtf_nyquist_x_after",
    *EDGE_COLUMNS,
    "reference",
    "blurred",
    "error",
)


def _match(restored: Path, where: Path | None) -> Path | None:
    """``where`` itself (a file), or the file in folder ``where`` with the same stem
    (``<stem>_restored`` -> ``<stem>``, then ``<stem>_sharp``/``<stem>_reference``)."""
    if where is None:
        return None
    if where.is_file():
        return where
    stem = restored.stem.removesuffix("_restored")
    cands = [
        stem,
        stem.removesuffix("_blurred"),
        f"{stem}_sharp",
        f"{stem}_reference",
        f"{stem.removesuffix('_blurred')}_sharp",
    ]
    for c in cands:
        hits = sorted(q for q in where.glob(f"{c}.*") if q.is_file() and q != restored)
        if hits:
            return hits[0]
    return None


def _model_of(scene_source, prov: dict, path: Path):
    """The model of the scene given on the command line, else of the one the restoration
    recorded in the file's provenance (its ``scene_table``), else the default scene's.

    None when the recorded scene cannot be rebuilt (e.g. its trajectory file is gone): the
    model's figures are then left out rather than computed for another motion."""
    table = (prov.get("scene") or {}).get("scene_table")
    if scene_source.is_default and isinstance(table, dict):
        from ..mtf.scene import SceneError, scene_from_table

        try:
            return scene_from_table(table, source=f"{path} (provenance)").model
        except SceneError:
            return None
    return scene_source.for_frame(prov.get("input") or str(path)).model


@click.command()
@click.argument("restored", nargs=-1, required=True)
@scene_options
@click.option(
    "--reference",
    type=click.Path(exists=True, path_type=Path),
    help="Sharp reference: a file (one RESTORED) or a folder matched by name.",
)
@click.option(
    "--blurred",
    type=click.Path(exists=True, path_type=Path),
    help="The blurred inputs (file or folder); default: the input recorded in "
    "each restored file's provenance, if it exists.",
)
@click.option(
    "-o",
    "--output",
    type=click.Path(dir_okay=False, path_type=Path),
    help="Write the table as .json or .csv.",
)
@click.option(
    "--edges",
    "edges",
    is_flag=True,
    help="Also measure straight edges found in the blurred input, before and after: MTF "
    "at Nyquist, RER, overshoot, SNR and noise gain (slanted-edge method).",
)
@gsd_options
@click.option("--overwrite", is_flag=True, help="Replace an existing output.")
def evaluate(
    restored,
    scene_source,
    reference: Path | None,
    blurred: Path | None,
    output: Path | None,
    edges: bool,
    gsd: float | None,
    elevation: float | None,
    overwrite: bool,
) -> None:
    """Quality of restored frames: PSNR, SSIM, ISNR against references, or without one
    the noise estimate, edge overshoot and the MTF at Nyquist from the scene's model (the
    scene options, else the scene and prior recorded in each file's provenance). With
    --edges, the MTF at Nyquist, RER, overshoot and SNR measured on straight edges of
    the frame before and after (and the GIQE-5 NIIRS with --gsd).

    RESTORED may be files, folders and globs. ISNR needs the blurred input too.

    \b
    Examples:
      dynmtf evaluate dynmtf-out/moon_blurred_restored.tif
      dynmtf evaluate out/ --reference sharp/ --blurred frames/ -o quality.csv
      dynmtf evaluate r.tif --reference ref.tif --blurred b.tif -o q.json
      dynmtf evaluate out/ --blurred frames/ --edges --gsd 0.5 -o edges.csv

    Exit codes: 0 ok, 1 some files could not be evaluated, 2 usage error.
    """
    from ..io import FrameIOError, read_frame
    from ..restore.quality import no_reference, with_reference
    from . import batch

    if gsd is not None and not edges:
        raise click.UsageError("--gsd needs --edges (the NIIRS comes from edges' RER)")
    if elevation is not None and gsd is None:
        raise click.UsageError("--elevation needs --gsd")
    elevation = 90.0 if elevation is None else elevation
    if output is not None:
        if output.suffix.lower() not in (".json", ".csv"):
            raise click.BadParameter("use a .json or .csv file", param_hint="--output")
        if output.exists() and not overwrite:
            raise click.UsageError(f"{output} exists; pass --overwrite to replace it")
    files, errors = batch.expand_inputs(restored)
    files = [f for f in files if not f.name.endswith("_before_after.png")]
    if reference is not None and reference.is_file() and len(files) > 1:
        raise click.UsageError(
            "--reference is a single file but several RESTORED were given; pass a folder"
        )
    rows = [{"file": e["input"], "status": "failed", "error": e["error"]} for e in errors]
    for f in files:
        row: dict = {"file": str(f), "status": "ok", "error": ""}
        try:
            img = read_frame(f)
            prov = img.provenance or {}
            bpath = _match(f, blurred)
            if bpath is None and prov.get("input") and Path(prov["input"]).is_file():
                bpath = Path(prov["input"])
            rpath = _match(f, reference)
            blur = read_frame(bpath).pixels if bpath is not None else None
            if blur is not None and blur.shape != img.pixels.shape:
                raise ValueError(
                    f"blurred {bpath} has shape {blur.shape}, the restored frame {img.pixels.shape}"
                )
            row["blurred"] = str(bpath) if bpath else ""
            model = _model_of(scene_source, prov, f)
            info = None
            params = prov.get("parameters") or {}
            if isinstance(params, dict) and params.get("reg"):
                # the restoration's own prior and working grid (older reports: the defaults)
                info = {
                    "reg": params["reg"],
                    "beta": params.get("beta"),
                    "prior": params.get("prior", "spectrum"),
                }
                if params.get("work_shape"):
                    info["work_shape"] = tuple(params["work_shape"])
            method = prov.get("method", "wiener")
            ref_q = no_reference(
                blur if blur is not None else img.pixels, img.pixels, model, method, info
            )
            if blur is None:
                for k in ("noise_input", "noise_ratio", "overshoot"):
                    ref_q[k] = None
            row.update(ref_q)
            if edges:
                if blur is None:
                    raise ValueError("--edges needs the blurred input (--blurred)")
                from ..restore.quality import edge_quality

                row.update(
                    edge_quality(blur, img.pixels, gsd=gsd, elevation=math.radians(elevation))
                )
            if rpath is not None:
                ref = read_frame(rpath).pixels
                row["reference"] = str(rpath)
                row.update(with_reference(ref, img.pixels, blur))
            elif reference is not None:
                raise ValueError(f"no reference for {f.name} in {reference}")
        except (FrameIOError, ValueError, OSError) as exc:
            row.update(status="failed", error=str(exc))
        rows.append(row)

    def fmt(v):
        if v is None or v == "":
            return "-"
        if isinstance(v, float):
            return f"{v:.4g}"
        return str(v)

    from rich.console import Console
    from rich.table import Table

    shown = [
        c
        for c in COLUMNS
        if c not in ("error", "reference", "blurred")
        and any(r.get(c) not in (None, "") for r in rows)
    ]
    table = Table(*shown, title="dynmtf evaluate")
    for r in rows:
        table.add_row(*[fmt(r.get(c)) for c in shown])
    Console(file=sys.stdout, width=200).print(table)
    for r in rows:
        if r["status"] == "failed":
            click.echo(f"failed: {r['file']}: {r['error']}", err=True)
    if output is not None:
        from ._files import atomic_text

        if output.suffix.lower() == ".json":
            atomic_text(
                output,
                json.dumps({"tool": "dynmtf evaluate", "files": rows}, indent=1, default=str)
                + "\n",
            )
        else:
            buf = io.StringIO()
            w = csv.DictWriter(buf, fieldnames=COLUMNS, extrasaction="ignore")
            w.writeheader()
            for r in rows:
                w.writerow({k: ("" if r.get(k) is None else r.get(k, "")) for k in COLUMNS})
            atomic_text(output, buf.getvalue())
        click.echo(f"wrote {output}")
    if any(r["status"] == "failed" for r in rows):
        sys.exit(1)
