"""Fixtures shared by the test modules."""

from __future__ import annotations

import pytest

from dynmtf import jit


@pytest.fixture(params=["small", "parallel"])
def both_versions(request, monkeypatch):
    """The kernels run in both versions (:mod:`dynmtf.jit`: below ``PARALLEL_FROM``
    elements the numpy version or the serial compilation, above it the parallel
    compilation), each against its reference."""
    monkeypatch.setattr(jit, "PARALLEL_FROM", 0 if request.param == "parallel" else 2**62)
    return request.param
