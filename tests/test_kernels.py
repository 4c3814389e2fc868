"""The compiled kernels against the plain-numpy references of ``tests/plain.py``.

Small frames (tens of pixels), with missing pixels and with channels; every reference is
float64 numpy written from the formula, so a disagreement is a bug in the kernel (or in
the formula as documented). Tolerances are a few times the float32 rounding measured on
these frames.
"""

from __future__ import annotations

import math
import os
import subprocess
import sys

import numpy as np
import pytest

from dynmtf import jit, mtf
from dynmtf.mtf.kernel import Kernel, band_limited_kernel, centred, pixel_kernel, psf
from dynmtf.mtf.system import Detector, DiffractionOptics, GaussianOptics, System
from dynmtf.restore import (
    fft,
    frame,
    images,
    otf_for,
    quality,
    reduce,
    richardson_lucy,
    simulate,
    transfer,
    wiener,
)
from dynmtf.restore import lucy as L
from dynmtf.restore.boundary import extend
from tests import plain

SMALL = mtf.Motion(1.0, mtf.Linear(5.0, 0.6), [mtf.Vibration(1.2, 3.0, 0.3, 2.2)])
ROW = mtf.Motion(1.0, mtf.Linear(6.0), [mtf.Vibration(1.5, 2.0)])


def test_kernel_versions_are_picked_by_the_largest_array(monkeypatch):
    from dynmtf.restore.wiener import _k_mask_norm as _k_mask

    small, big = np.zeros((4, 4), np.complex64), np.zeros((600, 600), np.complex64)
    assert _k_mask.pick((small, np.ones((4, 4), bool))) is _k_mask.small
    assert _k_mask.pick((big, np.ones((4, 4), bool))) is _k_mask.parallel
    assert _k_mask.serial is None and not hasattr(_k_mask.small, "py_func")  # numpy: no compiling
    monkeypatch.setattr(jit, "PARALLEL_FROM", 0)
    assert _k_mask.pick((small,)) is _k_mask.parallel
    assert L._k_cmul.small is L._k_cmul.serial  # no numpy version: the serial compilation
    assert L._k_cmul.serial.py_func.__qualname__ == "_k_cmul_serial"  # its own cache files


def _frame(shape=(24, 28), seed=0, channels=None):
    rng = np.random.default_rng(seed)
    base = rng.uniform(0.2, 0.9, shape)
    if channels:
        return np.stack([base * (1 + 0.3 * c) for c in range(channels)], axis=-1)
    return base


def _holes(shape):
    valid = np.ones(shape, bool)
    valid[5:9, 6:11] = False
    valid[-3:, 2] = False
    return valid


# ------------------------------------------------------------------ domains
@pytest.mark.usefixtures("both_versions")
@pytest.mark.parametrize("shape", [(24, 28), (17, 9), (5, 40)])
def test_mirror_extension_and_mask_are_np_pad(shape):
    data = _frame(shape).astype(np.float32)
    work = (shape[0] + 11, shape[1] + 14)
    u, mask, (top, left) = extend(data, np.ones(shape, bool), work, "masked")
    ref, (t0, l0) = plain.mirror_extend(data, work)
    assert (top, left) == (t0, l0)
    assert np.array_equal(u, ref.astype(np.float32))
    valid = _holes(shape) if min(shape) > 10 else np.ones(shape, bool)
    _, mask, _ = extend(data, valid, work, "masked")
    assert np.array_equal(mask, plain.frame_mask(valid, work, top, left))


@pytest.mark.usefixtures("both_versions")
@pytest.mark.parametrize(("shape", "skews"), [((24, 28), (-1.4, 2.9)), ((9, 7), (0.7, -4.0))])
def test_skew_mirror_extension_is_its_definition(shape, skews):
    """The matched mirror (corners and pads wider than the frame included) against the
    reflections written out in numpy."""
    data = _frame(shape).astype(np.float32)
    work = (shape[0] + 23, shape[1] + 30)
    u, _, (top, left) = extend(data, np.ones(shape, bool), work, "reflect", skews=skews)
    ref, (t0, l0) = plain.skew_mirror_extend(data, work, *skews)
    assert (top, left) == (t0, l0)
    assert np.array_equal(u, ref.astype(np.float32))


@pytest.mark.parametrize("angle", [30.0, -60.0, 120.0])
def test_blur_skews_map_a_drift_onto_itself(angle):
    """For a drift along ``d = (cos a, sin a)`` (x right, y down the rows), the skew
    reflections that map ``d`` to ``-d`` are ``c_v = -2 tan a`` across vertical edges and
    ``c_h = -2 / tan a`` across horizontal ones (clipped to 4); measured from the OTF's
    low frequencies within 2 %."""
    a = math.radians(angle)
    tr = otf_for(mtf.Motion(1.0, mtf.Linear(20.0, a)), (200, 200), boundary="reflect")
    cv, ch = tr.skews
    assert cv == pytest.approx(np.clip(-2 * math.tan(a), -4, 4), rel=0.02)
    assert ch == pytest.approx(np.clip(-2 / math.tan(a), -4, 4), rel=0.02)
    assert otf_for(ROW, (64, 64)).skews == (0.0, 0.0)  # a blur along the rows: the plain mirror


# ------------------------------------------------------------------ Wiener
@pytest.mark.usefixtures("both_versions")
@pytest.mark.parametrize("channels", [None, 2])
def test_one_shot_wiener_is_the_formula(channels):
    g = _frame(channels=channels)
    shape = g.shape[:2]
    tr = otf_for(SMALL, shape, boundary="reflect")
    otf, work = tr.mean, tr.shape
    reg, beta = 3e-3, 2.4
    x = wiener(g, otf, reg=reg, beta=beta, boundary="reflect")
    q = plain.spectrum_prior(work, beta)
    chans = [g] if channels is None else [g[..., c] for c in range(channels)]
    assert tr.skews != (0.0, 0.0)  # an oblique blur: the matched mirror is skewed
    for c, ch in enumerate(chans):
        u, (top, left) = plain.skew_mirror_extend(ch.astype(np.float32), work, *tr.skews)
        ref = plain.wiener_one_shot(u, otf.astype(complex), reg, q)[
            top : top + shape[0], left : left + shape[1]
        ]
        got = x if channels is None else x[..., c]
        assert np.max(np.abs(got - ref)) < 1e-6 * np.ptp(ref)  # measured 1.6e-7 (float32)


@pytest.mark.usefixtures("both_versions")
@pytest.mark.parametrize("holes", [False, True])
def test_masked_wiener_is_the_dense_least_squares_solution(holes):
    g = _frame((20, 22), seed=3)
    valid = _holes(g.shape) if holes else np.ones(g.shape, bool)
    img = np.where(valid, g, np.nan)
    tr = otf_for(SMALL, g.shape, boundary="masked")
    otf, work = tr.mean, tr.shape
    reg, beta = 1e-3, 2.0
    x = wiener(img, otf, reg=reg, beta=beta, cg_rtol=1e-7, cg_iterations=5000)
    u, (top, left) = plain.mirror_extend(np.where(valid, g, 0.0), work)
    mask = plain.frame_mask(valid, work, top, left)
    ref = plain.masked_wiener_dense(
        u, mask, otf.astype(complex), reg, plain.spectrum_prior(work, beta)
    )
    ref = ref[top : top + g.shape[0], left : left + g.shape[1]]
    err = np.max(np.abs(x - ref)[valid])
    assert err < 1e-3 * np.ptp(ref), err  # measured 2.4e-4: float32 CG, ill-conditioned


@pytest.mark.usefixtures("both_versions")
def test_masked_wiener_unknown_phase_is_the_dense_solution():
    g = _frame((18, 20), seed=4)
    model = mtf.Motion(1.0, mtf.Linear(3.0, 0.4), [mtf.Vibration(1.5, 0.7, 0.0, 1.9)])
    tr = otf_for(model, g.shape, boundary="masked", unknown_phase=True)
    mean, power, work = tr.mean, tr.power, tr.shape
    reg, beta = 2e-3, 2.0
    x = wiener(g, (mean, power), reg=reg, beta=beta, cg_rtol=1e-7, cg_iterations=5000)
    u, (top, left) = plain.mirror_extend(g, work)
    mask = plain.frame_mask(np.ones(g.shape, bool), work, top, left)
    ref = plain.masked_wiener_dense(
        u,
        mask,
        mean.astype(complex),
        reg,
        plain.spectrum_prior(work, beta),
        power=power.astype(float),
    )[top : top + g.shape[0], left : left + g.shape[1]]
    assert np.max(np.abs(x - ref)) < 1e-5 * np.ptp(ref)  # measured 1.2e-6


@pytest.mark.parametrize("block_bytes", [1 << 21, 8 * 8 * 9])  # one block; blocks of 8 rows
def test_spatial_rows_is_the_transform_of_the_rows_map(monkeypatch, block_bytes):
    """``spatial_rows``: ``rfft2(g(irfft2(X)))`` for a row-local ``g`` (here a mask and a
    misfit), its rows outside ``rows`` zero, against numpy in float64; the block path split
    into blocks of 8 rows with a short last block (37 rows)."""
    monkeypatch.setattr(fft, "_ROW_BLOCK_BYTES", block_bytes)
    rng = np.random.default_rng(3)
    shape = (37, 16)
    x = rng.random(shape)
    u = rng.random(shape).astype(np.float32)
    mask = rng.random(shape) > 0.3
    rows = (3, 33)
    inside = np.zeros(shape, bool)
    inside[rows[0] : rows[1]] = True

    def misfit(y, i0, i1):
        y[...] = np.where(mask[i0:i1], u[i0:i1] - y, 0.0)

    want = np.fft.rfft2(np.where(mask & inside, u - x, 0.0))
    got = fft.spatial_rows(np.fft.rfft2(x).astype(np.complex64), shape, misfit, rows)
    assert np.allclose(got, want, atol=1e-5 * np.abs(want).max())
    got = fft.spatial_rows(np.fft.rfft2(x).astype(np.complex64), shape, misfit)
    assert np.allclose(got, np.fft.rfft2(np.where(mask, u - x, 0.0)), atol=1e-4)
    # asked whether to go on once every row was visited: yes gives the same transform (the
    # rows kept meanwhile in the spectrum's memory), no gives None
    asked = []
    spec = np.fft.rfft2(x).astype(np.complex64)
    got = fft.spatial_rows(spec, shape, misfit, rows, proceed=lambda: asked.append(1) or True)
    assert asked == [1] and np.allclose(got, want, atol=1e-5 * np.abs(want).max())
    spec = np.fft.rfft2(x).astype(np.complex64)
    assert fft.spatial_rows(spec, shape, misfit, rows, proceed=lambda: False) is None


@pytest.mark.parametrize("block_bytes", [1 << 21, 8 * 8 * 9])
def test_irfft2_box_is_the_crop_of_the_inverse(monkeypatch, block_bytes):
    """``irfft2_box``: the crop of the real inverse transform, compact, in blocks of rows
    with a short last one, against numpy in float64."""
    monkeypatch.setattr(fft, "_ROW_BLOCK_BYTES", block_bytes)
    x = np.random.default_rng(4).random((37, 16))
    got = fft.irfft2_box(np.fft.rfft2(x).astype(np.complex64), x.shape, (3, 34, 2, 13))
    assert got.flags.c_contiguous and got.dtype == np.float32 and got.shape == (31, 11)
    assert np.allclose(got, x[3:34, 2:13], rtol=0, atol=1e-5)


@pytest.mark.usefixtures("both_versions")
def test_cg_reductions_are_their_formulas():
    """The masked solver's passes and reductions against numpy (complex128), with a known
    motion and with a second moment: the start's blur, the noise gain's ``|H|^2 / (P + reg
    Q)^2`` on the full grid (fft2) from the rfft2 half grid, the unmasked right-hand side's
    norm recovered from the start, the start, the step (the operator's last half fused with
    the update) and the next direction with their reductions, the two last steps, and the
    visits' masks with their sums of squares."""
    import importlib

    from dynmtf.restore.prior import prior_grid

    w = importlib.import_module("dynmtf.restore.wiener")
    rng = np.random.default_rng(8)
    work = (12, 10)
    psf = rng.random(work)
    psf /= psf.sum()
    hf = np.fft.fft2(psf)  # the full grid, complex128
    fy, fx = np.fft.fftfreq(12)[:, None], np.fft.fftfreq(10)[None, :]
    qf = fy**2 + fx**2 + (1 / 12) ** 2  # |f|^beta + f0^beta, beta = 2, f0 = 1 / max(Hp, Wp)
    qf[0, 0] = 0.0
    reg = 0.3
    wts = w._half_weights(work)
    h = np.ascontiguousarray(hf[:, :6], dtype=np.complex64)
    q = prior_grid(work, "spectrum", 2.0)
    assert np.allclose(q, qf[:, :6], rtol=1e-6)
    x0 = (rng.random((12, 6)) + 1j * rng.random((12, 6))).astype(np.complex64)
    t = np.empty_like(x0)
    w._k_blur(h, x0, t)
    assert np.allclose(t, hf[:, :6] * x0, rtol=0, atol=1e-6 * np.abs(x0).max())
    hc = hf[:, :6]
    # a known motion (P = |H|^2), then a second moment (vibrations of unknown phase):
    # P = E|H|^2 >= |E[H]|^2; the preconditioner and D are made in each pass from (H, P, Q, reg)
    pf = np.abs(hf) ** 2 + 0.05 * np.abs(np.fft.fft2(rng.random(work))) / work[0] / work[1]
    for power, p_full in ((None, np.abs(hf) ** 2), (pf[:, :6].astype(np.float32), pf)):
        op = (h, power, q, np.float32(reg))
        den = p_full + reg * qf
        pinv = (1.0 / den)[:, :6]
        d = (p_full - np.abs(hf) ** 2 + reg * qf)[:, :6]
        gain = w._k_gain(*op, wts)
        assert gain == pytest.approx(float(np.sum(np.abs(hf) ** 2 / den**2)), rel=1e-6)
        x = x0.copy()
        b0 = x.astype(complex) / pinv  # no smooth component: b0 = (P + reg Q) x0
        want = float(np.sum(wts[None, :] * np.abs(b0) ** 2 * pinv))
        assert w._k_rhs_norm(x, *op, None, wts) == pytest.approx(want, rel=1e-5)
        # the solver's start: r <- conj(H) r - D x, p <- pinv r, t <- H p, <r, pinv r>, <p, D p>
        r = (rng.random((12, 6)) + 1j * rng.random((12, 6))).astype(np.complex64)
        r0 = np.conj(hc) * r - d * x
        p, t = np.empty_like(r), np.empty_like(r)
        rz, pdp = w._k_start(r, x, *op, wts, p, t)
        tol = 1e-6 * np.abs(r0).max()  # float32 (fused multiply-adds in the compiled version)
        assert np.allclose(r, r0, rtol=0, atol=tol)
        p0 = pinv * r0
        assert np.allclose(p, p0, rtol=0, atol=1e-6 * np.abs(p0).max())
        assert np.allclose(t, hc * p0, rtol=0, atol=2e-6 * np.abs(hc * p0).max())
        assert rz == pytest.approx(float(np.sum(wts[None, :] * pinv * np.abs(r0) ** 2)), rel=1e-6)
        assert pdp == pytest.approx(float(np.sum(wts[None, :] * d * np.abs(p0) ** 2)), rel=1e-6)
        # the step from y = F[M h * p]: x += alpha p, r -= alpha (conj(H) y + D p), and
        # <r, pinv r>, <p, p>, <x, x>
        y = (rng.random((12, 6)) + 1j * rng.random((12, 6))).astype(np.complex64)
        alpha = 0.37
        x_new = x.astype(complex) + alpha * p
        r_new = r.astype(complex) - alpha * (np.conj(hc) * y + d * p)
        got = w._k_update(x, r, p, y, *op, np.float32(alpha), wts)
        assert np.allclose(x, x_new, rtol=0, atol=1e-6 * np.abs(x_new).max())
        assert np.allclose(r, r_new, rtol=0, atol=1e-6 * np.abs(r_new).max())
        want = [np.sum(wts[None, :] * v) for v in (pinv * np.abs(r_new) ** 2, np.abs(p) ** 2)]
        want.append(np.sum(wts[None, :] * np.abs(x_new) ** 2))
        assert got == pytest.approx([float(v) for v in want], rel=1e-5)
        # the next direction: p <- pinv r + beta p, t <- H p, and <p, D p>
        beta = 0.6
        p_new = pinv * r.astype(complex) + beta * p
        pdp = w._k_direction(p, r, np.float32(beta), *op, wts, t)
        assert np.allclose(p, p_new, rtol=0, atol=1e-6 * np.abs(p_new).max())
        assert np.allclose(t, hc * p_new, rtol=0, atol=2e-6 * np.abs(hc * p_new).max())
        want = float(np.sum(wts[None, :] * d * np.abs(p_new) ** 2))
        assert pdp == pytest.approx(want, rel=1e-6)
        # the noise rule's last step x += alpha p, and the polish x += omega pinv r
        want = x.astype(complex) + alpha * p.astype(complex)
        w._k_axpy(x, np.float32(alpha), p)
        assert np.allclose(x, want, rtol=0, atol=1e-6 * np.abs(want).max())
        want = x.astype(complex) + 2.0 * pinv * r.astype(complex)
        w._k_polish(x, r, *op, np.float32(2.0))
        assert np.allclose(x, want, rtol=0, atol=1e-6 * np.abs(want).max())
    # the visits' masks and sums of squares on the frame's pixels
    img = rng.normal(size=(9, 11)).astype(np.float32)
    keep = rng.random((9, 11)) > 0.4
    want = float(np.sum(img.astype(float)[keep] ** 2))
    y = img.copy()
    assert w._k_mask_norm(y, keep) == pytest.approx(want, rel=1e-6)
    assert np.array_equal(y, np.where(keep, img, 0.0))
    y = img.copy()
    assert w._k_box_norm(y, 3, 8) == pytest.approx(float(np.sum(img[:, 3:8].astype(float) ** 2)))
    assert not y[:, :3].any() and not y[:, 8:].any() and np.array_equal(y[:, 3:8], img[:, 3:8])


@pytest.mark.usefixtures("both_versions")
def test_filter_with_a_smooth_component_is_its_formula():
    """The fused filter ``conj(H) (U - S) / (P + reg Q) + S`` with Moisan's smooth component
    ``S = (dr[j] aq[i] + dc[i] br[j]) / (cq[i] + cr[j])`` (0 where the denominator is),
    for a known motion and with a second moment, against the formula in complex128."""
    import importlib

    w = importlib.import_module("dynmtf.restore.wiener")
    rng = np.random.default_rng(11)
    m, n = 10, 7

    def c(*shape):
        return (rng.normal(size=shape) + 1j * rng.normal(size=shape)).astype(np.complex64)

    spec, h = c(m, n), c(m, n)
    q = rng.uniform(0.5, 2.0, (m, n)).astype(np.float32)
    aq, dr, dc, br = c(m), c(n), c(m), c(n)
    cq, cr = rng.uniform(0, 1, m).astype(np.float32), rng.uniform(0, 1, n).astype(np.float32)
    cq[0], cr[0] = 0.0, 0.0  # the origin: no smooth component there
    den = cq[:, None].astype(float) + cr[None, :]
    with np.errstate(divide="ignore", invalid="ignore"):
        sm = np.where(den == 0, 0, (dr[None, :] * aq[:, None] + dc[:, None] * br[None, :]) / den)
    for power in (None, rng.uniform(1.0, 3.0, (m, n)).astype(np.float32)):
        p = np.abs(h.astype(complex)) ** 2 if power is None else power
        want = np.conj(h) * (spec - sm) / (p + 0.3 * q) + sm
        got = spec.copy()
        w._k_filter(got, h, power, q, (aq, dr, dc, br, cq, cr), np.float32(0.3))
        assert np.allclose(got, want, rtol=1e-5, atol=1e-5 * np.abs(want).max())


def _noise_rule_frame(length=5.0, n=520):
    """A frame of about n/2 pixels (the simulation bins a 2x canvas) blurred by a drift."""
    model = mtf.Motion(1.0, mtf.Linear(length, math.radians(30)))
    sim = simulate(images.mosaic((n, n), scale=1.0), model, oversample=2, photons=4000, seed=2)
    return sim, otf_for(model, sim.blurred.shape)


def test_the_noise_rule_stops_early_within_a_fifth_of_a_db():
    """The default stop (the last step, blurred, below 0.15 of the noise on the frame, or
    0.22 with the doubled step on its residual) on a frame 50x its blur: within 0.2 dB of
    the converged masked solution (itself the dense least-squares solution, tests above),
    in fewer iterations than the residual rule at 2e-5."""
    sim, tr = _noise_rule_frame()
    g, ref = sim.blurred, sim.sharp
    fast = wiener(g, tr, return_info=True)
    exact = wiener(g, tr, cg_rtol=1e-7, cg_iterations=5000, return_info=True)
    slow = wiener(g, tr, cg_rtol=2e-5, return_info=True)
    p_fast = quality.psnr(ref, fast.image, data_range=1.0)
    p_exact = quality.psnr(ref, exact.image, data_range=1.0)
    assert p_fast >= p_exact - 0.2, (p_fast, p_exact)  # measured -0.083 dB: 2 it. against 132
    assert fast.converged and fast.channels[0]["iterations"] < slow.channels[0]["iterations"]


@pytest.mark.parametrize("unknown_phase", [False, True])
def test_the_doubled_last_step_cannot_raise_the_error(unknown_phase):
    """The premise of the solver's last step ``x += 2 pinv r`` (``_POLISH_STEP``): the
    eigenvalues of ``pinv A`` lie in ``(0, 1]``, so ``I - 2 pinv A`` maps the error with
    eigenvalues in ``[-1, 1)`` and cannot raise its A-norm. Dense matrices written from the
    formulas: ``A = K^T M K + reg Q`` (``+ P - |H|^2`` for an unknown phase), the
    preconditioner the unmasked operator ``K^T K + reg Q`` (``+ P - |H|^2``), on a grid with
    a frame inside a margin as the solver's."""
    g = _frame((10, 12), seed=5)
    tr = otf_for(SMALL, g.shape, boundary="masked", unknown_phase=unknown_phase)
    work = tr.shape
    reg = 2e-3
    _, (top, left) = plain.mirror_extend(g, work)  # the frame placed as the solver places it
    m = plain.frame_mask(np.ones(g.shape, bool), work, top, left).ravel().astype(float)
    k = plain._circulant(tr.mean.astype(complex), work)
    r = plain._circulant(reg * plain.spectrum_prior(work, 2.0).astype(complex), work)
    if unknown_phase:
        extra = tr.power.astype(float) - np.abs(tr.mean.astype(complex)) ** 2
        r = r + plain._circulant(extra.astype(complex), work)
    a = k.T @ (m[:, None] * k) + r
    pre = k.T @ k + r
    lam = np.linalg.eigvals(np.linalg.solve(pre, a))
    assert np.max(np.abs(lam.imag)) < 1e-9  # similar to a symmetric matrix: real
    assert lam.real.min() > 0 and lam.real.max() <= 1 + 1e-9, (lam.real.min(), lam.real.max())
    assert np.all(np.abs(1 - 2 * lam.real) <= 1 + 1e-9)
    # and a step of 2 on a solver's error (mostly in the small eigenvalues) lowers its A-norm
    rng = np.random.default_rng(0)
    e = rng.normal(size=a.shape[0])
    e_new = e - 2 * np.linalg.solve(pre, a @ e)
    assert e_new @ a @ e_new < e @ a @ e


def test_the_noise_rule_s_second_threshold_finishes_the_iteration(monkeypatch):
    """A first step above the first threshold and under the second: the iteration is
    finished and the solver stops after the doubled step on its residual, the same iterate
    as the residual rule capped at one iteration (which ends with that step)."""
    import importlib

    w = importlib.import_module("dynmtf.restore.wiener")
    sim, tr = _noise_rule_frame()
    g = sim.blurred
    fit = wiener(g, tr, return_info=True).channels[0]
    kw = {"reg": fit["reg"], "beta": fit["beta"], "noise_sigma": fit["sigma"]}
    monkeypatch.setattr(w, "_BLURRED_STEP_OF_NOISE", 0.0)
    monkeypatch.setattr(w, "_POLISHED_STEP_OF_NOISE", 1e9)
    got = wiener(g, tr, return_info=True, **kw)
    assert got.channels[0]["iterations"] == 1
    capped = wiener(g, tr, cg_rtol=1e-12, cg_iterations=1, **kw)
    np.testing.assert_array_equal(got.image, capped)
    monkeypatch.setattr(w, "_BLURRED_STEP_OF_NOISE", 1e9)  # stopped before the residual
    early = wiener(g, tr, return_info=True, **kw)
    assert early.channels[0]["iterations"] == 1
    assert not np.array_equal(early.image, capped)


@pytest.mark.parametrize("case", ["long blur", "small frame", "missing pixels"])
def test_the_noise_rule_is_not_used_where_it_was_not_sized(case):
    """Blurs over 32 px, frames whose border band holds > 10 % of the pixels, and frames with
    missing pixels run the residual rule at 2e-5: the same iterates as asking for it."""
    if case == "long blur":
        import importlib

        applies = importlib.import_module("dynmtf.restore.wiener")._short_blur
        assert applies(31.0, (4000, 4000)) and not applies(33.0, (4000, 4000))  # length alone
        sim, tr = _noise_rule_frame(length=40.0, n=600)
    elif case == "small frame":
        sim, tr = _noise_rule_frame(n=180)
    else:
        sim, tr = _noise_rule_frame()
    g = sim.blurred.copy()
    if case == "missing pixels":
        g[40:44, 50:53] = np.nan
    default = wiener(g, tr, return_info=True)
    residual = wiener(g, tr, cg_rtol=2e-5, return_info=True)
    assert default.channels[0]["iterations"] == residual.channels[0]["iterations"]
    np.testing.assert_array_equal(default.image, residual.image)


# ------------------------------------------------------------------ Richardson–Lucy
def _rl_reference(g, valid, model, boundary, lam, sigma, levels):
    shape = g.shape
    tr = otf_for(model, shape, method="rl", boundary=boundary)
    otf, work = tr.mean, tr.shape
    u, _, (top, left) = extend(
        np.where(valid, g, 0).astype(np.float32), valid, work, boundary, skews=tr.skews
    )
    u = u.astype(np.float64)
    if boundary == "masked":
        mask = plain.frame_mask(valid, work, top, left)
    else:
        mask = np.ones(work, bool)
        mask[top : top + shape[0], left : left + shape[1]] = valid
    lo, hi, mean = levels
    off = max(0.0, -lo) + 1e-3 * (hi - lo) + 1e-6 * max(abs(hi), abs(lo), 1e-30)
    mean_g = mean + off
    tiny = 1e-3 * mean_g
    eps = max(3.0 * sigma, 1e-3 * mean_g, 1e-12)
    k = plain.kernel_of(otf, work)
    top_val = 2 * (hi + off) / np.sum(k * k)
    x0 = np.maximum(u + off, tiny)
    x1 = plain.rl_step(
        x0,
        np.where(mask, u + off, 0.0),
        mask,
        otf.astype(complex),
        lam=lam,
        eps=eps,
        tiny=tiny,
        top=top_val,
    )
    return otf, x1[top : top + shape[0], left : left + shape[1]] - off


@pytest.mark.usefixtures("both_versions")
@pytest.mark.parametrize("boundary", ["masked", "reflect", "periodic"])
@pytest.mark.parametrize("lam", [0.0, 0.05])
@pytest.mark.parametrize("model", [SMALL, ROW], ids=["oblique", "rows"])
def test_one_rl_and_rl_tv_step_is_the_formula(boundary, lam, model):
    g = _frame((26, 30), seed=5)
    valid = _holes(g.shape)
    levels = (0.2, 0.9, 0.55)
    sigma = 0.01
    otf, ref = _rl_reference(g, valid, model, boundary, lam, sigma, levels)
    x = richardson_lucy(
        np.where(valid, g, np.nan),
        otf,
        boundary=boundary,
        iterations=1,
        accelerate="none",
        stop="none",
        tv=lam,
        noise_sigma=sigma,
        levels=levels,
    )
    assert np.max(np.abs(x - ref)) < 1e-5 * np.ptp(ref)  # measured <= 2.6e-6


@pytest.mark.usefixtures("both_versions")
def test_rl_channels_are_the_formula_each():
    g = _frame((22, 24), seed=6, channels=2)
    valid = np.ones(g.shape[:2], bool)
    levels = (0.2, 1.2, 0.6)
    x = richardson_lucy(
        g,
        otf_for(SMALL, g.shape, method="rl"),
        iterations=1,
        accelerate="none",
        stop="none",
        tv=0.02,
        noise_sigma=0.01,
        levels=levels,
    )
    for c in range(2):
        _, ref = _rl_reference(g[..., c], valid, SMALL, "masked", 0.02, 0.01, levels)
        assert np.max(np.abs(x[..., c] - ref)) < 1e-5 * np.ptp(ref)


@pytest.mark.usefixtures("both_versions")
def test_rl_normaliser_is_the_adjoint_of_the_mask():
    shape = (21, 25)
    for model in (SMALL, ROW):
        tr = otf_for(model, shape, method="rl")
        otf, work = tr.mean, tr.shape
        h_row = fft.row_otf(otf)
        assert (h_row is not None) == (model is ROW)
        for valid in (np.ones(shape, bool), _holes(shape)):
            _, mask, (top, left) = extend(np.ones(shape, np.float32), valid, work, "masked")
            rect = (top, top + shape[0], left, left + shape[1]) if valid.all() else None
            got = L._norm(otf, h_row, work, mask, rect)
            ref = plain.circular(mask.astype(float), otf.astype(complex), conj=True)
            assert np.max(np.abs(got - ref)) < 1e-6


@pytest.mark.usefixtures("both_versions")
def test_plane_step_derivatives_are_the_objectives():
    """``_k_plane``'s gradient and Hessian in (a, b) against central differences of the
    Poisson + weighted-TV objective written out in numpy."""
    rng = np.random.default_rng(7)
    work = (20, 24)
    tr = otf_for(SMALL, (12, 14), method="rl", boundary="periodic", pad=(4, 5))
    otf = tr.mean
    assert tr.shape == work
    x = rng.uniform(0.5, 1.0, work).astype(np.float32)
    d = rng.normal(0, 0.05, work).astype(np.float32)
    p = rng.normal(0, 0.05, work).astype(np.float32)
    g = rng.uniform(0.5, 1.0, work).astype(np.float32)
    mask = rng.uniform(size=work) > 0.2
    norm = rng.uniform(0.5, 1.0, work).astype(np.float32)
    seen = rng.uniform(size=work) > 0.1
    lam, eps, tiny = 0.3, 0.05, 1e-3
    cplx = otf.astype(complex)
    u = plain.circular(x, cplx).astype(np.float32)
    hd = plain.circular(d, cplx).astype(np.float32)
    hp = plain.circular(p, cplx).astype(np.float32)
    a0, b0 = 0.8, 0.3
    out = L._k_plane(
        (u, hd, hp),
        (x, d, p),
        (g, np.float32(tiny)),
        (norm, np.float32(eps * eps)),
        mask,
        seen,
        a0,
        b0,
        np.float32(lam),
    )
    weight = np.where(seen, norm, 0.0)

    def phi(a, b):
        y = x.astype(float) + a * d.astype(float) + b * p.astype(float)  # float64 steps
        return plain.poisson_objective(
            y, g.astype(float), mask, cplx, lam=lam, eps=eps, tiny=tiny, weight=weight
        )

    h = 1e-3
    ga = (phi(a0 + h, b0) - phi(a0 - h, b0)) / (2 * h)
    gb = (phi(a0, b0 + h) - phi(a0, b0 - h)) / (2 * h)
    haa = (phi(a0 + h, b0) - 2 * phi(a0, b0) + phi(a0 - h, b0)) / h**2
    hbb = (phi(a0, b0 + h) - 2 * phi(a0, b0) + phi(a0, b0 - h)) / h**2
    hab = (
        phi(a0 + h, b0 + h) - phi(a0 + h, b0 - h) - phi(a0 - h, b0 + h) + phi(a0 - h, b0 - h)
    ) / (4 * h * h)
    total = out[:5] + out[5:]
    for got, ref in zip(total, (ga, gb, haa, hab, hbb), strict=True):
        assert got == pytest.approx(ref, rel=2e-3, abs=2e-3)


@pytest.mark.usefixtures("both_versions")
def test_small_rl_kernels_against_numpy():
    rng = np.random.default_rng(8)
    a = rng.uniform(-1, 2, (13, 17)).astype(np.float32)
    lo, hi, sm = L._k_range(a)
    assert (lo, hi) == (a.min(), a.max()) and sm == pytest.approx(a.astype(float).sum(), rel=1e-12)
    b = a.copy()
    assert L._k_unshift(b, np.float32(0.25)) and np.array_equal(b, a - np.float32(0.25))
    b[3, 4] = np.inf
    assert not L._k_unshift(b, np.float32(0.0))
    prev = rng.uniform(0, 1, a.shape).astype(np.float32)
    out = np.empty_like(a)
    L._k_extrap(a, prev, np.float32(0.7), np.float32(0.1), out)
    assert np.allclose(out, np.maximum(a + 0.7 * (a - prev), 0.1), atol=1e-6)
    tr = otf_for(SMALL, (16, 18), method="rl")
    h, work = tr.mean, tr.shape
    k = plain.kernel_of(h, work)
    assert L._kernel_power(h, work) == pytest.approx(np.sum(k * k), rel=1e-5)
    y = rng.normal(size=h.shape).astype(np.complex64)
    z = y.copy()
    L._k_cmul(z, h, True)
    assert np.allclose(z, y * np.conj(h), atol=1e-6)


@pytest.mark.usefixtures("both_versions")
def test_noise_estimate_kernel_is_the_formula():
    rng = np.random.default_rng(9)
    f = rng.normal(0.5, 0.02, (65, 70))
    ref = plain.haar_mad_sigma(f)
    assert L.estimate_noise(f) == pytest.approx(ref, rel=1e-12)
    assert L.estimate_noise(f.astype(np.float32)) == pytest.approx(ref, rel=1e-5)


# ------------------------------------------------------------------ frames, reductions, FFTs
@pytest.mark.usefixtures("both_versions")
def test_validity_finiteness_and_row_kernels_against_numpy():
    rng = np.random.default_rng(10)
    a = rng.uniform(0, 300, (15, 19, 2))
    a[2, 3, 0] = np.nan
    a[4, 5, 1] = np.inf
    a[6, 7, 0] = 255.0
    fr = frame.as_frame(a, saturation=255.0)
    ref = np.moveaxis(np.isfinite(a) & (a < 255.0), -1, 0)
    assert np.array_equal(fr.valid, ref)
    f32 = rng.uniform(size=(9, 11)).astype(np.float32)
    assert reduce.all_finite(f32)
    f32[3, 3] = np.nan
    assert not reduce.all_finite(f32)
    h = otf_for(SMALL, (16, 18)).mean
    top, finite = reduce._otf_stats(h)
    assert finite and top == pytest.approx(float(np.max(np.abs(h) ** 2)), rel=1e-6)
    hr = otf_for(ROW, (16, 18), method="rl").mean
    row = fft.row_otf(hr)
    assert row is not None and np.array_equal(row, hr[0])
    assert fft.row_otf(otf_for(SMALL, (16, 18), method="rl").mean) is None
    x = rng.uniform(size=(transfer.array_transfer(hr, (16, 18)).shape)).astype(np.float32)
    assert np.allclose(fft.conv_rows(x, row), plain.circular(x, hr.astype(complex)), atol=1e-5)


def test_kaiser_bessel_window_transform_is_the_formula():
    from dynmtf.mtf.grid import _kb_window_ft

    xi = np.linspace(-2, 2, 41)
    b, delta, beta = 3.0, 2.5, 12.0
    got = _kb_window_ft(xi, b, delta, beta)
    arg = beta**2 - (2 * math.pi * delta * xi) ** 2
    r = np.sqrt(np.abs(arg).astype(complex)).real
    kb = np.where(arg >= 0, np.sinh(r) / np.where(r == 0, 1, r), np.sin(r) / np.where(r == 0, 1, r))
    kb = np.where(r < 1e-8, 1.0, kb)
    with np.errstate(invalid="ignore", divide="ignore"):
        box = np.where(xi == 0, 2 * b, np.sin(2 * math.pi * b * xi) / (math.pi * xi))
    assert np.allclose(got, box * kb * beta / math.sinh(beta), rtol=1e-12, atol=1e-12)


# ------------------------------------------------------------------ the pixel kernel
def _path_samples(motion, n):
    t = (np.arange(n) + 0.5) / n * motion.exposure
    return motion.position(t)


def _brute_kernel(model, n=400_000, static=None):
    """Shift-and-add of the path at n instants (midpoint), each instant spread over the
    static displacements ``static = (dx, dy, w)`` (a quadrature of their density)."""
    motion = getattr(model, "motion", model)
    x, y = _path_samples(motion, n)
    w = None
    if static is not None:
        dx, dy, ws = static
        x = (x[:, None] + dx[None, :]).ravel()
        y = (y[:, None] + dy[None, :]).ravel()
        w = np.tile(ws / n, n)
    return Kernel(plain.shift_and_add((x, y), (90, 110), (45, 55), w), (45, 55), 0.0)


def _gauss_nodes(sigma, m):
    s = np.linspace(-5 * sigma, 5 * sigma, m)
    w = np.exp(-0.5 * (s / sigma) ** 2)
    return s, w / w.sum()


def _iso(sigma, m=41):
    s, w = _gauss_nodes(sigma, m)
    return np.repeat(s, m), np.tile(s, m), np.outer(w, w).ravel()


def _along(s, w, angle):
    return s * math.cos(angle), s * math.sin(angle), w


PATHS = {
    "long oblique drift": (mtf.Motion(1.0, mtf.Linear(30.0, math.radians(30))), None, 1e-9),
    "drift + vibration across": (
        mtf.Motion(1.0, mtf.Linear(30.0, math.radians(30)), [mtf.Vibration(3.0, 37.0, 0.4, 2.1)]),
        None,
        3e-5,  # measured 8e-6: the vibration sampled to 1e-5 px
    ),
    "two vibrations": (
        mtf.Motion(
            1.0, None, [mtf.Vibration(6.0, 0.3, 1.0, 0.5), mtf.Vibration(2.0, 23.0, 0.2, 2.0)]
        ),
        None,
        3e-5,
    ),
    "trajectory": (
        mtf.Trajectory(
            np.linspace(0, 1, 41), 3 * np.sin(np.linspace(0, 4, 41)), np.linspace(0, 5, 41) ** 1.2
        ),
        None,
        1e-9,
    ),
}


@pytest.mark.parametrize("name", list(PATHS))
def test_pixel_kernel_is_shift_and_add(name):
    model, _, tol = PATHS[name]
    got = centred(pixel_kernel(model), (61, 81))
    ref = centred(_brute_kernel(model, 1_000_000), (61, 81))
    assert np.max(np.abs(got - ref)) <= tol * ref.max() + 1e-9


STATIC = {
    "isotropic jitter": (mtf.Motion(1.0, mtf.Linear(10.0, 0.3), [], mtf.Jitter(0.7)), _iso(0.7)),
    "jitter along 52 degrees": (
        mtf.Motion(1.0, mtf.Linear(10.0, 0.3), [], mtf.Jitter(0.7, 0.9)),
        _along(*_gauss_nodes(0.7, 301), 0.9),
    ),
    "gaussian optics + detector": (
        System(mtf.Motion(1.0, mtf.Linear(10.0, 0.3)), GaussianOptics(0.8), Detector(0.64)),
        None,
    ),
    "diffraction optics": (
        System(mtf.Motion(1.0, mtf.Linear(10.0, 0.3)), DiffractionOptics(2.0, 0.55, 1.1)),
        "airy",
    ),
}


def _airy_nodes(optics, step=1 / 16):
    """The Airy pattern ``(2 J1(v)/v)^2``, ``v = pi r / (lambda N)`` (first zero at
    ``1.22 lambda N``), on a grid of ``step`` pixels out to the kernel's documented
    truncation radius, normalised."""
    from scipy import special

    r0 = 1.22 * optics.wavelength_um * optics.f_number / optics.pixel_pitch_um
    g = np.arange(-3 * r0, 3 * r0 + step / 2, step)
    xx, yy = np.meshgrid(g, g)
    r = np.hypot(xx, yy)
    v = 3.8317059702075125 * r / r0
    with np.errstate(invalid="ignore", divide="ignore"):
        a = np.where(v > 1e-12, (2 * special.j1(v) / v) ** 2, 1.0)
    a[r > 3 * r0] = 0.0
    keep = a > 0
    return xx[keep], yy[keep], a[keep] / a[keep].sum()


@pytest.mark.parametrize("name", list(STATIC))
def test_pixel_kernel_with_static_parts_is_shift_and_add(name):
    model, static = STATIC[name]
    if static == "airy":
        static = _airy_nodes(model.optics)
    if static is None:  # a Gaussian (0.8 px) convolved with the 0.8 px aperture square
        s, w = _gauss_nodes(0.8, 31)
        u = (np.arange(8) + 0.5) / 8 * 0.8 - 0.4
        sx = (s[:, None] + u[None, :]).ravel()
        wx = np.repeat(w, 8) / 8
        static = (np.repeat(sx, sx.size), np.tile(sx, sx.size), np.outer(wx, wx).ravel())
    got = centred(pixel_kernel(model), (61, 81))
    ref = centred(_brute_kernel(model, 2000, static), (61, 81))
    # measured 1.6e-4, 2.6e-4 and 6.7e-4 (the last limited by the reference's 8-point aperture)
    assert np.max(np.abs(got - ref)) < (1.5e-3 if "detector" in name else 6e-4) * ref.max()


def test_pixel_kernel_of_an_unknown_phase_averages_the_phase():
    model = mtf.Motion(1.0, mtf.Linear(10.0, 0.3), [mtf.Vibration(4.0, 3.0, 0.0, 1.2)])
    drift = mtf.Motion(1.0, mtf.Linear(10.0, 0.3))
    x, y = _path_samples(drift, 3000)
    ph = (np.arange(2000) + 0.5) / 2000 * 2 * math.pi
    d = 4.0 * np.cos(ph)
    ref = Kernel(
        plain.shift_and_add(
            ((x[:, None] + d * math.cos(1.2)).ravel(), (y[:, None] + d * math.sin(1.2)).ravel()),
            (90, 110),
            (45, 55),
        ),
        (45, 55),
        0.0,
    )
    got = centred(pixel_kernel(model, unknown_phase=True), (61, 81))
    assert np.max(np.abs(got - centred(ref, (61, 81)))) < 6e-4 * got.max()  # measured 2.3e-4


def test_psf_band_limited_is_the_dirichlet_average():
    model = mtf.Motion(1.0, mtf.Linear(9.0, math.radians(35)), [mtf.Vibration(2.0, 1.3, 0.2, 2.0)])
    shape = (33, 41)
    got = psf(model, shape, kind="band-limited")
    ref = plain.dirichlet_kernel(_path_samples(model, 20000), shape)
    assert np.max(np.abs(got - ref)) < 1e-7 * ref.max()  # measured 1.2e-8
    assert np.array_equal(
        got, band_limited_kernel(model, shape) / band_limited_kernel(model, shape).sum()
    )


def test_import_sets_a_passive_openmp_wait_unless_the_user_did():
    """numba's OpenMP threads spinning after each kernel took the cores from the FFTs that
    follow (docs/restore.md); ``import dynmtf`` sets the passive policy before any kernel
    starts them, and leaves a user's own setting alone."""
    code = "import dynmtf, os; print(os.environ['OMP_WAIT_POLICY'])"
    env = {k: v for k, v in os.environ.items() if k != "OMP_WAIT_POLICY"}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    assert out.stdout.strip() == "PASSIVE", out.stderr
    env["OMP_WAIT_POLICY"] = "ACTIVE"
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    assert out.stdout.strip() == "ACTIVE", out.stderr


@pytest.mark.usefixtures("both_versions")
def test_whittle_sums_are_the_likelihood_and_its_derivatives():
    """The prior fit's pass: the model ``m = A P / Q + sigma^2`` it writes, and its sums with
    numpy's ``sum ln m``, against the Whittle likelihood written from its definition
    (``Q = |f|^beta + f0^beta``), its gradient by central differences and the Fisher
    information ``sum d ln m / d theta_k d ln m / d theta_l`` from differenced ``ln m``."""
    import importlib
    import math

    from dynmtf.restore.prior import PowerLawSlope

    w = importlib.import_module("dynmtf.restore.wiener")
    rng = np.random.default_rng(5)
    n, work = 5000, (64, 64)
    fx, fy = rng.uniform(-0.5, 0.5, n), rng.uniform(-0.5, 0.5, n)
    per, pw = rng.exponential(size=n), rng.random(n)

    def model(th):  # m at theta = (ln A, beta, ln sigma^2)
        q = (fx**2 + fy**2) ** (th[1] / 2) + (1 / 64) ** th[1]
        return np.exp(th[0]) * pw / q + np.exp(th[2])

    def nll(th):
        m = model(th)
        return float(np.sum(np.log(m) + per / m))

    th = np.array([0.3, 2.2, -1.0])
    q, dlq = PowerLawSlope(fx, fy, work)(th[1])
    m = np.empty(n)
    sums = w._k_whittle(per, pw, q, dlq, math.exp(th[0]), math.exp(th[2]), m)
    assert np.allclose(m, model(th), rtol=1e-14, atol=0)  # measured 9e-16
    assert float(np.sum(np.log(m))) + sums[0] == pytest.approx(nll(th), rel=1e-13)
    eps = 1e-5
    grad = [(nll(th + eps * e) - nll(th - eps * e)) / (2 * eps) for e in np.eye(3)]
    assert sums[1:4] == pytest.approx(grad, rel=1e-9)  # measured 2.3e-11 (the differences')
    dlogm = [
        (np.log(model(th + eps * e)) - np.log(model(th - eps * e))) / (2 * eps) for e in np.eye(3)
    ]
    fisher = [float(np.sum(dlogm[i] * dlogm[j])) for i in range(3) for j in range(i, 3)]
    assert sums[4:] == pytest.approx(fisher, rel=1e-9)  # measured 1.3e-11
