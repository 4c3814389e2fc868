"""Shared helpers of the CLI tests: small blurred frames and the scene options."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]

# a small motion (short filters, small halos) for 64-256 px frames
SCENE_ARGS = ["--exposure", "0.5", "--velocity", "8", "--vibration", "1.5,3"]


def motion():
    from dynmtf.mtf import Linear, Motion, Vibration

    return Motion(0.5, Linear(8.0), [Vibration(1.5, 3.0)])


def blurred(size: int = 96, seed: int = 0, scale: float = 60000.0) -> np.ndarray:
    """A moon crop blurred by :func:`motion` with noise, in uint16 scale (float64)."""
    from dynmtf import restore

    moon = restore.images.moon()
    canvas = moon[: 2 * size + 40, : 2 * size + 40]
    sim = restore.simulate(canvas, motion(), oversample=2, photons=3000.0, seed=seed)
    return np.clip(sim.blurred[:size, :size], 0, 1) * scale


def spawn(args, cwd) -> subprocess.Popen:
    """``dynmtf ARGS`` from this checkout in a process of its own (for signals, concurrency)."""
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    code = "import sys; from dynmtf.cli.main import main; sys.exit(main())"
    return subprocess.Popen(
        [sys.executable, "-c", code, *map(str, args)],
        cwd=cwd,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
