"""Camera RAW frames through rawpy: demosaiced linear RGB or the normalised CFA mosaic."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from .errors import FrameIOError
from .frame import CFA, Frame
from .oiio import _check_readable

__all__ = ["RAW_EXTENSIONS", "merge_cfa", "split_cfa"]


#: File extensions decoded with rawpy (lower case, with the dot).
RAW_EXTENSIONS = frozenset(
    ".3fr .ari .arw .bay .cr2 .cr3 .crw .dcr .dng .erf .fff .iiq .k25 .kdc .mef .mos .mrw "
    ".nef .nrw .orf .pef .raf .raw .rw2 .rwl .sr2 .srf .srw .x3f".split()
)


def _is_raw(path: Path, kind: str) -> bool:
    if kind == "raw":
        return True
    if kind == "oiio":
        return False
    if kind != "auto":
        raise ValueError(f"kind must be 'auto', 'oiio' or 'raw', got {kind!r}")
    return path.suffix.lower() in RAW_EXTENSIONS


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

    Examples
    --------
    >>> import numpy as np
    >>> m = np.arange(16.0).reshape(4, 4)
    >>> planes = split_cfa(m, np.array([[0, 1], [1, 2]]))
    >>> planes.shape, planes[0].tolist()
    ((4, 2, 2), [[0.0, 2.0], [8.0, 10.0]])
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
    """Inverse of :func:`split_cfa`: interleave the planes into a mosaic of ``shape``.

    Parameters
    ----------
    planes : ndarray, (P*Q, h, w)
        As :func:`split_cfa` returns them.
    pattern : (P, Q) array or CFA
    shape : (int, int)
        The mosaic's shape.

    Returns
    -------
    ndarray, ``shape``

    Examples
    --------
    >>> import numpy as np
    >>> m = np.arange(15.0).reshape(3, 5)
    >>> pat = np.array([[0, 1], [1, 2]])
    >>> bool(np.array_equal(merge_cfa(split_cfa(m, pat), pat, m.shape), m))
    True
    """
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
