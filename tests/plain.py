"""Plain-numpy references, written from the formulas in the docs, for the numba kernels.

Each function is a few lines of float64 numpy and shares no code with :mod:`dynmtf.restore` or
:mod:`dynmtf.mtf`; the tests compare the compiled kernels against them on small frames, with
masks and channels. Conventions as in the library: rfft2 half grids of a working domain
``(Hp, Wp)``, frames at ``(top, left)`` inside it, rows y, columns x.
"""

from __future__ import annotations

import math

import numpy as np


# ------------------------------------------------------------------ frames and domains
def mirror_extend(frame: np.ndarray, work: tuple[int, int]) -> tuple[np.ndarray, tuple[int, int]]:
    """The frame centred on ``work`` (``top = (Hp - H) // 2``), mirrored (``np.pad`` symmetric)."""
    h, w = frame.shape
    top, left = (work[0] - h) // 2, (work[1] - w) // 2
    pads = ((top, work[0] - h - top), (left, work[1] - w - left))
    return np.pad(frame.astype(np.float64), pads, mode="symmetric"), (top, left)


def skew_mirror_extend(
    frame: np.ndarray, work: tuple[int, int], cv: float, ch: float
) -> tuple[np.ndarray, tuple[int, int]]:
    """The frame centred on ``work``, extended by skew reflections written from their
    definition: across a vertical edge ``x0`` (a half-integer, between pixels),
    ``(x, y) -> (2 x0 - x, y + cv (x - x0))``; across a horizontal edge ``y0``,
    ``(x, y) -> (x + ch (y - y0), 2 y0 - y)``; repeated until the point is in the frame,
    then the nearest pixel (ties up), clamped. All pixels at once, in numpy."""
    h, w = frame.shape
    top, left = (work[0] - h) // 2, (work[1] - w) // 2
    yy, xx = np.mgrid[0 : work[0], 0 : work[1]].astype(np.float64)
    y, x = yy - top, xx - left
    for _ in range(8):
        out_x = (x < -0.5) | (x > w - 0.5)
        x0 = np.where(x < -0.5, -0.5, w - 0.5)
        y = np.where(out_x, y + cv * (x - x0), y)
        x = np.where(out_x, 2 * x0 - x, x)
        out_y = (y < -0.5) | (y > h - 0.5)
        y0 = np.where(y < -0.5, -0.5, h - 0.5)
        x = np.where(out_y, x + ch * (y - y0), x)
        y = np.where(out_y, 2 * y0 - y, y)
    yi = np.clip(np.floor(y + 0.5), 0, h - 1).astype(int)
    xi = np.clip(np.floor(x + 0.5), 0, w - 1).astype(int)
    return frame.astype(np.float64)[yi, xi], (top, left)


def frame_mask(valid: np.ndarray, work: tuple[int, int], top: int, left: int) -> np.ndarray:
    m = np.zeros(work, bool)
    m[top : top + valid.shape[0], left : left + valid.shape[1]] = valid
    return m


def circular(x: np.ndarray, otf: np.ndarray, conj: bool = False) -> np.ndarray:
    """``h * x`` (circular), or ``h^T x`` with ``conj``, for the kernel whose rfft2 is ``otf``."""
    h = np.conj(otf) if conj else otf
    return np.fft.irfft2(np.fft.rfft2(x) * h, s=x.shape)


def kernel_of(otf: np.ndarray, work: tuple[int, int]) -> np.ndarray:
    """The circular kernel (displacement 0 at [0, 0]) whose rfft2 on ``work`` is ``otf``."""
    return np.fft.irfft2(np.asarray(otf, complex), s=work)


def spectrum_prior(work: tuple[int, int], beta: float) -> np.ndarray:
    """``Q = |f|^beta + f0^beta`` with ``f0 = 1/max(work)`` and ``Q(0) = 0`` (rfft2 grid)."""
    fy = np.fft.fftfreq(work[0])[:, None]
    fx = np.fft.rfftfreq(work[1])[None, :]
    q = (fy * fy + fx * fx) ** (beta / 2) + (1.0 / max(work)) ** beta
    q[0, 0] = 0.0
    return q


# ------------------------------------------------------------------ Wiener
def smooth_spectrum(u: np.ndarray) -> np.ndarray:
    """Moisan's smooth component ``s`` of ``u`` (rfft2): ``Lap(s) = v``, ``v`` the jumps of
    ``u`` across the periodic border, ``v[0, :] += u[-1] - u[0]``, ``v[-1, :] -= ...``, same
    for the columns; ``S(q, r) = V / (2 cos(2 pi q/M) + 2 cos(2 pi r/N) - 4)``, ``S(0) = 0``."""
    m, n = u.shape
    v = np.zeros((m, n))
    v[0, :] += u[-1, :] - u[0, :]
    v[-1, :] += u[0, :] - u[-1, :]
    v[:, 0] += u[:, -1] - u[:, 0]
    v[:, -1] += u[:, 0] - u[:, -1]
    den = (
        2 * np.cos(2 * math.pi * np.arange(m) / m)[:, None]
        + 2 * np.cos(2 * math.pi * np.arange(n // 2 + 1) / n)[None, :]
        - 4
    )
    den[0, 0] = 1.0
    s = np.fft.rfft2(v) / den
    s[0, 0] = 0.0
    return s


def wiener_one_shot(u: np.ndarray, otf: np.ndarray, reg: float, q: np.ndarray) -> np.ndarray:
    """``x = irfft2(conj(H) (U - S) / (|H|^2 + reg Q) + S)`` on the extended frame ``u``."""
    s = smooth_spectrum(u)
    x = np.conj(otf) * (np.fft.rfft2(u) - s) / (np.abs(otf) ** 2 + reg * q) + s
    return np.fft.irfft2(x, s=u.shape)


def _circulant(otf: np.ndarray, work: tuple[int, int]) -> np.ndarray:
    """The matrix of the circular convolution with the kernel whose rfft2 is ``otf``."""
    k = kernel_of(otf, work)
    iy, ix = np.indices(work)
    iy, ix = iy.ravel(), ix.ravel()
    return k[(iy[:, None] - iy[None, :]) % work[0], (ix[:, None] - ix[None, :]) % work[1]]


def masked_wiener_dense(
    u: np.ndarray, mask: np.ndarray, otf: np.ndarray, reg: float, q: np.ndarray, power=None
) -> np.ndarray:
    """Minimiser over the whole domain of ``||M (h * x - u)||^2 + reg ||Q^(1/2) x||^2``
    (``+ x^T (P - |H|^2) x`` for an unknown phase with ``P = E|H|^2``), by a dense solve."""
    work = u.shape
    k = _circulant(otf, work)
    r = _circulant(reg * q.astype(complex), work)
    if power is not None:
        r = r + _circulant((power - np.abs(otf) ** 2).astype(complex), work)
    m = mask.ravel().astype(float)
    a = k.T @ (m[:, None] * k) + r
    b = k.T @ (m * u.ravel())
    return np.linalg.solve(a, b).reshape(work)


# ------------------------------------------------------------------ Richardson–Lucy
def _ngrad(y: np.ndarray, eps2: float):
    gx = np.roll(y, -1, axis=1) - y
    gy = np.roll(y, -1, axis=0) - y
    k = 1.0 / np.sqrt(gx * gx + gy * gy + eps2)
    return gx * k, gy * k


def tv_divergence(y: np.ndarray, eps: float) -> np.ndarray:
    """``div(grad y / sqrt(|grad y|^2 + eps^2))``: forward differences, backward divergence,
    periodic."""
    nx, ny = _ngrad(y, eps * eps)
    return (nx - np.roll(nx, 1, axis=1)) + (ny - np.roll(ny, 1, axis=0))


def rl_step(x, g, mask, otf, *, lam, eps, tiny, top):
    """One RL(+TV) update on the working domain (the module doc of :mod:`dynmtf.restore.lucy`):
    ``x * H^T(M g / max(Hx, tiny)) / (w clip(1 - lam div, 0.5, 2))`` with ``w = H^T M``,
    capped at ``top``; pixels with ``w <= 1e-2`` (seen by no data) keep their value."""
    hx = np.maximum(circular(x, otf), tiny)
    back = circular(np.where(mask, g / hx, 0.0), otf, conj=True)
    w = circular(mask.astype(float), otf, conj=True)
    seen = w > 1e-2
    den = np.where(seen, w, 1.0)
    if lam:
        den = den * np.clip(1.0 - lam * tv_divergence(x, eps), 0.5, 2.0)
    return np.where(seen, np.minimum(x * back / den, top), x)


def poisson_objective(x, g, mask, otf, *, lam, eps, tiny, weight):
    """``sum M (Hx - g log Hx) + lam sum weight sqrt(|grad x|^2 + eps^2)``."""
    hx = np.maximum(circular(x, otf), tiny)
    data = np.sum(np.where(mask, hx - g * np.log(hx), 0.0))
    gx = np.roll(x, -1, axis=1) - x
    gy = np.roll(x, -1, axis=0) - x
    return data + lam * np.sum(weight * np.sqrt(gx * gx + gy * gy + eps * eps))


# ------------------------------------------------------------------ noise and kernels
def haar_mad_sigma(f: np.ndarray) -> float:
    """Donoho's estimator: ``median |a - b - c + e| / 2 / 0.6745`` over 2 x 2 blocks."""
    h, w = (f.shape[0] // 2) * 2, (f.shape[1] // 2) * 2
    f = f[:h, :w].astype(np.float64)
    d = f[0::2, 0::2] - f[0::2, 1::2] - f[1::2, 0::2] + f[1::2, 1::2]
    return float(np.median(np.abs(d)) / 2 / 0.6745)


def shift_and_add(positions, shape: tuple[int, int], origin: tuple[int, int], weights=None):
    """Bilinear splat of the displacements ``(x, y)`` (one per instant, equal weights
    unless given) into an array of ``shape`` whose ``origin`` is displacement 0."""
    x, y = (np.asarray(v, float).ravel() for v in positions)
    w = np.full(x.size, 1.0 / x.size) if weights is None else np.asarray(weights, float).ravel()
    out = np.zeros(shape)
    gx, gy = x + origin[1], y + origin[0]
    ix, iy = np.floor(gx).astype(int), np.floor(gy).astype(int)
    fx, fy = gx - ix, gy - iy
    for dy, wy in ((0, 1 - fy), (1, fy)):
        for dx, wx in ((0, 1 - fx), (1, fx)):
            np.add.at(out, (iy + dy, ix + dx), w * wy * wx)
    return out


def dirichlet_kernel(positions, shape: tuple[int, int]) -> np.ndarray:
    """The periodic band-limited kernel of displacements ``(x, y)`` on an odd ``shape``:
    the time average of ``D_H(n_y - y) D_W(n_x - x)``, ``D_N(t) = sin(pi t)/(N sin(pi t/N))``,
    centred (``[H//2, W//2]`` is displacement 0)."""
    h, w = shape
    assert h % 2 and w % 2, "odd shapes only (no Nyquist term)"

    def d(n, t, size):
        a = (n[:, None] - t[None, :]) % size  # periodic
        a = np.where(a > size / 2, a - size, a)
        with np.errstate(invalid="ignore", divide="ignore"):
            v = np.sin(math.pi * a) / (size * np.sin(math.pi * a / size))
        return np.where(np.abs(a) < 1e-12, 1.0, v)

    x, y = (np.asarray(v, float).ravel() for v in positions)
    dy = d(np.arange(h) - h // 2, y, h)
    dx = d(np.arange(w) - w // 2, x, w)
    return dy @ dx.T / x.size
