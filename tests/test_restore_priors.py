"""The fitted figures recover what made the data: the prior's A and beta, the noise sigma."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import ndimage

from dynmtf import mtf
from dynmtf.restore import estimate_noise, images
from dynmtf.restore.wiener import fit_prior

WORK = (512, 512)
BLUR = mtf.Motion(1.0, mtf.Linear(9.0, 0.5), [mtf.Vibration(2.0, 3.0, 0.2, 2.0)])


@pytest.mark.parametrize(
    ("a", "beta", "sigma", "seed"),
    [(1e-3, 2.0, 0.01, 0), (5e-4, 2.8, 0.003, 1), (2e-3, 1.6, 0.03, 2)],
)
def test_fit_prior_recovers_a_power_law_field(a, beta, sigma, seed):
    """A Gaussian field of spectrum A / (|f|^beta + f0^beta), blurred (periodically) by a
    known OTF, plus white noise sigma: the Whittle fit returns A, beta and sigma (measured
    within 3.2 %, 0.011 and 1.6 %)."""
    rng = np.random.default_rng(seed)
    fy = np.fft.fftfreq(WORK[0])[:, None]
    fx = np.fft.rfftfreq(WORK[1])[None, :]
    q = (fx**2 + fy**2) ** (beta / 2) + (1 / max(WORK)) ** beta
    x = np.fft.rfft2(rng.standard_normal(WORK)) * np.sqrt(a / q)
    x[0, 0] = 0.0
    h = BLUR.otf_grid(WORK)
    g = np.fft.irfft2(x * h, s=WORK) + sigma * rng.standard_normal(WORK)
    fit = fit_prior(np.fft.rfft2(g), np.abs(h) ** 2, WORK)
    assert fit["A"] == pytest.approx(a, rel=0.08)
    assert fit["beta"] == pytest.approx(beta, abs=0.03)
    assert fit["sigma"] == pytest.approx(sigma, rel=0.04)
    assert fit["reg"] == pytest.approx(fit["sigma"] ** 2 / fit["A"])


def _whittle_reference(per, pw, fx, fy, work, fixed_beta=None):
    """The Whittle fit written out from its formula: ``sum log m + I / m`` with
    ``m = A |H|^2 / (|f|^beta + f0^beta) + sigma^2``, minimised by Nelder-Mead (no gradient,
    no Fisher information) in (log A, beta, log sigma^2), beta within [0.5, 3.5]."""
    from scipy import optimize

    f0 = 1 / max(work)
    absf = np.hypot(fx, fy)

    def nll(th):
        la, b, ls = th if fixed_beta is None else (th[0], fixed_beta, th[1])
        b = min(max(b, 0.5), 3.5)
        m = np.exp(la) * pw / (absf**b + f0**b) + np.exp(ls)
        return float(np.sum(np.log(m) + per / m))

    start = [np.log(np.mean(per)), 2.0, np.log(np.median(per))]
    if fixed_beta is not None:
        start = [start[0], start[2]]
    res = optimize.minimize(
        nll, start, method="Nelder-Mead", options={"xatol": 1e-7, "fatol": 1e-9, "maxiter": 20000}
    )
    return res.x, nll


@pytest.mark.parametrize(("beta", "seed"), [(2.2, 0), (4.2, 1)])  # free, and held at 3.5
def test_fisher_scoring_reaches_the_whittle_optimum(beta, seed):
    """The fit's optimiser (Fisher scoring with bounds) against a derivative-free minimiser
    of the likelihood written out here, on a field whose beta is inside the box and on one
    beyond it (the fit holds beta at 3.5). Small enough (48^2) that every frequency is used.
    The likelihoods agree to 1e-3, the optimiser's stop (the Newton step's predicted
    decrease), and the parameters to 0.2 % (measured: 1.3e-4 and 0.05 % at worst)."""
    work = (48, 48)
    rng = np.random.default_rng(seed)
    fy = np.fft.fftfreq(work[0])[:, None]
    fx = np.fft.rfftfreq(work[1])[None, :]
    q = (fx**2 + fy**2) ** (beta / 2) + (1 / max(work)) ** beta
    x = np.fft.rfft2(rng.standard_normal(work)) * np.sqrt(1e-3 / q)
    x[0, 0] = 0.0
    h = BLUR.otf_grid(work)
    g = np.fft.irfft2(x * h, s=work) + 0.01 * rng.standard_normal(work)
    spec = np.fft.rfft2(g)
    fit = fit_prior(spec, np.abs(h) ** 2, work)
    # the fit samples all but DC when there are few frequencies; the reference does the same
    keep = np.ones(spec.shape, bool)
    keep[0, 0] = False
    fxx, fyy = np.broadcast_arrays(fx, fy)
    per = np.abs(spec[keep]) ** 2 / (work[0] * work[1])
    (la, b, ls), nll = _whittle_reference(per, np.abs(h[keep]) ** 2, fxx[keep], fyy[keep], work)
    b = min(max(b, 0.5), 3.5)
    ours = nll([np.log(fit["A"]), fit["beta"], np.log(fit["sigma"] ** 2)])
    assert ours <= nll([la, b, ls]) + 1e-3
    assert fit["beta"] == pytest.approx(b, abs=2e-3)
    assert fit["A"] == pytest.approx(np.exp(la), rel=2e-3)
    assert fit["sigma"] == pytest.approx(np.exp(ls / 2), rel=2e-3)


def test_a_frame_of_noise_alone_keeps_a_finite_filter():
    """White noise has no signal the likelihood can see, and its optimum takes A to 0; the
    fitted reg stops where the filter's gain is about 1e-6 at the lowest frequency, and the
    restoration is the frame's mean, finite and without a warning (reg 1e22 once overflowed
    the float32 solver)."""
    import warnings

    from dynmtf.restore import wiener

    g = np.random.default_rng(1).uniform(0.3, 0.6, (1, 64))
    model = mtf.Motion(1.0, mtf.Linear(12.0))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        r = wiener(g, model, return_info=True)
    reg, beta, work = r.channels[0]["reg"], r.channels[0]["beta"], r.info["work_shape"]
    f0 = 1 / max(work)
    gain_f0 = 1 / (1 + reg * 2 * f0**beta)  # |H| <= 1 at the lowest frequency
    assert 1e-6 <= gain_f0 <= 2e-6  # 1e-6 on the fit's grid (the frame's), whose f0 is >= this one
    np.testing.assert_allclose(r.image, g.mean(), atol=1e-4 * g.mean())


@pytest.mark.parametrize("sigma", [0.005, 0.02])
@pytest.mark.parametrize("smooth", [True, False])
def test_estimate_noise_recovers_sigma(sigma, smooth):
    """Donoho's MAD on a lunar frame plus white noise (measured within 1.1 %: the texture of
    the unsmoothed frame adds its own detail)."""
    img = images.moon()
    if smooth:
        img = ndimage.gaussian_filter(img, 2.0)
    noisy = img + sigma * np.random.default_rng(3).standard_normal(img.shape)
    assert estimate_noise(noisy) == pytest.approx(sigma, rel=0.03)
    valid = np.ones(img.shape, bool)
    valid[100:200, 50:300] = False
    assert estimate_noise(noisy, valid) == pytest.approx(sigma, rel=0.03)


@pytest.mark.usefixtures("both_versions")  # the grid's kernel copies mirrored rows
@pytest.mark.parametrize("work", [(12, 10), (13, 10)])  # even and odd row counts
@pytest.mark.parametrize("prior", ["spectrum", "laplacian"])
def test_prior_grid_and_values_follow_the_formula(prior, work):
    """Q on the rfft2 grid and at points, against the formulas written out here."""
    from dynmtf.restore.prior import prior_grid, prior_values

    beta = 2.6
    fy = np.fft.fftfreq(work[0])[:, None]
    fx = np.fft.rfftfreq(work[1])[None, :]
    f0 = 1 / max(work)
    if prior == "laplacian":
        lap = 4 * np.sin(np.pi * fx) ** 2 + 4 * np.sin(np.pi * fy) ** 2
        want = lap**2 / 64 + f0**4
    else:
        want = (fx**2 + fy**2) ** (beta / 2) + f0**beta
    want[0, 0] = 0.0
    np.testing.assert_allclose(prior_grid(work, prior, beta), want, rtol=3e-7, atol=1e-12)
    np.testing.assert_allclose(prior_grid(work, prior, beta, dtype=np.float64), want, rtol=1e-14)
    fxx, fyy = np.broadcast_arrays(fx, fy)
    np.testing.assert_allclose(prior_values(fxx, fyy, work, prior, beta), want, rtol=1e-14)


@pytest.mark.parametrize("prior", ["spectrum", "laplacian"])
def test_nyquist_figures_use_the_fitted_prior(prior):
    """The report's MTF at Nyquist after a Wiener restoration is |H|^2 / (|H|^2 + reg Q) with
    the prior the restoration used (the CLI's figure once ignored the Laplacian)."""
    from dynmtf.restore import deconvolve
    from dynmtf.restore.quality import no_reference

    frame = ndimage.uniform_filter(images.mosaic((96, 96)), 5)
    blurred = ndimage.convolve1d(frame, np.ones(9) / 9, axis=1, mode="wrap")
    model = mtf.Motion(1.0, mtf.Linear(9.0))
    r = deconvolve(blurred, model, prior=prior, return_info=True)
    out, info = r.image, r.info
    figures = no_reference(blurred, out, model, "wiener", info)
    reg, work = info["reg"][0], info["work_shape"]
    f0 = 1 / max(work)
    h = abs(np.sinc(9 * 0.5))  # the drift's OTF at fx = 1/2
    q = (
        4**2 / 64 + f0**4
        if prior == "laplacian"
        else 0.5 ** info["beta"][0] + f0 ** info["beta"][0]
    )
    assert figures["mtf_nyquist_x_before"] == pytest.approx(h, abs=1e-12)
    assert figures["mtf_nyquist_x_after"] == pytest.approx(h * h / (h * h + reg * q), rel=1e-9)
