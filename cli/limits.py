"""Limits checked before any work (a module of its own: the commands' ``--help`` imports it)."""

#: Frames declaring more pixels than this (16384 x 16384) are refused before any work
#: unless ``--max-pixels`` raises the limit: a 240 kB file can declare 30000 x 30000
#: (a decompression bomb), and nothing but the header is read before the limit.
MAX_PIXELS = 16384 * 16384


def max_pixels_option(func):
    """Add ``--max-pixels`` (default :data:`MAX_PIXELS`) to a command."""
    import click

    return click.option(
        "--max-pixels",
        type=click.IntRange(1, None),
        default=MAX_PIXELS,
        show_default=True,
        help="Refuse frames declaring more pixels (a guard against decompression bombs).",
    )(func)


def too_many_pixels(path, shape, limit: int | None) -> str | None:
    """Why the file at ``path``, declaring ``shape`` (rows, columns, ...), is refused before
    any pixel is read: more than ``limit`` pixels (None: no limit); None when it is not."""
    import math

    npix = math.prod(shape[:2])
    if limit is None or npix <= limit:
        return None
    return (
        f"{path}: declares {shape[1]} x {shape[0]} = {npix:.3g} pixels, above the limit of "
        f"{limit:.3g} (--max-pixels); raise the limit if the file is genuine"
    )
