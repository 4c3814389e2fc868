"""Writing: atomic whole-frame writes and a streaming writer for frames written band by band.

Writes go to a hidden temporary file in the output's directory (``.NAME.XXXXXXXX.tmp.EXT``)
renamed onto the output only once complete; on any exception it is removed. An input is
never overwritten, an existing output only with ``overwrite=True``.
"""

from __future__ import annotations

import contextlib
import os
import uuid
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from .errors import FrameIOError, PathLike
from .frame import Frame, WriteReport
from .oiio import (
    _ALLOW_OIIO,
    _DENY_KEYS,
    _DENY_PREFIXES,
    _NP_TYPE,
    _OIIO_TYPE,
    _drain_global_error,
    _oiio,
)
from .provenance import PROVENANCE_ATTR, _provenance_json, _version
from .tiff import PROVENANCE_TAG, GeoTag, _append_tiff_tags

__all__ = ["StreamingWriter", "write_frame"]


def _resolve_dtype(dtype: Any, like: Frame | None, path: Path) -> np.dtype:
    if dtype is None:
        dt = like.dtype if like is not None else np.dtype(np.float32)
    else:
        try:
            dt = np.dtype(_NP_TYPE.get(dtype, dtype) if isinstance(dtype, str) else dtype)
        except TypeError:
            raise FrameIOError(path, f"unknown output dtype {dtype!r}") from None
    dt = np.dtype(dt)
    if dt not in _OIIO_TYPE:
        raise FrameIOError(
            path,
            f"unsupported output dtype {dt} (use one of "
            f"{', '.join(sorted(str(d) for d in _OIIO_TYPE))})",
        )
    return dt


def _convert(pixels: np.ndarray, dt: np.dtype) -> tuple[np.ndarray, int, int]:
    """Convert float pixels in native scale to dt, counting clipped / non-finite samples."""
    src = np.asarray(pixels)
    if dt.kind == "f" and dt.itemsize >= 4:
        return np.ascontiguousarray(src, dtype=dt), 0, 0
    finite = np.isfinite(src)
    nonfinite = int(src.size - np.count_nonzero(finite))
    if dt.kind == "f":  # half: clip finite values to its range, keep NaN/inf
        hmax = float(np.finfo(np.float16).max)
        clipped = int(np.count_nonzero(finite & (np.abs(src) > hmax)))
        out = np.where(finite, np.clip(src, -hmax, hmax), src).astype(np.float16)
        return np.ascontiguousarray(out), clipped, 0
    info = np.iinfo(dt)
    # float32 holds every integer of 16 bits and fewer exactly; wider types need float64
    work = np.float32 if dt.itemsize <= 2 and src.dtype.itemsize <= 4 else np.float64
    vals = np.where(finite, src, 0).astype(work, copy=False)
    np.rint(vals, out=vals)
    clipped = int(np.count_nonzero(vals < info.min) + np.count_nonzero(vals > info.max))
    np.clip(vals, info.min, info.max, out=vals)
    return np.ascontiguousarray(vals.astype(dt)), clipped, nonfinite


def _protect(path: Path, like: Frame | None, protect: Iterable[PathLike]) -> None:
    sources = [Path(p) for p in protect]
    if like is not None and like.source is not None:
        sources.append(like.source)
    for src in sources:
        try:
            same = path.exists() and src.exists() and os.path.samefile(path, src)
        except OSError:
            same = False
        if same or path.resolve() == src.resolve():
            raise FrameIOError(path, f"refusing to overwrite the input {src}")


def _build_spec(
    path: Path,
    shape: tuple[int, ...],
    dt: np.dtype,
    like: Frame | None,
    provenance: Mapping[str, Any] | None,
    metadata: Mapping[str, Any] | None,
    compression: str | None,
    tile: tuple[int, int] | None,
    bigtiff: bool | None,
    fmt: str,
):
    oiio = _oiio()
    h, w = int(shape[0]), int(shape[1])
    nch = 1 if len(shape) == 2 else int(shape[2])
    spec = oiio.ImageSpec(w, h, nch, _OIIO_TYPE[dt])
    if like is not None and like.channels and len(like.channels) == nch and like.kind == "oiio":
        spec.channelnames = tuple(like.channels)
    if like is not None:
        for key, value in like.metadata.items():
            if key in _DENY_KEYS or key.startswith("raw:"):
                continue
            if key.startswith(_DENY_PREFIXES) and key not in _ALLOW_OIIO:
                continue
            _set_attr(spec, key, value)
        if compression is None and like.format == fmt and "compression" in like.metadata:
            compression = str(like.metadata["compression"])
    for key, value in (metadata or {}).items():
        _set_attr(spec, key, value)
    if compression is not None:
        spec.attribute("compression", compression)
    spec.attribute("Software", f"dynmtf {_version()}")
    spec.attribute(PROVENANCE_ATTR, _provenance_json(provenance))
    if fmt == "tiff":
        spec.attribute("tiff:write_exif", 0)
        nbytes = h * w * nch * dt.itemsize
        if bigtiff or (bigtiff is None and nbytes > 3_800_000_000):
            spec.attribute("tiff:bigtiff", 1)
    if tile is not None:
        spec.tile_height, spec.tile_width = int(tile[0]), int(tile[1])
        spec.tile_depth = 1
    return spec


def _set_attr(spec, key: str, value: Any) -> None:
    if isinstance(value, bool):
        spec.attribute(key, int(value))
    elif isinstance(value, int | float | str):
        spec.attribute(key, value)
    elif isinstance(value, np.ndarray | tuple | list):
        arr = np.asarray(value)
        if arr.dtype.kind == "f":
            spec.attribute(
                key, _oiio().TypeDesc(f"float[{arr.size}]"), tuple(float(v) for v in arr.ravel())
            )
        elif arr.dtype == np.uint8:
            spec.attribute(key, _oiio().TypeDesc(f"uint8[{arr.size}]"), arr.ravel())
        elif arr.dtype.kind in "iu":
            spec.attribute(
                key, _oiio().TypeDesc(f"int[{arr.size}]"), tuple(int(v) for v in arr.ravel())
            )
    # other types (None, dicts, ...) are not image attributes: skipped


class _AtomicTarget:
    """A temporary file next to ``path`` that becomes ``path`` on commit."""

    def __init__(self, path: Path, overwrite: bool) -> None:
        self.path = path
        self.overwrite = overwrite
        parent = path.parent
        if not parent.is_dir():
            raise FrameIOError(path, f"output directory {parent} does not exist")
        if path.is_dir():
            raise FrameIOError(path, "is a directory")
        if path.exists() and not overwrite:
            raise FrameIOError(path, "output exists; pass overwrite=True to replace it")
        self.tmp = parent / f".{path.stem}.{uuid.uuid4().hex[:8]}.tmp{path.suffix}"

    def commit(self) -> None:
        with self.tmp.open("rb+") as fh:
            os.fsync(fh.fileno())
        if self.overwrite:
            os.replace(self.tmp, self.path)
        else:
            try:  # no-clobber: link fails if the output appeared meanwhile
                os.link(self.tmp, self.path)
            except FileExistsError:
                raise FrameIOError(
                    self.path, "output exists; pass overwrite=True to replace it"
                ) from None
            except OSError:  # filesystem without hard links
                if self.path.exists():
                    raise FrameIOError(
                        self.path, "output exists; pass overwrite=True to replace it"
                    ) from None
                os.replace(self.tmp, self.path)
            with contextlib.suppress(FileNotFoundError):
                self.tmp.unlink()

    def discard(self) -> None:
        with contextlib.suppress(OSError):
            self.tmp.unlink()


def _create_output(path: Path):
    oiio = _oiio()
    out = oiio.ImageOutput.create(str(path))
    if out is None:
        raise FrameIOError(path, f"cannot write: {_drain_global_error() or 'unknown format'}")
    return out


def _open_output(out, target: _AtomicTarget, spec, dt: np.dtype):
    if spec.tile_width and not out.supports("tiles"):
        raise FrameIOError(target.path, f"format {out.format_name()} cannot write tiles")
    if not out.open(str(target.tmp), spec):
        raise FrameIOError(target.path, f"cannot open for writing: {out.geterror()}")
    got = np.dtype(_NP_TYPE.get(str(out.spec().format), np.float32))
    if got != dt:
        out.close()
        out.geterror()
        raise FrameIOError(
            target.path,
            f"format {out.format_name()} cannot store {dt} samples "
            f"(it would write {got}); choose another dtype or "
            f"format",
        )


def _post_tags(
    path: Path, fmt: str, like: Frame | None, shape: tuple[int, ...], provenance_json: str
) -> list[str]:
    """Append GeoTIFF + provenance tags to a TIFF just written; return notes."""
    notes: list[str] = []
    geo = dict(like.geotiff) if like is not None else {}
    if geo and like is not None and like.pixels.shape[:2] != tuple(shape[:2]):
        notes.append(
            f"GeoTIFF tags not copied: frame shape {tuple(shape[:2])} differs from "
            f"the source's {like.pixels.shape[:2]}"
        )
        geo = {}
    if fmt != "tiff":
        if geo:
            notes.append(f"GeoTIFF tags not written: format {fmt} cannot hold them")
        return notes
    data = provenance_json.encode("utf-8") + b"\x00"
    tags = [*geo.values(), GeoTag(PROVENANCE_TAG, 2, len(data), data, "<", provenance_json)]
    _append_tiff_tags(path, tags)
    return notes


def write_frame(
    path: PathLike,
    pixels: np.ndarray,
    *,
    like: Frame | None = None,
    dtype: Any = None,
    provenance: Mapping[str, Any] | None = None,
    overwrite: bool = False,
    metadata: Mapping[str, Any] | None = None,
    compression: str | None = None,
    tile: tuple[int, int] | None = None,
    bigtiff: bool | None = None,
    protect: Iterable[PathLike] = (),
) -> WriteReport:
    """Write a frame atomically with OpenImageIO.

    Parameters
    ----------
    path : str or path-like
        Output; the format follows the extension.
    pixels : array_like, (H, W) or (H, W, C)
        In the native scale of the output type (0..65535 for uint16, ...).
        Integer outputs are rounded and clipped (counted in the report).
    like : Frame, optional
        Source frame: its type (unless ``dtype``), attributes (resolution,
        orientation, description, colour space, ...) and GeoTIFF tags (if the
        shape matches) are carried; its file is never overwritten.
    dtype : numpy dtype or OIIO type name, optional
        Output sample type; default ``like.dtype`` or float32. A format that
        cannot store it (e.g. JPEG uint16, FITS uint16) is an error.
    provenance : mapping, optional
        Recorded in the output (see the module docstring), with the tool
        version. Dataclasses (e.g. an ``mtf.Motion``) are serialised field by field.
    overwrite : bool
        Replace an existing output (never an input).
    metadata : mapping, optional
        Extra attributes (OIIO names), applied after those of ``like``.
    compression : str, optional
        OIIO compression name ("none", "zip", "lzw", ...); default: the
        source's for the same format, else OIIO's default.
    tile : (tile_height, tile_width), optional
        Write a tiled file (TIFF, EXR).
    bigtiff : bool, optional
        Force (True) or forbid (False) BigTIFF; default: only when needed.
    protect : iterable of paths
        More inputs that must not be overwritten.

    Returns
    -------
    WriteReport

    Examples
    --------
    >>> import tempfile, numpy as np
    >>> from pathlib import Path
    >>> p = Path(tempfile.mkdtemp()) / "out.tif"
    >>> r = write_frame(p, np.array([[-5.0, 70000.0]]), dtype="uint16")
    >>> r.clipped, r.dtype
    (2, dtype('uint16'))
    >>> write_frame(p, np.zeros((2, 2)))
    Traceback (most recent call last):
    ...
    dynmtf.io.errors.FrameIOError: .../out.tif: output exists; pass overwrite=True to replace it
    """
    path = Path(path)
    arr = np.asarray(pixels)
    if arr.ndim not in (2, 3) or arr.size == 0 or (arr.ndim == 3 and arr.shape[2] < 1):
        raise FrameIOError(
            path, f"pixels must be a non-empty (H, W) or (H, W, C) array, got shape {arr.shape}"
        )
    if arr.dtype.kind not in "biuf":
        raise FrameIOError(path, f"pixels must be numeric, got dtype {arr.dtype}")
    dt = _resolve_dtype(dtype, like, path)
    _protect(path, like, protect)
    target = _AtomicTarget(path, overwrite)
    out = _create_output(path)
    fmt = out.format_name()
    prov = _provenance_json(provenance)
    spec = _build_spec(
        path, arr.shape, dt, like, provenance, metadata, compression, tile, bigtiff, fmt
    )
    data, clipped, nonfinite = _convert(arr, dt)
    if data.ndim == 2:
        data = data[..., None]  # OIIO writes a 2-D array transposed: always pass (H, W, C)
    try:
        _open_output(out, target, spec, dt)
        ok = out.write_image(data)
        err = out.geterror()
        closed = out.close()
        err = err or out.geterror()
        if not ok or not closed or err:
            raise FrameIOError(path, f"write failed: {err or 'unknown error'}")
        notes = _post_tags(target.tmp, fmt, like, arr.shape, prov)
        target.commit()
    except BaseException:
        with contextlib.suppress(Exception):
            out.close()
            out.geterror()
        target.discard()
        raise
    return WriteReport(path, dt, clipped, nonfinite, tuple(notes))


class StreamingWriter:
    """Write a frame band by band (scanlines), atomically.

    Parameters
    ----------
    path : str or path-like
    shape : (H, W) or (H, W, C)
    like, dtype, provenance, overwrite, metadata, compression, bigtiff, protect
        As for :func:`write_frame`.

    Notes
    -----
    Bands must come in order from the top (``write_rows`` checks ``y0``). On
    leaving the ``with`` block normally, all rows must have been written; the
    file is then closed, tagged and renamed onto ``path`` and :attr:`report`
    is set. On an exception (or :meth:`abort`) the temporary file is removed
    and nothing appears at ``path``.

    Examples
    --------
    >>> with StreamingWriter("out.tif", (H, W), like=frame) as w:  # doctest: +SKIP
    ...     for y0 in range(0, H, 256):
    ...         w.write_rows(restored_band(y0), y0=y0)
    """

    def __init__(
        self,
        path: PathLike,
        shape: tuple[int, ...],
        *,
        like: Frame | None = None,
        dtype: Any = None,
        provenance: Mapping[str, Any] | None = None,
        overwrite: bool = False,
        metadata: Mapping[str, Any] | None = None,
        compression: str | None = None,
        bigtiff: bool | None = None,
        protect: Iterable[PathLike] = (),
    ) -> None:
        self.path = Path(path)
        shape = tuple(int(s) for s in shape)
        if len(shape) not in (2, 3) or min(shape) < 1:
            raise FrameIOError(self.path, f"shape must be (H, W) or (H, W, C), got {shape}")
        self.shape = shape
        self.dtype = _resolve_dtype(dtype, like, self.path)
        self._like = like
        self._args = (like, provenance, metadata, compression, None, bigtiff)
        self._prov = _provenance_json(provenance)
        self._protect = tuple(protect)
        self._overwrite = overwrite
        self._out = None
        self._target: _AtomicTarget | None = None
        self.rows_written = 0
        self.clipped = 0
        self.nonfinite = 0
        self.report: WriteReport | None = None

    def open(self) -> StreamingWriter:
        """Open the temporary output (called by ``__enter__``)."""
        if self._out is not None:
            raise FrameIOError(self.path, "StreamingWriter is already open")
        _protect(self.path, self._like, self._protect)
        self._target = _AtomicTarget(self.path, self._overwrite)
        out = _create_output(self.path)
        self._fmt = out.format_name()
        like, provenance, metadata, compression, tile, bigtiff = self._args
        spec = _build_spec(
            self.path,
            self.shape,
            self.dtype,
            like,
            provenance,
            metadata,
            compression,
            tile,
            bigtiff,
            self._fmt,
        )
        try:
            _open_output(out, self._target, spec, self.dtype)
        except BaseException:
            self._target.discard()
            raise
        self._out = out
        return self

    def __enter__(self) -> StreamingWriter:
        return self.open()

    def write_rows(self, rows: np.ndarray, y0: int | None = None) -> None:
        """Write the next band ``rows`` (shape (n, W) or (n, W, C)), native scale."""
        if self._out is None:
            raise FrameIOError(self.path, "StreamingWriter is not open")
        rows = np.asarray(rows)
        if y0 is not None and y0 != self.rows_written:
            raise FrameIOError(
                self.path,
                f"bands must be written in order: expected y0={self.rows_written}, got {y0}",
            )
        want = (self.shape[1], *self.shape[2:])
        if rows.ndim == len(self.shape) - 1:  # a single row
            rows = rows[None]
        if rows.shape[1:] != want:
            raise FrameIOError(
                self.path, f"band of shape {rows.shape} does not match the frame {self.shape}"
            )
        n = rows.shape[0]
        if self.rows_written + n > self.shape[0]:
            raise FrameIOError(
                self.path,
                f"band of {n} rows at y0={self.rows_written} goes past "
                f"the frame height {self.shape[0]}",
            )
        # converted and written in chunks of ~8 MiB: a band's temporaries stay small
        step = max(1, (8 << 20) // max(1, rows[0].size * 4))
        for i in range(0, n, step):
            data, clipped, nonfinite = _convert(rows[i : i + step], self.dtype)
            if data.ndim == 2:
                data = data[..., None]
            y, m = self.rows_written, data.shape[0]
            ok = self._out.write_scanlines(y, y + m, 0, data)
            err = self._out.geterror()
            if not ok or err:
                raise FrameIOError(self.path, f"writing rows {y}:{y + m} failed: {err or 'error'}")
            self.rows_written += m
            self.clipped += clipped
            self.nonfinite += nonfinite

    def close(self) -> WriteReport:
        """Finish: all rows must be written; commit the file and return the report."""
        if self.report is not None:
            return self.report
        if self._out is None or self._target is None:
            raise FrameIOError(self.path, "StreamingWriter is not open")
        try:
            if self.rows_written != self.shape[0]:
                raise FrameIOError(
                    self.path,
                    f"only {self.rows_written} of {self.shape[0]} rows "
                    f"were written; output discarded",
                )
            ok = self._out.close()
            err = self._out.geterror()
            self._out = None
            if not ok or err:
                raise FrameIOError(self.path, f"write failed: {err or 'close failed'}")
            notes = _post_tags(self._target.tmp, self._fmt, self._like, self.shape, self._prov)
            self._target.commit()
        except BaseException:
            self.abort()
            raise
        self.report = WriteReport(self.path, self.dtype, self.clipped, self.nonfinite, tuple(notes))
        return self.report

    def abort(self) -> None:
        """Close and delete the temporary file; nothing is written at ``path``."""
        if self._out is not None:
            with contextlib.suppress(Exception):
                self._out.close()
                self._out.geterror()
            self._out = None
        if self._target is not None:
            self._target.discard()

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is not None:
            self.abort()
            return
        self.close()
