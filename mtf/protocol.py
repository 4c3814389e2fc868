"""What the rest of dynmtf may ask of a model of the blur: the :class:`BlurModel` protocol.

:class:`~dynmtf.mtf.Motion`, :class:`~dynmtf.mtf.Trajectory` and
:class:`~dynmtf.mtf.System` implement it; restoration, simulation, tiling and the command
line use only these members, never ``hasattr`` on a model. Units: pixels, seconds, cycles
per pixel; angles in radians from +x (columns) towards +y (rows).

Members
-------
``exposure``
    The exposure time ``te``, seconds.
``motion``
    The moving part (a ``Motion`` or a ``Trajectory``; the model itself for those two).
``jitter``, ``optics``, ``detector``
    The time-independent parts, each ``None`` when absent (a ``Trajectory`` has no jitter,
    only a ``System`` has optics or a detector).
``phase_averageable``
    Whether the OTF can be averaged over unknown vibration phases (``expected_otf``,
    ``otf_second_moment``): a ``Motion``, or a ``System`` of one.
``otf(fx, fy, *, tol)``, ``otf_grid(shape, *, tol)``
    The exact complex OTF at frequencies, and on the ``rfft2`` grid of ``shape``.
``extent()``
    ``(xmin, xmax, ymin, ymax)``, pixels: a box holding the path of the motion.
``support()``
    ``(xmin, xmax, ymin, ymax)``, pixels: a box holding the PSF, the path grown by four
    standard deviations of jitter and the radii of the optics and the detector; beyond it
    the PSF is below ~1e-4 of its peak (Gaussian parts) or zero (the rest).
``position(t)``
    The displacement ``(x, y)`` at times ``t`` in ``[0, te]`` (sampling the path).
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

import numpy as np

__all__ = ["BlurModel", "check_model"]


@runtime_checkable
class BlurModel(Protocol):
    """The members every model of the blur has (see the module doc for their meaning).

    Examples
    --------
    >>> from dynmtf import mtf
    >>> isinstance(mtf.Motion(1.0, mtf.Linear(3.0)), BlurModel)
    True
    >>> isinstance(object(), BlurModel)
    False
    """

    @property
    def exposure(self) -> float: ...

    @property
    def motion(self) -> Any: ...

    @property
    def jitter(self) -> Any: ...

    @property
    def optics(self) -> Any: ...

    @property
    def detector(self) -> Any: ...

    @property
    def phase_averageable(self) -> bool: ...

    def otf(self, fx, fy=None, *, tol: float = 1e-12) -> np.ndarray: ...

    def otf_grid(self, shape: tuple[int, int], *, tol: float = 1e-9) -> np.ndarray: ...

    def extent(self) -> tuple[float, float, float, float]: ...

    def support(self) -> tuple[float, float, float, float]: ...

    def position(self, t) -> tuple[np.ndarray, np.ndarray]: ...


def check_model(model: Any, name: str = "model") -> BlurModel:
    """``model`` if it implements :class:`BlurModel`, else a ValueError that says what it is.

    Parameters
    ----------
    model : object
    name : str
        What to call it in the message.

    Returns
    -------
    BlurModel
        ``model`` itself.

    Examples
    --------
    >>> check_model(3.0)
    Traceback (most recent call last):
    ...
    ValueError: model must be an mtf.Motion, mtf.Trajectory or mtf.System, got float
    """
    if not isinstance(model, BlurModel):
        raise ValueError(
            f"{name} must be an mtf.Motion, mtf.Trajectory or mtf.System, "
            f"got {type(model).__name__}"
        )
    return model


def grown(box: tuple[float, float, float, float], r: float) -> tuple[float, float, float, float]:
    """``box`` grown by ``r`` pixels on every side."""
    x0, x1, y0, y1 = box
    return x0 - r, x1 + r, y0 - r, y1 + r


#: Jitter's share of the PSF's support: this many standard deviations on each side.
JITTER_SIGMAS = 4.0
