"""The absolute tolerance every OTF evaluation takes, checked in one place (no numba here:
importing it must stay cheap)."""

from __future__ import annotations


def check_tol(tol: float) -> None:
    """Raise unless ``tol`` is a number in ``[1e-15, 1)`` (an absolute OTF error)."""
    if not (isinstance(tol, (int, float)) and 1e-15 <= tol < 1):
        raise ValueError(f"tol must be a number in [1e-15, 1), got {tol!r}")
