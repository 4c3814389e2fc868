"""One run at a time per output folder: an advisory lock held for the whole run.

Two ``dynmtf restore`` runs writing into one folder would race on its outputs, its
temporaries and its ``report.json`` (one deletes the other's temporary file as stale, the
last report written drops the other run's records). The run takes an exclusive
``flock`` on ``OUT_DIR/.dynmtf.lock`` before it touches anything there and keeps it to
the end, and removes the file when it is done; a second run is refused at once with the
first one's pid and start time. The kernel releases the lock when its holder dies (even
by SIGKILL), so a killed run never leaves the folder locked (its file stays, unlocked,
and is reused), and the temporaries left in a folder whose lock we hold belong to no live
run.
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path

LOCK_NAME = ".dynmtf.lock"


class FolderBusy(RuntimeError):
    """Another live run holds the output folder."""


class FolderLock:
    """``with FolderLock(out_dir):`` -- exclusive for the run; :class:`FolderBusy` if taken."""

    def __init__(self, folder: Path) -> None:
        self.folder = Path(folder)
        self.path = self.folder / LOCK_NAME
        self._fd: int | None = None

    def acquire(self) -> FolderLock:
        while True:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
            try:
                _lock(fd)
            except OSError:
                holder = _read_holder(fd)
                os.close(fd)
                raise FolderBusy(
                    f"another dynmtf run{holder} is writing to {self.folder}; wait for it to "
                    "finish or choose another output folder (-o)"
                ) from None
            # the holder we waited on may have unlinked the file we locked: lock the live one
            try:
                if os.stat(self.path).st_ino == os.fstat(fd).st_ino:
                    break
            except FileNotFoundError:
                pass
            os.close(fd)
        os.ftruncate(fd, 0)
        os.write(fd, json.dumps({"pid": os.getpid(), "started": time.time()}).encode())
        self._fd = fd
        return self

    def release(self) -> None:
        if self._fd is not None:
            self.path.unlink(missing_ok=True)  # while held: no other run has it open locked
            os.close(self._fd)
            self._fd = None

    def __enter__(self) -> FolderLock:
        return self.acquire()

    def __exit__(self, *exc) -> None:
        self.release()


def _lock(fd: int) -> None:
    try:
        import fcntl
    except ImportError:  # pragma: no cover - Windows
        import msvcrt

        msvcrt.locking(fd, msvcrt.LK_NBLCK, 1)
        return
    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)


def _read_holder(fd: int) -> str:
    try:
        info = json.loads(os.pread(fd, 4096, 0) or b"{}")
        started = time.strftime("%Y-%m-%d %H:%M:%S", time.localtime(float(info["started"])))
        return f" (pid {int(info['pid'])}, started {started})"
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        return ""
