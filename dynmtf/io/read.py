"""Reading: probe a file, read its header, the whole frame or a region of it."""

from __future__ import annotations

from pathlib import Path
from typing import Literal

import numpy as np

from .errors import FrameIOError, PathLike
from .frame import Frame, FrameInfo, Header
from .oiio import _OIIO_TYPE, _attribs, _open_input, _spec_dtype, _squeeze
from .provenance import PROVENANCE_ATTR, _parse_provenance
from .raw import _is_raw, _raw_open, _read_raw
from .tiff import (
    GDAL_NODATA_TAG,
    GEOTIFF_TAGS,
    PROVENANCE_TAG,
    GeoTag,
    _is_tiff_file,
    _parse_nodata,
    _read_tiff_tags,
)

__all__ = ["header_frame", "probe", "read_frame", "read_header", "read_region"]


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

    Examples
    --------
    >>> import tempfile, numpy as np
    >>> from pathlib import Path
    >>> from dynmtf.io import write_frame
    >>> p = Path(tempfile.mkdtemp()) / "a.png"
    >>> _ = write_frame(p, np.zeros((4, 6, 3), np.float32), dtype="uint8")
    >>> i = probe(p)
    >>> i.shape, i.dtype, i.format
    ((4, 6, 3), dtype('uint8'), 'png')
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
    >>> from dynmtf.io import write_frame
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
    >>> from dynmtf.io import write_frame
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

    Examples
    --------
    >>> import tempfile, numpy as np
    >>> from pathlib import Path
    >>> from dynmtf.io import write_frame
    >>> p = Path(tempfile.mkdtemp()) / "a.tif"
    >>> _ = write_frame(p, np.full((3, 4), 1000.0), dtype="uint16")
    >>> f = read_frame(p)
    >>> f.pixels.dtype, f.dtype, float(f.pixels[0, 0])
    (dtype('float32'), dtype('uint16'), 1000.0)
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
    pixels = np.ascontiguousarray(_squeeze(data), dtype=pixel_type(dtype))
    geotiff: dict[int, GeoTag] = {}
    if fmt == "tiff" and _is_tiff_file(path):
        tags = _read_tiff_tags(path, GEOTIFF_TAGS | {PROVENANCE_TAG})
        prov = tags.pop(PROVENANCE_TAG, None)
        if prov is not None and isinstance(prov.value, str):
            metadata[PROVENANCE_ATTR] = prov.value
        geotiff = tags
    return Frame(pixels, dtype, metadata, geotiff, path, "oiio", fmt, channels)


def read_region(
    path: PathLike,
    y0: int,
    y1: int,
    x0: int,
    x1: int,
    *,
    kind: Literal["auto", "oiio", "raw"] = "auto",
    raw_mode: Literal["rgb", "cfa"] = "rgb",
    native: bool = False,
) -> np.ndarray:
    """Read rows ``y0:y1`` and columns ``x0:x1`` without loading the whole file.

    Scanline files are read with ``read_scanlines(y0, y1)`` (only those rows
    are decoded), tiled files with ``read_tiles`` over the tile-aligned box
    around the region. RAW files cannot be decoded partially: the frame is
    decoded and sliced.

    Returns
    -------
    ndarray of float32, (y1-y0, x1-x0) or (y1-y0, x1-x0, C)
        Equal to ``read_frame(path).pixels[y0:y1, x0:x1]``; with ``native=True`` in the
        file's own sample type (half the memory of float32 for 16-bit data; RAW files
        are always float32).

    Parameters
    ----------
    path : str or path-like
    y0, y1, x0, x1 : int
        The rows ``y0:y1`` and columns ``x0:x1``, inside the image and not empty.
    kind, raw_mode : as for :func:`read_frame`.
    native : bool
        Keep the file's sample type.

    Examples
    --------
    >>> import tempfile, numpy as np
    >>> from pathlib import Path
    >>> from dynmtf.io import write_frame
    >>> p = Path(tempfile.mkdtemp()) / "a.tif"
    >>> _ = write_frame(p, np.arange(20.0).reshape(4, 5))
    >>> read_region(p, 1, 3, 2, 4).tolist()
    [[7.0, 8.0], [12.0, 13.0]]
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
        if _spec_dtype(spec) == np.float64:
            inp.close()
            return _float64_region(path, (spec.height, spec.width), y0, y1, x0, x1)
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
    data = _squeeze(data)
    return np.ascontiguousarray(data, dtype=None if native else pixel_type(_spec_dtype(spec)))


def _float64_region(path: Path, shape, y0: int, y1: int, x0: int, x1: int) -> np.ndarray:
    """Rows ``y0:y1``, columns ``x0:x1`` of a float64 file. OpenImageIO 3.2 reads a float64
    TIFF's scanlines and tiles wrong (uninitialised values; its whole-image read is right):
    an uncompressed TIFF is mapped (tifffile), any other file read whole and sliced."""
    import tifffile

    try:
        if _is_tiff_file(path):
            try:
                mapped = tifffile.memmap(path, mode="r")
            except ValueError:  # compressed or not contiguous: no mapping
                mapped = None
            if mapped is not None and tuple(mapped.shape[:2]) == tuple(shape):
                region = np.array(mapped[y0:y1, x0:x1], dtype=np.float64)
                del mapped
                return _squeeze(region)
    except (OSError, tifffile.TiffFileError) as exc:
        raise FrameIOError(path, f"cannot read rows {y0}:{y1}: {exc}") from None
    return read_frame(path).pixels[y0:y1, x0:x1].copy()


def pixel_type(sample: np.dtype) -> np.dtype:
    """The type of the pixels read from samples of type ``sample``: float32, float64 for a
    float64 file (float32 would overflow beyond 3.4e38, and round an offset of 1e6 to
    0.06)."""
    return np.dtype(np.float64 if sample == np.float64 else np.float32)


def _check_box(path: Path, h: int, w: int, y0: int, y1: int, x0: int, x1: int) -> None:
    if not (0 <= y0 < y1 <= h and 0 <= x0 < x1 <= w):
        raise FrameIOError(
            path, f"region rows {y0}:{y1}, columns {x0}:{x1} is empty or outside the {h}x{w} image"
        )
