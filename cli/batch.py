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

Outputs are written atomically by :mod:`dynmtf.io` (hidden temporary file
renamed on completion), so an output that exists is complete; temporary files
left by a killed run are removed at the next run (:func:`remove_stale_temps`).
"""

from __future__ import annotations

import csv
import dataclasses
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

from ..io import RAW_EXTENSIONS
from ._files import atomic_text
from .limits import MAX_PIXELS, too_many_pixels
from .options import EDGE_COLUMNS
from .screen import degenerate_output, outlier_limits, screen_input

__all__ = [
    "IMAGE_EXTENSIONS",
    "Job",
    "check_scheduler",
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
#: A restored frame whose values overshoot the input's range by more than this fraction of
#: it, with a boundary other than "masked", is flagged: measured on a 400 px mosaic with
#: drifts of 5-60 px at 0 and 30 degrees, every restoration worse than its input overshot by
#: 0.96-5.1 (Wiener) and 2.3-4.5 (RL), every masked one by at most 0.46.
RINGING_OVERSHOOT = 0.5
#: Provenance fields an output must match to be skipped on resume.
RESUME_FIELDS = ("input_identity", "scene", "method", "options", "dtype", "raw_mode", "version")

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

    Parameters
    ----------
    inputs : sequence of str or path-like
    recursive : bool
        Folders' subfolders too.

    Examples
    --------
    >>> import tempfile
    >>> from pathlib import Path
    >>> d = Path(tempfile.mkdtemp())
    >>> for n in ("b.tif", "a.png", "notes.txt"):
    ...     _ = (d / n).write_bytes(b"")
    >>> files, problems = expand_inputs([d])
    >>> [f.name for f in files], problems
    (['a.png', 'b.tif'], [])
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
        if not s.strip():  # Path("") is the current folder: an unset shell variable
            errors.append(_failed(s, None, "an empty input name (an unset shell variable?)"))
            continue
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
    """Everything needed to restore one file (picklable, for process/cluster workers).

    Examples
    --------
    >>> from dynmtf import mtf
    >>> j = Job("in.tif", "out/in_restored.tif", None, mtf.Motion(1.0, mtf.Linear(5.0)), {})
    >>> j.method, j.tile, j.max_pixels == 16384**2
    ('wiener', None, True)
    """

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
    max_pixels: int | None = MAX_PIXELS
    dtype_in: str | None = None  # the input's sample type (plan_jobs)
    tiled: bool = False  # decided by plan_jobs from the file's header
    identity: dict[str, Any] | None = None  # the input's identity (plan_jobs)
    nodata: float | None = None  # the input's declared nodata value (plan_jobs)
    threads: int | None = None  # this job's share of the cores (run_batch; None: all)
    simplify: bool = True  # restore with what the frame can see (restore.visible); --exact
    reference: str | None = None  # a sharp frame of the same scene (the demos'): PSNR
    edges: bool = False  # also the edge figures before and after (restore.quality)
    gsd: float | None = None  # with edges: the ground sample distance, m, for the NIIRS
    elevation: float = 90.0  # with gsd: degrees
    notes: list[str] = field(default_factory=list)  # found while planning (e.g. pages)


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


def input_identity(path: str | os.PathLike[str]) -> dict[str, Any]:
    """What identifies an input for resume: its resolved path, size and modification time."""
    p = Path(path)
    st = p.stat()
    return {"path": str(p.resolve()), "size": st.st_size, "mtime_ns": st.st_mtime_ns}


def _provenance(job: Job) -> dict[str, Any]:
    """The provenance recorded in ``job``'s output (see :data:`RESUME_FIELDS`)."""
    return {
        "tool": "dynmtf restore",
        "input": str(job.input),
        "input_identity": job.identity or input_identity(job.input),
        "scene": job.scene,
        "method": job.method,
        "options": dict(job.options),
        "dtype": job.dtype,
        "raw_mode": job.raw_mode,
        "simplify": job.simplify,
    }


def _reads_completely(path: Path, shape: tuple[int, ...]) -> bool:
    """Every pixel of ``path`` decodes (in bands of rows: bounded memory)."""
    from ..io import FrameIOError, read_region

    h, w = shape[:2]
    band = max(1, AUTO_TILE_BYTES // 4 // max(1, math.prod(shape[1:])))
    try:
        for y0 in range(0, h, band):
            read_region(path, y0, min(h, y0 + band), 0, w)
    except FrameIOError:
        return False
    return True


def resume_check(job: Job, info_shape: tuple[int, ...]) -> tuple[str | None, dict[str, Any]]:
    """``(None, provenance)`` when ``job.output`` is this job's complete output (skip it),
    else ``(why not, {})``.

    Complete means: not the input itself (a link), made by ``dynmtf restore`` from the same
    input (path, size, modification time) with the same scene, method, options and
    version (:data:`RESUME_FIELDS`), of the input's shape, and every pixel decodes.
    """
    from ..io import FrameIOError, read_header, stored_provenance

    out = Path(job.output)
    try:
        if os.path.samefile(out, job.input):
            return f"{out} is the input itself (a link to it), not a restored output", {}
        head = read_header(out)
    except (OSError, FrameIOError) as exc:
        return f"{out} exists but cannot be read ({_short(str(exc), 2, 300)})", {}
    prov = head.provenance
    if not prov or prov.get("tool") != "dynmtf restore" or prov.get("preview"):
        return f"{out} exists but was not written by dynmtf restore", {}
    want = stored_provenance(_provenance(job))
    differ = [k for k in RESUME_FIELDS if prov.get(k) != want.get(k)]
    if differ:
        return f"{out} exists but was made with a different {', '.join(differ)}", {}
    cfa = job.raw_mode == "cfa" and Path(job.input).suffix.lower() in RAW_EXTENSIONS
    if not cfa and tuple(head.info.shape) != tuple(info_shape):  # a CFA mosaic is 2-D
        return f"{out} exists but its shape {head.info.shape} is not the input's {info_shape}", {}
    if not _reads_completely(out, tuple(head.info.shape)):
        return f"{out} exists but its pixels do not read completely (truncated?)", {}
    return None, prov


_TEMP_RE = re.compile(r"^\.(?P<stem>.+)\.[0-9a-f]{8}\.tmp(?P<ext>\.[^.]+)$")


def remove_stale_temps(out_dir: Path, outputs: Sequence[Path]) -> list[Path]:
    """Delete the temporary files of ``outputs`` left in ``out_dir`` by a killed run.

    Only names of the exact form :mod:`dynmtf.io` uses for these outputs
    (``.<stem>.<8 hex>.tmp.<ext>``, plus ``.<name>.*.tmp`` of the reports) are touched.

    Parameters
    ----------
    out_dir : Path
    outputs : sequence of Path
        The outputs this run will write.

    Returns
    -------
    list of Path
        The files removed.

    Examples
    --------
    >>> import tempfile
    >>> from pathlib import Path
    >>> d = Path(tempfile.mkdtemp())
    >>> _ = (d / ".a_restored.0123abcd.tmp.tif").write_bytes(b"x")
    >>> _ = (d / ".other.0123abcd.tmp.tif").write_bytes(b"x")
    >>> [p.name for p in remove_stale_temps(d, [d / "a_restored.tif"])]
    ['.a_restored.0123abcd.tmp.tif']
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
    """Read every input's header: decide tiling; refuse what cannot work; resume.

    Before any pixel is read, a job fails when its frame declares more than
    ``job.max_pixels`` pixels or its blur spans more than the frame; it is ignored when
    the input is itself an output of ``dynmtf restore``; it is skipped when its output
    passes :func:`resume_check`. Returns the jobs paired with a final record
    (skipped/failed/ignored) or None (to run).
    """
    from ..io import FrameIOError, read_header
    from ..restore import check_blur_fits

    out = []
    for job in jobs:
        try:
            head = read_header(job.input)
            job.identity = input_identity(job.input)
        except (FrameIOError, OSError) as exc:
            out.append((job, _failed(job.input, job.output, _short(str(exc)))))
            continue
        info = head.info
        job.nodata = head.nodata
        job.dtype_in = str(info.dtype)
        prov = head.provenance or {}
        if prov.get("tool") == "dynmtf restore":
            what = "a before/after preview" if prov.get("preview") else "a restored output"
            out.append((job, _record(job, "ignored", f"{what} of dynmtf restore, not an input")))
            continue
        refused = too_many_pixels(job.input, info.shape, job.max_pixels)
        if refused:
            out.append((job, _failed(job.input, job.output, refused)))
            continue
        try:
            check_blur_fits(job.model, info.shape[:2])
        except ValueError as exc:
            out.append((job, _failed(job.input, job.output, f"{job.input}: {exc}")))
            continue
        if info.subimages > 1:
            job.notes.append(
                f"the file holds {info.subimages} pages (subimages); only the first is restored"
            )
        nbytes = math.prod(info.shape[:2]) * 4 * (math.prod(info.shape[2:]) or 1)
        job.tiled = job.tile not in (0,) and (job.tile is not None or nbytes > AUTO_TILE_BYTES)
        outp = Path(job.output)
        if outp.exists() and not job.overwrite:
            why, done = resume_check(job, tuple(info.shape))
            if why is None:
                rec = _record(job, "skipped", "output exists and is complete (resume)")
                rec["parameters"] = done.get("parameters")  # as recorded in the output
            else:
                rec = _failed(job.input, job.output, f"{why}; remove it or pass --overwrite")
            out.append((job, rec))
            continue
        out.append((job, None))
    return out


def _record(job: Job, status: str, note: str) -> dict[str, Any]:
    return {
        "input": job.input,
        "output": job.output,
        "status": status,
        "error": "",
        "seconds": 0.0,
        "note": note,
    }


def _short(text: str, lines: int = 6, chars: int = 800) -> str:
    """The first lines of a long error (libtiff can repeat one message 100 000 times)."""
    parts = text.splitlines()
    cut = "\n".join(parts[:lines])[:chars]
    if len(parts) > lines or len(text) > chars:
        cut += f" ... [cut: {len(parts)} lines, {len(text)} characters in all]"
    return cut


# --------------------------------------------------------------------------- one file
class RestoreFailed(RuntimeError):
    """A restoration that ran but gave no usable result (the message says why)."""

    path = None  # the message already names the file


def _chosen(method: str, info: dict[str, Any]) -> dict[str, Any]:
    keys = (
        ("prior", "reg", "beta", "sigma", "noise_gain", "iterations", "converged", "work_shape")
        if method == "wiener"
        else ("iterations", "converged", "tv", "sigma", "restarts")
    )
    out = {}
    for k in keys:
        v = info.get(k)
        if v is None or (isinstance(v, list) and not v):
            continue
        out[k] = (
            [float(x) if isinstance(x, float | np.floating) else x for x in v]
            if isinstance(v, list)
            else list(v)
            if isinstance(v, tuple)
            else v
        )
    return out


def run_job(
    job: Job, *, scheduler: Any = "synchronous", progress: Callable[[int], None] | None = None
) -> dict[str, Any]:
    """Restore ``job.input`` into ``job.output``; returns the report record (never raises
    for a bad input: the error is in the record).

    Parameters
    ----------
    job : Job
    scheduler : str or distributed.Client
        For a tiled job.
    progress : callable, optional
        Called with the rows done.

    Returns
    -------
    dict
        The report record (``status``, ``error``, ``parameters``, figures, ``seconds``).

    Examples
    --------
    >>> from dynmtf import mtf
    >>> rec = run_job(Job("missing.tif", "out.tif", None, mtf.Motion(1.0, mtf.Linear(5.0)), {}))
    >>> rec["status"], "missing.tif" in rec["error"]
    ('failed', True)
    """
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
        from ..restore.fft import thread_budget

        with thread_budget(job.threads):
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


def _against_reference(path: str, before: np.ndarray, after: np.ndarray) -> dict[str, float]:
    """PSNR of the input and of the restoration against a sharp frame of the same scene
    (the bundled demos'); nothing when its shape differs."""
    from ..io import read_frame
    from ..restore.quality import psnr

    ref = read_frame(path).pixels
    if ref.shape != after.shape:
        return {}
    return {"psnr": float(psnr(ref, after)), "psnr_input": float(psnr(ref, before))}


def _visible(pixels: np.ndarray, job: Job, opts: dict[str, Any]):
    """``(model, report)``: the model the frame's noise can tell apart
    (:func:`dynmtf.restore.visible.visible_for_options`), or the job's as given with
    ``--exact`` (report None)."""
    if not job.simplify:
        return job.model, None
    from ..restore.visible import visible_for_options

    return visible_for_options(pixels, job.model, opts)


def _edge_figures(
    job: Job, before, after, notes: list[str], saturation=None, where: str = ""
) -> dict:
    """The edge figures of ``--edges`` (:func:`dynmtf.restore.quality.edge_quality`; a
    multi-channel frame on its channels' mean), with ``edge_gsd_m`` and
    ``edge_elevation_deg``, and a note when no edge could be measured. A failure here is a
    note: it never costs the frame its restored output."""
    from ..restore.quality import edge_quality

    place = f" ({where})" if where else ""
    try:
        q = edge_quality(
            before,
            after,
            gsd=job.gsd,
            elevation=math.radians(job.elevation),
            saturation=saturation,
        )
    except Exception as exc:  # the figures are extra: the restoration stands
        notes.append(f"edge figures failed{place}: {type(exc).__name__}: {exc}")
        return {}
    if not q["edges"]:
        notes.append(
            f"edge figures: no straight, slanted edge above the noise could be measured in "
            f"both the frame and its restoration{place} (find_edges, measure_edge); the "
            "report's edge columns are empty"
        )
    q["edge_gsd_m"] = job.gsd
    q["edge_elevation_deg"] = job.elevation if job.gsd is not None else None
    return q


def _restore_one(job: Job, scheduler: Any, progress) -> dict[str, Any]:
    from .. import restore
    from ..io import StreamingWriter, header_frame, read_frame, write_frame
    from ..restore import tiles
    from ..restore.quality import no_reference

    opts = dict(job.options)
    if job.unknown_phase:
        opts["unknown_phase"] = True
    prov = _provenance(job)
    notes: list[str] = list(job.notes)
    if not job.tiled:
        frame = read_frame(job.input, raw_mode=job.raw_mode)
        if np.issubdtype(frame.dtype, np.integer) and "saturation" not in opts:
            # read as float32, the frame no longer says where the detector clipped
            opts["saturation"] = float(np.iinfo(frame.dtype).max)
        pixels, found, _ = screen_input(
            frame.pixels, nodata=frame.nodata, outliers=not np.issubdtype(frame.dtype, np.integer)
        )
        notes += found
        model, model_report = _visible(pixels, job, opts)
        result = restore.deconvolve(pixels, model, method=job.method, return_info=True, **opts)
        out, info = result.image, result.info
        bad = degenerate_output(pixels, out)
        if bad is not None:
            raise RestoreFailed(f"{job.input}: {bad}; nothing was written")
        quality = no_reference(pixels, out, model, job.method, info)
        if job.reference is not None:
            quality.update(_against_reference(job.reference, pixels, out))
        if job.edges:
            quality.update(_edge_figures(job, pixels, out, notes, opts.get("saturation")))
        if job.preview:
            from ..restore.visible import describe
            from .preview import before_after

            motion = getattr(model, "motion", model)
            before_after(
                Path(job.preview),
                pixels,
                out,
                name=Path(job.input).name,
                model=model if hasattr(model, "otf") else None,
                method=job.method,
                params=_chosen(job.method, info) | {"prior": info.get("prior", "spectrum")},
                figures=quality,
                model_lines=describe(motion) if hasattr(motion, "vibrations") else [],
                overwrite=job.overwrite,
            )
        if frame.nodata is not None:  # the output declares the same nodata: keep it true
            out[frame.pixels == np.float32(frame.nodata)] = np.float32(frame.nodata)
        chosen = _chosen(job.method, info)
        prov["parameters"] = chosen
        if not result.converged:
            cap = result.options.cg_iterations if job.method == "wiener" else None
            notes.append(
                f"the masked solver stopped at its cap of {cap} conjugate-gradient "
                "iterations before its tolerance (raise --option cg_iterations=N)"
                if job.method == "wiener"
                else f"Richardson-Lucy reached its cap of {result.options.iterations} "
                "iterations before its stop rule (raise --iterations)"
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
        shape = frame.shape
        extra = {}
    else:
        src = tiles.FileSource.open(job.input, raw_mode=job.raw_mode, nodata=job.nodata)
        integer = np.issubdtype(np.dtype(job.dtype_in or "float32"), np.integer)
        if integer:
            opts.setdefault("saturation", float(np.iinfo(np.dtype(job.dtype_in)).max))
        h, w = src.shape[:2]
        fh, fw = min(h, 1024), min(w, 1024)
        limits = (
            None
            if integer
            else outlier_limits(
                src.read((h - fh) // 2, (h + fh) // 2, (w - fw) // 2, (w + fw) // 2)
            )
        )
        if limits is not None:  # the same outlier limits on every tile
            src = tiles.FileSource.open(
                job.input, raw_mode=job.raw_mode, nodata=job.nodata, valid=limits
            )
        if job.simplify:  # decided once, on the central crop the parameters are fitted on
            y0, x0 = (h - fh) // 2, (w - fw) // 2
            model, model_report = _visible(src.read(y0, y0 + fh, x0, x0 + fw), job, opts)
        else:
            model, model_report = job.model, None
        per, fit = tiles.fixed_options(src, model, job.method, opts)
        tile = job.tile or DEFAULT_TILE
        halo = job.halo
        if halo is None:
            hs = [tiles.halo_for(model, job.method, options=p) for p in per]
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
        # the fitting crop restored with the tiles' options: a degenerate result stops the
        # job before the big write, and gives the no-reference figures (the frame does
        # not fit in memory)
        y0, y1, x0, x1 = fit["fit_box"]
        crop = src.read(y0, y1, x0, x1)
        n_missing = int(np.isnan(crop).sum())
        if n_missing:
            notes.append(
                f"{n_missing} pixels of the central {y1 - y0} x {x1 - x0} crop are nodata or "
                "non-physical outliers, treated as missing (the same rule on every tile)"
            )
        rcrop = restore.deconvolve(crop, model, method=job.method, **per[0])
        bad = degenerate_output(crop, rcrop)
        if bad is not None:
            raise RestoreFailed(f"{job.input}: {bad} (on the central crop); nothing was written")
        edge_q = (
            _edge_figures(job, crop, rcrop, notes, opts.get("saturation"), "its central crop")
            if job.edges
            else {}
        )
        if rcrop.ndim != 2:
            rcrop = None
        like = header_frame(job.input, raw_mode=job.raw_mode)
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
                model,
                job.method,
                per_channel=per,
                tile=tile,
                halo=halo,
                sink=w,
                scheduler=scheduler,
                progress=progress,
            )
        rep = w.report
        quality = (
            no_reference(crop, rcrop, model, job.method, fit["fit_info"])
            if rcrop is not None
            else {}
        )
        quality.update(edge_q)
        shape = src.shape
        extra = {
            "tile": tile,
            "halo": list(halo),
            "ntiles": tinfo["ntiles"],
            "timing": tinfo["timing"],
        }
    if model_report is not None and model_report["simplified"]:
        notes.append(
            f"model simplified: {'; '.join(model_report['dropped'])} "
            f"({model_report['why']}; --exact keeps it)"
        )
    boundary = opts.get("boundary", "masked")
    over = quality.get("overshoot")
    if boundary != "masked" and over is not None and over > RINGING_OVERSHOOT:
        notes.append(
            f"overshoot {over:.2f} of the input's range with boundary={boundary}: ringing from "
            "the borders, the restoration may be worse than its input; the default boundary "
            "(masked) avoids it"
        )
    return {
        "shape": list(shape),
        "dtype": str(rep.dtype),
        "clipped": rep.clipped,
        "nonfinite": rep.nonfinite,
        "notes": [*rep.notes, *notes],
        "parameters": chosen,
        "model": model_report,
        "preview": job.preview if (job.preview and not job.tiled) else None,
        **quality,
        **extra,
    }


# --------------------------------------------------------------------------- schedulers
def open_scheduler(spec: str, jobs: int):
    """``(scheduler, close)`` for ``--scheduler``: a local dask scheduler name or a Client.

    ``threads`` / ``processes`` / ``synchronous``: dask's local schedulers with
    ``jobs`` workers; ``local``: start a ``distributed.LocalCluster`` of
    ``jobs`` single-threaded worker processes; ``tcp://host:port``: connect to
    an existing cluster.

    Parameters
    ----------
    spec : str
        As for :func:`check_scheduler`.
    jobs : int
        Workers.

    Returns
    -------
    scheduler, close : (str or distributed.Client, callable)

    Examples
    --------
    >>> sched, close = open_scheduler("threads", 1)
    >>> sched
    'synchronous'
    >>> close()
    """
    check_scheduler(spec)
    if spec in LOCAL_SCHEDULERS:
        return (spec if jobs > 1 or spec != "threads" else "synchronous"), (lambda: None)
    from distributed import Client, LocalCluster

    if spec == "local":
        from distributed.security import Security

        # TLS with a throw-away certificate: a local user cannot submit code to its ports
        security = Security.temporary()
        cluster = LocalCluster(
            n_workers=max(1, jobs),
            threads_per_worker=1,
            processes=True,
            dashboard_address=None,
            protocol="tls://",
            host="127.0.0.1",
            security=security,
        )
        client = Client(cluster, security=security)

        def close():
            client.close()
            cluster.close()

        return client, close
    return _connect(spec, CONNECT_TIMEOUT)


#: dask's schedulers in this process; ``local`` starts a LocalCluster; an address of one of
#: :data:`CLUSTER_PROTOCOLS` connects to a running cluster.
LOCAL_SCHEDULERS = ("threads", "processes", "synchronous")
CLUSTER_PROTOCOLS = ("tcp://", "tls://", "ucx://", "inproc://")


def check_scheduler(spec: str) -> str:
    """``spec`` if it names a scheduler :func:`open_scheduler` can open, else ValueError.

    Parameters
    ----------
    spec : str
        ``threads``, ``processes``, ``synchronous``, ``local`` or a ``tcp://`` / ``tls://``
        address.

    Returns
    -------
    str

    Examples
    --------
    >>> check_scheduler("threads")
    'threads'
    >>> check_scheduler("thread")
    Traceback (most recent call last):
    ...
    ValueError: --scheduler must be threads, processes, synchronous, local or a ...
    """
    if spec in (*LOCAL_SCHEDULERS, "local") or spec.startswith(CLUSTER_PROTOCOLS):
        return spec
    raise ValueError(
        "--scheduler must be threads, processes, synchronous, local or a tcp:// (tls://) "
        f"address, got {spec!r}"
    )


#: Seconds to reach a ``--scheduler tcp://...`` cluster before giving up.
CONNECT_TIMEOUT = 10.0


def _connect(spec: str, timeout: float):
    """A Client of the cluster at ``spec``, or ValueError after ``timeout`` seconds.

    ``distributed``'s own timeout does not cover a peer that accepts the connection and
    never answers the handshake, so the connection is made in a daemon thread and
    abandoned when it overruns.
    """
    from distributed import Client

    box: dict[str, Any] = {}

    def connect() -> None:
        try:
            box["client"] = Client(spec, timeout=f"{timeout}s")
        except BaseException as exc:  # reported to the caller
            box["error"] = exc

    th = threading.Thread(target=connect, name="dynmtf-connect", daemon=True)
    th.start()
    th.join(timeout + 2.0)
    if th.is_alive():
        raise ValueError(
            f"--scheduler {spec}: no answer from the scheduler within {timeout:g} s "
            "(is it a dask scheduler, and is the port right?)"
        )
    if "error" in box:
        exc = box["error"]
        raise ValueError(f"--scheduler {spec}: cannot connect: {type(exc).__name__}: {exc}")
    client = box["client"]
    return client, client.close


def run_batch(
    jobs: Sequence[Job],
    *,
    scheduler: Any = "synchronous",
    num_workers: int = 1,
    on_record: Callable[[dict[str, Any]], None] | None = None,
    on_tiles: Callable[[int], None] | None = None,
) -> list[dict[str, Any]]:
    """Run the jobs; records come back in the jobs' order (``on_record`` as each finishes).

    Parameters
    ----------
    jobs : sequence of Job
    scheduler : str or distributed.Client
    num_workers : int
    on_record : callable, optional
        Called with each record as its job finishes.

    Returns
    -------
    list of dict
        One record per job, in order.

    Examples
    --------
    >>> from dynmtf import mtf
    >>> m = mtf.Motion(1.0, mtf.Linear(5.0))
    >>> recs = run_batch([Job(f"no{i}.tif", f"o{i}.tif", None, m, {}) for i in range(2)])
    >>> [r["status"] for r in recs]
    ['failed', 'failed']
    """
    import dask
    from dask.callbacks import Callback

    planned = plan_jobs(jobs)
    records: list[dict[str, Any] | None] = [None] * len(planned)

    def done(i: int, rec: dict[str, Any]) -> None:
        records[i] = rec
        if on_record is not None:
            on_record(rec)

    on_this_machine = not hasattr(scheduler, "submit") or (
        type(getattr(scheduler, "cluster", None)).__name__ == "LocalCluster"
    )
    if num_workers > 1 and on_this_machine:
        # k jobs at once on this machine share its cores (FFT workers, numba threads)
        share = max(1, (os.cpu_count() or 1) // num_workers)
        planned = [(dataclasses.replace(j, threads=share), r) for j, r in planned]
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
#: Record statuses: restored, resumed, failed, not started after an interrupt (cancelled),
#: running when the run was interrupted, and inputs that are dynmtf's own outputs.
STATUSES = ("ok", "skipped", "failed", "cancelled", "interrupted", "ignored")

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
    "model",
    "noise_input",
    "noise_output",
    "noise_ratio",
    "overshoot",
    "mtf_nyquist_x_before",
    "mtf_nyquist_x_after",
    "mtf_nyquist_y_before",
    "mtf_nyquist_y_after",
    *EDGE_COLUMNS,
    "preview",
    "notes",
)


def write_reports(
    out_dir: Path, records: Sequence[dict[str, Any]], meta: dict[str, Any]
) -> tuple[Path, Path]:
    """``report.json`` (run metadata + every record) and ``report.csv`` (one row a file).

    A record that is not ``ok`` this time (skipped on resume, interrupted, failed) carries
    the last ``ok`` record of the same output from earlier reports (``previous``), and the
    records of earlier runs for files this run did not touch are kept under ``earlier``:
    rerunning loses nothing.

    Parameters
    ----------
    out_dir : Path
    records : sequence of dict
    meta : dict
        The run's metadata.

    Returns
    -------
    (Path, Path)
        ``report.json`` and ``report.csv``.

    Examples
    --------
    >>> import json, tempfile
    >>> from pathlib import Path
    >>> d = Path(tempfile.mkdtemp())
    >>> rec = {"input": "a.tif", "output": str(d / "a_r.tif"), "status": "failed", "error": "x"}
    >>> j, c = write_reports(d, [rec], {"tool": "dynmtf"})
    >>> json.loads(j.read_text())["files"][0]["status"], c.name
    ('failed', 'report.csv')
    """
    jpath, cpath = out_dir / "report.json", out_dir / "report.csv"
    previous: dict[str, Any] = {}
    old_files: list[dict[str, Any]] = []
    if jpath.exists():
        try:
            old = json.loads(jpath.read_text())
            old_files = [
                r for r in [*old.get("files", []), *old.get("earlier", [])] if isinstance(r, dict)
            ]
            for r in old_files:
                prev = r.get("previous") if r.get("status") != "ok" else r
                if prev and prev.get("status") == "ok":
                    previous[str(r.get("output"))] = prev
        except (OSError, ValueError, AttributeError):
            old_files = []
    recs = []
    for r in records:
        r = dict(r)
        if r.get("status") != "ok" and str(r.get("output")) in previous:
            r["previous"] = previous[str(r["output"])]  # a skip, or a redo that did not finish
        recs.append(r)
    counts = {s: sum(r.get("status") == s for r in recs) for s in STATUSES}
    # records of earlier runs for outputs this run did not touch: never lost
    here = {str(r.get("output")) for r in recs} | {str(r.get("input")) for r in recs}
    earlier = [
        r for r in old_files if str(r.get("output")) not in here and str(r.get("input")) not in here
    ]
    doc = {**meta, "counts": counts, "files": recs, "earlier": earlier}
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
        for k in ("parameters", "model", "shape", "notes"):
            if not isinstance(row[k], str):
                row[k] = json.dumps(row[k], default=str)
        w.writerow(row)
    atomic_text(cpath, buf.getvalue())
    return jpath, cpath
