"""``dynmtf evaluate``: quality of restored frames, with or without a sharp reference."""

from __future__ import annotations

import csv
import glob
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
    "note",
)

#: The smallest frame evaluated, rows and columns: one 2 x 2 block of the noise estimate
#: (:func:`dynmtf.restore.estimate_noise`).
MIN_SIDE = 2


def _check_frame(pixels, name: str) -> None:
    """A ``ValueError`` naming ``name`` when the frame is too small to evaluate or has no
    finite pixel (no figure could be computed from it)."""
    import numpy as np

    h, w = (*pixels.shape, 1, 1)[:2]
    if min(h, w) < MIN_SIDE:
        raise ValueError(
            f"{name} is {h} x {w} pixels, too small to evaluate (at least {MIN_SIDE} x {MIN_SIDE})"
        )
    if not np.isfinite(pixels).any():
        raise ValueError(f"{name} has no finite pixels")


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
        pattern = f"{glob.escape(c)}.*"  # frame[1].tif: a name, not a character class
        hits = sorted(q for q in where.glob(pattern) if q.is_file() and q != restored)
        if hits:
            return hits[0]
    return None


def _model_of(scene_source, prov: dict, path: Path):
    """``(model, note)``: the model of the scene given on the command line, else of the
    one the restoration recorded in the file's provenance (its ``scene_table``); note "".

    ``(None, why)`` when neither gives one (no scene option, no recorded scene) or the
    recorded scene cannot be rebuilt (e.g. its trajectory file is gone): the model's
    figures are then left out rather than computed for another motion (the default
    scene's)."""
    if not scene_source.is_default:
        return scene_source.for_frame(prov.get("input") or str(path)).model, ""
    scene = prov.get("scene")
    table = scene.get("scene_table") if isinstance(scene, dict) else None
    if not isinstance(table, dict):
        return None, (
            "MTF at Nyquist left out: no scene option was given and the file's provenance "
            "records no scene"
        )
    from ..mtf.scene import SceneError, scene_from_table

    try:
        return scene_from_table(table, source=f"{path} (provenance)").model, ""
    except SceneError as exc:
        return None, f"MTF at Nyquist left out: the recorded scene cannot be rebuilt: {exc}"


def _finite_or_none(row: dict) -> dict:
    """``row`` with any NaN or infinite float figure as None (JSON has neither; the
    figures' own functions give +-1e300 for an infinite PSNR and None where undefined, so
    this only guards what they do not)."""
    return {k: None if isinstance(v, float) and not math.isfinite(v) else v for k, v in row.items()}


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
    scene options, else the scene and prior recorded in each file's provenance; with
    neither, the MTF is left out and the row's note says so). With --edges, the MTF at
    Nyquist, RER, overshoot and SNR measured on straight edges of the frame before and
    after (and the GIQE-5 NIIRS with --gsd).

    RESTORED may be files, folders and globs, of at least 2 x 2 pixels. ISNR needs the
    blurred input too (none when it equals the reference: the row's note says so). A file
    that fails (its reference included) keeps no figures in the table or the output.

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
        from ._files import check_out_dir

        check_out_dir(output.parent)  # exit 2 now, not a traceback after all the work
    files, errors = batch.expand_inputs(restored)
    files = [f for f in files if not f.name.endswith("_before_after.png")]
    if reference is not None and reference.is_file() and len(files) > 1:
        raise click.UsageError(
            "--reference is a single file but several RESTORED were given; pass a folder"
        )
    rows = [{"file": e["input"], "status": "failed", "error": e["error"]} for e in errors]
    for f in files:
        row: dict = {"file": str(f), "status": "ok", "error": ""}
        notes: list[str] = []
        try:
            img = read_frame(f)
            _check_frame(img.pixels, str(f))
            prov = img.provenance or {}
            bpath = _match(f, blurred)
            if bpath is None and prov.get("input") and Path(prov["input"]).is_file():
                bpath = Path(prov["input"])
            rpath = _match(f, reference)
            row["blurred"] = str(bpath) if bpath else ""
            blur = read_frame(bpath).pixels if bpath is not None else None
            if blur is not None and blur.shape != img.pixels.shape:
                raise ValueError(
                    f"blurred {bpath} has shape {blur.shape}, the restored frame {img.pixels.shape}"
                )
            if blur is not None:
                _check_frame(blur, f"blurred {bpath}")
            model, why = _model_of(scene_source, prov, f)
            if why:
                notes.append(why)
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
                row["reference"] = str(rpath)
                ref = read_frame(rpath).pixels
                names = (f"reference {rpath}", f"restored frame {f}", f"blurred {bpath}")
                row.update(with_reference(ref, img.pixels, blur, names=names))
                if blur is not None and row["isnr"] is None:
                    notes.append(
                        f"ISNR undefined: the blurred input {bpath} equals the reference "
                        f"{rpath} (no error to improve on)"
                    )
            elif reference is not None:
                raise ValueError(f"no reference for {f.name} in {reference}")
        except (FrameIOError, ValueError, OSError) as exc:
            # a failed file keeps no figures: none of them stands for the file
            row = {
                "file": str(f),
                "status": "failed",
                "error": str(exc),
                **{k: row[k] for k in ("blurred", "reference") if k in row},
            }
        else:
            row["note"] = "; ".join(notes)
        rows.append(_finite_or_none(row))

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
        if c not in ("error", "reference", "blurred", "note")
        and any(r.get(c) not in (None, "") for r in rows)
    ]
    table = Table(*shown, title="dynmtf evaluate")
    for r in rows:
        table.add_row(*[fmt(r.get(c)) for c in shown])
    Console(file=sys.stdout, width=200).print(table)
    for r in rows:
        if r["status"] == "failed":
            click.echo(f"failed: {r['file']}: {r['error']}", err=True)
        elif r.get("note"):
            click.echo(f"note: {r['file']}: {r['note']}", err=True)
    if output is not None:
        from ._files import atomic_text

        if output.suffix.lower() == ".json":
            atomic_text(
                output,
                json.dumps(
                    {"tool": "dynmtf evaluate", "files": rows},
                    indent=1,
                    default=str,
                    allow_nan=False,
                )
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
