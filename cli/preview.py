"""The before/after figure of ``dynmtf restore``: labelled frames, a detail at native
resolution, and the MTF of the model with the restoration's effective transfer.

Drawn with matplotlib's object API (imported here only, when a preview is written; no
pyplot, whose global state is not thread-safe, and batches draw from several threads) into
an RGB array,
then written by :func:`dynmtf.io.write_frame` with the ``preview`` provenance that tells
the batch's resume logic it is not a restored frame.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

#: Side of the detail crop, pixels (shown without resampling).
DETAIL = 128


def _display(a: np.ndarray) -> np.ndarray:
    a = np.asarray(a, dtype=np.float32)
    if a.ndim == 3:
        a = a[..., :3] if a.shape[2] >= 3 else a[..., 0]
    return a


def detail_box(frame: np.ndarray, size: int = DETAIL) -> tuple[int, int, int]:
    """``(y0, x0, n)``: the ``n x n`` window (``n <= size``) of ``frame`` with the most
    gradient energy, where restoration shows best.

    Parameters
    ----------
    frame : ndarray, (H, W) or (H, W, C)
    size : int

    Returns
    -------
    (int, int, int)

    Examples
    --------
    >>> import numpy as np
    >>> f = np.zeros((300, 300)); f[200:, 240:] = 1.0  # one corner holds all the edges
    >>> y0, x0, n = detail_box(f, 64)
    >>> n, 136 <= y0 <= 200, 176 <= x0 <= 240
    (64, True, True)
    """
    a = _display(frame)
    if a.ndim == 3:
        a = a.mean(axis=2)
    a = np.nan_to_num(a)
    h, w = a.shape
    n = int(min(size, h, w))
    gy, gx = np.gradient(a)
    e = gy * gy + gx * gx
    c = np.zeros((h + 1, w + 1))
    c[1:, 1:] = e.cumsum(0).cumsum(1)
    step = max(1, n // 8)
    ys, xs = np.arange(0, h - n + 1, step), np.arange(0, w - n + 1, step)

    def corner(dy, dx):  # the integral image at every window's corner (dy, dx)
        return c[np.ix_(ys + dy, xs + dx)]

    sums = corner(n, n) - corner(0, n) - corner(n, 0) + corner(0, 0)
    i, j = np.unravel_index(int(np.argmax(sums)), sums.shape)
    return int(ys[i]), int(xs[j]), n


def cut_directions(model) -> list[tuple[float, str]]:
    """The directions (radians, names) whose MTF cuts matter: the drift's and each
    vibration's, merged within 1 degree (a blur is invisible in a cut across it).

    Parameters
    ----------
    model : BlurModel

    Returns
    -------
    list of (float, str)

    Examples
    --------
    >>> import math
    >>> from dynmtf import mtf
    >>> m = mtf.Motion(1.0, mtf.Linear(15.0, math.radians(35)),
    ...                [mtf.Vibration(2.0, 5.0, 0.0, math.radians(125))])
    >>> [(round(math.degrees(a)), n) for a, n in cut_directions(m)]
    [(35, 'drift'), (125, 'vibration 0')]
    """
    motion = getattr(model, "motion", model)
    out: list[tuple[float, str]] = []
    lin = getattr(motion, "linear", None)
    if lin is not None and lin.velocity != 0:
        out.append((lin.angle, "drift"))
    for i, v in enumerate(getattr(motion, "vibrations", ())):
        if v.amplitude != 0 and v.frequency != 0:
            out.append((v.angle, f"vibration {i}"))
    kept: list[tuple[float, str]] = []
    for ang, name in out or [(0.0, "x")]:
        for j, (a, n) in enumerate(kept):
            if abs(math.remainder(ang - a, math.pi)) < math.radians(1):
                kept[j] = (a, f"{n} + {name}")
                break
        else:
            kept.append((ang, name))
    return kept


def _mtf_panel(ax, model, method: str, params: dict[str, Any], work: tuple[int, int]) -> None:
    from dynmtf.restore.prior import prior_values

    f = np.linspace(0.0, 0.5, 256)
    reg = params.get("reg")
    reg = float(reg[0]) if isinstance(reg, list) and reg else None
    beta = params.get("beta")
    beta = float(beta[0]) if isinstance(beta, list) and beta else None
    colours = ("C0", "C1", "C2", "C3", "C4")
    for k, (ang, name) in enumerate(cut_directions(model)[:5]):
        fx, fy = f * math.cos(ang), f * math.sin(ang)
        h = np.asarray(model.otf(fx, fy))
        col = colours[k]
        ax.plot(f, np.abs(h), color=col, label=f"model |H|, {name} ({math.degrees(ang):.0f}°)")
        if method == "wiener" and reg is not None:
            q = prior_values(fx, fy, work, params.get("prior", "spectrum"), beta)
            eff = np.abs(h) ** 2 / (np.abs(h) ** 2 + reg * q)
            ax.plot(f, eff, color=col, ls="--", label=f"restored |H W|, {name}")
    ax.set_xlim(0, 0.5)
    ax.set_ylim(0, 1.05)
    ax.set_xlabel("spatial frequency (cycles/pixel)")
    ax.set_ylabel("MTF")
    ax.set_title("MTF: the blur, and blur × Wiener filter" if method == "wiener" else "MTF")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="upper right")


def before_after(
    path: Path,
    before: np.ndarray,
    after: np.ndarray,
    *,
    name: str,
    model,
    method: str,
    params: dict[str, Any],
    figures: dict[str, Any],
    model_lines: list[str],
    overwrite: bool = False,
) -> list[str]:
    """Write the labelled before/after PNG of one restoration; returns its texts (titles,
    axis labels, legend entries and the figures' panel).

    Parameters
    ----------
    path : Path
        The PNG.
    before, after : ndarray
        The input and the restored frame (one stretch, the input's percentiles).
    name : str
        The input's name, for the title.
    model : BlurModel or None
        Its MTF cuts are drawn (along the drift and each vibration); None: no MTF panel.
    method : {"wiener", "rl"}
    params : dict
        The restoration's chosen parameters (``reg``, ``beta``, ``prior``, ``work_shape``).
    figures : dict
        No-reference figures (:func:`dynmtf.restore.quality.no_reference`), and ``psnr``
        and ``psnr_input`` when a sharp frame exists (the demos).
    model_lines : list of str
        The model's components as restored (:func:`dynmtf.restore.visible.describe`).
    overwrite : bool

    Returns
    -------
    list of str

    Examples
    --------
    >>> import tempfile, numpy as np
    >>> from dynmtf import mtf
    >>> g = np.random.default_rng(0).random((64, 80))
    >>> p = Path(tempfile.mkdtemp()) / "f_before_after.png"
    >>> texts = before_after(p, g, g, name="f.tif", model=mtf.Motion(1.0, mtf.Linear(5.0)),
    ...                      method="rl", params={}, figures={}, model_lines=["drift 5 px/s"])
    >>> p.exists(), "input (blurred), 80 × 64 px" in texts
    (True, True)
    """
    # the object API, not pyplot: a batch draws previews from several threads at once
    import matplotlib.text
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.patches import Rectangle

    from dynmtf.io import write_frame

    b, a = _display(before), _display(after)
    finite = b[np.isfinite(b)]
    lo, hi = np.percentile(finite, [0.5, 99.5]) if finite.size else (0.0, 1.0)
    hi = hi if hi > lo else lo + 1.0

    def shown(x):
        return np.clip((np.nan_to_num(x) - lo) / (hi - lo), 0, 1)

    y0, x0, n = detail_box(b)
    step = max(1, math.ceil(max(b.shape[:2]) / 1024))  # whole frames: at most 1024 px shown
    fig = Figure(figsize=(13, 8.6), dpi=100)
    canvas = FigureCanvasAgg(fig)
    # fixed margins: tight_layout measured every tick label, 0.5 s of a 2 s figure
    grid = fig.add_gridspec(
        2,
        3,
        height_ratios=(1.25, 1),
        left=0.02,
        right=0.98,
        top=0.92,
        bottom=0.07,
        wspace=0.12,
        hspace=0.18,
    )
    cmap = "gray" if b.ndim == 2 else None
    for col, (img, label) in enumerate(((b, "input (blurred)"), (a, f"restored ({method})"))):
        ax = fig.add_subplot(grid[0, col])
        ax.imshow(
            shown(img[::step, ::step]),
            cmap=cmap,
            vmin=0,
            vmax=1,
            interpolation="antialiased",
            extent=(-0.5, img.shape[1] - 0.5, img.shape[0] - 0.5, -0.5),
        )
        ax.add_patch(Rectangle((x0 - 0.5, y0 - 0.5), n, n, fill=False, ec="yellow", lw=1.2))
        ax.set_title(f"{label}, {img.shape[1]} × {img.shape[0]} px", fontsize=10)
        ax.set_axis_off()
        dx = fig.add_subplot(grid[1, col])
        dx.imshow(
            shown(img[y0 : y0 + n, x0 : x0 + n]),
            cmap=cmap,
            vmin=0,
            vmax=1,
            interpolation="nearest",
        )
        dx.set_title(f"detail {n} × {n} px at x={x0}, y={y0}, pixel for pixel", fontsize=9)
        dx.set_axis_off()
    info_ax = fig.add_subplot(grid[0, 2])
    info_ax.set_axis_off()
    lines = ["model restored with:", *[f"  {m}" for m in model_lines]]
    if params.get("reg"):
        lines.append(
            f"Wiener: reg {params['reg'][0]:.3g}, prior beta {params.get('beta', [0])[0]:.2f}"
        )
    if params.get("iterations"):
        lines.append(f"iterations: {params['iterations'][0]}")
    if figures.get("psnr") is not None:
        lines.append(f"PSNR {figures['psnr']:.2f} dB against the sharp frame")
        if figures.get("psnr_input") is not None:
            lines.append(f"  (the input: {figures['psnr_input']:.2f} dB)")
    else:
        lines.append("no reference: figures from the frames themselves")
    for key, label in (
        ("noise_ratio", "noise gain (output / input)"),
        ("overshoot", "overshoot (of the input's range)"),
        ("mtf_nyquist_x_before", "MTF at Nyquist along x, before"),
        ("mtf_nyquist_x_after", "MTF at Nyquist along x, after"),
    ):
        v = figures.get(key)
        if v is not None:
            lines.append(f"{label}: {v:.3g}")
    info_ax.text(0.0, 1.0, "\n".join(lines), va="top", ha="left", fontsize=9, family="monospace")
    if model is not None:
        work = tuple(params.get("work_shape") or b.shape[:2])
        _mtf_panel(fig.add_subplot(grid[1, 2]), model, method, params, work)
    fig.suptitle(f"{name}: restored by dynmtf ({method})", fontsize=12)
    canvas.draw()
    rgb = np.asarray(canvas.buffer_rgba())[..., :3].astype(np.float32)
    texts = [t.get_text() for t in fig.findobj(matplotlib.text.Text) if t.get_text()]
    write_frame(
        path,
        rgb,
        dtype=np.uint8,
        overwrite=overwrite,
        provenance={"tool": "dynmtf restore", "preview": True},
    )
    return texts
