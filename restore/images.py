"""Test and demo images, float64 in [0, 1], loaded or made offline (the sharp scenes that the
tests, benchmarks and demos blur; not the motion "scene" of a TOML scene file).

* :func:`moon` — scikit-image's lunar surface (512 x 512), a planetary frame;
* :func:`mosaic` — a synthetic high-contrast "fields and roads" mosaic:
  Voronoi fields with crop-row texture, bright roads and dark canals, rendered
  at any resolution (the hard case for automatic regularisation);
* :func:`camera` — scikit-image's cameraman (512 x 512), a natural image;
* :func:`edge` — a slanted step edge (for overshoot / ringing measurements).
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["SCENES", "camera", "edge", "get", "moon", "mosaic"]


def moon() -> np.ndarray:
    """scikit-image's lunar surface (512 x 512, float64 in [0, 1]).

    Examples
    --------
    >>> moon().shape
    (512, 512)
    """
    from skimage import data

    return data.moon().astype(float) / 255.0


def camera() -> np.ndarray:
    """scikit-image's cameraman (512 x 512, float64 in [0, 1]).

    Examples
    --------
    >>> float(camera().max()) <= 1.0
    True
    """
    from skimage import data

    return data.camera().astype(float) / 255.0


def mosaic(
    shape: tuple[int, int] = (512, 512),
    *,
    seed: int = 7,
    fields: int | None = None,
    scale: float | None = None,
) -> np.ndarray:
    """Fields-and-roads mosaic of ``shape`` (float64 in [0.03, 0.97]).

    ``scale`` (pixels per unit of the 512-px scene): by default ``min(shape) / 512``, so a
    larger canvas is the same scene sampled more finely (40 fields, 9 roads, 12 buildings).
    Given, the features keep that size (``scale=1``: crop rows of 5-14 px, roads 1-3 px
    wide, at any canvas size) and their numbers grow with the canvas: a wider area seen at
    the same resolution, as a big sensor frame is. ``fields`` overrides the field count.

    Parameters
    ----------
    shape : (int, int)
    seed : int
        The mosaic's random layout.
    fields, scale : optional
        Number of fields and their typical size (default: from the shape).

    Returns
    -------
    ndarray of float64

    Examples
    --------
    >>> m = mosaic((64, 80))
    >>> m.shape, bool(0.03 <= m.min() and m.max() <= 0.97)
    ((64, 80), True)
    """
    from scipy.spatial import cKDTree

    h, w = (int(s) for s in shape)
    if h < 8 or w < 8:
        raise ValueError(f"mosaic shape must be at least 8 x 8, got {shape!r}")
    if scale is not None and not (math.isfinite(scale) and scale > 0):
        raise ValueError(f"mosaic scale must be a positive number, got {scale!r}")
    rng = np.random.default_rng(seed)
    s = min(h, w) / 512.0 if scale is None else float(scale)
    area = 1.0 if scale is None else h * w / (512.0 * s) ** 2  # in default scenes
    if fields is None:
        fields = max(1, round(40 * area))
    pts = rng.uniform(0, 1, (fields, 2)) * [h, w]
    yy, xx = np.mgrid[0:h, 0:w].astype(float)
    _, lab = cKDTree(pts).query(np.column_stack([yy.ravel(), xx.ravel()]))
    lab = lab.reshape(h, w)
    level = rng.uniform(0.15, 0.75, fields)
    ang = rng.uniform(0, math.pi, fields)
    period = rng.uniform(5, 14, fields) * s
    depth = rng.uniform(0.0, 0.12, fields)
    phase = (xx * np.cos(ang[lab]) + yy * np.sin(ang[lab])) / period[lab]
    img = level[lab] + depth[lab] * np.sign(np.sin(2 * math.pi * phase))
    # roads (bright) and canals (dark): straight lines across the scene
    for i in range(max(1, round(9 * math.sqrt(area)))):
        a = rng.uniform(0, math.pi)
        c = rng.uniform(0.1, 0.9) * np.array([h, w])
        dist = np.abs((xx - c[1]) * math.sin(a) - (yy - c[0]) * math.cos(a))
        width = rng.uniform(1.0, 3.0) * s
        val = 0.97 if i % 3 else 0.03
        img = np.where(dist < width, val, img)
    # a few bright buildings
    for _ in range(max(1, round(12 * area))):
        y0, x0 = rng.uniform(0, 1, 2) * [h, w]
        sy, sx = rng.uniform(3, 12, 2) * s
        img[int(y0) : int(y0 + sy), int(x0) : int(x0 + sx)] = 0.9
    return np.clip(img, 0.03, 0.97)


def edge(
    shape: tuple[int, int] = (256, 256), angle_deg: float = 5.0, low: float = 0.2, high: float = 0.8
) -> np.ndarray:
    """Slanted step edge through the centre (``low`` left, ``high`` right).

    Parameters
    ----------
    shape : (int, int)
    angle_deg : float
        The edge's tilt from the columns, degrees.
    low, high : float
        The two levels.

    Returns
    -------
    ndarray of float64

    Examples
    --------
    >>> e = edge((32, 32), 0.0)
    >>> float(e[16, 0]), float(e[16, -1])
    (0.2, 0.8)
    """
    h, w = shape
    yy, xx = np.mgrid[0:h, 0:w].astype(float)
    a = math.radians(angle_deg)
    d = (xx - w / 2) * math.cos(a) + (yy - h / 2) * math.sin(a)
    return np.where(d > 0, high, low)


SCENES = {"moon": moon, "mosaic": mosaic, "camera": camera}


def get(name: str) -> np.ndarray:
    """Scene by name (one of :data:`SCENES`).

    Parameters
    ----------
    name : {"moon", "mosaic", "camera"}

    Returns
    -------
    ndarray of float64

    Examples
    --------
    >>> get("mosaic").shape
    (512, 512)
    """
    if name not in SCENES:
        raise ValueError(f"unknown scene {name!r}; choose from {sorted(SCENES)}")
    return SCENES[name]()
