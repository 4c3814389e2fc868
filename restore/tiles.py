"""Tiled restoration of frames larger than memory, on dask.

A frame is cut into *core* tiles (``tile`` pixels square by default); each is
restored from its core plus a *halo* of real neighbouring pixels, and only the core is
kept. At the frame's edge the read box is shifted inwards rather than cut (the
restorer's own boundary treatment applies there, as for the whole frame: dask's
``boundary="none"``), so every tile reads a box of one shape and all share one
transfer function. Tiles are grouped into *bands* of rows: a band is decoded once (in
a background thread, one band ahead), its tiles run in parallel on a dask scheduler,
and the band is assembled and handed to a sink (e.g. :class:`dynmtf.io.StreamingWriter`)
in another thread while the next band is restored, so peak memory is about three bands
plus the tiles in flight, whatever the frame size (1.08 GB for a 16384² uint16 frame in
2048 tiles).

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
import time
from collections.abc import Callable, Mapping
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
    >>> [len(band) for band in plan.bands()], plan.bands()[0][0].read, plan.read_shape
    ([2, 2], (0, 80, 0, 80), (80, 80))
    """

    shape: tuple[int, int]
    tile: tuple[int, int]
    halo: tuple[int, int]

    @property
    def read_shape(self) -> tuple[int, int]:
        """The shape of every tile's read box: the core plus the halo on each side, at most
        the frame. A tile at the frame's edge reads the same box shifted inwards (more real
        context where there is no halo), so that every tile shares one transfer function."""
        (h, w), (th, tw), (hy, hx) = self.shape, self.tile, self.halo
        return min(h, th + 2 * hy), min(w, tw + 2 * hx)

    def bands(self) -> list[list[TileBox]]:
        """Tiles grouped by band of rows, top to bottom, each band left to right."""
        h, w = self.shape
        th, tw = self.tile
        hy, hx = self.halo
        rh, rw = self.read_shape
        out = []
        for y0 in range(0, h, th):
            y1 = min(y0 + th, h)
            ry0 = min(max(0, y0 - hy), h - rh)
            band = []
            for x0 in range(0, w, tw):
                x1 = min(x0 + tw, w)
                rx0 = min(max(0, x0 - hx), w - rw)
                band.append(TileBox((y0, y1, x0, x1), (ry0, ry0 + rh, rx0, rx0 + rw)))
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

    def read_native(self, y0: int, y1: int, x0: int, x1: int) -> np.ndarray:
        """The region as stored (a view: no copy); :meth:`prepare` makes it :meth:`read`'s."""
        return self.pixels[y0:y1, x0:x1]

    @staticmethod
    def prepare(data: np.ndarray) -> np.ndarray:
        # static: a task that pickles it (the processes scheduler) does not carry the frame
        return np.ascontiguousarray(data, dtype=np.float32)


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
        return self.prepare(self.read_native(y0, y1, x0, x1))

    def read_native(self, y0: int, y1: int, x0: int, x1: int) -> np.ndarray:
        """The region in the file's sample type (a band of a 16-bit frame held at half the
        memory of float32); :meth:`prepare` turns it into what :meth:`read` returns."""
        from ..io import read_region

        return read_region(
            self.path, y0, y1, x0, x1, kind=self.kind, raw_mode=self.raw_mode, native=True
        )

    def prepare(self, data: np.ndarray) -> np.ndarray:
        """float32, with ``nodata`` and the pixels outside ``valid`` as NaN."""
        data = np.array(data, dtype=np.float32)  # a copy: ``data`` may be a shared band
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
    data: np.ndarray,
    box: TileBox,
    model,
    method: str,
    per_channel: list[dict[str, Any]],
    *,
    threads: int | None = None,
) -> tuple[np.ndarray, float, float]:
    """Restore one tile from the pixels of its read box.

    Parameters
    ----------
    data : ndarray, the read box's pixels, (h, w) or (h, w, C)
    box : TileBox
    model : BlurModel, Transfer or array
        As for :func:`dynmtf.restore.deconvolve` (a :class:`Transfer` made once for the
        read box's shape saves the OTF on every tile).
    method : {"wiener", "rl"}
    per_channel : list of dict
        Complete options per channel (:func:`fixed_options`).
    threads : int, optional
        The tile's :func:`dynmtf.restore.fft.thread_budget`.

    Returns
    -------
    core : ndarray of float32
    seconds, fft_seconds : float
        The tile's time, and the part of it in the transforms.
    """
    from . import deconvolve
    from .fft import fft_seconds, thread_budget

    t0, f0 = time.perf_counter(), fft_seconds()
    ys, xs = box.inner
    with thread_budget(threads):
        if data.ndim == 2 or all(p == per_channel[0] for p in per_channel[1:]):
            out = deconvolve(data, model, method=method, **per_channel[0])
            core = np.ascontiguousarray(out[ys, xs])
        else:
            core = np.empty((ys.stop - ys.start, xs.stop - xs.start, data.shape[2]), np.float32)
            for c in range(data.shape[2]):
                out = deconvolve(data[..., c], model, method=method, **per_channel[c])
                core[..., c] = out[ys, xs]
    return core, time.perf_counter() - t0, fft_seconds() - f0


def _read_and_restore(source, box: TileBox, model, method, per_channel, budgets=None):
    """A distributed worker's task: read the tile itself (it sees the same filesystem) and
    restore it on the threads its worker's budget allows (``budgets``: per worker address,
    from :func:`worker_budgets`; a worker that joined later gets the smallest)."""
    t0 = time.perf_counter()
    data = source.read(*box.read)
    threads = None
    if budgets:
        from distributed import get_worker

        try:
            threads = budgets.get(get_worker().address, min(budgets.values()))
        except ValueError:  # not in a worker (a synchronous client)
            threads = None
    core, sec, fsec = restore_tile(data, box, model, method, per_channel, threads=threads)
    return core, sec, fsec, time.perf_counter() - t0 - sec


def _host_cores() -> int:
    from dask.system import cpu_count  # the cgroup's and the affinity's limits too

    return max(1, int(cpu_count() or 1))


def worker_budgets(client) -> dict[str, int]:
    """Per worker of a ``distributed`` cluster, the threads each of its tasks may use: its
    host's cores over the threads that all the workers on that host run at once (two
    single-threaded workers on two cores: 1 thread each, not 2 FFT workers and 2 numba
    threads each, the oversubscription a worker's defaults give). ``{}`` (no budget) when
    the cluster cannot be asked.

    Parameters
    ----------
    client : distributed.Client

    Returns
    -------
    dict
        Worker address to threads (>= 1).

    Examples
    --------
    The two questions it asks of a client, here for one host of 2 cores with 2
    single-threaded workers:

    >>> class Client:
    ...     def scheduler_info(self, n_workers=5):
    ...         w = {"host": "h", "nthreads": 1}
    ...         return {"workers": {"tcp://h:1": w, "tcp://h:2": w}}
    ...     def run(self, fn):
    ...         return {"tcp://h:1": 2, "tcp://h:2": 2}
    >>> worker_budgets(Client())
    {'tcp://h:1': 1, 'tcp://h:2': 1}
    """
    try:
        try:
            workers = client.scheduler_info(n_workers=-1)["workers"]  # all, not the first 5
        except TypeError:  # a distributed without the argument lists all
            workers = client.scheduler_info()["workers"]
        cores = client.run(_host_cores)
    except Exception:  # a lost worker or a timeout: the budget is an optimisation
        return {}
    on_host: dict[str, int] = {}
    for w in workers.values():
        on_host[w["host"]] = on_host.get(w["host"], 0) + int(w.get("nthreads", 1))
    return {
        addr: max(1, int(cores.get(addr, 1)) // max(1, on_host[w["host"]]))
        for addr, w in workers.items()
    }


def _is_client(scheduler) -> bool:
    return hasattr(scheduler, "submit") and hasattr(scheduler, "gather")


def _shared_transfer(model, method: str, shape: tuple[int, int], opts: Mapping[str, Any]):
    """The transfer function every tile uses, made once for the read box's ``shape``; an
    explicit :class:`Transfer` or array is used as given."""
    if isinstance(model, Transfer | np.ndarray | tuple | list):
        return model
    from .transfer import otf_for

    return otf_for(
        model,
        shape,
        method=method,
        boundary=opts.get("boundary", "masked"),
        unknown_phase=bool(opts.get("unknown_phase", False)),
        pad=opts.get("pad"),
    )


class _Pipeline:
    """Reads the next band and writes the last one in background threads while the tiles
    of the current band are restored (OpenImageIO releases the GIL while it decodes and
    encodes), and keeps each stage's seconds."""

    def __init__(self, source, sink, width: int) -> None:
        from concurrent.futures import ThreadPoolExecutor

        self.source, self.sink, self.width = source, sink, width
        self._reader = ThreadPoolExecutor(1, thread_name_prefix="dynmtf-read")
        self._writer = ThreadPoolExecutor(1, thread_name_prefix="dynmtf-write")
        self._written = None
        self.seconds = {"read": 0.0, "write": 0.0}

    def _timed(self, stage: str, fn, *args):
        t0 = time.perf_counter()
        try:
            return fn(*args)
        finally:
            self.seconds[stage] += time.perf_counter() - t0

    def read(self, band: list[TileBox]):
        """A future of the band's rows, full width (one decode for all its tiles)."""
        ry0, ry1 = band[0].read[:2]
        read = getattr(self.source, "read_native", self.source.read)
        return self._reader.submit(self._timed, "read", read, ry0, ry1, 0, self.width)

    def write(self, rows: np.ndarray, y0: int) -> None:
        """Queue a band for the sink once the previous one is written (at most one band
        waits: the memory stays about two bands)."""
        self.flush()
        self._written = self._writer.submit(self._timed, "write", self.sink.write_rows, rows, y0)

    def flush(self) -> None:
        if self._written is not None:
            done, self._written = self._written, None
            done.result()  # a failed write raises here, in the caller's thread

    def close(self) -> None:
        self._reader.shutdown(wait=True, cancel_futures=True)
        self._writer.shutdown(wait=True)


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
    threads: int | None = None,
) -> tuple[np.ndarray | None, dict[str, Any]]:
    """Restore a frame tile by tile, band by band, on dask.

    With a local scheduler each band of rows is read once (full width, in a background
    thread, one band ahead) and sliced into its tiles; the restored band is written in
    another thread while the next one is restored. The transfer function is made once, for
    the read box's shape, which every tile shares (:attr:`TilePlan.read_shape`). Tiles run
    with ``cores // workers`` threads each (:func:`dynmtf.restore.fft.thread_budget`), the
    cores being the calling thread's budget: workers never oversubscribe the machine. On a
    ``distributed`` client each worker reads its own tiles, and each task runs on its
    host's cores over the threads that all that host's workers run (:func:`worker_budgets`);
    ``timing["threads"]`` is then the smallest of those budgets (None: no budget known).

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
        Workers of a local scheduler (default: one per core of the budget).
    progress : callable, optional
        Called with the number of tiles just finished.
    lookahead : int
        With a distributed client: bands submitted ahead of the one being written.
    threads : int, optional
        FFT workers and numba threads of each tile with a local scheduler (default
        ``cores // workers``; more oversubscribes the cores); a distributed client's
        tasks take their worker's budget instead.

    Returns
    -------
    result : ndarray float32 or None
        The restored frame when no ``sink`` was given.
    info : dict
        ``tile``, ``halo``, ``ntiles``, ``options`` (per channel), the fit info and
        ``timing``: seconds of ``wall`` time, of ``read`` and ``write`` (in their own
        threads, overlapping the rest), ``otf`` (once), ``restore`` (summed over the
        tiles, on ``threads`` threads each) and its part in the ``transforms``.

    Examples
    --------
    >>> import numpy as np
    >>> from dynmtf import mtf
    >>> g = np.random.default_rng(0).random((96, 130)).astype(np.float32)
    >>> out, info = restore_tiled(g, mtf.Motion(1.0, mtf.Linear(5.0)), tile=64,
    ...                           scheduler="synchronous")
    >>> out.shape, sorted(info["timing"])[:3]
    ((96, 130), ['otf', 'read', 'restore'])
    """
    import dask

    from .fft import cores

    t_start = time.perf_counter()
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
    shape = source.shape
    t0 = time.perf_counter()
    transfer = _shared_transfer(model, method, plan.read_shape, per_channel[0])
    timing = {"otf": time.perf_counter() - t0, "read": 0.0, "write": 0.0, "restore": 0.0}
    timing["transforms"] = 0.0

    def assemble(band: list[TileBox], results) -> np.ndarray:
        y0, y1 = band[0].core[:2]
        rows = np.empty((y1 - y0, w, *shape[2:]), dtype=np.float32)
        for b, (core, sec, fsec, *_) in zip(band, results, strict=True):
            rows[:, b.core[2] : b.core[3]] = core
            timing["restore"] += sec
            timing["transforms"] += fsec
        return rows

    if _is_client(scheduler):
        client = scheduler
        src = client.scatter(source, broadcast=True) if isinstance(source, ArraySource) else source
        shared = client.scatter(transfer, broadcast=True)
        budgets = worker_budgets(client)

        def submit(band):
            return [
                client.submit(
                    _read_and_restore, src, b, shared, method, per_channel, budgets, pure=False
                )
                for b in band
            ]

        queue = [submit(b) for b in bands[: max(1, lookahead)]]
        nxt = len(queue)
        for band in bands:
            futures = queue.pop(0)
            if nxt < len(bands):
                queue.append(submit(bands[nxt]))
                nxt += 1
            results = client.gather(futures)
            timing["read"] += sum(r[3] for r in results)
            t0 = time.perf_counter()
            sink.write_rows(assemble(band, results), band[0].core[0])
            timing["write"] += time.perf_counter() - t0
            if progress is not None:
                progress(len(band))
        threads = min(budgets.values(), default=None)
    else:
        kw: dict[str, Any] = {"scheduler": scheduler}
        total = cores()
        nw = 1 if scheduler == "synchronous" else int(num_workers or total)
        if scheduler in ("threads", "processes"):
            kw["num_workers"] = nw
        threads = max(1, total // nw) if threads is None else max(1, int(threads))
        pipe = _Pipeline(source, sink, w)
        prepare = getattr(source, "prepare", None)
        prepare = dask.delayed(prepare, pure=False) if prepare is not None else (lambda d: d)
        try:
            pending = pipe.read(bands[0])
            for i, band in enumerate(bands):
                rows_in = pending.result()
                if i + 1 < len(bands):
                    pending = pipe.read(bands[i + 1])
                ry0 = band[0].read[0]
                tasks = []
                for b in band:
                    data = rows_in[b.read[0] - ry0 : b.read[1] - ry0, b.read[2] : b.read[3]]
                    tasks.append(
                        dask.delayed(restore_tile, pure=False)(
                            prepare(data), b, transfer, method, per_channel, threads=threads
                        )
                    )
                results = dask.compute(*tasks, **kw)
                del rows_in, tasks
                pipe.write(assemble(band, results), band[0].core[0])
                if progress is not None:
                    progress(len(band))
            pipe.flush()
        finally:
            pipe.close()
        timing["read"] += pipe.seconds["read"]
        timing["write"] += pipe.seconds["write"]
    timing["wall"] = time.perf_counter() - t_start
    timing["threads"] = threads
    info.update(
        {
            "tile": list(plan.tile),
            "halo": list(plan.halo),
            "ntiles": plan.ntiles,
            "options": [_plain(p) for p in per_channel],
            "timing": {k: (round(v, 3) if isinstance(v, float) else v) for k, v in timing.items()},
        }
    )
    return (sink.result if own_sink else None), info
