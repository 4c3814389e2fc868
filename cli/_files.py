"""Atomic output files for the commands: a hidden temporary file, then a rename."""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable
from pathlib import Path

import click


def atomic_write(path: Path, write: Callable[[Path], object]) -> None:
    """Call ``write(tmp)`` on a temporary file beside ``path``, then rename it onto ``path``.

    An interrupted or failing write leaves ``path`` untouched and no temporary file.
    """
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(fd)
    try:
        write(Path(tmp))
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def atomic_text(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` atomically (see :func:`atomic_write`)."""

    def write(tmp: Path) -> None:
        with tmp.open("w", newline="") as fh:
            fh.write(text)

    atomic_write(path, write)


def unique_stem(f: Path, stems: dict[str, Path]) -> str:
    """``f``'s stem for the outputs named after it, or ``stem-2``, ``stem-3``... when
    another input of this run already has it (a/x.tif, b/x.tif): no input's outputs
    replace another's. ``stems`` maps the stems given so far to their inputs."""
    stem, n = f.stem, 1
    while stems.get(stem, f) != f:
        n += 1
        stem = f"{f.stem}-{n}"
    stems[stem] = f
    return stem


def save_figure(fig, path: Path, dpi: int = 110) -> None:
    """Save a matplotlib figure as PNG atomically and close it."""
    import matplotlib.pyplot as plt

    try:
        atomic_write(path, lambda tmp: fig.savefig(tmp, format="png", dpi=dpi, bbox_inches="tight"))
    finally:
        plt.close(fig)


def check_out_dir(out_dir: Path) -> None:
    """The output folder exists (made if need be) and takes a file: exit 2 before any work."""
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(dir=out_dir, prefix=".dynmtf-write-check.")
        os.close(fd)
        os.unlink(probe)
    except FileExistsError:
        raise click.UsageError(f"-o {out_dir}: exists and is not a folder") from None
    except OSError as exc:
        why = exc.strerror or type(exc).__name__
        where = f" ({exc.filename})" if exc.filename and str(exc.filename) != str(out_dir) else ""
        raise click.UsageError(f"-o {out_dir}: cannot write there: {why}{where}") from None
