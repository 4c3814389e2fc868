"""What a restoration returns when asked for more than the image: a :class:`Restoration`."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any

import numpy as np

__all__ = ["Restoration"]


@dataclass(frozen=True, eq=False)
class Restoration:
    """A restored frame with the parameters and figures of each channel.

    Attributes
    ----------
    image : ndarray of float32
        The restored frame, the input's shape, in its intensity scale.
    method : {"wiener", "rl"}
    options : WienerOptions or RLOptions
        The validated options the solver ran with (defaults filled in).
    work_shape : (int, int)
        The working domain (the frame plus its boundary extension).
    channels : tuple of mappings
        Per channel, what the solver fitted and measured. Wiener: ``reg``, ``beta``,
        ``sigma`` (the noise, fitted or given), ``iterations`` and ``converged`` of the
        masked solver's conjugate gradients (0 and True for a channel restored by the
        one-shot filter), ``noise_gain`` (the filter's white-noise gain).
        Richardson–Lucy: ``iterations``, ``converged`` (the stop rule met within the cap;
        True for ``stop="none"``), ``tv``, ``sigma``, ``restarts`` and ``levels``.
    prior : str or None
        Wiener's prior shape (:mod:`dynmtf.restore.prior`); None for Richardson–Lucy.
    model : mapping or None
        With ``simplify=True``: what :func:`dynmtf.restore.visible.visible_model` kept and
        dropped of the model, and why; None otherwise.

    Examples
    --------
    >>> import numpy as np
    >>> from dynmtf import mtf, restore
    >>> g = np.random.default_rng(0).random((48, 48))
    >>> r = restore.wiener(g, mtf.Motion(1.0, mtf.Linear(5.0)), return_info=True)
    >>> r.image.shape, r.converged, sorted(r.channels[0])[:3]
    ((48, 48), True, ['beta', 'converged', 'iterations'])
    """

    image: np.ndarray
    method: str
    options: Any
    work_shape: tuple[int, int]
    channels: tuple[Mapping[str, Any], ...]
    prior: str | None = None
    model: Mapping[str, Any] | None = None

    @property
    def converged(self) -> bool:
        """Whether every channel's iterations met their tolerance within the cap."""
        return all(bool(c.get("converged", True)) for c in self.channels)

    @property
    def info(self) -> dict[str, Any]:
        """The per-channel figures as lists, one entry per channel (the report's layout)."""
        keys: list[str] = []
        for c in self.channels:
            keys += [k for k in c if k not in keys]
        out: dict[str, Any] = {k: [c.get(k) for c in self.channels] for k in keys}
        out["work_shape"] = self.work_shape
        if self.prior is not None:
            out["prior"] = self.prior
        return out

    @classmethod
    def from_lists(
        cls,
        image: np.ndarray,
        method: str,
        options: Any,
        lists: Mapping[str, list],
        work_shape: tuple[int, int],
        prior: str | None = None,
    ) -> Restoration:
        """Build it from a solver's per-channel lists (keys with an empty list are left out)."""
        n = max((len(v) for v in lists.values()), default=0)
        channels = tuple(
            MappingProxyType({k: v[c] for k, v in lists.items() if len(v) == n}) for c in range(n)
        )
        return cls(image, method, options, tuple(work_shape), channels, prior)
