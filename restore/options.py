"""The options of each restoration method: names, defaults, ranges, and one validation.

:class:`WienerOptions` and :class:`RLOptions` list every option of
:func:`dynmtf.restore.wiener.wiener` and :func:`dynmtf.restore.lucy.richardson_lucy` with its
default and
its valid range; :func:`validate` checks a mapping of them (unknown names get the list of
valid ones and a close match) and returns the normalised options. The solvers validate
their keyword arguments through it, and ``dynmtf restore`` validates ``--option`` values
through it before any file is read, so a misspelt or out-of-range option is a usage error
at once, not a failure of every file.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import numbers
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

__all__ = ["METHODS", "RLOptions", "WienerOptions", "option_names", "validate"]

from .boundary import BOUNDARIES
from .prior import PRIORS

STOPS = ("change", "discrepancy", "none")
ACCELERATIONS = ("biggs-andrews", "subspace", "none")
#: Largest iteration cap (Wiener's conjugate gradients, Richardson–Lucy's iterations).
MAX_ITERATIONS = 100_000


def _number(owner: str, name: str, value: Any, *, lo=None, hi=None, lo_open=False, hi_open=False):
    if isinstance(value, bool) or not isinstance(value, int | float):
        try:
            if isinstance(value, bool) or value is None:
                raise TypeError
            value = float(value)
        except (TypeError, ValueError):
            raise ValueError(f"{owner}: {name} must be a number, got {value!r}") from None
    x = float(value)
    if not math.isfinite(x):
        raise ValueError(f"{owner}: {name} must be finite, got {value!r}")
    if lo is not None and (x < lo or (lo_open and x == lo)):
        raise ValueError(
            f"{owner}: {name} must be {'>' if lo_open else '>='} {lo:g}, got {value!r}"
        )
    if hi is not None and (x > hi or (hi_open and x == hi)):
        raise ValueError(
            f"{owner}: {name} must be {'<' if hi_open else '<='} {hi:g}, got {value!r}"
        )
    return x


def _integer(owner: str, name: str, value: Any, lo: int, hi: int) -> int:
    x = _number(owner, name, value, lo=lo, hi=hi)
    if x != int(x):
        raise ValueError(f"{owner}: {name} must be an integer, got {value!r}")
    return int(x)


def _choice(owner: str, name: str, value: Any, choices) -> str:
    if value not in choices:
        raise ValueError(
            f"{owner}: {name} must be one of {', '.join(map(repr, choices))}, got {value!r}"
        )
    return value


def _flag(owner: str, name: str, value: Any) -> bool:
    if not isinstance(value, bool):
        raise ValueError(f"{owner}: {name} must be true or false, got {value!r}")
    return value


def check_pad(owner: str, value: Any) -> tuple[int, int] | None:
    """``pad`` as ``(rows, cols)`` of non-negative integers (None stays None), or a
    ValueError naming ``owner``, the option and the value."""
    if value is None:
        return None
    pair = (value, value) if isinstance(value, numbers.Real) else value
    try:
        py, px = pair
    except (TypeError, ValueError):
        raise ValueError(f"{owner}: pad must be an int or (rows, cols), got {value!r}") from None
    return (
        _integer(owner, "pad", py, 0, 1 << 30),
        _integer(owner, "pad", px, 0, 1 << 30),
    )


def _optional(check, value):
    return None if value is None else check(value)


@dataclass(frozen=True)
class WienerOptions:
    """Options of :func:`dynmtf.restore.wiener.wiener` (see it for their meaning).

    ``reg > 0``, ``beta > 0``, ``noise_sigma >= 0`` (None: fitted); ``prior`` in
    :data:`PRIORS`; ``boundary`` in :data:`BOUNDARIES`; ``pad >= 0`` pixels (None: the
    PSF's half span + 4); ``cg_iterations`` in 1..100000 and ``0 < cg_rtol < 1`` or None
    (the masked solver's conjugate gradients; None: stop on the noise, see ``wiener``);
    ``saturation`` a number or None.

    Examples
    --------
    >>> o = WienerOptions(boundary="reflect", reg=1e-3)
    >>> o.boundary, o.cg_iterations
    ('reflect', 1000)
    >>> WienerOptions(cg_rtol=2.0)
    Traceback (most recent call last):
    ...
    ValueError: wiener: cg_rtol must be < 1, got 2.0
    """

    reg: float | None = None
    prior: str = "spectrum"
    beta: float | None = None
    noise_sigma: float | None = None
    boundary: str = "masked"
    pad: int | tuple[int, int] | None = None
    unknown_phase: bool = False
    saturation: float | None = None
    cg_iterations: int = 1000
    cg_rtol: float | None = None

    def __post_init__(self) -> None:
        o = "wiener"
        s = object.__setattr__
        s(self, "reg", _optional(lambda v: _number(o, "reg", v, lo=0.0, lo_open=True), self.reg))
        s(self, "prior", _choice(o, "prior", self.prior, PRIORS))
        s(
            self,
            "beta",
            _optional(lambda v: _number(o, "beta", v, lo=0.0, lo_open=True, hi=10.0), self.beta),
        )
        s(
            self,
            "noise_sigma",
            _optional(lambda v: _number(o, "noise_sigma", v, lo=0.0), self.noise_sigma),
        )
        s(self, "boundary", _choice(o, "boundary", self.boundary, BOUNDARIES))
        s(self, "pad", check_pad(o, self.pad))
        s(self, "unknown_phase", _flag(o, "unknown_phase", self.unknown_phase))
        s(
            self,
            "saturation",
            _optional(lambda v: _number(o, "saturation", v), self.saturation),
        )
        s(
            self,
            "cg_iterations",
            _integer(o, "cg_iterations", self.cg_iterations, 1, MAX_ITERATIONS),
        )
        s(
            self,
            "cg_rtol",
            _optional(
                lambda v: _number(o, "cg_rtol", v, lo=0.0, lo_open=True, hi=1.0, hi_open=True),
                self.cg_rtol,
            ),
        )


@dataclass(frozen=True)
class RLOptions:
    """Options of :func:`dynmtf.restore.lucy.richardson_lucy` (see it for their meaning).

    ``iterations`` in 1..100000; ``accelerate`` in :data:`ACCELERATIONS`; ``tv`` ``"auto"``,
    a number ``>= 0`` or None; ``stop`` in :data:`STOPS`; ``0 < rtol < 1``;
    ``0 <= alpha_max < 1``; ``noise_sigma >= 0`` or None; ``boundary``, ``pad``,
    ``saturation``, ``unknown_phase`` as for Wiener; ``levels`` three numbers or None.

    Examples
    --------
    >>> RLOptions(iterations=30, accelerate="subspace").accelerate
    'subspace'
    >>> RLOptions(accelerate=True)
    Traceback (most recent call last):
    ...
    ValueError: rl: accelerate must be one of 'biggs-andrews', 'subspace', 'none', got True
    """

    iterations: int = 100
    accelerate: str = "biggs-andrews"
    tv: float | str | None = "auto"
    stop: str = "change"
    rtol: float = 2e-3
    alpha_max: float = 0.9
    noise_sigma: float | None = None
    boundary: str = "masked"
    pad: int | tuple[int, int] | None = None
    saturation: float | None = None
    unknown_phase: bool = False
    levels: tuple[float, float, float] | None = None

    def __post_init__(self) -> None:
        o = "rl"
        s = object.__setattr__
        s(self, "iterations", _integer(o, "iterations", self.iterations, 1, MAX_ITERATIONS))
        s(self, "accelerate", _choice(o, "accelerate", self.accelerate, ACCELERATIONS))
        tv = self.tv
        if isinstance(tv, str):
            tv = _choice(o, "tv", tv, ("auto",))
        elif tv is not None:
            tv = _number(o, "tv", tv, lo=0.0)
        s(self, "tv", tv)
        s(self, "stop", _choice(o, "stop", self.stop, STOPS))
        s(
            self,
            "rtol",
            _number(o, "rtol", self.rtol, lo=0.0, lo_open=True, hi=1.0, hi_open=True),
        )
        s(
            self,
            "alpha_max",
            _number(o, "alpha_max", self.alpha_max, lo=0.0, hi=1.0, hi_open=True),
        )
        s(
            self,
            "noise_sigma",
            _optional(lambda v: _number(o, "noise_sigma", v, lo=0.0), self.noise_sigma),
        )
        s(self, "boundary", _choice(o, "boundary", self.boundary, BOUNDARIES))
        s(self, "pad", check_pad(o, self.pad))
        s(
            self,
            "saturation",
            _optional(lambda v: _number(o, "saturation", v), self.saturation),
        )
        s(self, "unknown_phase", _flag(o, "unknown_phase", self.unknown_phase))
        if self.levels is not None:
            try:
                lv = tuple(_number(o, "levels", v) for v in self.levels)
            except TypeError:
                raise ValueError(
                    f"rl: levels must be (lo, hi, mean), got {self.levels!r}"
                ) from None
            if len(lv) != 3:
                raise ValueError(f"rl: levels must be (lo, hi, mean), got {self.levels!r}")
            s(self, "levels", lv)


METHODS: dict[str, type] = {"wiener": WienerOptions, "rl": RLOptions}


def option_names(method: str) -> tuple[str, ...]:
    """The option names of ``method``.

    Parameters
    ----------
    method : {"wiener", "rl"}

    Returns
    -------
    tuple of str

    Examples
    --------
    >>> option_names("wiener")[:3]
    ('reg', 'prior', 'beta')
    """
    return tuple(f.name for f in dataclasses.fields(METHODS[method]))


def validate(method: str, options: Mapping[str, Any]):
    """Check ``options`` of ``method`` and return them as a :class:`WienerOptions` or
    :class:`RLOptions` (values normalised, defaults filled in).

    Parameters
    ----------
    method : {"wiener", "rl"}
    options : mapping of str to value

    Returns
    -------
    WienerOptions or RLOptions

    Raises
    ------
    ValueError
        An unknown method or option (naming the valid ones and the closest match) or a
        value out of its range (naming the option, the value and the range).

    Examples
    --------
    >>> validate("rl", {"iterations": 20}).iterations
    20
    >>> validate("rl", {"iteratons": 5})
    Traceback (most recent call last):
    ...
    ValueError: rl has no option 'iteratons' (did you mean 'iterations'?); its options: ...
    """
    if method not in METHODS:
        raise ValueError(f"method must be one of {', '.join(map(repr, METHODS))}, got {method!r}")
    names = option_names(method)
    for key in options:
        if key not in names:
            hint = difflib.get_close_matches(str(key), names, n=1, cutoff=0.6)
            other = [m for m in METHODS if m != method and key in option_names(m)]
            more = f" (did you mean {hint[0]!r}?)" if hint else ""
            if other:
                more += f" ({key!r} is an option of {other[0]!r})"
            raise ValueError(
                f"{method} has no option {key!r}{more}; its options: {', '.join(names)}"
            )
    return METHODS[method](**options)
