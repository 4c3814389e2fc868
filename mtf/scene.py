"""Scene files: the image motion (and optics, detector) behind a set of frames.

A scene is a TOML file (read with :mod:`tomllib`). Units are part of the key
names; angles are given in degrees in files (``*_deg``) or radians
(``*_rad``) and converted to the radians used by :mod:`dynmtf.mtf`. See
``samples/scenes/example.toml`` for every key. In short::

    description = "free text"          # optional
    exposure_s = 1.0                   # exposure time te, seconds (> 0)

    [drift]                            # optional: uniform drift
    velocity_px_s = 12.0               # pixels / second (any sign)
    angle_deg = 0.0                    # direction, 0 = +x (columns); default 0

    [[vibrations]]                     # optional, any number
    amplitude_px = 8.0                 # D, pixels (>= 0)
    frequency_hz = 1.0                 # nu, Hz (>= 0)
    phase_deg = 0.0                    # phase at exposure start; default 0;
                                       # "random": unknown phase (see below)
    angle_deg = 0.0                    # direction; default 0

    [jitter]                           # optional: Gaussian jitter
    sigma_px = 0.3                     # standard deviation, pixels (>= 0)
    angle_deg = 90.0                   # omit for isotropic jitter

    [optics]                           # optional
    type = "diffraction"               # f_number, wavelength_um, pixel_pitch_um
    # type = "gaussian"                # sigma_px

    [detector]                         # optional
    fill_factor = 1.0                  # in (0, 1]

    # instead of exposure_s / drift / vibrations, a measured path:
    # trajectory = "path.csv"          # CSV with columns t, x, y (s, px, px),
                                       # relative to the scene file

    [frames."frame_007.tif"]           # per-frame overrides, by file name
    exposure_s = 0.5
    [frames."*_long.tif".drift]        # ... or by glob (fnmatch) pattern
    velocity_px_s = 30.0

Overrides are merged into the base table key by key (sub-tables merge,
``vibrations`` is replaced as a whole). ``drift``, ``jitter``, ``optics``,
``detector`` or ``trajectory`` set to the string ``"none"`` removes that
part; ``vibrations = []`` removes all vibrations. For a file, matching glob
patterns apply in the order they appear, then an exact file name match. A
pattern containing ``/`` is matched against the path as given, otherwise
against the file name.

``phase_deg = "random"`` means the vibration phase is unknown: the parsed
:class:`Scene` has ``random_phase=True`` and the restorer should use the
expected OTF over a uniform random phase (:meth:`dynmtf.mtf.Motion.expected_otf`).
That averages the phases of *all* vibrations, so mixing random and fixed
phases in one scene is an error.

Every problem -- unknown key (with a suggestion), missing field, wrong type,
out-of-range value -- raises :class:`SceneError` naming the file, the key and
the value.
"""

from __future__ import annotations

import copy
import difflib
import fnmatch
import math
import os
import re
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from . import system
from .model import Jitter, Linear, Motion, Vibration
from .trajectory import Trajectory

__all__ = [
    "Scene",
    "SceneError",
    "SceneFile",
    "load_scene",
    "options_table",
    "scene_from_options",
    "scene_from_table",
]

PathLike = str | os.PathLike[str]

_TOP_KEYS = (
    "description",
    "exposure_s",
    "drift",
    "vibrations",
    "jitter",
    "optics",
    "detector",
    "trajectory",
    "frames",
)
_DRIFT_KEYS = ("velocity_px_s", "angle_deg", "angle_rad")
_VIB_KEYS = ("amplitude_px", "frequency_hz", "phase_deg", "phase_rad", "angle_deg", "angle_rad")
_JITTER_KEYS = ("sigma_px", "angle_deg", "angle_rad")
_OPTICS_KEYS = {
    "diffraction": ("type", "f_number", "wavelength_um", "pixel_pitch_um"),
    "gaussian": ("type", "sigma_px"),
}
_DETECTOR_KEYS = ("fill_factor",)
_REMOVABLE = ("drift", "jitter", "optics", "detector", "trajectory")


class SceneError(ValueError):
    """An invalid scene: the message names the file, the key and the value.

    Examples
    --------
    >>> from dynmtf.mtf import scene
    >>> try:
    ...     scene.scene_from_table({"exposure_s": -1.0})
    ... except scene.SceneError as e:
    ...     print(e.key, e.value)
    exposure_s -1.0
    """

    def __init__(self, source: str, key: str | None, value: Any, reason: str) -> None:
        self.source = source
        self.key = key
        self.value = value
        self.reason = reason
        where = f"{source}: {key}" if key else source
        shown = "" if value is _NOVALUE else f" = {value!r}"
        super().__init__(f"{where}{shown}: {reason}")

    def __reduce__(self):
        return (type(self), (self.source, self.key, self.value, self.reason))


class _NoValue:
    def __repr__(self) -> str:
        return "<no value>"


_NOVALUE = _NoValue()


@dataclass(frozen=True)
class Scene:
    """A parsed, validated scene for one frame.

    Attributes
    ----------
    model : Motion, Trajectory or mtf.system.System
        A ``System`` when the scene has optics or a detector, else the motion.
    random_phase : bool
        The vibration phases are unknown (``phase_deg = "random"``): restore
        with the expected OTF over uniform random phases.
    source : Path or None
        The scene file (None for a scene built from options).
    frame : str or None
        The frame name this scene was resolved for.
    raw : dict
        The effective table (base merged with the frame's overrides), as in
        the file, for provenance.

    Examples
    --------
    >>> s = scene_from_options(exposure=0.5, velocity=10.0)
    >>> s.model.extent(), s.random_phase
    ((0.0, 5.0, 0.0, 0.0), False)
    """

    model: Any
    random_phase: bool = False
    source: Path | None = None
    frame: str | None = None
    raw: dict[str, Any] = field(default_factory=dict)

    @property
    def motion(self) -> Any:
        """The motion part (:class:`Motion` or :class:`Trajectory`) of the model."""
        return self.model.motion

    def provenance(self) -> dict[str, Any]:
        """A JSON-friendly description for output metadata."""
        return {
            "scene": None if self.source is None else str(self.source),
            "frame": self.frame,
            "random_phase": self.random_phase,
            "scene_table": self.raw,
        }


# --------------------------------------------------------------------------- validation
class _Ctx:
    """Where a table comes from, to name keys in errors."""

    def __init__(
        self,
        source: str,
        prefix: str = "",
        names: Mapping[str, str] | None = None,
        base_dir: Path | None = None,
    ) -> None:
        self.source = source
        self.prefix = prefix
        self.names = names or {}
        self.base_dir = base_dir

    def key(self, path: str) -> str:
        full = f"{self.prefix}{path}"
        alias = self.names.get(re.sub(r"\[\d+\]", "", path))
        return f"{full} ({alias})" if alias else full

    def error(self, path: str | None, value: Any, reason: str) -> SceneError:
        return SceneError(self.source, None if path is None else self.key(path), value, reason)


def _check_keys(ctx: _Ctx, where: str, table: Any, allowed: Sequence[str]) -> dict[str, Any]:
    if not isinstance(table, dict):
        raise ctx.error(where or None, table, "must be a table")
    for key in table:
        if key not in allowed:
            hint = difflib.get_close_matches(key, allowed, n=1, cutoff=0.5)
            more = f"; did you mean {hint[0]!r}?" if hint else ""
            raise ctx.error(
                f"{where}.{key}" if where else key,
                table[key],
                f"unknown key (allowed: {', '.join(allowed)}){more}",
            )
    return table


def _number(
    ctx: _Ctx,
    path: str,
    value: Any,
    *,
    lo: float | None = None,
    lo_open: bool = False,
    hi: float | None = None,
) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ctx.error(path, value, "must be a number")
    x = float(value)
    if not math.isfinite(x):
        raise ctx.error(path, value, "must be finite")
    if lo is not None and (x < lo or (lo_open and x == lo)):
        raise ctx.error(path, value, f"must be {'>' if lo_open else '>='} {lo:g}")
    if hi is not None and x > hi:
        raise ctx.error(path, value, f"must be <= {hi:g}")
    return x


def _require(ctx: _Ctx, where: str, table: dict[str, Any], key: str) -> Any:
    if key not in table:
        path = f"{where}.{key}" if where else key
        raise ctx.error(path, _NOVALUE, "missing (required)")
    return table[key]


def _angle(
    ctx: _Ctx,
    where: str,
    table: dict[str, Any],
    stem: str,
    *,
    default: float | None = 0.0,
    allow_random: bool = False,
) -> float | str | None:
    deg, rad = f"{stem}_deg", f"{stem}_rad"
    if deg in table and rad in table:
        raise ctx.error(f"{where}.{rad}", table[rad], f"give either {deg} or {rad}, not both")
    for key, conv in ((deg, math.radians), (rad, float)):
        if key in table:
            value = table[key]
            if allow_random and isinstance(value, str):
                if value.strip().lower() == "random":
                    return "random"
                raise ctx.error(f"{where}.{key}", value, 'must be a number or "random"')
            return conv(_number(ctx, f"{where}.{key}", value))
    return default


def _is_none(value: Any) -> bool:
    return isinstance(value, str) and value.strip().lower() == "none"


def _merge(base: dict[str, Any], over: Mapping[str, Any]) -> dict[str, Any]:
    out = copy.deepcopy(base)
    for key, value in over.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = _merge(out[key], value)
        else:
            out[key] = copy.deepcopy(value)
    return out


def _check_structure(ctx: _Ctx, table: Any) -> None:
    """Keys and value types of a (possibly partial) scene table, without completeness."""
    _check_keys(ctx, "", table, _TOP_KEYS)
    if "description" in table and not isinstance(table["description"], str):
        raise ctx.error("description", table["description"], "must be a string")
    if "exposure_s" in table:
        _number(ctx, "exposure_s", table["exposure_s"], lo=0.0, lo_open=True)
    for name in _REMOVABLE:
        value = table.get(name)
        if isinstance(value, str) and not _is_none(value) and name != "trajectory":
            raise ctx.error(name, value, 'must be a table or "none"')
    if "trajectory" in table and not isinstance(table["trajectory"], str):
        raise ctx.error("trajectory", table["trajectory"], "must be a CSV path (string)")
    drift = table.get("drift")
    if drift is not None and not _is_none(drift):
        _check_keys(ctx, "drift", drift, _DRIFT_KEYS)
        if "velocity_px_s" in drift:
            _number(ctx, "drift.velocity_px_s", drift["velocity_px_s"])
        _angle(ctx, "drift", drift, "angle")
    if "vibrations" in table:
        vibs = table["vibrations"]
        if not isinstance(vibs, list):
            raise ctx.error("vibrations", vibs, "must be an array of tables ([[vibrations]])")
        for i, vib in enumerate(vibs):
            w = f"vibrations[{i}]"
            _check_keys(ctx, w, vib, _VIB_KEYS)
            if "amplitude_px" in vib:
                _number(ctx, f"{w}.amplitude_px", vib["amplitude_px"], lo=0.0)
            if "frequency_hz" in vib:
                _number(ctx, f"{w}.frequency_hz", vib["frequency_hz"], lo=0.0)
            _angle(ctx, w, vib, "phase", allow_random=True)
            _angle(ctx, w, vib, "angle")
    jitter = table.get("jitter")
    if jitter is not None and not _is_none(jitter):
        _check_keys(ctx, "jitter", jitter, _JITTER_KEYS)
        if "sigma_px" in jitter:
            _number(ctx, "jitter.sigma_px", jitter["sigma_px"], lo=0.0)
        _angle(ctx, "jitter", jitter, "angle", default=None)
    optics = table.get("optics")
    if optics is not None and not _is_none(optics):
        if not isinstance(optics, dict):
            raise ctx.error("optics", optics, "must be a table")
        kind = optics.get("type")
        if kind is not None and kind not in _OPTICS_KEYS:
            raise ctx.error("optics.type", kind, f"must be one of {', '.join(_OPTICS_KEYS)}")
        allowed = (
            _OPTICS_KEYS[kind]
            if kind
            else tuple(dict.fromkeys(k for keys in _OPTICS_KEYS.values() for k in keys))
        )
        _check_keys(ctx, "optics", optics, allowed)
        for key in ("f_number", "wavelength_um", "pixel_pitch_um"):
            if key in optics:
                _number(ctx, f"optics.{key}", optics[key], lo=0.0, lo_open=True)
        if "sigma_px" in optics:
            _number(ctx, "optics.sigma_px", optics["sigma_px"], lo=0.0)
    detector = table.get("detector")
    if detector is not None and not _is_none(detector):
        _check_keys(ctx, "detector", detector, _DETECTOR_KEYS)
        if "fill_factor" in detector:
            _number(
                ctx, "detector.fill_factor", detector["fill_factor"], lo=0.0, lo_open=True, hi=1.0
            )


def _present(table: Mapping[str, Any], key: str) -> bool:
    return key in table and not _is_none(table[key])


def _build(ctx: _Ctx, table: dict[str, Any], frame: str | None) -> Scene:
    """Validate a complete scene table and build the model."""
    _check_structure(ctx, table)
    random_phase = False
    if _present(table, "trajectory"):
        for key in ("drift", "vibrations", "jitter"):
            if _present(table, key) and not (key == "vibrations" and not table[key]):
                raise ctx.error(
                    key,
                    table[key],
                    "cannot be combined with trajectory (the CSV gives the whole path)",
                )
        csv = Path(table["trajectory"]).expanduser()
        if not csv.is_absolute() and ctx.base_dir is not None:
            csv = ctx.base_dir / csv
        try:
            motion: Any = Trajectory.from_csv(csv)
        except ValueError as exc:
            raise ctx.error("trajectory", table["trajectory"], str(exc)) from None
        if "exposure_s" in table:
            te = float(table["exposure_s"])
            if not math.isclose(te, motion.exposure, rel_tol=1e-9, abs_tol=1e-12):
                raise ctx.error(
                    "exposure_s",
                    table["exposure_s"],
                    f"differs from the trajectory's span t[-1] - t[0] = {motion.exposure:g} s",
                )
    else:
        te = _number(
            ctx, "exposure_s", _require(ctx, "", table, "exposure_s"), lo=0.0, lo_open=True
        )
        linear = None
        if _present(table, "drift"):
            drift = table["drift"]
            v = _require(ctx, "drift", drift, "velocity_px_s")
            linear = Linear(float(v), float(_angle(ctx, "drift", drift, "angle")))
        vibs = []
        phases = []
        for i, vib in enumerate(table.get("vibrations", [])):
            w = f"vibrations[{i}]"
            amp = _require(ctx, w, vib, "amplitude_px")
            freq = _require(ctx, w, vib, "frequency_hz")
            phase = _angle(ctx, w, vib, "phase", allow_random=True)
            phases.append(phase == "random")
            vibs.append(
                Vibration(
                    float(amp),
                    float(freq),
                    0.0 if phase == "random" else float(phase),
                    float(_angle(ctx, w, vib, "angle")),
                )
            )
        if any(phases) and not all(phases):
            i = phases.index(False)
            key = next(
                (k for k in ("phase_deg", "phase_rad") if k in table["vibrations"][i]), "phase_deg"
            )
            raise ctx.error(
                f"vibrations[{i}].{key}",
                table["vibrations"][i].get(key, 0.0),
                'mixing "random" and fixed vibration phases is not supported (the '
                "expected OTF averages all phases); make them all random or all "
                "fixed",
            )
        random_phase = any(phases)
        jitter = None
        if _present(table, "jitter"):
            jt = table["jitter"]
            sigma = _require(ctx, "jitter", jt, "sigma_px")
            jitter = Jitter(float(sigma), _angle(ctx, "jitter", jt, "angle", default=None))
        try:
            motion = Motion(te, linear, tuple(vibs), jitter)
        except ValueError as exc:  # pragma: no cover - values were checked above
            raise ctx.error(None, _NOVALUE, str(exc)) from None
    model = motion
    if _present(table, "optics") or _present(table, "detector"):
        model = _build_system(ctx, table, motion)
    raw = {k: v for k, v in table.items() if k != "frames"}
    source = None if ctx.base_dir is None or ctx.source.startswith("<") else Path(ctx.source)
    return Scene(model, random_phase, source, frame, raw)


def _build_system(ctx: _Ctx, table: dict[str, Any], motion: Any) -> Any:
    optics_t = table.get("optics") if _present(table, "optics") else None
    detector_t = table.get("detector") if _present(table, "detector") else None
    # check completeness first, so that errors in the file come first
    if optics_t is not None:
        kind = _require(ctx, "optics", optics_t, "type")
        for key in _OPTICS_KEYS[kind][1:]:
            _require(ctx, "optics", optics_t, key)
    optics = None
    if optics_t is not None:
        if optics_t["type"] == "diffraction":
            optics = system.DiffractionOptics(
                float(optics_t["f_number"]),
                float(optics_t["wavelength_um"]),
                float(optics_t["pixel_pitch_um"]),
            )
        else:
            optics = system.GaussianOptics(float(optics_t["sigma_px"]))
    detector = None
    if detector_t is not None:
        detector = system.Detector(float(detector_t.get("fill_factor", 1.0)))
    return system.System(motion, optics=optics, detector=detector)


# --------------------------------------------------------------------------- files
class SceneFile:
    """A loaded scene file: a base scene plus per-frame overrides.

    Use :meth:`for_frame` to get the :class:`Scene` of one frame.

    Examples
    --------
    >>> sf = SceneFile({"exposure_s": 1.0, "drift": {"velocity_px_s": 4.0},
    ...                 "frames": {"long*.tif": {"exposure_s": 2.0}}})
    >>> sf.for_frame("a.tif").model.exposure, sf.for_frame("long_1.tif").model.exposure
    (1.0, 2.0)
    """

    def __init__(self, table: dict[str, Any], path: Path | None = None) -> None:
        self.path = path
        self.table = table
        source = str(path) if path is not None else "<scene>"
        self._base_dir = path.parent if path is not None else None
        self._source = source
        frames = table.get("frames", {})
        ctx = self._ctx()
        _check_structure(ctx, table)
        if not isinstance(frames, dict):
            raise ctx.error("frames", frames, 'must be a table of [frames."name"] tables')
        self.base = {k: v for k, v in table.items() if k != "frames"}
        self.frames: dict[str, dict[str, Any]] = {}
        for pattern, over in frames.items():
            fctx = self._ctx(f'frames."{pattern}".')
            if not isinstance(over, dict):
                raise fctx.error(None, over, "must be a table")
            if "frames" in over:
                raise fctx.error("frames", over["frames"], "frames cannot be nested")
            _check_structure(fctx, over)
            self.frames[pattern] = over
        # complete scenes are built now so that errors show at load time; a base that is
        # completed only by overrides is checked when a frame asks for it
        if not self.frames:
            self._base_scene = _build(ctx, self.base, None)
        else:
            for pattern in self.frames:
                self._build_for([pattern], pattern)

    def _ctx(self, prefix: str = "") -> _Ctx:
        return _Ctx(self._source, prefix, base_dir=self._base_dir)

    def _build_for(
        self, patterns: Sequence[str], frame: str | None, overrides: Mapping[str, Any] | None = None
    ) -> Scene:
        table = self.base
        for p in patterns:
            table = _merge(table, self.frames[p])
        if overrides:
            table = _merge(table, overrides)
        where = " + ".join(f'frames."{p}"' for p in patterns)
        ctx = self._ctx()
        try:
            return _build(ctx, table, frame)
        except SceneError as exc:
            if not where:
                raise
            raise SceneError(
                exc.source, exc.key, exc.value, f"{exc.reason} (base merged with {where})"
            ) from None

    def patterns_for(self, filename: PathLike) -> list[str]:
        """The override tables that apply to ``filename``, in the order they apply."""
        given = Path(filename).as_posix()
        name = Path(filename).name
        exact = [p for p in self.frames if p in (name, given)]
        globs = [
            p
            for p in self.frames
            if p not in exact and fnmatch.fnmatchcase(given if "/" in p else name, p)
        ]
        return globs + exact

    def for_frame(
        self, filename: PathLike | None = None, overrides: Mapping[str, Any] | None = None
    ) -> Scene:
        """The scene of one frame: base, then matching overrides, then ``overrides``.

        Parameters
        ----------
        filename : path-like or None
            The frame's file (None: the base scene).
        overrides : mapping, optional
            A table in the file's schema applied last (e.g. from
            :func:`options_table`, for command-line options).
        """
        if overrides:
            _check_structure(_Ctx("<options>", names=_OPTION_NAMES), dict(overrides))
        patterns = [] if filename is None else self.patterns_for(filename)
        frame = None if filename is None else Path(filename).name
        if not patterns and not overrides and not self.frames:
            return Scene(
                self._base_scene.model,
                self._base_scene.random_phase,
                self._base_scene.source,
                frame,
                self._base_scene.raw,
            )
        return self._build_for(patterns, frame, overrides)


def load_scene(path: PathLike) -> SceneFile:
    """Read and validate a TOML scene file.

    Parameters
    ----------
    path : str or path-like
        The TOML file (see the module doc for its keys).

    Returns
    -------
    SceneFile
        ``.for_frame(name)`` gives the :class:`Scene` (model, random-phase flag) of a frame,
        with the file's per-frame overrides applied.

    Raises
    ------
    SceneError
        Unreadable file, TOML syntax error, unknown key, missing field, bad
        value; the message names the file, the key and the value.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> p = pathlib.Path(tempfile.mkdtemp()) / "s.toml"
    >>> _ = p.write_text("\\n".join(["exposure_s = 1.0", "[drift]", "velocity_px_s = 12.0"]))
    >>> load_scene(p).for_frame("a.tif").model.extent()
    (0.0, 12.0, 0.0, 0.0)
    """
    path = Path(path)
    try:
        with path.open("rb") as fh:
            table = tomllib.load(fh)
    except FileNotFoundError:
        raise SceneError(str(path), None, _NOVALUE, "no such scene file") from None
    except OSError as exc:
        raise SceneError(str(path), None, _NOVALUE, f"cannot read: {exc.strerror}") from None
    except tomllib.TOMLDecodeError as exc:
        raise SceneError(str(path), None, _NOVALUE, f"invalid TOML: {exc}") from None
    except UnicodeDecodeError as exc:
        raise SceneError(
            str(path), None, _NOVALUE, f"not UTF-8 text (byte {exc.start}): not a TOML scene file"
        ) from None
    return SceneFile(table, path)


def scene_from_table(
    table: Mapping[str, Any], *, source: str = "<scene>", base_dir: PathLike | None = None
) -> Scene:
    """Build the base scene of a table in the file schema (no ``frames``).

    Parameters
    ----------
    table : mapping
        The scene-file schema (see the module doc), without ``frames``.
    source : str
        What to call it in error messages.
    base_dir : path-like, optional
        The folder a relative ``trajectory`` path is read from.

    Returns
    -------
    Scene

    Examples
    --------
    >>> scene_from_table({"exposure_s": 1.0, "jitter": {"sigma_px": 0.4}}).model.jitter.sigma
    0.4
    """
    table = dict(table)
    if "frames" in table:
        raise SceneError(source, "frames", table["frames"], "use SceneFile for frames")
    ctx = _Ctx(source, base_dir=None if base_dir is None else Path(base_dir))
    return _build(ctx, table, None)


# --------------------------------------------------------------------------- options
_OPTION_NAMES = {
    "exposure_s": "--exposure",
    "drift.velocity_px_s": "--velocity",
    "drift.angle_deg": "--drift-angle",
    "vibrations": "--vibration",
    "vibrations.amplitude_px": "--vibration",
    "vibrations.frequency_hz": "--vibration",
    "vibrations.phase_deg": "--vibration",
    "vibrations.angle_deg": "--vibration",
    "jitter.sigma_px": "--jitter",
    "jitter.angle_deg": "--jitter",
    "trajectory": "--trajectory",
    "optics.f_number": "--f-number",
    "optics.wavelength_um": "--wavelength",
    "optics.pixel_pitch_um": "--pixel-pitch",
    "optics.sigma_px": "--optics-sigma",
    "detector.fill_factor": "--fill-factor",
}


def _split_numbers(
    option: str, text: Any, names: Sequence[str], required: int, allow_random: str | None = None
) -> dict[str, Any]:
    if isinstance(text, int | float) and not isinstance(text, bool):
        parts: list[Any] = [text]
    elif isinstance(text, str):
        parts = [p.strip() for p in text.split(",")]
    elif isinstance(text, Sequence):
        parts = list(text)
    else:
        raise SceneError("<options>", option, text, f"expected {','.join(names)}")
    if not required <= len(parts) <= len(names):
        raise SceneError(
            "<options>",
            option,
            text,
            f"expected {required} to {len(names)} comma-separated values: {','.join(names)}",
        )
    out: dict[str, Any] = {}
    for name, part in zip(names, parts, strict=False):
        if isinstance(part, str):
            if allow_random == name and part.lower() == "random":
                out[name] = "random"
                continue
            try:
                part = float(part)
            except ValueError:
                raise SceneError(
                    "<options>", option, text, f"{name} must be a number, got {part!r}"
                ) from None
        out[name] = part
    return out


def options_table(
    *,
    exposure: float | None = None,
    velocity: float | None = None,
    drift_angle: float | None = None,
    vibration: Sequence[str] | None = None,
    jitter: str | float | None = None,
    trajectory: PathLike | None = None,
    f_number: float | None = None,
    wavelength: float | None = None,
    pixel_pitch: float | None = None,
    optics_sigma: float | None = None,
    fill_factor: float | None = None,
) -> dict[str, Any]:
    """Translate command-line option values into a table of the scene-file schema.

    Options left at None are omitted, so the result can also override a
    scene file (:meth:`SceneFile.for_frame`). Units as in files: seconds,
    pixels, pixels/second, Hz, **degrees**, micrometres.

    Parameters
    ----------
    exposure : float
        ``--exposure`` te, seconds.
    velocity : float
        ``--velocity`` drift, pixels/second.
    drift_angle : float
        ``--drift-angle`` degrees (default 0).
    vibration : sequence of str
        ``--vibration "D,nu[,phase_deg[,angle_deg]]"`` (repeatable); phase may
        be ``random``.
    jitter : str or float
        ``--jitter "sigma[,angle_deg]"``, pixels.
    trajectory : path
        ``--trajectory`` CSV with columns t, x, y.
    f_number, wavelength, pixel_pitch : float
        ``--f-number``, ``--wavelength`` (um), ``--pixel-pitch`` (um): diffraction optics.
    optics_sigma : float
        ``--optics-sigma`` pixels: Gaussian optics.
    fill_factor : float
        ``--fill-factor`` detector fill factor in (0, 1].

    Examples
    --------
    >>> options_table(exposure=2.0, velocity=6.0, drift_angle=30.0)
    {'exposure_s': 2.0, 'drift': {'velocity_px_s': 6.0, 'angle_deg': 30.0}}
    """
    table: dict[str, Any] = {}
    if exposure is not None:
        table["exposure_s"] = exposure
    if velocity is not None or drift_angle is not None:
        table["drift"] = {}
        if velocity is not None:
            table["drift"]["velocity_px_s"] = velocity
        if drift_angle is not None:
            table["drift"]["angle_deg"] = drift_angle
    if vibration is not None:
        items = [vibration] if isinstance(vibration, str) else list(vibration)
        table["vibrations"] = [
            _split_numbers(
                "--vibration",
                v,
                ("amplitude_px", "frequency_hz", "phase_deg", "angle_deg"),
                2,
                allow_random="phase_deg",
            )
            for v in items
        ]
    if jitter is not None:
        table["jitter"] = _split_numbers("--jitter", jitter, ("sigma_px", "angle_deg"), 1)
    if trajectory is not None:
        table["trajectory"] = os.fspath(trajectory)
    diffraction = {"f_number": f_number, "wavelength_um": wavelength, "pixel_pitch_um": pixel_pitch}
    if any(v is not None for v in diffraction.values()):
        if optics_sigma is not None:
            raise SceneError(
                "<options>",
                "--optics-sigma",
                optics_sigma,
                "give either Gaussian optics (--optics-sigma) or diffraction "
                "optics (--f-number, --wavelength, --pixel-pitch), not both",
            )
        table["optics"] = {
            "type": "diffraction",
            **{k: v for k, v in diffraction.items() if v is not None},
        }
    elif optics_sigma is not None:
        table["optics"] = {"type": "gaussian", "sigma_px": optics_sigma}
    if fill_factor is not None:
        table["detector"] = {"fill_factor": fill_factor}
    return table


def scene_from_options(**options: Any) -> Scene:
    """Build a scene from command-line option values (see :func:`options_table`).

    Parameters
    ----------
    **options
        The keyword arguments of :func:`options_table`.

    Returns
    -------
    Scene

    Examples
    --------
    >>> s = scene_from_options(exposure=1.0, velocity=12.0, vibration=["8,1"])
    >>> s.model.vibrations[0].amplitude
    8.0
    """
    table = options_table(**options)
    ctx = _Ctx("<options>", names=_OPTION_NAMES, base_dir=Path.cwd())
    return _build(ctx, table, None)
