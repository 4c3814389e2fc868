"""No-reference and reference quality figures for the reports of ``restore`` and ``evaluate``.

No reference (what a restored frame alone, with its input and its scene, tells):

* ``noise_input`` / ``noise_output``: noise standard deviation (wavelet MAD,
  :func:`dynmtf.restore.estimate_noise`), mean over channels; ``noise_ratio`` their ratio
  (the restoration's noise amplification as seen on the data);
* ``overshoot``: over/undershoot of the restored values beyond the input's
  range, ``max(p99.9(out) - p99.9(in), p0.1(in) - p0.1(out), 0) / (p99.9(in) - p0.1(in))``
  (ringing at strong edges shows up here first);
* ``mtf_nyquist_{x,y}_{before,after}``: the model's MTF at Nyquist, and for
  Wiener the restored system's ``|W H|`` with the chosen parameters.

With a reference: ``psnr``, ``ssim`` and, given the blurred input, ``isnr``
(:mod:`dynmtf.restore.quality`).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

__all__ = ["no_reference", "with_reference"]


def _channels(a: np.ndarray) -> list[np.ndarray]:
    a = np.asarray(a, dtype=np.float32)
    return [a] if a.ndim == 2 else [a[..., c] for c in range(a.shape[2])]


def _noise(a: np.ndarray) -> float:
    from ..restore import estimate_noise

    vals = []
    for c in _channels(a):
        ok = np.isfinite(c)
        vals.append(estimate_noise(np.where(ok, c, 0.0), ok))
    return float(np.mean(vals))


def _nyquist(model, method: str, info: dict[str, Any] | None) -> dict[str, float | None]:
    from ..restore import quality

    out: dict[str, float | None] = {}
    try:
        reg = beta = None
        if method == "wiener" and info and info.get("reg"):
            reg = float(info["reg"][0])
            beta = float(info["beta"][0]) if info.get("beta") else 2.0
        work = (info or {}).get("work_shape") or (1024, 1024)
        f0 = 1.0 / max(work)

        def prior_q(fx, fy):
            return (np.asarray(fx) ** 2 + np.asarray(fy) ** 2) ** (0.5 * beta) + f0**beta

        r = quality.mtf_nyquist(model, reg=reg, prior_q=prior_q if reg is not None else None)
    except Exception:  # a model without otf(fx, fy): no figure rather than a failed file
        return {
            k: None
            for k in (
                "mtf_nyquist_x_before",
                "mtf_nyquist_y_before",
                "mtf_nyquist_x_after",
                "mtf_nyquist_y_after",
            )
        }
    out["mtf_nyquist_x_before"], out["mtf_nyquist_y_before"] = r["before"]
    after = r["after"] or (None, None)
    out["mtf_nyquist_x_after"], out["mtf_nyquist_y_after"] = after
    return out


def no_reference(
    before: np.ndarray,
    after: np.ndarray,
    model,
    method: str = "wiener",
    info: dict[str, Any] | None = None,
) -> dict[str, float | None]:
    """No-reference figures of one restoration (see the module doc)."""
    b = np.asarray(before, dtype=np.float32)
    a = np.asarray(after, dtype=np.float32)
    nb, na = _noise(b), _noise(a)
    fb, fa = b[np.isfinite(b)], a[np.isfinite(a)]
    lo, hi = np.percentile(fb, [0.1, 99.9])
    alo, ahi = np.percentile(fa, [0.1, 99.9])
    span = float(hi - lo) or 1.0
    out: dict[str, float | None] = {
        "noise_input": nb,
        "noise_output": na,
        "noise_ratio": (na / nb) if nb > 0 else None,
        "overshoot": max(float(ahi - hi), float(lo - alo), 0.0) / span,
    }
    if model is not None:
        out.update(_nyquist(model, method, info))
    return out


def with_reference(
    reference: np.ndarray, restored: np.ndarray, blurred: np.ndarray | None = None
) -> dict[str, float | None]:
    """PSNR, SSIM against ``reference`` (its own range), and ISNR if ``blurred`` is given."""
    from ..restore import quality

    ref = np.asarray(reference, dtype=np.float64)
    img = np.asarray(restored, dtype=np.float64)
    if ref.shape != img.shape:
        raise ValueError(f"restored shape {img.shape} differs from the reference's {ref.shape}")
    out: dict[str, float | None] = {"psnr": quality.psnr(ref, img), "ssim": quality.ssim(ref, img)}
    out["isnr"] = None
    if blurred is not None:
        bl = np.asarray(blurred, dtype=np.float64)
        if bl.shape != ref.shape:
            raise ValueError(f"blurred shape {bl.shape} differs from the reference's {ref.shape}")
        out["isnr"] = quality.isnr(ref, bl, img)
        out["psnr_blurred"] = quality.psnr(ref, bl)
    for k, v in out.items():
        if isinstance(v, float) and math.isinf(v):
            out[k] = 1e300 if v > 0 else -1e300
    return out
