"""``dynmtf estimate``: the motion estimated blind from each frame, written as scene files."""

from __future__ import annotations

import csv
import json
import math
import sys
from pathlib import Path

import click

from ._files import atomic_write, check_out_dir, unique_stem
from .options import finite_number

COLUMNS = (
    "file",
    "status",
    "kind",
    "drift_px",
    "drift_sigma_px",
    "drift_deg",
    "drift_sigma_deg",
    "vibration_px",
    "vibration_hz",
    "vibration_phase_deg",
    "vibration_deg",
    "noise",
    "support_drift",
    "support_vibration",
    "scene_file",
    "seconds",
    "error",
)


def _finite(figures: dict) -> dict:
    """``figures`` with a value that is not finite as None (JSON has no NaN or infinity:
    a standard error is infinite where the fit's information is singular)."""
    return {k: v if v is None or math.isfinite(v) else None for k, v in figures.items()}


def estimate_record(path: Path, est, exposure: float, scene_file: Path | None) -> dict:
    """One frame's estimate as a JSON-ready record (also for ``restore --estimate``)."""
    return {
        "file": str(path),
        "exposure_s": exposure,
        "kind": est.kind,
        "parameters": _finite(est.parameters),
        "sigma": _finite(est.sigma),
        "support": _finite(est.support),
        "dispersion": est.dispersion if math.isfinite(est.dispersion) else None,
        "notes": list(est.notes),
        "scene_file": None if scene_file is None else str(scene_file),
    }


def frame_for_estimate(path: Path):
    """The frame's pixels, a GeoTIFF's nodata value and an integer file's saturated ones
    (its type's maximum) as NaN: both missing to the estimate, as to restore (the file's
    pixels are floats, so the estimate cannot tell the saturated ones itself)."""
    from ..io import read_frame

    return read_frame(path).masked()


@click.command()
@click.argument("frames", nargs=-1, required=True)
@click.option(
    "--exposure",
    type=click.FloatRange(min=0, min_open=True),
    callback=finite_number,
    default=1.0,
    show_default=True,
    help="Exposure time, s: it turns the blur's length into a velocity (px/s) and a "
    "vibration's cycles into Hz.",
)
@click.option(
    "--vibration/--no-vibration",
    default=False,
    show_default=True,
    help="Also try a drift with one vibration (~40 s more per 256 px frame); it is kept "
    "only when the frame supports it.",
)
@click.option(
    "--max-length",
    type=click.FloatRange(min=3.0),
    callback=finite_number,
    help="The longest drift searched, px (default: a quarter of the frame's smaller side, "
    "at most 128).",
)
@click.option(
    "--channel", type=int, help="Use one channel of a multi-channel frame (default: their mean)."
)
@click.option(
    "-o",
    "--output",
    type=click.Path(file_okay=False, path_type=Path),
    default=Path("dynmtf-estimate"),
    show_default=True,
    help="Folder for estimate.json, estimate.csv and a <stem>_estimate.toml per frame.",
)
@click.option("--overwrite", is_flag=True, help="Replace existing outputs.")
def estimate(
    frames,
    exposure: float,
    vibration: bool,
    max_length: float | None,
    channel: int | None,
    output: Path,
    overwrite: bool,
) -> None:
    """The motion estimated blind from each of FRAMES (no scene file, no edges): a drift's
    length and angle from the frame's spectrum, centred so that restoring keeps the
    frame's geolocation. Each estimate is written as <stem>_estimate.toml, which
    dynmtf restore --scene reads.

    FRAMES may be files, folders and globs. A drift of 6 px or more is measured to a few
    per cent on natural frames; a frame that shows no measurable blur gets kind "none".

    \b
    Examples:
      dynmtf estimate frame.tif -o est/
      dynmtf restore frame.tif --scene est/frame_estimate.toml -o out/
      dynmtf restore frames/ --estimate -o out/      # both in one step

    Exit codes: 0 ok, 1 some frames could not be estimated, 2 usage error.
    """
    import time

    from ..io import FrameIOError
    from ..mtf.estimate import estimate_motion
    from . import batch

    table, doc = output / "estimate.csv", output / "estimate.json"
    for p in (table, doc):
        if p.exists() and not overwrite:
            raise click.UsageError(f"{p} exists; pass --overwrite to replace it")
    files, errors = batch.expand_inputs(frames)
    rows = [{"file": e["input"], "status": "failed", "error": e["error"]} for e in errors]
    records = []
    check_out_dir(output)
    stems: dict[str, Path] = {}
    for f in files:
        stem = unique_stem(f, stems)
        scene_file = output / f"{stem}_estimate.toml"
        t0 = time.perf_counter()
        try:
            if scene_file.exists() and not overwrite:
                raise ValueError(f"{scene_file} exists; pass --overwrite to replace it")
            pixels = frame_for_estimate(f)
            if channel is not None:
                if pixels.ndim != 3 or not 0 <= channel < pixels.shape[-1]:
                    n = pixels.shape[-1] if pixels.ndim == 3 else 1
                    raise ValueError(f"{f} has {n} channel(s); --channel {channel} is none")
                pixels = pixels[..., channel]
            est = estimate_motion(pixels, exposure, vibration=vibration, max_length=max_length)
        except (FrameIOError, ValueError, OSError) as exc:
            rows.append({"file": str(f), "status": "failed", "error": str(exc)})
            continue
        desc = f"estimated blind by dynmtf estimate from {f.name} ({est.kind})"
        atomic_write(scene_file, lambda tmp, e=est, d=desc: tmp.write_text(e.scene_toml(d)))
        seconds = time.perf_counter() - t0
        p, s = est.parameters, est.sigma
        rows.append(
            {
                "file": str(f),
                "status": "ok",
                "kind": est.kind,
                "drift_px": p.get("drift_px"),
                "drift_sigma_px": s.get("drift_px"),
                "drift_deg": p.get("drift_deg"),
                "drift_sigma_deg": s.get("drift_deg"),
                "vibration_px": p.get("vibration_px"),
                "vibration_hz": p.get("vibration_hz"),
                "vibration_phase_deg": p.get("vibration_phase_deg"),
                "vibration_deg": p.get("vibration_deg"),
                "noise": p.get("noise"),
                "support_drift": est.support.get("drift"),
                "support_vibration": est.support.get("vibration"),
                "scene_file": str(scene_file),
                "seconds": round(seconds, 2),
                "error": "",
            }
        )
        records.append(estimate_record(f, est, exposure, scene_file))

    def write_csv(tmp: Path) -> None:
        with tmp.open("w", newline="") as fh:
            w = csv.DictWriter(fh, COLUMNS, extrasaction="ignore")
            w.writeheader()
            for r in rows:
                w.writerow({c: "" if r.get(c) is None else r.get(c, "") for c in COLUMNS})

    atomic_write(table, write_csv)
    text = json.dumps({"estimates": records}, indent=1, allow_nan=False)
    atomic_write(doc, lambda tmp: tmp.write_text(text))
    ok = [r for r in rows if r["status"] == "ok"]
    for r, rec in zip(ok, records, strict=True):
        if r["kind"] == "none":
            what = "no measurable blur"
        else:
            what = (
                f"drift {r['drift_px']:.2f} px at {r['drift_deg']:.1f} deg (statistical "
                f"error {r['drift_sigma_px']:.2g} px, {r['drift_sigma_deg']:.2g} deg)"
            )
            if r["vibration_px"] is not None:
                what += (
                    f", vibration {r['vibration_px']:.2f} px at {r['vibration_hz']:.3g} Hz, "
                    f"{r['vibration_deg']:.1f} deg"
                )
        click.echo(
            f"{r['file']}: {r['kind']}: {what} ({r['seconds']:.1f} s); wrote {r['scene_file']}"
        )
        for note in rec["notes"]:
            click.echo(f"  note: {note}")
    for r in rows:
        if r["status"] != "ok":
            click.echo(f"failed: {r['file']}: {r['error']}", err=True)
    click.echo(f"{len(ok)} frame(s) estimated; wrote {table}, {doc}")
    sys.exit(1 if len(ok) < len(rows) or not ok else 0)
