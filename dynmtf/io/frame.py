"""What a read returns: a frame's pixels and metadata, its header, a write's outcome."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np

from .provenance import PROVENANCE_ATTR, _parse_provenance
from .tiff import GDAL_NODATA_TAG, GeoTag, _parse_nodata

__all__ = ["CFA", "Frame", "FrameInfo", "Header", "WriteReport"]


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

    Examples
    --------
    >>> import numpy as np
    >>> CFA(np.array([[0, 1], [3, 2]]), "RGBG", (64.0,) * 4, 1023.0).plane_names()
    ['R@0,0', 'G@0,1', 'G@1,0', 'B@1,1']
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
    pixels : ndarray of float32 (float64 for a float64 file), (H, W) or (H, W, C)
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

    Examples
    --------
    >>> import numpy as np
    >>> f = Frame(np.zeros((4, 5, 3), np.float32), np.dtype(np.uint8))
    >>> f.shape, f.nchannels, f.provenance, f.nodata
    ((4, 5, 3), 3, None, None)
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

    @property
    def saturation(self) -> float | None:
        """The value of a clipped pixel: an integer type's maximum (None for a float type)."""
        if np.issubdtype(self.dtype, np.integer):
            return float(np.iinfo(self.dtype).max)
        return None

    def masked(self) -> np.ndarray:
        """The pixels, those missing (the file's nodata value) or clipped (at
        :attr:`saturation`) set to NaN: a copy, of the pixels' type.

        Examples
        --------
        >>> import numpy as np
        >>> f = Frame(np.array([[0.0, 7.0], [255.0, 9.0]], np.float32), np.dtype(np.uint8))
        >>> f.masked()
        array([[ 0.,  7.],
               [nan,  9.]], dtype=float32)
        """
        invalid = np.zeros(self.pixels.shape, bool)
        if self.nodata is not None:
            invalid |= self.pixels == self.nodata
        if self.saturation is not None:
            invalid |= self.pixels >= self.saturation
        return np.where(invalid, np.nan, self.pixels).astype(self.pixels.dtype, copy=False)


@dataclass(frozen=True)
class FrameInfo:
    """What :func:`probe` tells about a file without reading its pixels.

    Examples
    --------
    See :func:`dynmtf.io.probe`.
    """

    path: Path
    shape: tuple[int, ...]
    dtype: np.dtype
    channels: tuple[str, ...]
    kind: Literal["oiio", "raw"]
    format: str
    tile: tuple[int, int] | None  # (tile_height, tile_width) or None for scanline files
    subimages: int = 1


@dataclass(frozen=True)
class Header:
    """What :func:`read_header` tells: the file's shape and type, its declared nodata value
    and the provenance dynmtf recorded in it (both None when absent).

    Examples
    --------
    See :func:`dynmtf.io.read_header`.
    """

    info: FrameInfo
    nodata: float | None
    provenance: dict[str, Any] | None


@dataclass(frozen=True)
class WriteReport:
    """Outcome of a write.

    ``clipped`` counts the samples (pixel x channel values) that were outside
    the range of an integer (or half) output type and were clipped to it;
    ``nonfinite`` the NaN/inf samples written as 0 into an integer output
    (kept as they are in float outputs). ``notes`` lists what could not be
    carried (e.g. GeoTIFF tags into a PNG).

    Examples
    --------
    See :func:`dynmtf.io.write_frame`.
    """

    path: Path
    dtype: np.dtype
    clipped: int = 0
    nonfinite: int = 0
    notes: tuple[str, ...] = ()
