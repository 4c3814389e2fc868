"""Batch restoration: inputs -> jobs -> dask -> outputs + a JSON/CSV report.

* :func:`expand_inputs` turns files, folders and glob patterns into a list of
  image files (and error entries for inputs that name nothing).
* :func:`run_job` restores one file and *never raises* for a bad input: it
  returns a record with ``status`` ``"ok"``, ``"skipped"`` (resume: the output
  exists and is complete) or ``"failed"`` (with the error).
* :func:`run_batch` runs the whole-frame jobs in parallel on a dask scheduler
  (``threads``, ``processes``, ``synchronous`` or a ``distributed.Client``), then
  the tiled ones (frames too large for memory) one at a time with their
  tiles in parallel on the same scheduler.

Outputs are written atomically by :mod:`restore.io` (hidden temporary file
renamed on completion), so an output that exists is complete; temporary files
left by a killed run are removed at the next run (:func:`remove_stale_temps`).
"""

from __future__ import annotations

import csv
import glob
import json
import math
import os
import re
import threading
import time
import traceback
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from restore.io import RAW_EXTENSIONS

from ._files import atomic_text

__all__ = [
    "IMAGE_EXTENSIONS",
    "Job",
    "expand_inputs",
    "open_scheduler",
    "remove_stale_temps",
    "run_batch",
    "run_job",
    "write_reports",
]

IMAGE_EXTENSIONS = (
    frozenset(
        ".tif .tiff .png .exr .jpg .jpeg .jp2 .j2k .jxl .fits .fit .fts .dpx .hdr .pnm .pgm .ppm "
        ".pbm .webp .bmp .tga .sgi .rgb .iff .cin .psd".split()
    )
    | RAW_EXTENSIONS
)

#: Frames whose float32 pixels exceed this are restored in tiles (``tile=None``).
AUTO_TILE_BYTES = 256 * 2**20
DEFAULT_TILE = 2048

CANCEL = threading.Event()  # set on SIGINT/SIGTERM: jobs not yet started are skipped


# --------------------------------------------------------------------------- inputs
def _is_glob(s: str) -> bool:
    return any(c in s for c in "*?[")


def expand_inputs(
    inputs: Sequence[str | os.PathLike[str]], *, recursive: bool = False
) -> tuple[list[Path], list[dict[str, Any]]]:
    """Files, folders (their image files, sorted) and glob patterns -> image files.

    Returns
    -------
    files : list of Path
        In the order given, each once.
    errors : list of dict
        One failed record per input that names nothing (no such file, empty
        folder, glob without match).
    """
    files: list[Path] = []
    errors: list[dict[str, Any]] = []
    seen: set[Path] = set()

    def add(p: Path) -> None:
        key = p.resolve()
        if key not in seen:
            seen.add(key)
            files.append(p)

    for raw in inputs:
        s = str(raw)
        p = Path(s)
        if p.is_dir():
            pattern = "**/*" if recursive else "*"
            found = sorted(
                q
                for q in p.glob(pattern)
                if q.is_file()
                and q.suffix.lower() in IMAGE_EXTENSIONS
                and not q.name.startswith(".")
            )
            if not found:
                errors.append(
                    _failed(
                        s,
                        None,
                        f"folder {s} holds no image file "
                        f"({'recursively' if recursive else 'top level'})",
                    )
                )
            for q in found:
                add(q)
        elif p.exists():
            add(p)
        elif _is_glob(s):
            found = sorted(Path(q) for q in glob.glob(s, recursive=True) if Path(q).is_file())
            if not found:
                errors.append(_failed(s, None, f"pattern {s!r} matches no file"))
            for q in found:
                add(q)
        else:
            errors.append(_failed(s, None, "no such file or folder"))
    return files, errors


# --------------------------------------------------------------------------- jobs
@dataclass
class Job:
    """Everything needed to restore one file (picklable, for process/cluster workers)."""

    input: str
    output: str
    preview: str | None
    model: Any
    scene: dict[str, Any]
    method: str = "wiener"
    options: dict[str, Any] = field(default_factory=dict)
    unknown_phase: bool = False
    tile: int | None = None  # None: automatic; 0: never; N: tiles of N pixels
    halo: tuple[int, int] | None = None
    dtype: str | None = None
    overwrite: bool = False
    raw_mode: str = "rgb"
    tiled: bool = False  # decided by plan_jobs from the file's header


def _failed(inp: str, out: str | None, error: str, **extra: Any) -> dict[str, Any]:
    return {
        "input": inp,
        "output": out,
        "status": "failed",
        "error": error,
        "seconds": 0.0,
        **extra,
    }


def output_name(path: Path, out_dir: Path, fmt: str | None) -> Path:
    """``OUT_DIR/<stem>_restored.<ext>``; RAW inputs become 16-bit TIFF."""
    ext = ("." + fmt.lstrip(".")) if fmt else path.suffix.lower()
    if ext in RAW_EXTENSIONS:
        ext = ".tif"
    return out_dir / f"{path.stem}_restored{ext}"


def output_is_complete(output: Path, input_shape: tuple[int, ...]) -> bool:
    """An output that opens and has the input's shape (writes are atomic: exists = done)."""
    from restore.io import FrameIOError, probe

    try:
        info = probe(output)
    except FrameIOError:
        return False
    return tuple(info.shape) == tuple(input_shape)


_TEMP_RE = re.compile(r"^\.(?P<stem>.+)\.[0-9a-f]{8}\.tmp(?P<ext>\.[^.]+)$")


def remove_stale_temps(out_dir: Path, outputs: Sequence[Path]) -> list[Path]:
    """Delete the temporary files of ``outputs`` left in ``out_dir`` by a killed run.

    Only names of the exact form :mod:`restore.io` uses for these outputs
    (``.<stem>.<8 hex>.tmp.<ext>``, plus ``.<name>.*.tmp`` of the reports) are touched.
    """
    wanted = {(p.stem, p.suffix) for p in outputs}
    removed = []
    if not out_dir.is_dir():
        return removed
    for q in out_dir.iterdir():
        m = _TEMP_RE.match(q.name)
        hit = m is not None and (m["stem"], m["ext"]) in wanted
        hit = hit or (
            q.name.startswith((".report.json.", ".report.csv.")) and q.name.endswith(".tmp")
        )
        if hit and q.is_file():
            try:
                q.unlink()
                removed.append(q)
            except OSError:
                pass
    return removed


def plan_jobs(jobs: Sequence[Job]) -> list[tuple[Job, dict[str, Any] | None]]:
    """Probe every input (header only): decide tiling, resume skips and early failures.

    Returns the jobs paired with a final record (skipped/failed) or None (to run).
    """
    from restore.io import FrameIOError, probe

    out = []
    for job in jobs:
        try:
            info = probe(job.input)
        except FrameIOError as exc:
            out.append((job, _failed(job.input, job.output, str(exc))))
            continue
        nbytes = math.prod(info.shape) * 4
        job.tiled = job.tile not in (0,) and (job.tile is not None or nbytes > AUTO_TILE_BYTES)
        outp = Path(job.output)
        if outp.exists() and not job.overwrite:
            if output_is_complete(outp, info.shape):
                out.append(
                    (
                        job,
                        {
                            "input": job.input,
                            "output": job.output,
                            "status": "skipped",
                            "error": "",
                            "seconds": 0.0,
                            "note": "output exists and is complete (resume)",
                        },
                    )
                )
            else:
                out.append(
                    (
                        job,
                        _failed(
                            job.input,
                            job.output,
                            f"{outp} exists but is not a complete image of shape "
                            f"{info.shape}; remove it or pass --overwrite",
                        ),
                    )
                )
            continue
        out.append((job, None))
    return out


# --------------------------------------------------------------------------- one file
def _preview(path: Path, before: np.ndarray, after: np.ndarray, overwrite: bool) -> None:
    """Side-by-side PNG (before | after), same stretch, at most 1024 px high."""
    from restore.io import write_frame

    def prep(a: np.ndarray) -> np.ndarray:
        a = np.asarray(a, dtype=np.float32)
        if a.ndim == 3:
            a = a[..., :3] if a.shape[2] >= 3 else a[..., 0]
        return a

    b, a = prep(before), prep(after)
    step = max(1, math.ceil(max(b.shape[:2]) / 1024))
    b, a = b[::step, ::step], a[::step, ::step]
    lo, hi = np.percentile(b[np.isfinite(b)], [0.5, 99.5])
    hi = hi if hi > lo else lo + 1.0

    def stretch(x):
        return np.clip((np.nan_to_num(x) - lo) / (hi - lo) * 255.0, 0, 255)

    gap = np.full((b.shape[0], 4, *b.shape[2:]), 255.0, np.float32)
    write_frame(
        path,
        np.concatenate([stretch(b), gap, stretch(a)], axis=1),
        dtype=np.uint8,
        overwrite=overwrite,
        provenance={"tool": "dynmtf restore", "preview": True},
    )


def _chosen(method: str, info: dict[str, Any]) -> dict[str, Any]:
    keys = (
        ("reg", "beta", "sigma", "noise_gain", "iterations", "converged")
        if method == "wiener"
        else ("iterations", "tv", "sigma", "restarts")
    )
    out = {}
    for k in keys:
        v = info.get(k)
        if v is None or (isinstance(v, list) and not v):
            continue
        out[k] = (
            [float(x) if isinstance(x, float | np.floating) else x for x in v]
            if isinstance(v, list)
            else v
        )
    return out


def run_job(
    job: Job, *, scheduler: Any = "synchronous", progress: Callable[[int], None] | None = None
) -> dict[str, Any]:
    """Restore ``job.input`` into ``job.output``; returns the report record (never raises
    for a bad input: the error is in the record)."""
    t0 = time.perf_counter()
    rec: dict[str, Any] = {
        "input": job.input,
        "output": job.output,
        "status": "failed",
        "error": "",
        "method": job.method,
        "tiled": job.tiled,
    }
    if CANCEL.is_set():
        rec.update(status="cancelled", error="run interrupted before this file", seconds=0.0)
        return rec
    try:
        rec.update(_restore_one(job, scheduler, progress))
        rec["status"] = "ok"
    except KeyboardInterrupt:
        raise
    except MemoryError:
        rec["error"] = (
            f"{job.input}: out of memory; restore it in tiles (--tile 1024) or with fewer --jobs"
        )
    except Exception as exc:  # isolate per-file failures: the batch goes on
        rec["error"] = str(exc) if str(exc) else type(exc).__name__
        if not hasattr(exc, "path"):
            rec["error"] = f"{job.input}: {type(exc).__name__}: {rec['error']}"
            rec["traceback"] = traceback.format_exc(limit=4)
    rec["seconds"] = round(time.perf_counter() - t0, 4)
    return rec


def _restore_one(job: Job, scheduler: Any, progress) -> dict[str, Any]:
    import restore
    from restore import tiles
    from restore.io import StreamingWriter, read_frame, write_frame

    from .metrics import no_reference

    opts = dict(job.options)
    if job.unknown_phase:
        opts["unknown_phase"] = True
    prov = {
        "tool": "dynmtf restore",
        "input": str(job.input),
        "scene": job.scene,
        "method": job.method,
    }
    notes: list[str] = []
    if not job.tiled:
        frame = read_frame(job.input, raw_mode=job.raw_mode)
        out, info = restore.deconvolve(
            frame.pixels, job.model, method=job.method, return_info=True, **opts
        )
        chosen = _chosen(job.method, info)
        prov["parameters"] = chosen
        if not all(info.get("converged", [True])):
            notes.append(
                f"the masked solver stopped at its cap of {opts.get('iterations', 1000)} "
                "iterations before its tolerance (raise --option iterations=N)"
            )
        rep = write_frame(
            job.output,
            out,
            like=frame,
            dtype=job.dtype,
            provenance=prov,
            overwrite=job.overwrite,
            protect=[job.input],
        )
        if job.preview:
            _preview(Path(job.preview), frame.pixels, out, job.overwrite)
        quality = no_reference(frame.pixels, out, job.model, job.method, info)
        shape = frame.shape
        extra = {}
    else:
        src = tiles.FileSource.open(job.input, raw_mode=job.raw_mode)
        per, fit = tiles.fixed_options(src, job.model, job.method, opts)
        tile = job.tile or DEFAULT_TILE
        halo = job.halo
        if halo is None:
            hs = [tiles.halo_for(job.model, job.method, options=p) for p in per]
            halo = (max(h[0] for h in hs), max(h[1] for h in hs))
        chosen = {
            "fitted_on": fit["fit_box"],
            "per_channel": [
                {
                    k: v
                    for k, v in p.items()
                    if k in ("reg", "beta", "noise_sigma", "iterations", "tv")
                }
                for p in per
            ],
        }
        prov["parameters"] = chosen
        prov["tiles"] = {"tile": tile, "halo": list(halo)}
        like = _header_frame(job.input, job.raw_mode)
        with StreamingWriter(
            job.output,
            src.shape,
            like=like,
            dtype=job.dtype,
            provenance=prov,
            overwrite=job.overwrite,
            protect=[job.input],
        ) as w:
            _, tinfo = tiles.restore_tiled(
                src,
                job.model,
                job.method,
                per_channel=per,
                tile=tile,
                halo=halo,
                sink=w,
                scheduler=scheduler,
                progress=progress,
            )
        rep = w.report
        # no-reference figures on the fitting crop (the frame does not fit in memory)
        y0, y1, x0, x1 = fit["fit_box"]
        crop = src.read(y0, y1, x0, x1)
        rcrop = (
            restore.deconvolve(crop, job.model, method=job.method, **per[0])
            if crop.ndim == 2
            else None
        )
        quality = (
            no_reference(crop, rcrop, job.model, job.method, fit["fit_info"])
            if rcrop is not None
            else {}
        )
        shape = src.shape
        extra = {"tile": tile, "halo": list(halo), "ntiles": tinfo["ntiles"]}
    return {
        "shape": list(shape),
        "dtype": str(rep.dtype),
        "clipped": rep.clipped,
        "nonfinite": rep.nonfinite,
        "notes": [*rep.notes, *notes],
        "parameters": chosen,
        "preview": job.preview if (job.preview and not job.tiled) else None,
        **quality,
        **extra,
    }


def _header_frame(path: str, raw_mode: str):
    """A pixel-less :class:`restore.io.Frame` carrying the source's type, metadata and tags
    (for :class:`restore.io.StreamingWriter` ``like=``) without reading the pixels."""
    from restore.io import (
        GEOTIFF_TAGS,
        Frame,
        _attribs,
        _is_tiff_file,
        _open_input,
        _read_tiff_tags,
        probe,
    )
    from restore.io import RAW_EXTENSIONS as RAW

    p = Path(path)
    info = probe(p)
    if p.suffix.lower() in RAW:
        from restore.io import read_frame

        f = read_frame(p, raw_mode=raw_mode)
        f.pixels = np.empty((info.shape[0], info.shape[1], *info.shape[2:]), np.float32)[:0]
        return f
    inp = _open_input(p)
    try:
        meta = _attribs(inp.spec())
        fmt = inp.format_name()
    finally:
        inp.close()
    geo = _read_tiff_tags(p, GEOTIFF_TAGS) if fmt == "tiff" and _is_tiff_file(p) else {}
    # a zero-copy stand-in of the right shape: broadcast view, no memory
    pix = np.broadcast_to(np.float32(0), info.shape)
    return Frame(pix, info.dtype, meta, geo, p, "oiio", fmt, info.channels)


# --------------------------------------------------------------------------- schedulers
def open_scheduler(spec: str, jobs: int):
    """``(scheduler, close)`` for ``--scheduler``: a local dask scheduler name or a Client.

    ``threads`` / ``processes`` / ``synchronous``: dask's local schedulers with
    ``jobs`` workers; ``local``: start a ``distributed.LocalCluster`` of
    ``jobs`` single-threaded worker processes; ``tcp://host:port``: connect to
    an existing cluster.
    """
    if spec in ("threads", "processes", "synchronous"):
        return (spec if jobs > 1 or spec != "threads" else "synchronous"), (lambda: None)
    from distributed import Client, LocalCluster

    if spec == "local":
        cluster = LocalCluster(
            n_workers=max(1, jobs), threads_per_worker=1, processes=True, dashboard_address=None
        )
        client = Client(cluster)

        def close():
            client.close()
            cluster.close()

        return client, close
    if spec.startswith(("tcp://", "tls://", "ucx://", "inproc://")):
        try:
            client = Client(spec, timeout="10s")
        except OSError as exc:
            raise ValueError(f"--scheduler {spec}: cannot connect: {exc}") from None
        return client, client.close
    raise ValueError(
        f"--scheduler must be threads, processes, synchronous, local or a "
        f"tcp:// address, got {spec!r}"
    )


def run_batch(
    jobs: Sequence[Job],
    *,
    scheduler: Any = "synchronous",
    num_workers: int = 1,
    on_record: Callable[[dict[str, Any]], None] | None = None,
    on_tiles: Callable[[int], None] | None = None,
) -> list[dict[str, Any]]:
    """Run the jobs; records come back in the jobs' order (``on_record`` as each finishes)."""
    import dask
    from dask.callbacks import Callback

    planned = plan_jobs(jobs)
    records: list[dict[str, Any] | None] = [None] * len(planned)

    def done(i: int, rec: dict[str, Any]) -> None:
        records[i] = rec
        if on_record is not None:
            on_record(rec)

    whole = []
    tiled = []
    for i, (job, rec) in enumerate(planned):
        if rec is not None:
            done(i, rec)
        elif job.tiled:
            tiled.append(i)
        else:
            whole.append(i)

    if whole:
        if hasattr(scheduler, "submit"):  # distributed.Client
            from distributed import as_completed

            futs = {scheduler.submit(run_job, planned[i][0], pure=False): i for i in whole}
            for fut in as_completed(futs):
                try:
                    rec = fut.result()
                except Exception as exc:  # a worker died, ...
                    job = planned[futs[fut]][0]
                    rec = _failed(job.input, job.output, f"{type(exc).__name__}: {exc}")
                done(futs[fut], rec)
        else:

            class _Report(Callback):
                def _posttask(self, key, result, dsk, state, worker_id):
                    k = key[0] if isinstance(key, tuple) else key
                    if (
                        isinstance(k, str)
                        and k.startswith("restore-")
                        and isinstance(result, dict)
                        and records[int(k.split("-")[1])] is None
                    ):
                        done(int(k.split("-")[1]), result)

            kw = {"scheduler": scheduler}
            if scheduler in ("threads", "processes"):
                kw["num_workers"] = num_workers
            with _Report():
                results = dask.compute(
                    *[
                        dask.delayed(run_job, pure=False, name=f"restore-{i}")(planned[i][0])
                        for i in whole
                    ],
                    **kw,
                )
            for i, rec in zip(whole, results, strict=True):
                if records[i] is None:  # the callback did not see it (e.g. processes)
                    done(i, rec)
    for i in tiled:  # one at a time, its tiles in parallel on the scheduler
        done(i, run_job(planned[i][0], scheduler=scheduler, progress=on_tiles))
    return [r for r in records if r is not None]


# --------------------------------------------------------------------------- reports
CSV_FIELDS = (
    "input",
    "output",
    "status",
    "error",
    "seconds",
    "method",
    "tiled",
    "shape",
    "dtype",
    "clipped",
    "parameters",
    "noise_input",
    "noise_output",
    "noise_ratio",
    "overshoot",
    "mtf_nyquist_x_before",
    "mtf_nyquist_x_after",
    "mtf_nyquist_y_before",
    "mtf_nyquist_y_after",
    "preview",
    "notes",
)


def write_reports(
    out_dir: Path, records: Sequence[dict[str, Any]], meta: dict[str, Any]
) -> tuple[Path, Path]:
    """``report.json`` (run metadata + every record) and ``report.csv`` (one row a file).

    A record skipped on resume carries the previous report's record for the
    same output (``previous``), so rerunning loses nothing.
    """
    jpath, cpath = out_dir / "report.json", out_dir / "report.csv"
    previous: dict[str, Any] = {}
    if jpath.exists():
        try:
            old = json.loads(jpath.read_text())
            for r in old.get("files", []):
                prev = r.get("previous") if r.get("status") == "skipped" else r
                if prev and prev.get("status") == "ok":
                    previous[str(r.get("output"))] = prev
        except (OSError, ValueError, AttributeError):
            pass
    recs = []
    for r in records:
        r = dict(r)
        if r.get("status") == "skipped" and str(r.get("output")) in previous:
            r["previous"] = previous[str(r["output"])]
        recs.append(r)
    counts = {
        s: sum(r.get("status") == s for r in recs) for s in ("ok", "skipped", "failed", "cancelled")
    }
    doc = {**meta, "counts": counts, "files": recs}
    atomic_text(jpath, json.dumps(doc, indent=1, default=str) + "\n")

    import io

    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=CSV_FIELDS, extrasaction="ignore")
    w.writeheader()
    for r in recs:
        src = r.get("previous", r) if r.get("status") == "skipped" else r
        row = {k: src.get(k, "") for k in CSV_FIELDS}
        row.update(
            input=r["input"],
            output=r.get("output") or "",
            status=r["status"],
            error=r.get("error", ""),
            seconds=r.get("seconds", 0.0),
        )
        for k in ("parameters", "shape", "notes"):
            if not isinstance(row[k], str):
                row[k] = json.dumps(row[k], default=str)
        w.writerow(row)
    atomic_text(cpath, buf.getvalue())
    return jpath, cpath
