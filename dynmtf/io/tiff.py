"""TIFF tags that OpenImageIO does not carry: GeoTIFF georeferencing, GDAL nodata, provenance.

Tags are read with tifffile as raw bytes and appended to a TIFF written by OpenImageIO by
writing a new first directory at the end of the file (the pixel data are untouched).
"""

from __future__ import annotations

import os
import struct
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np

from .errors import FrameIOError

__all__ = ["GDAL_NODATA_TAG", "GEOTIFF_TAGS", "PROVENANCE_TAG", "GeoTag"]


#: TIFF tags carried across as georeferencing (GeoTIFF, GDAL metadata/nodata, RPCs).
GEOTIFF_TAGS = frozenset({33550, 33920, 33922, 34264, 34735, 34736, 34737, 42112, 42113, 50844})

#: GDAL's nodata tag (ASCII, the fill value as text).
GDAL_NODATA_TAG = 42113

#: Private TIFF tag (ASCII, JSON) holding the provenance in TIFF outputs.
PROVENANCE_TAG = 65000


_ITEMSIZE = {1: 1, 2: 1, 3: 2, 4: 4, 5: 8, 6: 1, 7: 1, 8: 2, 9: 4, 10: 8, 11: 4, 12: 8, 13: 4}

_ITEMSIZE.update({16: 8, 17: 8, 18: 8})

_SWAPUNIT = {5: 4, 10: 4}  # rationals swap each 32-bit half


@dataclass(frozen=True)
class GeoTag:
    """One TIFF tag copied verbatim: ``data`` is the raw value bytes in ``byteorder``.

    ``value`` is tifffile's decoded value (for display and tests).

    Examples
    --------
    >>> t = GeoTag(GDAL_NODATA_TAG, 2, 6, b"-9999\\x00", "<", "-9999")
    >>> _parse_nodata(t)
    -9999.0
    """

    code: int
    dtype: int
    count: int
    data: bytes
    byteorder: Literal["<", ">"]
    value: Any = None


def _is_tiff_file(path: Path) -> bool:
    try:
        with path.open("rb") as fh:
            head = fh.read(4)
    except OSError:
        return False
    return head in (b"II*\x00", b"MM\x00*", b"II+\x00", b"MM\x00+")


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


def _parse_nodata(tag: GeoTag | None) -> float | None:
    if tag is None:
        return None
    raw = tag.value if isinstance(tag.value, str) else tag.data.decode("latin-1")
    text = raw.strip("\x00 \t\r\n")
    try:
        return float(text)
    except ValueError:
        return None  # GDAL writes numbers; anything else declares nothing usable
