"""Provenance: the tool's version and the caller's record (motion, method, parameters) as JSON.

Stored as the image attribute ``dynmtf:provenance`` (EXR, PNG) or, in TIFF, the private
ASCII tag :data:`dynmtf.io.PROVENANCE_TAG`.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
from collections.abc import Mapping
from typing import Any

import numpy as np

__all__ = ["PROVENANCE_ATTR", "stored_provenance"]


PROVENANCE_ATTR = "dynmtf:provenance"


def _version() -> str:
    try:
        from importlib.metadata import version

        return version("dynmtf")
    except Exception:  # pragma: no cover - not installed
        return "unknown"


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


def _provenance_json(provenance: Mapping[str, Any] | None) -> str:
    body = {"tool": "dynmtf", "version": _version()}
    if provenance:
        body.update(_jsonable(dict(provenance)))
    return json.dumps(body, sort_keys=True, separators=(",", ":"), allow_nan=False)


def stored_provenance(provenance: Mapping[str, Any] | None) -> dict[str, Any]:
    """``provenance`` as :func:`write_frame` stores it (JSON types, the version added): what
    :attr:`Frame.provenance` and :func:`read_header` read back from the file.

    Parameters
    ----------
    provenance : mapping or None
        The caller's record (dataclasses, arrays and paths are converted).

    Returns
    -------
    dict

    Examples
    --------
    >>> p = stored_provenance({"method": "rl", "pad": (3, 4)})
    >>> p["tool"], p["method"], p["pad"]
    ('dynmtf', 'rl', [3, 4])
    """
    return json.loads(_provenance_json(provenance))
