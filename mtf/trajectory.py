"""A measured image-motion trajectory (attitude telemetry, jitter from parallax, ...).

The path between samples is taken as piecewise linear, and the OTF of that
path is integrated *exactly*: on a segment from ``r_j`` to ``r_{j+1}``,
``(1/dt) int exp(-2 pi i f.r(t)) dt = exp(-2 pi i f.r_j) E(-2 pi f.(r_{j+1} - r_j))``
with ``E(b) = (e^{ib} - 1)/(ib)``. So the only error is the interpolation of
the true path between samples (second order in the sample spacing), none
from quadrature; a path sampled from a :class:`dynmtf.mtf.Motion` converges to its
OTF as ``O(dt^2)``.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np

from .model import _broadcast

__all__ = ["Trajectory"]


def _excerpt(text: str, n: int = 12) -> str:
    """A short, escaped quote of a line that failed to parse: an error about a file that is
    not a trajectory must not print the file (``trajectory = "/etc/passwd"``)."""
    return repr(text[:n]) + ("..." if len(text) > n else "")


class Trajectory:
    """Sampled image positions ``(x(t), y(t))`` in pixels over one exposure.

    Parameters
    ----------
    t : (n,) array, seconds, strictly increasing, n >= 2. The exposure is
        ``t[-1] - t[0]``.
    x, y : (n,) arrays of positions in pixels (``y=None``: 0).

    Examples
    --------
    A measured drift of 6 px in 1 s, sampled at 5 instants:

    >>> import numpy as np
    >>> tr = Trajectory(np.linspace(0, 1, 5), np.linspace(0, 6, 5))
    >>> tr.exposure, tr.extent()
    (1.0, (0.0, 6.0, 0.0, 0.0))
    >>> round(abs(complex(tr.otf(0.1))), 6)  # |sinc(0.6)| of the uniform drift
    0.504551
    """

    def __init__(self, t, x, y=None) -> None:
        t = np.asarray(t, dtype=float).ravel()
        x = np.asarray(x, dtype=float).ravel()
        y = np.zeros_like(x) if y is None else np.asarray(y, dtype=float).ravel()
        for name, arr in (("t", t), ("x", x), ("y", y)):
            if not np.all(np.isfinite(arr)):
                bad = int(np.flatnonzero(~np.isfinite(arr))[0])
                raise ValueError(f"Trajectory.{name}[{bad}] is not finite: {arr[bad]!r}")
        if not (t.size == x.size == y.size):
            raise ValueError(
                f"Trajectory t, x, y must have equal lengths, got {t.size}, {x.size}, {y.size}"
            )
        if t.size < 2:
            raise ValueError(f"Trajectory needs at least 2 samples, got {t.size}")
        dt = np.diff(t)
        if np.any(dt <= 0):
            bad = int(np.flatnonzero(dt <= 0)[0])
            raise ValueError(
                f"Trajectory.t must be strictly increasing: t[{bad}]={t[bad]!r}, "
                f"t[{bad + 1}]={t[bad + 1]!r}"
            )
        self.t, self.x, self.y = t, x, y
        for arr in (self.t, self.x, self.y):
            arr.setflags(write=False)

    @property
    def exposure(self) -> float:
        return float(self.t[-1] - self.t[0])

    # BlurModel members (see dynmtf.mtf.protocol): a measured path and nothing else
    jitter = None
    optics = None
    detector = None
    phase_averageable = False

    @property
    def motion(self) -> Trajectory:
        return self

    def support(self) -> tuple[float, float, float, float]:
        """The PSF's box: the path's :meth:`extent` (a trajectory has no static parts)."""
        return self.extent()

    @classmethod
    def from_csv(cls, path: str | Path) -> Trajectory:
        """Read a CSV with columns ``t, x, y`` (header row with those names; y optional)."""
        path = Path(path)
        try:
            with path.open(newline="", encoding="utf-8") as fh:
                rows = list(csv.reader(fh))
        except OSError as exc:
            raise ValueError(f"{path}: cannot read trajectory CSV: {exc.strerror}") from None
        except UnicodeDecodeError:
            raise ValueError(f"{path}: not a text (UTF-8) CSV file") from None
        except csv.Error as exc:
            raise ValueError(f"{path}: not a CSV file ({exc})") from None
        rows = [r for r in rows if r and not r[0].lstrip().startswith("#")]
        if not rows:
            raise ValueError(f"{path}: empty trajectory CSV")
        header = [h.strip().lower() for h in rows[0]]
        if "t" not in header or "x" not in header:
            raise ValueError(
                f"{path}: the first line must name the columns t, x (and y); it starts "
                f"{_excerpt(','.join(rows[0]))}"
            )
        cols = {name: header.index(name) for name in ("t", "x", "y") if name in header}
        data: dict[str, list[float]] = {k: [] for k in cols}
        for lineno, row in enumerate(rows[1:], start=2):
            for name, j in cols.items():
                try:
                    data[name].append(float(row[j]))
                except (IndexError, ValueError):
                    cell = _excerpt(row[j]) if j < len(row) else "<missing>"
                    raise ValueError(
                        f"{path}: line {lineno}, column {name!r}: not a number: {cell}"
                    ) from None
        try:
            return cls(data["t"], data["x"], data.get("y"))
        except ValueError as exc:
            raise ValueError(f"{path}: {exc}") from None

    def position(self, t) -> tuple[np.ndarray, np.ndarray]:
        """The displacement ``(x, y)``, pixels, at times ``t`` in seconds from the start of
        the exposure (``self.t[0]``), linear between the samples."""
        t = np.asarray(t, dtype=float) + self.t[0]
        return np.interp(t, self.t, self.x), np.interp(t, self.t, self.y)

    def extent(self) -> tuple[float, float, float, float]:
        return float(self.x.min()), float(self.x.max()), float(self.y.min()), float(self.y.max())

    def otf(self, fx, fy=None, *, tol: float = 1e-12, method: str = "auto") -> np.ndarray:
        """Complex OTF of the piecewise-linear path (exact integration; tol unused)."""
        from .evaluate import exposure_average  # keeps numba out of `import`

        del tol, method
        fx, fy = _broadcast(fx, fy)
        shape = fx.shape
        fx = fx.ravel()
        fy = fy.ravel()
        w = np.diff(self.t) / self.exposure
        x0, y0 = self.x[:-1], self.y[:-1]
        dx, dy = np.diff(self.x), np.diff(self.y)
        out = np.empty(fx.size, dtype=complex)
        step = max(1, 2**21 // w.size)
        for a in range(0, fx.size, step):
            u = fx[a : a + step, None]
            v = fy[a : a + step, None]
            phase0 = u * x0 + v * y0  # cycles
            phase0 = phase0 - np.round(phase0)
            seg = np.exp(-2j * math.pi * phase0) * exposure_average(
                -2 * math.pi * (u * dx + v * dy)
            )
            out[a : a + step] = seg @ w
        return out.reshape(shape)

    def mtf(self, fx, fy=None, **kw) -> np.ndarray:
        return np.abs(self.otf(fx, fy, **kw))

    def ptf(self, fx, fy=None, **kw) -> np.ndarray:
        return np.angle(self.otf(fx, fy, **kw))

    def otf_grid(self, shape: tuple[int, int], *, tol: float = 1e-9) -> np.ndarray:
        from .grid import otf_grid

        return otf_grid(self, shape, tol=tol)

    def psf(self, shape=None, *, kind: str = "pixel") -> np.ndarray:
        """The blur kernel on the pixel grid, centred and normalised (:func:`dynmtf.mtf.kernel.psf`:
        ``kind="pixel"``, non-negative and compact, or ``"band-limited"``)."""
        from .kernel import psf

        return psf(self, shape, kind=kind)

    def __repr__(self) -> str:
        return f"Trajectory(n={self.t.size}, exposure={self.exposure:g} s)"
