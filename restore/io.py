"""Reading and writing frames: OpenImageIO for ordinary images, rawpy for camera RAW.

Conventions
-----------
* Pixels are ``float32`` arrays of shape ``(H, W)`` (one channel) or
  ``(H, W, C)``, **in the native scale of the source type**: 0..255 for
  ``uint8``, 0..65535 for ``uint16``, the stored values for float files. (A
  ``uint32``/``int32`` file above 2**24 loses precision in float32.)
* Pixels are returned as stored: the ``Orientation`` attribute is kept in the
  metadata and written back, never applied.
* Every failure (missing file, unknown format, truncated or corrupt data, a
  format that cannot hold the requested type, refused overwrite) raises one
  :class:`FrameIOError` whose message names the file and the reason.
  OpenImageIO never raises, so every call is checked through its return value
  *and* ``geterror()`` (some writers report a failure only there).
* Writes are atomic: the image is written to a hidden temporary file in the
  output's directory (``.NAME.XXXXXXXX.tmp.EXT``) which is renamed onto the
  output only once complete; on any exception the temporary file is removed.
  An input is never overwritten; an existing output only with
  ``overwrite=True``.
* GeoTIFF georeferencing tags (which OpenImageIO ignores) are read with
  tifffile and appended to the TIFF written by OpenImageIO by rewriting its
  first directory (the pixel data written by OpenImageIO are untouched).
* Provenance (tool version plus a caller's dict: motion, method, parameters)
  is stored as the attribute ``dynmtf:provenance`` (JSON) -- kept by EXR and
  PNG -- and, for TIFF (which drops custom attributes), in the private ASCII
  tag 65000; ``Software`` is set to ``dynmtf <version>``. :attr:`Frame.provenance`
  reads either back.

RAW files (by extension, see :data:`RAW_EXTENSIONS`) are decoded with rawpy:

* ``raw_mode="rgb"``: demosaiced *linear* RGB (black and white levels applied,
  camera white balance, camera colour space, no gamma, no auto-brightness,
  ``adjust_maximum_thr=0``, no flip), uint16 scale 0..65535.
* ``raw_mode="cfa"``: the visible Bayer/X-Trans mosaic normalised per pixel as
  ``(raw - black[colour]) / (white - black[colour])`` (0 = black, 1 = white),
  float32, with its :class:`CFA` description; :func:`split_cfa` /
  :func:`merge_cfa` give the planes of each CFA position.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import math
import os
import struct
import uuid
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np

__all__ = [
    "CFA",
    "GDAL_NODATA_TAG",
    "GEOTIFF_TAGS",
    "PROVENANCE_TAG",
    "RAW_EXTENSIONS",
    "Frame",
    "FrameIOError",
    "FrameInfo",
    "GeoTag",
    "Header",
    "StreamingWriter",
    "WriteReport",
    "header_frame",
    "merge_cfa",
    "probe",
    "read_frame",
    "read_header",
    "read_region",
    "split_cfa",
    "stored_provenance",
    "write_frame",
]

PathLike = str | os.PathLike[str]

#: File extensions decoded with rawpy (lower case, with the dot).
RAW_EXTENSIONS = frozenset(
    ".3fr .ari .arw .bay .cr2 .cr3 .crw .dcr .dng .erf .fff .iiq .k25 .kdc .mef .mos .mrw "
    ".nef .nrw .orf .pef .raf .raw .rw2 .rwl .sr2 .srf .srw .x3f".split()
)

#: TIFF tags carried across as georeferencing (GeoTIFF, GDAL metadata/nodata, RPCs).
GEOTIFF_TAGS = frozenset({33550, 33920, 33922, 34264, 34735, 34736, 34737, 42112, 42113, 50844})

#: GDAL's nodata tag (ASCII, the fill value as text).
GDAL_NODATA_TAG = 42113

#: Private TIFF tag (ASCII, JSON) holding the provenance in TIFF outputs.
PROVENANCE_TAG = 65000

PROVENANCE_ATTR = "dynmtf:provenance"

_TIFF_EXT = frozenset({".tif", ".tiff", ".tx", ".env", ".sm", ".vsm"})

# numpy dtype <-> OpenImageIO type names
_OIIO_TYPE = {
    np.dtype(np.uint8): "uint8",
    np.dtype(np.int8): "int8",
    np.dtype(np.uint16): "uint16",
    np.dtype(np.int16): "int16",
    np.dtype(np.uint32): "uint",  # OIIO 3.2 does not parse "uint32" / "int32" (-> uint8)
    np.dtype(np.int32): "int",
    np.dtype(np.float16): "half",
    np.dtype(np.float32): "float",
    np.dtype(np.float64): "double",
}
_NP_TYPE = {v: k for k, v in _OIIO_TYPE.items()}
_NP_TYPE.update({"uint32": np.dtype(np.uint32), "int32": np.dtype(np.int32)})

# Attributes that describe the encoding of the source, not the image: never copied.
_DENY_PREFIXES = ("tiff:", "png:", "jpeg:", "jpeg2000:", "openexr:", "fits:", "oiio:", "Exif:")
_DENY_KEYS = frozenset(
    {"compression", "Compression", "planarconfig", "DateTime", "Software", PROVENANCE_ATTR}
)
_ALLOW_OIIO = frozenset({"oiio:ColorSpace", "oiio:Gamma"})


class FrameIOError(ValueError):
    """Reading or writing a frame failed; the message names the file and the reason."""

    def __init__(self, path: PathLike | None, reason: str) -> None:
        self.path = None if path is None else Path(path)
        self.reason = reason.strip() or "unknown error"
        super().__init__(f"{self.path}: {self.reason}" if self.path else self.reason)

    def __reduce__(self):  # picklable (dask/distributed ship exceptions between processes)
        return (type(self), (self.path, self.reason))


# --------------------------------------------------------------------------- data classes
@dataclass(frozen=True)
class GeoTag:
    """One TIFF tag copied verbatim: ``data`` is the raw value bytes in ``byteorder``.

    ``value`` is tifffile's decoded value (for display and tests).
    """

    code: int
    dtype: int
    count: int
    data: bytes
    byteorder: Literal["<", ">"]
    value: Any = None


@dataclass(frozen=True)
class CFA:
    """Colour filter array of a RAW frame.

    Attributes
    ----------
    pattern : ndarray of int, shape (P, Q)
        Colour index of each position of the repeating tile (2x2 Bayer, 6x6
        X-Trans), indexing ``colors``.
    colors : str
        Colour letter per index, e.g. ``"RGBG"`` (index 3 is the second green).
    black : tuple of float
        Black level per colour index, in raw units.
    white : float
        White (saturation) level in raw units.
    """

    pattern: np.ndarray
    colors: str
    black: tuple[float, ...]
    white: float

    def plane_names(self) -> list[str]:
        """Name of each plane of :func:`split_cfa`: colour letter + ``@row,col``."""
        p, q = self.pattern.shape
        return [f"{self.colors[self.pattern[i, j]]}@{i},{j}" for i in range(p) for j in range(q)]


@dataclass
class Frame:
    """A frame read from a file.

    Attributes
    ----------
    pixels : ndarray of float32, (H, W) or (H, W, C)
        In the native scale of ``dtype`` (e.g. 0..65535 for uint16).
    dtype : numpy.dtype
        Type of the source samples; :func:`write_frame` with ``like=frame``
        writes this type. For RAW ``"cfa"`` frames it is float32 (the
        normalised mosaic), for ``"rgb"`` frames uint16.
    metadata : dict
        Image attributes (OpenImageIO names: ``ImageDescription``,
        ``Orientation``, ``XResolution``, ...; ``raw:*`` for RAW).
    geotiff : dict of int to GeoTag
        Georeferencing tags of a TIFF source (empty otherwise).
    source : Path or None
    kind : {"oiio", "raw"}
    format : str
        OpenImageIO format name (``"tiff"``, ``"png"``, ``"openexr"``, ...) or ``"raw"``.
    channels : tuple of str
        Channel names.
    cfa : CFA or None
        For RAW frames read with ``raw_mode="cfa"``.
    """

    pixels: np.ndarray
    dtype: np.dtype
    metadata: dict[str, Any] = field(default_factory=dict)
    geotiff: dict[int, GeoTag] = field(default_factory=dict)
    source: Path | None = None
    kind: Literal["oiio", "raw"] = "oiio"
    format: str = ""
    channels: tuple[str, ...] = ()
    cfa: CFA | None = None

    @property
    def shape(self) -> tuple[int, ...]:
        return tuple(self.pixels.shape)

    @property
    def nchannels(self) -> int:
        return 1 if self.pixels.ndim == 2 else int(self.pixels.shape[2])

    @property
    def provenance(self) -> dict[str, Any] | None:
        """The provenance recorded by dynmtf in the source file, if any."""
        return _parse_provenance(self.metadata.get(PROVENANCE_ATTR))

    @property
    def nodata(self) -> float | None:
        """The fill value of missing pixels declared by the file (GDAL_NODATA), if any."""
        return _parse_nodata(self.geotiff.get(GDAL_NODATA_TAG))


@dataclass(frozen=True)
class FrameInfo:
    """What :func:`probe` tells about a file without reading its pixels."""

    path: Path
    shape: tuple[int, ...]
    dtype: np.dtype
    channels: tuple[str, ...]
    kind: Literal["oiio", "raw"]
    format: str
    tile: tuple[int, int] | None  # (tile_height, tile_width) or None for scanline files
    subimages: int = 1


@dataclass(frozen=True)
class WriteReport:
    """Outcome of a write.

    ``clipped`` counts the samples (pixel x channel values) that were outside
    the range of an integer (or half) output type and were clipped to it;
    ``nonfinite`` the NaN/inf samples written as 0 into an integer output
    (kept as they are in float outputs). ``notes`` lists what could not be
    carried (e.g. GeoTIFF tags into a PNG).
    """

    path: Path
    dtype: np.dtype
    clipped: int = 0
    nonfinite: int = 0
    notes: tuple[str, ...] = ()


# --------------------------------------------------------------------------- helpers
def _oiio():
    import OpenImageIO as oiio

    return oiio


def _drain_global_error() -> str:
    return _oiio().geterror() or ""


def _version() -> str:
    try:
        from importlib.metadata import version

        return version("dynmtf")
    except Exception:  # pragma: no cover - not installed
        return "unknown"


def _is_raw(path: Path, kind: str) -> bool:
    if kind == "raw":
        return True
    if kind == "oiio":
        return False
    if kind != "auto":
        raise ValueError(f"kind must be 'auto', 'oiio' or 'raw', got {kind!r}")
    return path.suffix.lower() in RAW_EXTENSIONS


def _check_readable(path: Path) -> None:
    if not path.exists():
        raise FrameIOError(path, "no such file")
    if path.is_dir():
        raise FrameIOError(path, "is a directory, not an image file")
    if not os.access(path, os.R_OK):
        raise FrameIOError(path, "permission denied")


def _open_input(path: Path):
    oiio = _oiio()
    _check_readable(path)
    inp = oiio.ImageInput.open(str(path))
    if inp is None:
        raise FrameIOError(path, f"cannot open: {_drain_global_error() or 'unknown format'}")
    return inp


def _spec_dtype(spec) -> np.dtype:
    fmts = [str(f) for f in spec.channelformats] or [str(spec.format)]
    if len(set(fmts)) > 1:  # mixed per-channel types (EXR): read all as the widest float
        return np.dtype(np.float32)
    try:
        return _NP_TYPE[fmts[0]]
    except KeyError:
        return np.dtype(np.float32)


def _attribs(spec) -> dict[str, Any]:
    return {p.name: p.value for p in spec.extra_attribs}


def _squeeze(a: np.ndarray) -> np.ndarray:
    return a[..., 0] if a.ndim == 3 and a.shape[2] == 1 else a


def _is_tiff_file(path: Path) -> bool:
    try:
        with path.open("rb") as fh:
            head = fh.read(4)
    except OSError:
        return False
    return head in (b"II*\x00", b"MM\x00*", b"II+\x00", b"MM\x00+")


_ITEMSIZE = {1: 1, 2: 1, 3: 2, 4: 4, 5: 8, 6: 1, 7: 1, 8: 2, 9: 4, 10: 8, 11: 4, 12: 8, 13: 4}
_ITEMSIZE.update({16: 8, 17: 8, 18: 8})
_SWAPUNIT = {5: 4, 10: 4}  # rationals swap each 32-bit half


def _read_tiff_tags(path: Path, codes: Iterable[int]) -> dict[int, GeoTag]:
    """Raw bytes of the given tags in the first IFD of a TIFF (tifffile)."""
    import tifffile

    wanted = set(codes)
    out: dict[int, GeoTag] = {}
    try:
        with tifffile.TiffFile(path) as tif:
            bo = tif.byteorder
            page = tif.pages.first if hasattr(tif.pages, "first") else tif.pages[0]
            fh = tif.filehandle
            for tag in page.tags.values():
                if tag.code not in wanted:
                    continue
                dtype = int(tag.dtype)
                nbytes = tag.count * _ITEMSIZE.get(dtype, 1)
                fh.seek(tag.valueoffset)
                data = fh.read(nbytes)
                if len(data) != nbytes:
                    raise FrameIOError(path, f"TIFF tag {tag.code} is truncated")
                value = tag.value
                if isinstance(value, bytes | str) or not hasattr(value, "__len__"):
                    pass
                else:
                    value = tuple(np.asarray(value).ravel().tolist())
                out[tag.code] = GeoTag(tag.code, dtype, int(tag.count), data, bo, value)
    except FrameIOError:
        raise
    except Exception as exc:
        raise FrameIOError(path, f"cannot read TIFF tags with tifffile: {exc}") from None
    return out


def _swap(data: bytes, dtype: int) -> bytes:
    unit = _SWAPUNIT.get(dtype, _ITEMSIZE.get(dtype, 1))
    if unit == 1:
        return data
    arr = np.frombuffer(data, dtype=f"<u{unit}")
    return arr.byteswap().tobytes()


def _append_tiff_tags(path: Path, tags: Iterable[GeoTag]) -> None:
    """Add (or replace) tags in the first IFD of a TIFF written by someone else.

    A new first directory (old entries + the new ones, sorted) is written at
    the end of the file and the header is pointed at it; the old directory
    becomes unreferenced. Offsets in the old entries stay valid because no
    byte before the end of the file moves.
    """
    tags = list(tags)
    if not tags:
        return
    with path.open("r+b") as fh:
        head = fh.read(16)
        bo = "<" if head[:2] == b"II" else ">"
        magic = struct.unpack(bo + "H", head[2:4])[0]
        big = magic == 43
        if magic not in (42, 43):
            raise FrameIOError(path, "not a TIFF file; cannot add tags")
        cnt_fmt, off_fmt, esize, inline = ("Q", "Q", 20, 8) if big else ("H", "I", 12, 4)
        ifd0 = struct.unpack(bo + off_fmt, head[8:16] if big else head[4:8])[0]
        fh.seek(ifd0)
        n = struct.unpack(bo + cnt_fmt, fh.read(struct.calcsize(cnt_fmt)))[0]
        raw = fh.read(n * esize)
        next_ifd = fh.read(struct.calcsize(off_fmt))
        entries = {
            struct.unpack(bo + "H", raw[i : i + 2])[0]: raw[i : i + esize]
            for i in range(0, n * esize, esize)
        }
        fh.seek(0, os.SEEK_END)
        for tag in tags:
            data = tag.data if tag.byteorder == bo else _swap(tag.data, tag.dtype)
            if len(data) <= inline:
                value = data.ljust(inline, b"\x00")
            else:
                pos = fh.tell()
                if pos % 2:
                    fh.write(b"\x00")
                    pos += 1
                fh.write(data)
                value = struct.pack(bo + off_fmt, pos)
            cfmt = "Q" if big else "I"
            entries[tag.code] = (
                struct.pack(bo + "HH" + cfmt, tag.code, tag.dtype, tag.count) + value
            )
        pos = fh.tell()
        pad = (-pos) % (8 if big else 2)
        fh.write(b"\x00" * pad)
        new_ifd = pos + pad
        fh.write(struct.pack(bo + cnt_fmt, len(entries)))
        for code in sorted(entries):
            fh.write(entries[code])
        fh.write(next_ifd)
        fh.seek(8 if big else 4)
        fh.write(struct.pack(bo + off_fmt, new_ifd))
        fh.flush()
        os.fsync(fh.fileno())


def _jsonable(obj: Any) -> Any:
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        out = {"type": type(obj).__name__}
        for f in dataclasses.fields(obj):
            out[f.name] = _jsonable(getattr(obj, f.name))
        return out
    if isinstance(obj, Mapping):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple | set | frozenset):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        if obj.size <= 4096:
            return _jsonable(obj.tolist())
        return f"<array shape={obj.shape} dtype={obj.dtype}>"
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return repr(obj)
    if obj is None or isinstance(obj, bool | int | float | str):
        return obj
    if isinstance(obj, os.PathLike):
        return os.fspath(obj)
    if hasattr(obj, "t") and hasattr(obj, "x") and hasattr(obj, "y"):  # mtf.Trajectory
        return {
            "type": type(obj).__name__,
            "t": _jsonable(obj.t),
            "x": _jsonable(obj.x),
            "y": _jsonable(obj.y),
        }
    return repr(obj)


def _parse_provenance(text: Any) -> dict[str, Any] | None:
    if not isinstance(text, str):
        return None
    try:
        out = json.loads(text)
    except json.JSONDecodeError:
        return None
    return out if isinstance(out, dict) else None


def _parse_nodata(tag: GeoTag | None) -> float | None:
    if tag is None:
        return None
    raw = tag.value if isinstance(tag.value, str) else tag.data.decode("latin-1")
    text = raw.strip("\x00 \t\r\n")
    try:
        return float(text)
    except ValueError:
        return None  # GDAL writes numbers; anything else declares nothing usable


def _provenance_json(provenance: Mapping[str, Any] | None) -> str:
    body = {"tool": "dynmtf", "version": _version()}
    if provenance:
        body.update(_jsonable(dict(provenance)))
    return json.dumps(body, sort_keys=True, separators=(",", ":"), allow_nan=False)


def stored_provenance(provenance: Mapping[str, Any] | None) -> dict[str, Any]:
    """``provenance`` as :func:`write_frame` stores it (JSON types, the version added): what
    :attr:`Frame.provenance` and :func:`read_header` read back from the file."""
    return json.loads(_provenance_json(provenance))


# --------------------------------------------------------------------------- reading
def probe(path: PathLike, *, kind: Literal["auto", "oiio", "raw"] = "auto") -> FrameInfo:
    """Shape, type and channels of an image file without reading its pixels.

    Parameters
    ----------
    path : str or path-like
    kind : {"auto", "oiio", "raw"}
        ``"auto"`` decides by extension (:data:`RAW_EXTENSIONS` go to rawpy).

    Returns
    -------
    FrameInfo
        For RAW files, the shape of the demosaiced RGB frame ``(H, W, 3)`` of
        ``read_frame(path, raw_mode="rgb")`` and dtype uint16.
    """
    path = Path(path)
    if _is_raw(path, kind):
        with _raw_open(path) as raw:
            s = raw.sizes
            return FrameInfo(
                path,
                (int(s.height), int(s.width), 3),
                np.dtype(np.uint16),
                ("R", "G", "B"),
                "raw",
                "raw",
                None,
            )
    inp = _open_input(path)
    try:
        spec = inp.spec()
        n = 1
        while inp.seek_subimage(n, 0):
            n += 1
        inp.geterror()
        shape = (
            (spec.height, spec.width)
            if spec.nchannels == 1
            else (spec.height, spec.width, spec.nchannels)
        )
        tile = (spec.tile_height, spec.tile_width) if spec.tile_width else None
        return FrameInfo(
            path,
            shape,
            _spec_dtype(spec),
            tuple(spec.channelnames),
            "oiio",
            inp.format_name(),
            tile,
            n,
        )
    finally:
        inp.close()


@dataclass(frozen=True)
class Header:
    """What :func:`read_header` tells: the file's shape and type, its declared nodata value
    and the provenance dynmtf recorded in it (both None when absent)."""

    info: FrameInfo
    nodata: float | None
    provenance: dict[str, Any] | None


def read_header(path: PathLike, *, kind: Literal["auto", "oiio", "raw"] = "auto") -> Header:
    """Shape, type, nodata value and dynmtf provenance of a file, without its pixels.

    Parameters
    ----------
    path : str or path-like
    kind : {"auto", "oiio", "raw"}
        As for :func:`probe`.

    Returns
    -------
    Header

    Raises
    ------
    FrameIOError
        Missing, unreadable or corrupt file, unknown format.

    Examples
    --------
    >>> import tempfile, numpy as np
    >>> from pathlib import Path
    >>> p = Path(tempfile.mkdtemp()) / "a.tif"
    >>> _ = write_frame(p, np.zeros((4, 5), np.float32), provenance={"tool": "demo"})
    >>> h = read_header(p)
    >>> h.info.shape, h.nodata, h.provenance["tool"]
    ((4, 5), None, 'demo')
    """
    path = Path(path)
    info = probe(path, kind=kind)
    if info.kind == "raw":
        return Header(info, None, None)
    nodata = prov = None
    if info.format == "tiff" and _is_tiff_file(path):
        tags = _read_tiff_tags(path, {GDAL_NODATA_TAG, PROVENANCE_TAG})
        nodata = _parse_nodata(tags.get(GDAL_NODATA_TAG))
        tag = tags.get(PROVENANCE_TAG)
        prov = _parse_provenance(tag.value if tag is not None else None)
    if prov is None:
        inp = _open_input(path)
        try:
            prov = _parse_provenance(inp.spec().getattribute(PROVENANCE_ATTR))
        finally:
            inp.close()
    return Header(info, nodata, prov)


def header_frame(path: PathLike, *, raw_mode: Literal["rgb", "cfa"] = "rgb") -> Frame:
    """A :class:`Frame` with the file's type, metadata and georeferencing but no pixel data.

    For :class:`StreamingWriter` ``like=`` when the frame is too big to read: its
    ``pixels`` is a zero-copy broadcast of the right shape (no memory). RAW files cannot
    be read partially; they are decoded once and the pixels dropped.

    Parameters
    ----------
    path : str or path-like
    raw_mode : {"rgb", "cfa"}
        As for :func:`read_frame` (RAW files only).

    Returns
    -------
    Frame

    Examples
    --------
    >>> import tempfile, numpy as np
    >>> from pathlib import Path
    >>> p = Path(tempfile.mkdtemp()) / "a.tif"
    >>> _ = write_frame(p, np.zeros((4, 5), np.float32), metadata={"ImageDescription": "x"})
    >>> f = header_frame(p)
    >>> f.shape, f.dtype, f.metadata["ImageDescription"], f.pixels.strides
    ((4, 5), dtype('float32'), 'x', (0, 0))
    """
    path = Path(path)
    info = probe(path)
    if info.kind == "raw":
        f = read_frame(path, raw_mode=raw_mode)
        f.pixels = np.broadcast_to(np.float32(0), f.pixels.shape)
        return f
    inp = _open_input(path)
    try:
        meta = _attribs(inp.spec())
        fmt = inp.format_name()
    finally:
        inp.close()
    geo = _read_tiff_tags(path, GEOTIFF_TAGS) if fmt == "tiff" and _is_tiff_file(path) else {}
    pix = np.broadcast_to(np.float32(0), info.shape)
    return Frame(pix, info.dtype, meta, geo, path, "oiio", fmt, info.channels)


def read_frame(
    path: PathLike,
    *,
    raw_mode: Literal["rgb", "cfa"] = "rgb",
    kind: Literal["auto", "oiio", "raw"] = "auto",
) -> Frame:
    """Read a whole frame (first subimage) into a :class:`Frame`.

    Parameters
    ----------
    path : str or path-like
    raw_mode : {"rgb", "cfa"}
        For RAW files: demosaiced linear RGB (uint16 scale) or the
        black/white-normalised CFA mosaic with its :class:`CFA`.
    kind : {"auto", "oiio", "raw"}
        Decoder; ``"auto"`` by extension.

    Returns
    -------
    Frame

    Raises
    ------
    FrameIOError
        Missing, unreadable, truncated or corrupt file, unknown format.
    """
    path = Path(path)
    if raw_mode not in ("rgb", "cfa"):
        raise ValueError(f"raw_mode must be 'rgb' or 'cfa', got {raw_mode!r}")
    if _is_raw(path, kind):
        return _read_raw(path, raw_mode)
    inp = _open_input(path)
    try:
        spec = inp.spec()
        dtype = _spec_dtype(spec)
        data = inp.read_image(0, 0, 0, spec.nchannels, _OIIO_TYPE[dtype])
        err = inp.geterror()
        if data is None or err:
            raise FrameIOError(
                path, f"cannot read pixels (truncated or corrupt?): {err or 'read_image failed'}"
            )
        metadata = _attribs(spec)
        fmt = inp.format_name()
        channels = tuple(spec.channelnames)
    finally:
        inp.close()
    data = np.asarray(data)
    if data.ndim == 2:  # some readers return (H, W) for one channel
        data = data[..., None]
    pixels = np.ascontiguousarray(_squeeze(data), dtype=np.float32)
    geotiff: dict[int, GeoTag] = {}
    if fmt == "tiff" and _is_tiff_file(path):
        tags = _read_tiff_tags(path, GEOTIFF_TAGS | {PROVENANCE_TAG})
        prov = tags.pop(PROVENANCE_TAG, None)
        if prov is not None and isinstance(prov.value, str):
            metadata[PROVENANCE_ATTR] = prov.value
        geotiff = tags
    return Frame(pixels, dtype, metadata, geotiff, path, "oiio", fmt, channels)


def _raw_open(path: Path):
    import rawpy

    _check_readable(path)
    try:
        return rawpy.imread(str(path))
    except rawpy.LibRawError as exc:
        raise FrameIOError(path, f"rawpy cannot open: {type(exc).__name__}: {exc}") from None
    except OSError as exc:
        raise FrameIOError(path, f"rawpy cannot open: {exc}") from None


_FLIP_TO_ORIENTATION = {0: 1, 3: 3, 5: 8, 6: 6}


def _read_raw(path: Path, raw_mode: str) -> Frame:
    import rawpy

    with _raw_open(path) as raw:
        try:
            sizes = raw.sizes
            meta: dict[str, Any] = {
                "raw:color_desc": raw.color_desc.decode("ascii", "replace"),
                "raw:black_level_per_channel": tuple(float(b) for b in raw.black_level_per_channel),
                "raw:white_level": float(raw.white_level),
                "raw:camera_whitebalance": tuple(float(w) for w in raw.camera_whitebalance),
                "raw:raw_type": str(raw.raw_type),
                "Orientation": _FLIP_TO_ORIENTATION.get(int(sizes.flip), 1),
            }
            if raw_mode == "rgb":
                rgb = raw.postprocess(
                    gamma=(1, 1),
                    no_auto_bright=True,
                    output_bps=16,
                    use_camera_wb=True,
                    output_color=rawpy.ColorSpace.raw,
                    user_flip=0,
                    adjust_maximum_thr=0.0,
                )
                return Frame(
                    np.ascontiguousarray(rgb, dtype=np.float32),
                    np.dtype(np.uint16),
                    meta,
                    {},
                    path,
                    "raw",
                    "raw",
                    ("R", "G", "B"),
                )
            if raw.raw_type != rawpy.RawType.Flat:
                raise FrameIOError(
                    path, f"raw_mode='cfa' needs a CFA mosaic, this file holds {raw.raw_type}"
                )
            mosaic = raw.raw_image_visible.astype(np.float32)
            colors = raw.raw_colors_visible
            pattern = np.array(raw.raw_pattern, dtype=np.int64)
            black = np.asarray(raw.black_level_per_channel, dtype=np.float32)
            white = float(raw.white_level)
        except rawpy.LibRawError as exc:
            raise FrameIOError(path, f"rawpy cannot decode: {type(exc).__name__}: {exc}") from None
    scale = white - black
    if np.any(scale <= 0):
        raise FrameIOError(path, f"white level {white} not above black levels {black.tolist()}")
    norm = (mosaic - black[colors]) / scale[colors]
    desc = meta["raw:color_desc"]
    cfa = CFA(pattern, desc, tuple(float(b) for b in black), white)
    return Frame(
        np.ascontiguousarray(norm, dtype=np.float32),
        np.dtype(np.float32),
        meta,
        {},
        path,
        "raw",
        "raw",
        ("CFA",),
        cfa,
    )


def split_cfa(mosaic: np.ndarray, pattern: np.ndarray | CFA) -> np.ndarray:
    """Planes of a CFA mosaic, one per position of the repeating pattern.

    Parameters
    ----------
    mosaic : (H, W) array
    pattern : (P, Q) array or CFA

    Returns
    -------
    ndarray, shape (P*Q, ceil(H/P), ceil(W/Q))
        Plane ``k = i*Q + j`` is ``mosaic[i::P, j::Q]``; a plane shorter than
        the others (odd sizes) is padded by repeating its last row/column.
        Names: :meth:`CFA.plane_names`.
    """
    pat = pattern.pattern if isinstance(pattern, CFA) else np.asarray(pattern)
    mosaic = np.asarray(mosaic)
    if mosaic.ndim != 2 or pat.ndim != 2:
        raise ValueError(f"need a 2-D mosaic and pattern, got {mosaic.shape} and {pat.shape}")
    p, q = pat.shape
    h, w = mosaic.shape
    hh, ww = -(-h // p), -(-w // q)
    out = np.empty((p * q, hh, ww), dtype=mosaic.dtype)
    for i in range(p):
        for j in range(q):
            plane = mosaic[i::p, j::q]
            out[i * q + j] = np.pad(
                plane, ((0, hh - plane.shape[0]), (0, ww - plane.shape[1])), mode="edge"
            )
    return out


def merge_cfa(planes: np.ndarray, pattern: np.ndarray | CFA, shape: tuple[int, int]) -> np.ndarray:
    """Inverse of :func:`split_cfa`: interleave the planes into a mosaic of ``shape``."""
    pat = pattern.pattern if isinstance(pattern, CFA) else np.asarray(pattern)
    p, q = pat.shape
    h, w = shape
    planes = np.asarray(planes)
    if planes.ndim != 3 or planes.shape[0] != p * q:
        raise ValueError(f"need {p * q} planes for a {p}x{q} pattern, got shape {planes.shape}")
    out = np.empty((h, w), dtype=planes.dtype)
    for i in range(p):
        for j in range(q):
            dst = out[i::p, j::q]
            dst[...] = planes[i * q + j, : dst.shape[0], : dst.shape[1]]
    return out


def read_region(
    path: PathLike,
    y0: int,
    y1: int,
    x0: int,
    x1: int,
    *,
    kind: Literal["auto", "oiio", "raw"] = "auto",
    raw_mode: Literal["rgb", "cfa"] = "rgb",
) -> np.ndarray:
    """Read rows ``y0:y1`` and columns ``x0:x1`` without loading the whole file.

    Scanline files are read with ``read_scanlines(y0, y1)`` (only those rows
    are decoded), tiled files with ``read_tiles`` over the tile-aligned box
    around the region. RAW files cannot be decoded partially: the frame is
    decoded and sliced.

    Returns
    -------
    ndarray of float32, (y1-y0, x1-x0) or (y1-y0, x1-x0, C)
        Equal to ``read_frame(path).pixels[y0:y1, x0:x1]``.
    """
    path = Path(path)
    if _is_raw(path, kind):
        info = probe(path, kind="raw")
        _check_box(path, info.shape[0], info.shape[1], y0, y1, x0, x1)
        return read_frame(path, kind="raw", raw_mode=raw_mode).pixels[y0:y1, x0:x1].copy()
    inp = _open_input(path)
    try:
        spec = inp.spec()
        _check_box(path, spec.height, spec.width, y0, y1, x0, x1)
        typ = _OIIO_TYPE[_spec_dtype(spec)]
        nch = spec.nchannels
        if spec.tile_width:
            tw, th = spec.tile_width, spec.tile_height
            ax0, ay0 = (x0 // tw) * tw, (y0 // th) * th
            ax1 = min(-(-x1 // tw) * tw, spec.width)
            ay1 = min(-(-y1 // th) * th, spec.height)
            data = inp.read_tiles(
                0,
                0,
                spec.x + ax0,
                spec.x + ax1,
                spec.y + ay0,
                spec.y + ay1,
                spec.z,
                spec.z + max(spec.depth, 1),
                0,
                nch,
                typ,
            )
            err = inp.geterror()
            if data is None or err:
                raise FrameIOError(
                    path,
                    f"cannot read tiles of rows {y0}:{y1}, columns "
                    f"{x0}:{x1}: {err or 'read_tiles failed'}",
                )
            data = np.asarray(data).reshape(ay1 - ay0, ax1 - ax0, nch)
            data = data[y0 - ay0 : y1 - ay0, x0 - ax0 : x1 - ax0]
        else:
            data = inp.read_scanlines(0, 0, spec.y + y0, spec.y + y1, spec.z, 0, nch, typ)
            err = inp.geterror()
            if data is None or err:
                raise FrameIOError(
                    path, f"cannot read rows {y0}:{y1}: {err or 'read_scanlines failed'}"
                )
            data = np.asarray(data).reshape(y1 - y0, spec.width, nch)[:, x0:x1]
    finally:
        inp.close()
    return np.ascontiguousarray(_squeeze(data), dtype=np.float32)


def _check_box(path: Path, h: int, w: int, y0: int, y1: int, x0: int, x1: int) -> None:
    if not (0 <= y0 < y1 <= h and 0 <= x0 < x1 <= w):
        raise FrameIOError(
            path, f"region rows {y0}:{y1}, columns {x0}:{x1} is empty or outside the {h}x{w} image"
        )


# --------------------------------------------------------------------------- writing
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
    vals = np.where(finite, src, 0.0)
    vals = np.rint(vals.astype(np.float64, copy=False))
    clipped = int(np.count_nonzero(vals < info.min) + np.count_nonzero(vals > info.max))
    out = np.clip(vals, info.min, info.max).astype(dt)
    return np.ascontiguousarray(out), clipped, nonfinite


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
        data, clipped, nonfinite = _convert(rows, self.dtype)
        if data.ndim == 2:
            data = data[..., None]
        y = self.rows_written
        ok = self._out.write_scanlines(y, y + n, 0, data)
        err = self._out.geterror()
        if not ok or err:
            raise FrameIOError(self.path, f"writing rows {y}:{y + n} failed: {err or 'error'}")
        self.rows_written += n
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
