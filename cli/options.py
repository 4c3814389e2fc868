"""Options shared by the commands: the scene (a file, one-off options, or the default) and
the edge figures' ground sample distance and elevation."""

from __future__ import annotations

import functools
from pathlib import Path
from typing import TYPE_CHECKING

import click

if TYPE_CHECKING:  # the model (numpy and all) loads when a scene is read, not for --help
    from ..mtf.scene import Scene

DEFAULT_SCENE = "paper"  # the paper's scene, embedded below


def default_scene() -> Scene:
    """The paper's scene: drift 12 px/s along x + vibration 8 px at 1 Hz, te = 1 s."""
    from ..mtf.scene import scene_from_options

    return scene_from_options(exposure=1.0, velocity=12.0, vibration=["8,1,0,0"])


_SCENE_OPTIONS = [
    click.option(
        "--scene",
        "scene_file",
        type=click.Path(dir_okay=False, path_type=Path),
        help="TOML scene file (see samples/scenes/example.toml).",
    ),
    click.option("--exposure", type=float, help="Exposure time te, seconds."),
    click.option("--velocity", type=float, help="Drift velocity, pixels/second."),
    click.option("--drift-angle", type=float, help="Drift direction, degrees (0 = +x)."),
    click.option(
        "--vibration",
        multiple=True,
        metavar="D,NU[,PHASE[,ANGLE]]",
        help="Vibration: amplitude px, frequency Hz, phase deg (or 'random'), "
        "angle deg. Repeatable.",
    ),
    click.option("--jitter", metavar="SIGMA[,ANGLE]", help="Gaussian jitter, pixels."),
    click.option(
        "--trajectory",
        type=click.Path(dir_okay=False, path_type=Path),
        help="Measured path: CSV with columns t, x, y (s, px, px).",
    ),
    click.option("--f-number", type=float, help="Diffraction optics: f-number."),
    click.option("--wavelength", type=float, help="Diffraction optics: wavelength, um."),
    click.option("--pixel-pitch", type=float, help="Diffraction optics: pixel pitch, um."),
    click.option("--optics-sigma", type=float, help="Gaussian optics: sigma, pixels."),
    click.option("--fill-factor", type=float, help="Detector fill factor in (0, 1]."),
]

_OPTION_KEYS = (
    "exposure",
    "velocity",
    "drift_angle",
    "vibration",
    "jitter",
    "trajectory",
    "f_number",
    "wavelength",
    "pixel_pitch",
    "optics_sigma",
    "fill_factor",
)


def scene_options(func):
    """Add the scene options to a click command; it receives ``scene_source`` instead."""

    @functools.wraps(func)
    def wrapper(*args, **kwargs):
        scene_file = kwargs.pop("scene_file")
        opts = {k: kwargs.pop(k) for k in _OPTION_KEYS}
        if not opts["vibration"]:
            opts["vibration"] = None
        kwargs["scene_source"] = SceneSource(scene_file, opts)
        return func(*args, **kwargs)

    for option in reversed(_SCENE_OPTIONS):
        wrapper = option(wrapper)
    return wrapper


class SceneSource:
    """Resolves the scene for a frame: file + per-frame overrides + options, or the default."""

    def __init__(self, path: Path | None, options: dict) -> None:
        from ..mtf.scene import SceneError, load_scene, options_table

        self.path = path
        self.options = {k: v for k, v in options.items() if v is not None}
        try:
            self._file = load_scene(path) if path is not None else None
            self._overrides = options_table(**self.options)
        except SceneError as exc:
            raise click.UsageError(str(exc)) from None

    @property
    def is_default(self) -> bool:
        return self._file is None and not self.options

    def for_frame(self, filename: str | None = None) -> Scene:
        from ..mtf.scene import SceneError, scene_from_options

        try:
            if self._file is not None:
                return self._file.for_frame(filename, overrides=self._overrides or None)
            if self.options:
                return scene_from_options(**self.options)
            return default_scene()
        except SceneError as exc:
            raise click.UsageError(str(exc)) from None


#: The report columns of the edge figures (the keys of
#: :func:`dynmtf.restore.quality.edge_quality`), in the reports' order.
EDGE_COLUMNS = (
    "edges",
    "edge_mtf_nyquist_before",
    "edge_mtf_nyquist_after",
    "rer_before",
    "rer_after",
    "edge_overshoot_before",
    "edge_overshoot_after",
    "edge_snr_before",
    "edge_snr_after",
    "edge_noise_gain",
    "niirs_before",
    "niirs_after",
)


def finite_number(ctx, param, value):
    """click's FloatRange lets nan and inf through (``nan < 0`` is False)."""
    import math

    if value is not None and not math.isfinite(value):
        raise click.BadParameter(f"must be a finite number, got {value}")
    return value


def gsd_options(func):
    """Add ``--gsd`` and ``--elevation`` (the GIQE-5 NIIRS of the edge figures)."""
    func = click.option(
        "--elevation",
        type=click.FloatRange(0, 90, min_open=True),
        callback=finite_number,
        help="With --gsd: the sensor's elevation angle seen from the ground, degrees "
        "(default 90, nadir).",
    )(func)
    return click.option(
        "--gsd",
        type=click.FloatRange(min=0, min_open=True),
        callback=finite_number,
        help="With --edges: the ground sample distance, m, for the GIQE-5 NIIRS.",
    )(func)
