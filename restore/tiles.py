"""Tiled restoration of frames larger than memory, on dask.

A frame is cut into *core* tiles (``tile`` pixels square by default); each is
restored from its core plus a *halo* of real neighbouring pixels (clipped at
the frame edge, where the restorer's own boundary treatment applies, as for
the whole frame: dask's ``boundary="none"``), and only the core is kept. Tiles
are grouped into *bands* of rows: the tiles of a band run in parallel on a
dask scheduler, the band is assembled and handed to a sink (e.g.
:class:`dynmtf.io.StreamingWriter`), so peak memory is about one band plus
the tiles in flight, whatever the frame size.

Equivalence with the whole-frame result
---------------------------------------
The automatic parameters of a method (Wiener's regularisation weight, prior
exponent and noise level; Richardson–Lucy's iteration count, TV weight and
noise level) are fitted once, on a central crop of the frame
(:func:`fixed_options`), and then used unchanged for every tile: a tile never
re-fits them. With fixed parameters Wiener is a linear filter; the default
halo is the reach of its impulse response (:func:`wiener_reach`), which for a
motion with near-zeros of its OTF is far larger than the PSF. With the default
``boundary="masked"`` (and a tight ``cg_rtol`` for its conjugate gradients) the
tiled result equals the whole-frame result to ~1e-5 of the frame's range
beyond ~20 px of the frame's border (``tests/test_cli_tiles.py``).
``boundary="reflect"`` is *not* tile-local: its periodic-plus-smooth
decomposition is global and tiles differ by ~2e-3 of the range. For
Richardson–Lucy :func:`fixed_options` fixes every per-image scalar — iteration
count, TV weight, noise, intensity levels (``levels``) — and turns the
Biggs–Andrews acceleration off, since its step is a per-image scalar: tiles then
equal the whole frame run with the same options to < 1e-4 of the range
(``tests/test_cli_tiles.py``); accelerated tiles differ (~5e-2 on a mosaic).

This module does not import :mod:`dynmtf.cli`.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..mtf.protocol import BlurModel
from .fft import fast_len
from .prior import prior_beta, prior_grid
from .transfer import Transfer, array_transfer

__all__ = [
    "ArraySink",
    "ArraySource",
    "FileSource",
    "TileBox",
    "TilePlan",
    "fixed_options",
    "halo_for",
    "plan_tiles",
    "restore_tiled",
    "wiener_reach",
]

#: Default halo, in units of the PSF's full size along each axis, per method.
HALO_FACTOR = {"wiener": 3.0, "rl": 3.0}
#: Smallest halo, pixels (the regulariser spreads the filter even without blur).
MIN_HALO = 32


# --------------------------------------------------------------------------- geometry
@dataclass(frozen=True)
class TileBox:
    """One tile: the core it produces and the (larger) box it reads, ``[y0, y1) x [x0, x1)``.

    Examples
    --------
    >>> b = TileBox(core=(10, 20, 0, 8), read=(6, 24, 0, 12))
    >>> b.inner
    (slice(4, 14, None), slice(0, 8, None))
    """

    core: tuple[int, int, int, int]
    read: tuple[int, int, int, int]

    @property
    def inner(self) -> tuple[slice, slice]:
        """Slices of the core inside the read box."""
        cy0, cy1, cx0, cx1 = self.core
        ry0, _, rx0, _ = self.read
        return slice(cy0 - ry0, cy1 - ry0), slice(cx0 - rx0, cx1 - rx0)


@dataclass(frozen=True)
class TilePlan:
    """Tiles of a frame of ``shape = (H, W)``: ``tile = (th, tw)`` cores, ``halo = (hy, hx)``.

    Examples
    --------
    >>> plan = TilePlan((100, 100), (64, 64), (8, 8))
    >>> [len(band) for band in plan.bands()], plan.bands()[0][0].read
    ([2, 2], (0, 72, 0, 72))
    """

    shape: tuple[int, int]
    tile: tuple[int, int]
    halo: tuple[int, int]

    def bands(self) -> list[list[TileBox]]:
        """Tiles grouped by band of rows, top to bottom, each band left to right."""
        h, w = self.shape
        th, tw = self.tile
        hy, hx = self.halo
        out = []
        for y0 in range(0, h, th):
            y1 = min(y0 + th, h)
            band = []
            for x0 in range(0, w, tw):
                x1 = min(x0 + tw, w)
                read = (max(0, y0 - hy), min(h, y1 + hy), max(0, x0 - hx), min(w, x1 + hx))
                band.append(TileBox((y0, y1, x0, x1), read))
            out.append(band)
        return out

    @property
    def ntiles(self) -> int:
        return sum(len(b) for b in self.bands())


def _psf_size(model: BlurModel) -> tuple[int, int]:
    """The odd kernel box ``(ky, kx)`` covering the PSF's support: the path, jitter and, for
    a :class:`dynmtf.mtf.System`, the optics and detector."""
    from ..mtf.grid import psf_shape

    return psf_shape(model)


def wiener_reach(
    model,
    reg: float,
    beta: float,
    prior: str = "spectrum",
    *,
    tol: float = 1e-5,
    max_reach: int = 2048,
) -> tuple[tuple[int, int], bool]:
    """Radius ``(ry, rx)`` holding all but ``tol`` of the Wiener filter's impulse response.

    The filter ``conj(H) / (|H|^2 + reg Q)`` (:mod:`dynmtf.restore.wiener`) is built on
    a periodic grid that doubles until the radius is below a quarter of it; the
    energy ``sum w^2`` outside the box ``|dy| <= ry, |dx| <= rx`` is at most
    ``tol^2 * sum w^2``: the RMS difference that a halo of that size makes is
    about ``tol`` times the RMS of the (unknown) data beyond it. (The L1 tail,
    a worst-case bound, is far more pessimistic: the power-law prior has a
    kink at Nyquist on the periodic grid, which gives the filter an
    alternating ``r^-2`` tail that cancels on real data.) Returns the radius
    and whether it was capped at ``max_reach``.

    Parameters
    ----------
    model : BlurModel
    reg, beta : float
        The Wiener filter's regularisation weight and prior exponent.
    prior : {"spectrum", "laplacian"}
    tol : float
        The share of the impulse response's energy left outside.
    max_reach : int
        The cap, pixels.

    Returns
    -------
    (ry, rx), capped : ((int, int), bool)

    Examples
    --------
    >>> from dynmtf import mtf
    >>> (ry, rx), capped = wiener_reach(mtf.Motion(1.0, mtf.Linear(8.0)), 1e-3, 2.0)
    >>> bool(rx > ry), capped  # the filter reaches farther along the drift
    (True, False)
    """
    from scipy import fft as sfft

    ky, kx = _psf_size(model)
    n = [fast_len(max(256, 8 * ky)), fast_len(max(256, 8 * kx))]
    while True:
        work = (n[0], n[1])
        h = np.asarray(model.otf_grid(work, tol=1e-11))
        q = prior_grid(work, prior, beta, dtype=np.float64)
        w = sfft.irfft2(np.conj(h) / (np.abs(h) ** 2 + reg * q), s=work) ** 2
        total = float(w.sum())
        radii = []
        for axis, size in ((1, n[0]), (0, n[1])):
            prof = w.sum(axis=axis)
            d = np.minimum(np.arange(size), size - np.arange(size))
            tail = total - np.cumsum(np.bincount(d, weights=prof))
            ok = tail <= 0.5 * tol * tol * total
            radii.append(int(np.argmax(ok)) if ok[-1] else size // 2)
        done = [r < size // 4 or size >= 2 * max_reach for r, size in zip(radii, n, strict=True)]
        if all(done):
            capped = any(r > max_reach for r in radii)
            return (min(radii[0], max_reach), min(radii[1], max_reach)), capped
        n = [fast_len(2 * size) if not ok else size for size, ok in zip(n, done, strict=True)]


def halo_for(
    model,
    method: str = "wiener",
    factor: float | None = None,
    *,
    options: Mapping[str, Any] | None = None,
    tol: float = 1e-4,
    max_halo: int = 2048,
    frame_shape: tuple[int, int] | None = None,
) -> tuple[int, int]:
    """Halo ``(hy, hx)`` in pixels for restoring tiles of a frame blurred by ``model``.

    * Wiener with a known ``reg`` and ``beta`` (``options``, e.g. from
      :func:`fixed_options`): the reach of the filter's impulse response at
      ``tol`` (:func:`wiener_reach`) plus the PSF's half size. A motion with
      near-zeros of its OTF and a weak regularisation has a filter hundreds of
      pixels long; this is what the tiled result needs to equal the whole-frame
      one.
    * Otherwise (Richardson–Lucy, or no parameters yet): ``factor`` (default
      :data:`HALO_FACTOR`) times the PSF's full size along each axis
      (:func:`dynmtf.mtf.grid.psf_shape`), and at least :data:`MIN_HALO`.

    An explicit OTF array has no known extent: a quarter of its grid along each axis (an
    rfft2 half grid of ``n`` columns, the layout :func:`dynmtf.restore.otf_for` returns, spans
    ``2 (n - 1)`` columns; pass ``frame_shape`` to resolve it as the solvers do).

    Parameters
    ----------
    model : BlurModel, Transfer or array
    method : {"wiener", "rl"}
    factor : float, optional
        Multiple of the PSF's size (default :data:`HALO_FACTOR`).
    options : mapping, optional
        The method's options; Wiener's ``reg`` and ``beta`` give the filter's reach.
    tol : float
    max_halo : int
    frame_shape : (int, int), optional
        The frame of an explicit OTF array.

    Returns
    -------
    (int, int)

    Examples
    --------
    >>> from dynmtf import mtf
    >>> hy, hx = halo_for(mtf.Motion(1.0, mtf.Linear(20.0)), "rl")
    >>> bool(hx > hy)
    True
    """
    if factor is None:
        factor = HALO_FACTOR.get(method, 3.0)
    if not (factor > 0 and math.isfinite(factor)):
        raise ValueError(f"halo factor must be a positive number, got {factor!r}")
    if isinstance(model, Transfer):
        hp, wp = model.shape
        return max(MIN_HALO, hp // 4), max(MIN_HALO, wp // 4)
    if isinstance(model, np.ndarray | tuple | list):
        if frame_shape is not None:
            hp, wp = array_transfer(model, tuple(frame_shape[:2])).shape
        else:
            arr = np.asarray(model[0] if isinstance(model, tuple | list) else model)
            hp, wp = arr.shape[0], 2 * (arr.shape[1] - 1)
        return max(MIN_HALO, hp // 4), max(MIN_HALO, wp // 4)
    ky, kx = _psf_size(model)
    opts = dict(options or {})
    if method == "wiener" and opts.get("reg") is not None:
        beta = opts.get("beta")
        prior = opts.get("prior", "spectrum")
        beta = prior_beta(prior, beta)
        (ry, rx), _ = wiener_reach(
            model, float(opts["reg"]), beta, prior, tol=tol, max_reach=max_halo
        )
        return (
            min(max_halo, max(MIN_HALO, ry + ky // 2)),
            min(max_halo, max(MIN_HALO, rx + kx // 2)),
        )
    return (max(MIN_HALO, math.ceil(factor * ky)), max(MIN_HALO, math.ceil(factor * kx)))


def plan_tiles(
    shape: tuple[int, ...], tile: int | tuple[int, int], halo: tuple[int, int]
) -> TilePlan:
    """A :class:`TilePlan` for a frame ``shape`` ((H, W) or (H, W, C)).

    Parameters
    ----------
    shape : (int, int) or (int, int, int)
    tile : int or (int, int)
        The tile, pixels (>= 16).
    halo : (int, int)

    Returns
    -------
    TilePlan

    Examples
    --------
    >>> plan_tiles((100, 250), 64, (8, 8)).ntiles
    8
    """
    h, w = int(shape[0]), int(shape[1])
    th, tw = (tile, tile) if np.isscalar(tile) else tile
    th, tw = int(th), int(tw)
    if th < 16 or tw < 16:
        raise ValueError(f"tile must be >= 16 pixels, got {tile!r}")
    hy, hx = (int(halo[0]), int(halo[1]))
    if hy < 0 or hx < 0:
        raise ValueError(f"halo must be >= 0, got {halo!r}")
    return TilePlan((h, w), (min(th, h), min(tw, w)), (hy, hx))


# --------------------------------------------------------------------------- sources, sinks
class ArraySource:
    """An in-memory frame as a tile source.

    Examples
    --------
    >>> import numpy as np
    >>> ArraySource(np.arange(12.0).reshape(3, 4)).read(1, 3, 0, 2).tolist()
    [[4.0, 5.0], [8.0, 9.0]]
    """

    def __init__(self, pixels: np.ndarray) -> None:
        self.pixels = np.asarray(pixels)
        if self.pixels.ndim not in (2, 3):
            raise ValueError(f"frame must be (H, W) or (H, W, C), got shape {self.pixels.shape}")
        self.shape = tuple(self.pixels.shape)

    def read(self, y0: int, y1: int, x0: int, x1: int) -> np.ndarray:
        return np.ascontiguousarray(self.pixels[y0:y1, x0:x1], dtype=np.float32)


@dataclass(frozen=True)
class FileSource:
    """A frame on disk read region by region (:func:`dynmtf.io.read_region`).

    Picklable (a path and options): tiles can be read by dask workers that
    see the same filesystem.

    Examples
    --------
    >>> import tempfile, numpy as np
    >>> from pathlib import Path
    >>> from dynmtf.io import write_frame
    >>> p = Path(tempfile.mkdtemp()) / "f.tif"
    >>> _ = write_frame(p, np.array([[1.0, -9999.0], [3.0, 4.0]]))
    >>> FileSource(str(p), (2, 2), nodata=-9999.0).read(0, 1, 0, 2).tolist()
    [[1.0, nan]]
    """

    path: str
    shape: tuple[int, ...]
    kind: str = "auto"
    raw_mode: str = "rgb"
    #: pixels equal to ``nodata``, or outside ``valid`` = (lo, hi), are read as NaN (missing)
    nodata: float | None = None
    valid: tuple[float, float] | None = None

    @classmethod
    def open(
        cls,
        path: str | os.PathLike[str],
        *,
        kind: str = "auto",
        raw_mode: str = "rgb",
        nodata: float | None = None,
        valid: tuple[float, float] | None = None,
    ) -> FileSource:
        from ..io import probe

        info = probe(path, kind=kind)
        return cls(str(Path(path)), tuple(info.shape), kind, raw_mode, nodata, valid)

    def read(self, y0: int, y1: int, x0: int, x1: int) -> np.ndarray:
        from ..io import read_region

        data = read_region(self.path, y0, y1, x0, x1, kind=self.kind, raw_mode=self.raw_mode)
        if self.nodata is not None:
            data[data == np.float32(self.nodata)] = np.nan
        if self.valid is not None:
            with np.errstate(invalid="ignore"):
                data[(data < self.valid[0]) | (data > self.valid[1])] = np.nan
        return data


class ArraySink:
    """Collects bands into an in-memory float32 array (``.result``).

    Examples
    --------
    >>> import numpy as np
    >>> s = ArraySink((2, 3)); s.write_rows(np.ones((1, 3)), 1); s.write_rows(np.zeros((1, 3)), 0)
    >>> s.result.tolist()
    [[0.0, 0.0, 0.0], [1.0, 1.0, 1.0]]
    """

    def __init__(self, shape: tuple[int, ...]) -> None:
        self.result = np.empty(shape, dtype=np.float32)

    def write_rows(self, rows: np.ndarray, y0: int) -> None:
        self.result[y0 : y0 + rows.shape[0]] = rows


# --------------------------------------------------------------------------- parameters
_FIT_KEYS = {"wiener": ("reg", "beta", "noise_sigma"), "rl": ("iterations", "tv", "noise_sigma")}


def fixed_options(
    source,
    model,
    method: str = "wiener",
    options: Mapping[str, Any] | None = None,
    *,
    fit_size: int = 1024,
    deconvolve: Callable | None = None,
) -> tuple[list[dict[str, Any]], dict[str, Any]]:
    """Fit a method's automatic parameters once, on a central crop, for use on every tile.

    Parameters
    ----------
    source : ArraySource or FileSource (``shape``, ``read(y0, y1, x0, x1)``)
    model : the blur model passed to :func:`dynmtf.restore.deconvolve`
    method : {"wiener", "rl"}
    options : mapping
        The user's options; an explicitly given ``reg``/``beta``/``noise_sigma``
        (Wiener) or ``tv``/``noise_sigma`` (RL) is kept, the rest is fitted.
    fit_size : int
        Side of the central crop used for the fit.

    Returns
    -------
    per_channel : list of dict
        Complete options for each channel (fitted values filled in; RL gets
        ``stop="none"`` and the fitted iteration count).
    info : dict
        The fit's crop box and the restorer's info dict.

    Examples
    --------
    >>> import numpy as np
    >>> from dynmtf import mtf
    >>> src = ArraySource(np.random.default_rng(0).random((96, 96)).astype(np.float32))
    >>> per, fit = fixed_options(src, mtf.Motion(1.0, mtf.Linear(5.0)), "wiener")
    >>> sorted(k for k in per[0] if k in ("reg", "beta"))
    ['beta', 'reg']
    """
    if deconvolve is None:
        from . import deconvolve
    options = dict(options or {})
    h, w = source.shape[:2]
    fh, fw = min(h, fit_size), min(w, fit_size)
    y0, x0 = (h - fh) // 2, (w - fw) // 2
    crop = source.read(y0, y0 + fh, x0, x0 + fw)
    nch = 1 if crop.ndim == 2 else crop.shape[2]
    info = deconvolve(crop, model, method=method, return_info=True, **options).info
    per = []
    for c in range(nch):
        opts = dict(options)
        if method == "wiener":
            if opts.get("reg") is None:
                opts["reg"] = float(info["reg"][c])
                opts["beta"] = float(info["beta"][c])
                if info["sigma"][c] is not None:
                    opts["noise_sigma"] = float(info["sigma"][c])
        elif method == "rl":
            # every per-image scalar fixed: RL becomes local, tiles equal the whole frame.
            # The Biggs-Andrews step is a per-image scalar too, so tiles run unaccelerated.
            opts["iterations"] = int(info["iterations"][c])
            opts["stop"] = "none"
            opts["accelerate"] = "none"
            if opts.get("tv", "auto") == "auto":
                opts["tv"] = float(info["tv"][c])
            opts["noise_sigma"] = float(info["sigma"][c])
            opts["levels"] = tuple(info["levels"][c])
        per.append(opts)
    return per, {"fit_box": (y0, y0 + fh, x0, x0 + fw), "fit_info": _plain(info)}


def _plain(obj):
    if isinstance(obj, dict):
        return {k: _plain(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_plain(v) for v in obj]
    if isinstance(obj, np.generic):
        return obj.item()
    return obj


# --------------------------------------------------------------------------- the work
def restore_tile(
    source, box: TileBox, model, method: str, per_channel: list[dict[str, Any]]
) -> np.ndarray:
    """Restore one tile (read box) and return its core, float32."""
    from . import deconvolve

    data = source.read(*box.read)
    ys, xs = box.inner
    if data.ndim == 2 or all(p == per_channel[0] for p in per_channel[1:]):
        out = deconvolve(data, model, method=method, **per_channel[0])
        return np.ascontiguousarray(out[ys, xs])
    core = np.empty((ys.stop - ys.start, xs.stop - xs.start, data.shape[2]), np.float32)
    for c in range(data.shape[2]):
        core[..., c] = deconvolve(data[..., c], model, method=method, **per_channel[c])[ys, xs]
    return core


def _is_client(scheduler) -> bool:
    return hasattr(scheduler, "submit") and hasattr(scheduler, "gather")


def restore_tiled(
    source,
    model,
    method: str = "wiener",
    *,
    options: Mapping[str, Any] | None = None,
    per_channel: list[dict[str, Any]] | None = None,
    tile: int | tuple[int, int] = 1024,
    halo: tuple[int, int] | None = None,
    sink=None,
    scheduler: Any = "threads",
    num_workers: int | None = None,
    progress: Callable[[int], None] | None = None,
    lookahead: int = 2,
) -> tuple[np.ndarray | None, dict[str, Any]]:
    """Restore a frame tile by tile, band by band, on dask.

    Parameters
    ----------
    source : ArraySource, FileSource or an (H, W[, C]) array
    model, method, options
        As for :func:`dynmtf.restore.deconvolve`; automatic parameters are fitted once
        (:func:`fixed_options`) unless ``per_channel`` gives them.
    tile : int or (int, int)
        Core tile size, pixels.
    halo : (int, int), optional
        Default :func:`halo_for`.
    sink : object with ``write_rows(rows, y0)``, optional
        Receives the bands in order (e.g. an open :class:`dynmtf.io.StreamingWriter`).
        Default: an :class:`ArraySink`, whose array is returned.
    scheduler : "threads", "processes", "synchronous" or a ``distributed.Client``
    num_workers : int, optional
        Workers of a local scheduler.
    progress : callable, optional
        Called with the number of tiles just finished.
    lookahead : int
        With a distributed client: bands submitted ahead of the one being written.

    Returns
    -------
    result : ndarray float32 or None
        The restored frame when no ``sink`` was given.
    info : dict
        ``tile``, ``halo``, ``ntiles``, ``options`` (per channel) and the fit info.

    Examples
    --------
    >>> import numpy as np
    >>> from dynmtf import mtf
    >>> g = np.random.default_rng(0).random((96, 130)).astype(np.float32)
    >>> out, info = restore_tiled(g, mtf.Motion(1.0, mtf.Linear(5.0)), tile=64,
    ...                           scheduler="synchronous")
    >>> out.shape
    (96, 130)
    """
    import dask

    if isinstance(source, np.ndarray):
        source = ArraySource(source)
    info: dict[str, Any] = {}
    if per_channel is None:
        per_channel, fit = fixed_options(source, model, method, options)
        info.update(fit)
    if halo is None:
        hs = [halo_for(model, method, options=p) for p in per_channel]
        halo = (max(h[0] for h in hs), max(h[1] for h in hs))
    plan = plan_tiles(source.shape, tile, halo)
    own_sink = sink is None
    if own_sink:
        sink = ArraySink(source.shape)
    bands = plan.bands()
    w = plan.shape[1]

    def assemble(band: list[TileBox], cores: Iterable[np.ndarray]) -> np.ndarray:
        y0, y1 = band[0].core[:2]
        rows = np.empty((y1 - y0, w, *source.shape[2:]), dtype=np.float32)
        for b, core in zip(band, cores, strict=True):
            rows[:, b.core[2] : b.core[3]] = core
        return rows

    if _is_client(scheduler):
        client = scheduler
        src = client.scatter(source, broadcast=True) if isinstance(source, ArraySource) else source
        mdl = client.scatter(model, broadcast=True) if not isinstance(model, np.ndarray) else model

        def submit(band):
            return [
                client.submit(restore_tile, src, b, mdl, method, per_channel, pure=False)
                for b in band
            ]

        queue = [submit(b) for b in bands[: max(1, lookahead)]]
        nxt = len(queue)
        for band in bands:
            futures = queue.pop(0)
            if nxt < len(bands):
                queue.append(submit(bands[nxt]))
                nxt += 1
            cores = client.gather(futures)
            sink.write_rows(assemble(band, cores), band[0].core[0])
            if progress is not None:
                progress(len(band))
    else:
        kw = {"scheduler": scheduler}
        if num_workers is not None and scheduler in ("threads", "processes"):
            kw["num_workers"] = int(num_workers)
        for band in bands:
            tasks = [
                dask.delayed(restore_tile, pure=False)(source, b, model, method, per_channel)
                for b in band
            ]
            cores = dask.compute(*tasks, **kw)
            sink.write_rows(assemble(band, cores), band[0].core[0])
            if progress is not None:
                progress(len(band))
    info.update(
        {
            "tile": list(plan.tile),
            "halo": list(plan.halo),
            "ntiles": plan.ntiles,
            "options": [_plain(p) for p in per_channel],
        }
    )
    return (sink.result if own_sink else None), info
