"""``dynmtf measure``: the MTF measured from straight edges in frames (slanted-edge method)."""

from __future__ import annotations

import csv
import json
import math
import re
import sys
from pathlib import Path

import click

from ._files import atomic_write, check_out_dir, unique_stem
from .limits import max_pixels_option, too_many_pixels
from .options import scene_options

#: A ``--roi`` holding more pixels than this (2048 x 2048, about 0.8 GB to measure) is
#: refused before any pixel is read unless ``--max-roi-pixels`` raises the limit: the
#: measurement holds every pixel of the region many times over (an 8000 x 8000 region
#: peaked at 10.7 GB), and the ESF uses only the pixels within 200 px of the edge.
MAX_ROI_PIXELS = 2048 * 2048
#: Peak memory of :func:`dynmtf.mtf.measure_edge` per pixel of its region, bytes
#: (measured 167 on 8000 x 8000, 193 on 1024 x 1024).
_ROI_BYTES_PER_PIXEL = 190
#: The plots this command writes, ``<stem>_edge<k>.png``: never read as frames.
_PLOT = re.compile(r".+_edge\d+\.png")

COLUMNS = (
    "file",
    "edge",
    "status",
    "x0",
    "y0",
    "x1",
    "y1",
    "normal_deg",
    "normal_sigma_deg",
    "mtf_nyquist",
    "model_mtf_nyquist",
    "rer",
    "overshoot",
    "undershoot",
    "fwhm",
    "noise",
    "contrast",
    "snr",
    "pixels",
    "truncated",
    "plot",
    "error",
)


def _roi(text: str) -> tuple[int, int, int, int]:
    try:
        vals = tuple(int(v) for v in text.split(","))
    except ValueError:
        vals = ()
    if len(vals) != 4:
        raise click.BadParameter(f"{text!r}: give x0,y0,x1,y1 (integers)", param_hint="--roi")
    return vals  # type: ignore[return-value]


def _check_roi_size(text: str, box: tuple[int, int, int, int], limit: int) -> None:
    """A usage error, before any pixel is read, for a region of more than ``limit``
    pixels (``--max-roi-pixels``)."""
    x0, y0, x1, y1 = box
    n = max(x1 - x0, 0) * max(y1 - y0, 0)
    if n > limit:
        raise click.BadParameter(
            f"{text!r} holds {x1 - x0} x {y1 - y0} = {n:,} pixels, above the limit of "
            f"{limit:,} (--max-roi-pixels; the measurement needs about "
            f"{_ROI_BYTES_PER_PIXEL} bytes a pixel of the region, "
            f"{n * _ROI_BYTES_PER_PIXEL / 1e9:.1f} GB here): the ESF uses only the pixels "
            "within 200 px of the edge, so give a region about 400 px across the edge (or "
            "several --roi along it), or raise --max-roi-pixels if the memory is there",
            param_hint="--roi",
        )


def _json_ready(obj):
    """``obj`` with every float that is not finite as None: JSON has no NaN (a parameter
    the fit does not identify has no standard error)."""
    import numpy as np

    if isinstance(obj, dict):
        return {k: _json_ready(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_json_ready(v) for v in obj]
    if isinstance(obj, float | np.floating):
        return float(obj) if math.isfinite(obj) else None
    return obj


def _shown_parameter(name: str, value, sigma, identified: bool) -> str:
    """One fitted parameter for the terminal: its value, its standard error or "no
    standard error" where it has none (not identified), never "nan"."""
    text = f"{name} {value:.4g}" if value is not None else f"{name} (none)"
    if sigma is None:
        return text + " (not identified: no standard error)"
    return text + f" ± {sigma:.2g}" + ("" if identified else " (not identified)")


def _plane(pixels, channel: int | None, name: str):
    import numpy as np

    a = np.asarray(pixels)
    if a.ndim == 3:
        if channel is None:
            if a.shape[-1] == 1:
                return a[..., 0]
            raise ValueError(
                f"{name} has {a.shape[-1]} channels: pick one with --channel (0 to "
                f"{a.shape[-1] - 1})"
            )
        if not 0 <= channel < a.shape[-1]:
            raise ValueError(f"{name} has {a.shape[-1]} channels; --channel {channel} is none")
        return a[..., channel]
    if channel not in (None, 0):
        raise ValueError(f"{name} has one channel; --channel {channel} is none")
    return a


def _model_curve(model, m):
    """The model's MTF and centroid-referred PTF along the measured normal, with a square
    pixel's aperture for a bare motion (a System brings its own detector)."""
    import numpy as np

    from .mtf_cmd import _centroid_along

    c, s = math.cos(m.normal), math.sin(m.normal)
    f = m.frequency
    h = np.asarray(model.otf(f * c, f * s), dtype=complex)
    if getattr(model, "motion", model) is model:
        h = h * np.sinc(f * c) * np.sinc(f * s)
    centroid = _centroid_along(model, m.normal)
    return np.abs(h), np.angle(h * np.exp(2j * math.pi * f * centroid))


def _pixel_cdf(x, a: float, b: float):
    """The distribution function of ``u.n`` for ``u`` uniform on a unit square pixel
    (``a, b = |cos|, |sin|`` of the normal): the sum of two uniforms, a trapezoid."""
    import numpy as np

    a, b = max(a, b), min(a, b)
    if b < 1e-12:
        return np.clip(x / a + 0.5, 0.0, 1.0)
    lo, mid = 0.5 * (a + b), 0.5 * (a - b)
    out = np.where(x < -mid, (x + lo) ** 2 / (2 * a * b), (x + 0.5 * a) / a)
    out = np.where(x >= mid, 1.0 - (lo - x) ** 2 / (2 * a * b), out)
    return np.where(x < -lo, 0.0, np.where(x >= lo, 1.0, out))


def _model_esf(model, m):
    """The fitted motion's normalised ESF on the measurement's distances, centred as the
    measured one is (on the LSF's centroid): the displacement along the normal at 4000
    instants of the exposure, each moving the pixel's own ESF (a Gaussian jitter then
    convolved in). In the spatial domain, so that a drift's sharp LSF has no ringing."""
    import numpy as np

    c, s = math.cos(m.normal), math.sin(m.normal)
    t = (np.arange(4000) + 0.5) / 4000 * model.exposure
    px, py = model.position(t)
    shift = px * c + py * s
    step = 1.0 / m.oversample
    x = m.distance - float(np.sum(m.lsf * m.distance) * step)
    esf = np.mean(_pixel_cdf(x[:, None] - (shift - shift.mean())[None, :], abs(c), abs(s)), axis=1)
    if model.jitter is not None and model.jitter.sigma > 0:
        sig = model.jitter.sigma
        if model.jitter.angle is not None:
            sig *= abs(math.cos(model.jitter.angle - m.normal))
        k = np.arange(-int(4 * sig / step) - 1, int(4 * sig / step) + 2) * step
        g = np.exp(-0.5 * (k / max(sig, 1e-9)) ** 2)
        esf = np.convolve(np.pad(esf, k.size, mode="edge"), g / g.sum(), mode="same")
        esf = esf[k.size : -k.size]
    return esf


def _plot(path: Path, m, title: str, curve=None, fitted=None) -> None:
    """The edge's figure; ``curve`` the scene's model (MTF, PTF), ``fitted`` the fitted
    motion's ``(mtf, esf)``."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(13.5, 4.0))
    ax_e, ax_l, ax_m = fig.subplots(1, 3)
    fig.subplots_adjust(left=0.05, right=0.95, top=0.84, bottom=0.14, wspace=0.28)
    d = m.distance
    ax_e.plot(d, m.esf, color="k", lw=1.2, label="measured")
    if fitted is not None:
        ax_e.plot(d, fitted[1], color="tab:purple", lw=1.0, ls="--", label="fitted motion")
    ax_e.axhline(0, color="0.7", lw=0.6)
    ax_e.axhline(1, color="0.7", lw=0.6)
    ax_e.axvspan(*m.support, color="tab:blue", alpha=0.08, label="LSF support")
    span = d[m.window > 0]
    reach = 1.5 * (span[-1] - span[0])
    ax_e.set_xlim(max(d[0], span[0] - reach), min(d[-1], span[-1] + reach))
    ax_e.set(xlabel="distance from the edge along its normal (px)", ylabel="ESF (normalised)")
    ax_e.set_title(f"ESF: RER {m.rer:.3f}, overshoot {m.overshoot:.3f}", fontsize=10)
    ax_e.legend(loc="lower right", fontsize=8)
    ax_l.plot(d, m.lsf / max(m.lsf.max(), 1e-300), color="tab:blue", lw=1.2, label="LSF")
    ax_l.plot(d, m.window, color="tab:orange", lw=0.9, ls="--", label="window")
    pad = 0.5 * (span[-1] - span[0])
    ax_l.set(xlabel="distance (px)", ylabel="LSF (peak 1)", xlim=(span[0] - pad, span[-1] + pad))
    ax_l.set_title(f"LSF: FWHM {m.fwhm:.2f} px, noise {m.noise:.3g}", fontsize=10)
    ax_l.legend(loc="upper right", fontsize=8)
    f = m.frequency
    ax_m.plot(f, m.mtf, color="k", lw=1.4, label="measured MTF")
    if curve is not None:
        ax_m.plot(f, curve[0], color="tab:red", lw=1.0, ls="--", label="model x pixel")
    if fitted is not None:
        ax_m.plot(f, fitted[0], color="tab:purple", lw=1.0, ls="--", label="fitted x pixel")
    ax_m.axvline(0.5, color="0.6", lw=0.7, ls=":")
    ax_m.text(0.5, 1.02, " Nyquist", fontsize=8, color="0.4")
    ax_m.set(xlabel="cycles/px along the normal", ylabel="MTF", ylim=(0, 1.1), xlim=(0, f[-1]))
    ax_m.set_title(f"MTF at Nyquist {m.mtf_nyquist:.3f}", fontsize=10)
    axp = ax_m.twinx()
    keep = m.mtf > 0.05
    axp.plot(f[keep], m.ptf[keep], color="tab:green", lw=0.8, alpha=0.7, label="PTF")
    if curve is not None:
        axp.plot(f[keep], curve[1][keep], color="tab:olive", lw=0.7, ls=":", label="model PTF")
    axp.set(ylabel="PTF about the centroid (rad)", ylim=(-math.pi, math.pi))
    h1, l1 = ax_m.get_legend_handles_labels()
    h2, l2 = axp.get_legend_handles_labels()
    ax_m.legend(h1 + h2, l1 + l2, loc="upper right", fontsize=8)
    fig.suptitle(
        f"{title}\nedge at {m.point[0]:.1f}, {m.point[1]:.1f} (x, y); normal "
        f"{math.degrees(m.normal):.2f} deg (dark to bright); SNR {m.snr:.0f}; "
        f"ROI {m.roi}{'; LSF truncated by the ROI' if m.truncated else ''}",
        fontsize=10,
    )
    atomic_write(path, lambda tmp: fig.savefig(tmp, format="png", dpi=100))


def _fit(f: Path, stem: str, measured, scene_source, output: Path, overwrite: bool, rows, free):
    """The motion fitted to one frame's edges, written as a scene file: ``(motion,
    record)``, or ``(None, None)`` (and a failed row) when it cannot be. The scene's optics
    and detector, if any, enter the fit: fixed, or fitted from there when in ``free``."""
    from ..mtf.fit import fit_motion

    exposure = 1.0
    optics = detector = None
    if not scene_source.is_default:  # a System's exposure is its motion's
        model = scene_source.for_frame(str(f)).model
        exposure = float(getattr(getattr(model, "motion", model), "exposure", 1.0))
        optics, detector = getattr(model, "optics", None), getattr(model, "detector", None)
    path = output / f"{stem}_fit.toml"
    try:
        if path.exists() and not overwrite:
            raise ValueError(f"{path} exists; pass --overwrite to replace it")
        fit = fit_motion(measured, exposure, optics=optics, detector=detector, free=free)
    except ValueError as exc:
        rows.append({"file": str(f), "edge": "fit", "status": "failed", "error": str(exc)})
        return None, None
    atomic_write(
        path,
        lambda tmp: tmp.write_text(
            fit.scene_toml(f"fitted by dynmtf measure --fit to {len(measured)} edge(s) of {f.name}")
        ),
    )
    return fit.motion, {
        "file": str(f),
        "scene_file": str(path),
        "exposure_s": exposure,
        "kind": fit.kind,
        "parameters": fit.parameters,
        "sigma": fit.sigma,
        "identifiable": fit.identifiable,
        "correlation": fit.correlation,
        "notes": list(fit.notes),
        "chi2": fit.chi2,
        "optics": repr(fit.optics) if fit.optics is not None else None,
        "detector": repr(fit.detector) if fit.detector is not None else None,
        "edges": len(measured),
    }


@click.command()
@click.argument("frames", nargs=-1, required=True)
@click.option(
    "--roi",
    "rois",
    multiple=True,
    metavar="X0,Y0,X1,Y1",
    help="A region holding one straight edge (half-open pixels, x the column); repeat "
    "for several. Default: find the edges (--edges).",
)
@click.option(
    "--edges",
    "n_edges",
    type=click.IntRange(1, 50),
    default=3,
    show_default=True,
    help="Without --roi: measure the best this many regions found.",
)
@click.option(
    "--size",
    type=click.IntRange(16, 1024),
    default=64,
    show_default=True,
    help="Without --roi: the side of the regions searched, px (a smaller frame's own).",
)
@click.option("--channel", type=int, help="The channel of a multi-channel frame.")
@click.option(
    "--oversample",
    type=click.IntRange(2, 16),
    default=4,
    show_default=True,
    help="ESF bins per pixel.",
)
@click.option(
    "--fit",
    "do_fit",
    is_flag=True,
    help="Also fit the motion to each frame's edges (drift, and a vibration where the "
    "edges need one) and write it as <stem>_fit.toml for dynmtf restore --scene. "
    "Frequencies are in Hz of the scene's exposure (--exposure/--scene), else per "
    "1 s exposure.",
)
@click.option(
    "--fit-free",
    "fit_free",
    type=click.Choice(["optics", "detector"]),
    multiple=True,
    help="With --fit: also fit the scene's optics (a diffraction lens's cut-off, as its "
    "f-number, or a Gaussian's sigma; the scene must have [optics]) or the detector's fill "
    "factor (from the scene's, else 1). Without it the scene's optics and detector are "
    "held fixed. Repeatable.",
)
@scene_options
@click.option(
    "-o",
    "--output",
    type=click.Path(file_okay=False, path_type=Path),
    default=Path("dynmtf-measure"),
    show_default=True,
    help="Folder for measure.json, measure.csv and a PNG per edge.",
)
@click.option("--overwrite", is_flag=True, help="Replace existing outputs.")
@max_pixels_option
@click.option(
    "--max-roi-pixels",
    type=click.IntRange(1, None),
    default=MAX_ROI_PIXELS,
    show_default=True,
    help=f"Refuse a --roi of more pixels (the measurement holds about "
    f"{_ROI_BYTES_PER_PIXEL} bytes a pixel of its region).",
)
def measure(
    frames,
    rois,
    n_edges: int,
    size: int,
    channel: int | None,
    oversample: int,
    do_fit: bool,
    fit_free: tuple[str, ...],
    scene_source,
    output: Path,
    overwrite: bool,
    max_pixels: int,
    max_roi_pixels: int,
) -> None:
    """The MTF measured from straight edges in FRAMES (ISO 12233 slanted-edge method):
    per edge its MTF and PTF along the normal, ESF, LSF, RER, overshoot, FWHM and noise.
    With a scene (--scene or the scene options) the model's MTF along each normal is
    drawn beside the measured one.

    FRAMES may be files, folders and globs (this command's own plots, <stem>_edgeN.png,
    are passed over). Edges should be slanted 2 degrees or more from the pixel grid and
    its diagonals. A GeoTIFF's nodata pixels and an integer file's saturated ones (its
    type's maximum) are left out.

    \b
    Examples:
      dynmtf measure frame.tif                       # the 3 best edges found
      dynmtf measure frame.tif --roi 100,40,164,104 --scene scene.toml -o m/

    Exit codes: 0 ok, 1 some frames or edges could not be measured, 2 usage error.
    """
    import numpy as np

    from ..io import FrameIOError, read_frame, read_header
    from ..mtf.edge import _find_edges_info, _none_found, measure_edge
    from . import batch

    boxes = [_roi(r) for r in rois]
    src = click.get_current_context().get_parameter_source
    for name, flag in (("n_edges", "--edges"), ("size", "--size")):
        if boxes and src(name) == click.core.ParameterSource.COMMANDLINE:
            raise click.UsageError(f"{flag} chooses regions to find: give it without --roi")
    if fit_free and not do_fit:
        raise click.UsageError("--fit-free says what --fit also fits: give it with --fit")
    if "optics" in fit_free and scene_source.is_default:
        raise click.UsageError(
            "--fit-free optics fits the scene's optics from its values: give a scene with "
            "[optics] (--scene)"
        )
    for text, box in zip(rois, boxes, strict=True):
        _check_roi_size(text, box, max_roi_pixels)
    files, errors = batch.expand_inputs(frames)
    plots = [f for f in files if _PLOT.fullmatch(f.name)]  # an earlier run's, in a folder
    files = [f for f in files if not _PLOT.fullmatch(f.name)]
    stems: dict[str, Path] = {}
    stem_of = {f: unique_stem(f, stems) for f in files}  # a/x.tif, b/x.tif: x and x-2
    # every output this run may write, checked before any work: a plot left by an earlier
    # run would otherwise fail its edge (and a partial rerun mix two runs' figures)
    table, doc = output / "measure.csv", output / "measure.json"
    planned = [table, doc]
    for stem in stem_of.values():
        planned += [output / f"{stem}_edge{k}.png" for k in range(len(boxes) or n_edges)]
        if do_fit:
            planned.append(output / f"{stem}_fit.toml")
    there = [p for p in planned if p.exists()]
    if there and not overwrite:
        more = f" (and {len(there) - 1} more of this run's outputs)" if len(there) > 1 else ""
        raise click.UsageError(
            f"{there[0]} exists{more}; pass --overwrite to replace " + ("them" if more else "it")
        )
    check_out_dir(output)  # -o under a file: exit 2 now, not a traceback
    rows = [
        {"file": e["input"], "edge": "", "status": "failed", "error": e["error"]} for e in errors
    ]
    curves, fits = [], []
    for f in files:
        measured, drawn = [], []
        stem = stem_of[f]
        try:
            refused = too_many_pixels(f, read_header(f).info.shape, max_pixels)
            if refused:
                raise ValueError(refused)
            frame = read_frame(f)
            plane = _plane(frame.pixels, channel, str(f))
            if frame.nodata is not None:  # missing, as to estimate and restore
                plane = np.where(plane == frame.nodata, np.float32(np.nan), plane)
            # the file's pixels are floats: an integer file's saturation level is its
            # type's maximum, given so that measure_edge leaves those pixels out (and says
            # so, as it does for the integer array itself)
            saturation = frame.saturation
            model = None if scene_source.is_default else scene_source.for_frame(str(f)).model
            if boxes:
                todo = list(boxes)
            else:  # candidates beyond n_edges stand in for those that cannot be measured
                found, search = _find_edges_info(plane, size, 3 * n_edges, saturation)
                todo = [c.roi for c in found]
                if not todo:
                    why = _none_found(search, str(f))
                    if not search["near_axis"]:
                        why += "; give one with --roi" + (
                            ", or try another --size" if search["size"] >= 16 else ""
                        )
                    raise ValueError(why)
        except (FrameIOError, ValueError, OSError) as exc:
            rows.append({"file": str(f), "edge": "", "status": "failed", "error": str(exc)})
            continue
        k = 0
        for box in todo:
            if not boxes and k >= n_edges:
                break
            x0, y0, x1, y1 = box
            row = {"file": str(f), "edge": k, "x0": x0, "y0": y0, "x1": x1, "y1": y1}
            try:
                m = measure_edge(plane, box, oversample=oversample, saturation=saturation)
            except ValueError as exc:
                # a region found automatically that does not measure is passed over
                row.update(status="skipped" if not boxes else "failed", error=str(exc))
                row["edge"] = ""
                rows.append(row)
                continue
            fig = m.figures()
            png = output / f"{stem}_edge{k}.png"
            row.update(
                {key: fig[key] for key in fig if key in COLUMNS},
                status="ok",
                plot=str(png),
                error="",
            )
            entry = {"file": str(f), "edge": k, "figures": fig, **m.as_dict()}
            curve = None
            if model is not None:
                curve = _model_curve(model, m)
                row["model_mtf_nyquist"] = float(np.interp(0.5, m.frequency, curve[0]))
                entry.update(model_mtf=curve[0].tolist(), model_ptf=curve[1].tolist())
            _plot(png, m, f"{f.name}, edge {k}", curve)
            rows.append(row)
            curves.append(entry)
            measured.append(m)
            drawn.append((png, m, f"{f.name}, edge {k}", curve))
            k += 1
        if do_fit and measured:
            motion, record = _fit(
                f, stem, measured, scene_source, output, overwrite, rows, fit_free
            )
            fits.append(record)
            if motion is not None:  # the figures again, with the fitted motion's curves
                for png, m, title, curve in drawn:
                    _plot(png, m, title, curve, (_model_curve(motion, m)[0], _model_esf(motion, m)))
        if not boxes and k == 0:
            rows.append(
                {
                    "file": str(f),
                    "edge": "",
                    "status": "failed",
                    "error": f"none of the {len(todo)} regions found holds a usable edge",
                }
            )

    def write_csv(tmp: Path) -> None:
        with tmp.open("w", newline="") as fh:
            w = csv.DictWriter(fh, COLUMNS, extrasaction="ignore")
            w.writeheader()
            for r in rows:
                w.writerow({c: r.get(c, "") for c in COLUMNS})

    atomic_write(table, write_csv)
    # JSON has no NaN: a figure that is not finite (the standard error of a parameter the
    # fit does not identify) is null, and allow_nan=False makes a missed one an error
    fits = [x for x in fits if x is not None]
    body = _json_ready({"edges": curves, **({"fits": fits} if do_fit else {})})
    fits = body.get("fits", [])
    text = json.dumps(body, indent=1, allow_nan=False)
    atomic_write(doc, lambda tmp: tmp.write_text(text))
    ok = [r for r in rows if r["status"] == "ok"]
    for r in ok:
        click.echo(
            f"{r['file']} edge {r['edge']} ({r['x0']},{r['y0']},{r['x1']},{r['y1']}): "
            f"MTF at Nyquist {r['mtf_nyquist']:.3f}, RER {r['rer']:.3f}, overshoot "
            f"{r['overshoot']:.3f}, FWHM {r['fwhm']:.2f} px, normal {r['normal_deg']:.2f} deg"
            + (
                f"; model {r['model_mtf_nyquist']:.3f}"
                if r.get("model_mtf_nyquist") is not None
                else ""
            )
        )
    for r in rows:
        if r["status"] != "ok":
            where = f" edge {r['edge']}" if r.get("edge") != "" else ""
            box = f" ({r['x0']},{r['y0']},{r['x1']},{r['y1']})" if "x0" in r else ""
            click.echo(f"{r['status']}: {r['file']}{where}{box}: {r['error']}", err=True)
    for fit in fits:
        shown = ", ".join(
            _shown_parameter(k, v, fit["sigma"].get(k), fit["identifiable"].get(k, False))
            for k, v in fit["parameters"].items()
        )
        click.echo(f"fit {fit['file']}: {fit['kind']}: {shown}; wrote {fit['scene_file']}")
        for note in fit["notes"]:
            click.echo(f"  note: {note}")
    ignored = f"; {len(plots)} ignored (plots of dynmtf measure)" if plots else ""
    click.echo(f"{len(ok)} edge(s) measured{ignored}; wrote {table}, {doc}")
    sys.exit(1 if any(r["status"] == "failed" for r in rows) or not ok else 0)
