"""OpenImageIO plumbing: type maps, opening inputs with checked errors, attributes.

OpenImageIO never raises, so every call is checked through its return value *and*
``geterror()`` (some readers and writers report a failure only there).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from .errors import FrameIOError
from .provenance import PROVENANCE_ATTR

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


def _oiio():
    import OpenImageIO as oiio

    return oiio


def _drain_global_error() -> str:
    return _oiio().geterror() or ""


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
