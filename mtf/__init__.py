"""dynmtf.mtf — exact dynamic OTF of image motion (drift, vibrations, jitter, trajectories).

See :mod:`mtf.model` for units and the OTF convention.
"""

from .model import (
    Jitter,
    Linear,
    Motion,
    OTFInfo,
    Simplified,
    Vibration,
    cpp_to_lpmm,
    lpmm_to_cpp,
)
from .trajectory import Trajectory

__all__ = [
    "Jitter",
    "Linear",
    "Motion",
    "OTFInfo",
    "Simplified",
    "Trajectory",
    "Vibration",
    "cpp_to_lpmm",
    "lpmm_to_cpp",
]

__version__ = "0.1.0"
