"""dynmtf.mtf — exact dynamic OTF of image motion (drift, vibrations, jitter, trajectories).

See :mod:`dynmtf.mtf.model` for units and the OTF convention.
"""

from .edge import EdgeCandidate, EdgeMeasurement, find_edges, measure_edge
from .estimate import MotionEstimate, estimate_motion
from .fit import MotionFit, fit_motion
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
from .scene import Scene, SceneError, SceneFile, load_scene
from .system import Detector, DiffractionOptics, GaussianOptics, System
from .trajectory import Trajectory

__all__ = [
    "Detector",
    "DiffractionOptics",
    "EdgeCandidate",
    "EdgeMeasurement",
    "GaussianOptics",
    "Jitter",
    "Linear",
    "Motion",
    "MotionEstimate",
    "MotionFit",
    "OTFInfo",
    "Scene",
    "SceneError",
    "SceneFile",
    "Simplified",
    "System",
    "Trajectory",
    "Vibration",
    "cpp_to_lpmm",
    "estimate_motion",
    "find_edges",
    "fit_motion",
    "load_scene",
    "lpmm_to_cpp",
    "measure_edge",
]
