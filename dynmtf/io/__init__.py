"""Reading and writing frames: OpenImageIO for ordinary images, rawpy for camera RAW.

Modules, one concern each: :mod:`~dynmtf.io.read` (probe, header, frame, region),
:mod:`~dynmtf.io.write` (atomic and streaming writes), :mod:`~dynmtf.io.raw` (rawpy, CFA),
:mod:`~dynmtf.io.tiff` (GeoTIFF, nodata and provenance tags), :mod:`~dynmtf.io.provenance`,
:mod:`~dynmtf.io.frame` (the data classes), :mod:`~dynmtf.io.oiio` (OpenImageIO plumbing).

Conventions
-----------
* Pixels are ``float32`` arrays (``float64`` for a float64 file) of shape ``(H, W)``
  (one channel) or ``(H, W, C)``, **in the native scale of the source type**: 0..255
  for ``uint8``, 0..65535 for ``uint16``, the stored values for float files. (A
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

from .errors import FrameIOError
from .frame import CFA, Frame, FrameInfo, Header, WriteReport
from .provenance import PROVENANCE_ATTR, stored_provenance
from .raw import RAW_EXTENSIONS, merge_cfa, split_cfa
from .read import header_frame, probe, read_frame, read_header, read_region
from .tiff import GDAL_NODATA_TAG, GEOTIFF_TAGS, PROVENANCE_TAG, GeoTag
from .write import StreamingWriter, write_frame

__all__ = [
    "CFA",
    "GDAL_NODATA_TAG",
    "GEOTIFF_TAGS",
    "PROVENANCE_ATTR",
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
