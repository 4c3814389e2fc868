"""Independent high-precision references for the OTF (mpmath, 30 digits).

* :func:`otf_quad` integrates the definition ``(1/te) int exp(-2 pi i f.r(t)) dt``
  directly with mpmath's tanh-sinh quadrature, on sub-intervals of about one
  oscillation of the integrand each.
* :func:`otf_series_mp` sums the one-vibration Jacobi–Anger series with
  mpmath's own Bessel functions in 30-digit arithmetic; it is checked against
  :func:`otf_quad` where both are affordable and used where the direct
  integral is too oscillatory (2 pi f D ~ 1000, te/T = 1e4).

Neither shares code with :mod:`dynmtf.mtf`. Both are memoised (several tests ask for
the same cases, the slowest taking seconds each).
"""

from __future__ import annotations

import functools

import mpmath as mp

mp.mp.dps = 30


def _path(t, te, v, ang_v, vibs):
    x = v * t * mp.cos(ang_v)
    y = v * t * mp.sin(ang_v)
    for D, nu, phi, ang in vibs:
        s = D * mp.cos(2 * mp.pi * nu * t + phi)
        x += s * mp.cos(ang)
        y += s * mp.sin(ang)
    return x, y


def otf_quad(fx, fy, te, v=0.0, ang_v=0.0, vibs=()):
    """Direct integral; vibs is a sequence of (D, nu, phi, angle)."""
    key = tuple(float(a) for a in (fx, fy, te, v, ang_v))
    return _otf_quad(*key, tuple(tuple(float(a) for a in vib) for vib in vibs))


@functools.cache
def _otf_quad(fx, fy, te, v, ang_v, vibs):
    fx, fy, te, v, ang_v = (mp.mpf(a) for a in (fx, fy, te, v, ang_v))
    vibs = [tuple(mp.mpf(a) for a in vib) for vib in vibs]

    def g(t):
        x, y = _path(t, te, v, ang_v, vibs)
        return mp.expj(-2 * mp.pi * (fx * x + fy * y))

    # number of oscillations of the integrand over the exposure (generous)
    rate = abs(fx * mp.cos(ang_v) + fy * mp.sin(ang_v)) * abs(v) * te
    for D, nu, _, ang in vibs:
        rate += abs(fx * mp.cos(ang) + fy * mp.sin(ang)) * D * 2 * mp.pi * max(nu * te, 1)
    n = int(min(4000, max(4, 2 * rate + 4)))
    pts = [te * k / n for k in range(n + 1)]
    return complex(mp.quad(g, pts) / te)


def otf_series_mp(f, te, v, D, nu, phi, extra=60):
    """One vibration along the drift axis (angle 0), all in mpmath."""
    return _otf_series_mp(*(float(a) for a in (f, te, v, D, nu, phi)), int(extra))


@functools.cache
def _otf_series_mp(f, te, v, D, nu, phi, extra):
    f, te, v, D, nu, phi = (mp.mpf(a) for a in (f, te, v, D, nu, phi))
    z = 2 * mp.pi * f * D
    d = f * v * te
    c = nu * te
    nmax = int(abs(z)) + extra
    total = mp.mpc(0)
    for n in range(-nmax, nmax + 1):
        b = 2 * mp.pi * (n * c - d)
        E = mp.mpf(1) if b == 0 else (mp.expj(b) - 1) / (1j * b)
        total += (1, -1j, -1, 1j)[n % 4] * mp.besselj(n, z) * mp.expj(n * phi) * E
    return complex(total)
