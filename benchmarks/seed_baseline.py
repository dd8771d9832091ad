"""The seed's own algorithm (Appendix A.1 ``imgsoln``; A.2 for the BVP), as the baseline to beat.

Benchmark code only -- never part of the package. Faithful to A.1: for every frame t (outer loop)
and every output point b = i L / N, i = 1..N (inner loop), freeze B, B', I at b, solve the
constant-coefficient ODE on ``np.linspace(0, b, 40)`` with ``scipy.integrate.odeint`` (LSODA,
default
tolerances) once for gamma and once for delta, form theta on those 40 points and integrate cos/sin
with Simpson's rule. Nothing is reused between frames (the ODE does not depend on t, but A.1 solves
it again for each frame). Plotting, the GIF and the per-frame PNGs are left out of the timing.

Deliberate, stated deviations (none changes the numbers):

* ``scipy.integrate.simps`` no longer exists (seed NOTES item 6). ``simpson="modern"`` uses
  ``scipy.integrate.simpson`` (for 40 points = 39 intervals, SciPy >= 1.11 corrects the last
  interval, Cartwright's formula); ``simpson="avg"`` re-implements the old default ``even='avg'``
  (mean of "Simpson on the first 38 intervals + trapezoid on the last" and the mirror image),
  what the seed's SciPy did; the two differ by a factor ~40 in error.
* ``amplitude="appendix"`` is line 78 as Python evaluates it, ``(-1/m**2*P**2*rho)`` = -P^2 rho/m^2;
  ``amplitude="equation"`` is eq. (4.9), -1/(m^2 P^2 rho) (seed NOTES item 1).
* A polynomial B (a list) is evaluated with numpy instead of ``sympy.evalf`` (that would only make
  the baseline slower); a callable rho is evaluated at b (the seed only takes a number).
* The BVP (A.2) runs ``solve_bvp`` on the same 40-point mesh of [0, b] from ``np.ones`` with its
  default tol = 1e-3, and theta is read from ``sol.sol(s)`` on the 40 points (``sol.y`` lives on the
  refined mesh, which the seed's Simpson call could not take); failures are counted, as the seed
  never checks ``sol.status``.

Usage::

    python benchmarks/seed_baseline.py --scene appendix --frames 4        # time + error
    python benchmarks/seed_baseline.py --scene appendix --simpson avg --amplitude equation
"""

from __future__ import annotations

import argparse
import pathlib
import sys
import time
import warnings

if not __package__:  # `python benchmarks/seed_baseline.py`: import the package, not loose files
    sys.path[0] = str(pathlib.Path(__file__).resolve().parents[1])

import numpy as np
import scipy.integrate
from scipy.integrate import odeint, solve_bvp

SEED_SIMPSON_POINTS = 40


def simpson_avg(y, x):
    """Old ``scipy.integrate.simps(y, x, even='avg')`` for an even number of points."""
    y = np.asarray(y)
    x = np.asarray(x)
    n = len(y)
    if n % 2 == 1:
        return scipy.integrate.simpson(y, x=x)

    def basic(yy, xx):  # composite Simpson on an odd number of points (even intervals), any spacing
        h = np.diff(xx)
        h0, h1 = h[0::2], h[1::2]
        hsum = h0 + h1
        hprod = h0 * h1
        h0divh1 = h0 / h1
        return np.sum(
            hsum
            / 6.0
            * (
                yy[0:-1:2] * (2 - 1.0 / h0divh1)
                + yy[1::2] * hsum * hsum / hprod
                + yy[2::2] * (2 - h0divh1)
            )
        )

    first = basic(y[: n - 1], x[: n - 1]) + 0.5 * (x[-1] - x[-2]) * (y[-1] + y[-2])
    last = basic(y[1:], x[1:]) + 0.5 * (x[1] - x[0]) * (y[1] + y[0])
    return 0.5 * (first + last)


def imgsoln(
    N,
    L,
    r0,
    m,
    P,
    rho,
    R,
    B,
    trange,
    gamvec,
    delvec,
    Bdash=0,
    *,
    tno=368,
    frame_indices=None,
    amplitude="appendix",
    simpson="modern",
    bvp=None,
):
    """A.1 ``imgsoln`` without the plotting. Returns (t, s, r, info): t (F,), s (N,) = i L / N,
    r (F, N, 2) = r0 + (Simpson of cos theta, of sin theta); info counts warnings and failures."""
    integ = scipy.integrate.simpson if simpson == "modern" else simpson_avg
    if simpson not in ("modern", "avg"):
        raise ValueError(f"`simpson` must be 'modern' or 'avg', got {simpson!r}")
    ts = np.linspace(0, trange, tno)
    sel = list(range(tno)) if frame_indices is None else list(frame_indices)
    out = np.zeros((len(sel), N, 2))
    info = dict(odeint_warnings=0, bvp_failures=0)
    for fi, co in enumerate(sel):
        t = ts[co]
        cosint, sinint = [], []
        if type(B) is list:  # B entered as a polynomial (numpy instead of sympy.evalf)
            poly = np.polynomial.Polynomial(B)
            dpoly = poly.deriv()
        for i in range(1, N + 1):
            b = i * L / N
            s = np.linspace(0, b, SEED_SIMPSON_POINTS)
            if type(B) is list:
                Bfunc1 = poly(b)
                Bdash1 = dpoly(b)
            elif callable(B) and Bdash != 0:
                Bfunc1 = B(b)
                Bdash1 = Bdash(b)
            else:
                print("B or Bdash given incorrect input.")
                sys.exit()
            rho_b = rho(b) if callable(rho) else rho
            I = (np.pi * (R(b)) ** 4) / 4  # noqa: E741
            coefs = [Bfunc1 / (m**2 * P**2 * rho_b), Bdash1 / (m**2 * P**2 * rho_b), I, 0, -1]

            if bvp is None:

                def vectorf(w, s):
                    x1, x2, x3, x4 = w
                    return [x2, x3, x4, (x1 - coefs[2] * x3 - coefs[1] * x4) / coefs[0]]

                with warnings.catch_warnings(record=True) as wlist:
                    warnings.simplefilter("always")
                    sol1m = odeint(vectorf, gamvec, s)
                    sol2m = odeint(vectorf, delvec, s)
                info["odeint_warnings"] += len(wlist)
                x3 = sol1m[:, 2]
                y3 = sol2m[:, 2]
            else:

                def vectorf_bvp(s, w):
                    return np.vstack(
                        (w[1], w[2], w[3], (w[0] - coefs[2] * w[2] - coefs[1] * w[3]) / coefs[0])
                    )

                cols = []
                for conds in bvp:

                    def bc(ya, yb, conds=conds):
                        return np.array(
                            [(ya if where == "0" else yb)[k] - v for k, where, v in conds]
                        )

                    with warnings.catch_warnings():
                        warnings.simplefilter("ignore")
                        sol = solve_bvp(vectorf_bvp, bc, s, np.ones((4, s.size)))
                    if sol.status != 0:
                        info["bvp_failures"] += 1
                    cols.append(sol.sol(s)[2])
                x3, y3 = cols

            if amplitude == "appendix":
                fac = -1 / m**2 * P**2 * rho_b  # line 78, as Python reads it: -P^2 rho / m^2
            elif amplitude == "equation":
                fac = -1 / (m**2 * P**2 * rho_b)
            else:
                raise ValueError(f"`amplitude` must be 'appendix' or 'equation', got {amplitude!r}")
            a1m = fac * np.array(x3)
            a2m = fac * np.array(y3)
            theta = a1m * np.cos(m * P * t) + a2m * np.sin(m * P * t)
            integrand = [np.cos(theta), np.sin(theta), 0]
            cosint.append(integ(integrand[0], x=s))
            sinint.append(integ(integrand[1], x=s))
        x, y = np.array(cosint), np.array(sinint)
        out[fi, :, 0] = x + r0[0]
        out[fi, :, 1] = y + r0[1]
    return ts[sel], L * np.arange(1, N + 1) / N, out, info


def seed_args(spec):
    """The seed's positional arguments for a benchmarks.reference.SceneSpec (single mode)."""
    if len(spec.modes) != 1:
        raise ValueError(f"the seed handles one mode, the scene has {len(spec.modes)}")
    md = spec.modes[0]
    R = lambda x: spec.radius(x)  # noqa: E731
    if spec.stiffness is not None:
        B = lambda x: spec.stiffness(x)  # noqa: E731
        dB = lambda x: spec.stiffness.deriv(x)  # noqa: E731
    else:
        E = spec.youngs_modulus
        B = lambda x: (np.pi * E / 4) * spec.radius(x) ** 4  # noqa: E731
        dB = lambda x: E * np.pi * spec.radius(x) ** 3 * spec.radius.deriv(x)  # noqa: E731
    if isinstance(spec.b_prime, str):
        if spec.b_prime == "zero":
            dB = lambda x: 0  # noqa: E731  (NOTES item 3: Bdash=0 makes the seed exit)
    else:
        dB = lambda x: spec.b_prime(x)  # noqa: E731
    rho = spec.density if callable(spec.density) else spec.density
    bvp = None
    gam, dl = md.gamma, md.delta
    if md.is_bvp:
        bvp = (md.bvp, md.bvp_sin or md.bvp)
        gam = dl = [1, 1, 1, 1]
    args = (
        spec.points,
        spec.length,
        list(spec.base),
        md.m,
        spec.P,
        rho,
        R,
        B,
        spec.t_end,
        list(gam),
        list(dl),
        dB,
    )
    return args, dict(tno=spec.frames, bvp=bvp)


def run_seed(spec, frame_indices=None, amplitude="appendix", simpson="modern"):
    """Run the seed on a scene; returns dict(t, s, r, seconds, seconds_per_frame, info)."""
    args, kw = seed_args(spec)
    t0 = time.perf_counter()
    t, s, r, info = imgsoln(
        *args, frame_indices=frame_indices, amplitude=amplitude, simpson=simpson, **kw
    )
    dt = time.perf_counter() - t0
    return dict(t=t, s=s, r=r, seconds=dt, seconds_per_frame=dt / len(t), info=info)


def spread_frames(frames, k):
    """k frame indices spread over [0, frames - 1] (used to time and score a subset)."""
    return sorted(set(np.linspace(0, frames - 1, k).round().astype(int).tolist()))


def main(argv=None):
    from benchmarks import reference, scenes

    ap = argparse.ArgumentParser(description="Time the seed's A.1 algorithm and score it")
    ap.add_argument("--scene", default="appendix")
    ap.add_argument("--frames", type=int, default=4, help="number of frames actually run (spread)")
    ap.add_argument("--points", type=int, default=None)
    ap.add_argument("--amplitude", default="appendix", choices=["appendix", "equation"])
    ap.add_argument("--simpson", default="modern", choices=["modern", "avg"])
    a = ap.parse_args(argv)
    spec = scenes.get(a.scene)
    if a.points:
        spec = spec.with_(points=a.points)
    idx = spread_frames(spec.frames, a.frames)
    out = run_seed(spec, idx, a.amplitude, a.simpson)
    ref = reference.prefix_reference(
        spec, np.concatenate([[0.0], out["s"]]), out["t"], amplitude=a.amplitude
    )
    err = np.abs(out["r"] - ref.r[:, 1:]).max() / spec.length
    print(
        f"seed A.1 on {a.scene} ({spec.points} points, {len(idx)} of {spec.frames} frames,"
        f" amplitude {a.amplitude}, simpson {a.simpson}): {out['seconds']:.2f} s,"
        f" {out['seconds_per_frame']:.3f} s/frame, extrapolated to {spec.frames} frames:"
        f" {out['seconds_per_frame'] * spec.frames:.1f} s; max|r - r_ref|/L = {err:.2e}"
        f" (prefix reference, err_est {ref.err_est.max():.1e}); {out['info']}"
    )


if __name__ == "__main__":
    main()
