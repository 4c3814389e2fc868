"""dynmtf.mtf — exact dynamic OTF of image motion (drift, vibrations, jitter, trajectories).

See :mod:`dynmtf.mtf.model` for units and the OTF convention.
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
from .system import Detector, DiffractionOptics, GaussianOptics, System
from .trajectory import Trajectory

__all__ = [
    "Detector",
    "DiffractionOptics",
    "GaussianOptics",
    "Jitter",
    "Linear",
    "Motion",
    "OTFInfo",
    "Simplified",
    "System",
    "Trajectory",
    "Vibration",
    "cpp_to_lpmm",
    "lpmm_to_cpp",
]

__version__ = "0.1.0"
