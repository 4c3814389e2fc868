"""The one error every reading or writing failure raises."""

from __future__ import annotations

import os
from pathlib import Path

__all__ = ["FrameIOError", "PathLike"]


PathLike = str | os.PathLike[str]


class FrameIOError(ValueError):
    """Reading or writing a frame failed; the message names the file and the reason.

    Examples
    --------
    >>> from dynmtf.io import read_frame
    >>> try:
    ...     read_frame("no/such.tif")
    ... except FrameIOError as e:
    ...     print(e.path.name, "|", e.reason)
    such.tif | no such file
    """

    def __init__(self, path: PathLike | None, reason: str) -> None:
        self.path = None if path is None else Path(path)
        self.reason = reason.strip() or "unknown error"
        super().__init__(f"{self.path}: {self.reason}" if self.path else self.reason)

    def __reduce__(self):  # picklable (dask/distributed ship exceptions between processes)
        return (type(self), (self.path, self.reason))
