"""Cross-checks of the reference against itself and mpmath; prints a markdown table::

    python -m benchmarks.reference --selfcheck           # 3 min
    python -m benchmarks.reference --selfcheck --fast    # without the antenna rod
    python -m benchmarks.reference --describe            # Sp, max|theta|, max|kappa| per scene

from the repository root (`python benchmarks/reference --selfcheck` works too).
"""

from __future__ import annotations

import argparse
import sys

import mpmath
import numpy as np

from benchmarks import scenes

from . import (
    closed_form,
    closed_form_theta_mp,
    coefficients,
    companion,
    continuous_reference,
    expm_batch,
    mp_continuous_point,
    mp_prefix_point,
    prefix_reference,
)


def selfcheck(fast=False):
    """Run the cross-checks; True if every one passes."""
    rows = []
    t_chk = np.array([0.0, 0.37, 1.9, 4.2])

    def add(what, scene, err, bound):
        rows.append((what, scene, err, bound, "ok" if err <= bound else "FAIL"))

    # 0. the batched expm against mpmath's at 40 digits, on the appendix rod's frozen operators
    # (norms up to 22, exponentials up to 2e9: several squarings). Forward error ~ ||A|| eps.
    app = scenes.appendix()
    pts = np.linspace(0.0, app.length, 9)
    A = companion(5.0, *coefficients(app, pts)) * 0.5
    with mpmath.workdps(40):
        want = np.array([mpmath.expm(mpmath.matrix(a.tolist())).tolist() for a in A], float)
    add(
        "expm_batch vs mpmath expm, max rel (normwise)",
        "appendix",
        float(
            np.max(np.abs(expm_batch(A) - want).max(axis=(1, 2)) / np.abs(want).max(axis=(1, 2)))
        ),
        1e-13,
    )
    # 1. uniform rod: prefix == continuous == closed form (3.33)
    u = scenes.uniform().with_(points=60, frames=16)
    s, t = u.s_default(), u.t_default()
    rc = continuous_reference(u, s, t)
    rp = prefix_reference(u, s, t)
    rf = closed_form(u, s, t)
    th_cf = closed_form_theta_mp(u, s, t)
    add(
        "uniform: prefix vs continuous, max|r|/L",
        "uniform",
        np.abs(rc.r - rp.r).max() / u.length,
        1e-12,
    )
    add(
        "uniform: closed form (quad_vec) vs prefix, max|r|/L",
        "uniform",
        np.abs(rf.r - rp.r).max() / u.length,
        1e-12,
    )
    add(
        "uniform: continuous vs (3.33), max|theta|",
        "uniform",
        np.abs(rc.theta - th_cf).max(),
        1e-11,
    )
    add("uniform: prefix vs (3.33), max|theta|", "uniform", np.abs(rp.theta - th_cf).max(), 1e-11)
    add(
        "uniform: closed form (double) vs (3.33) in mpmath, max|theta|",
        "uniform",
        np.abs(rf.theta - th_cf).max(),
        1e-11,
    )
    for amp in ("appendix",):
        rc2 = continuous_reference(u, s, t, amplitude=amp)
        th2 = closed_form_theta_mp(u, s, t, amplitude=amp)
        add(
            f"uniform ({amp} amplitude): continuous vs (3.33)",
            "uniform",
            np.abs(rc2.theta - th2).max(),
            1e-11,
        )
    # r of the uniform rod against mpmath quadrature of the closed form (via the prefix mp routine:
    # a constant-coefficient rod is its own prefix)
    th_mp, r_mp = mp_prefix_point(u, u.length, t_chk)
    rp_pt = prefix_reference(u, np.array([0.0, u.length]), t_chk)
    add(
        "uniform: prefix r(L) vs mpmath eig+quad",
        "uniform",
        np.abs(rp_pt.r[:, -1] - r_mp).max() / u.length,
        1e-13,
    )
    # uniform rod, BVP: prefix ("L" = end of each prefix) and continuous coincide at the tip
    ub = u.with_(
        modes=(scenes.ModeSpec(5.0, bvp=tuple((k, w, 10 * v) for k, w, v in scenes.APPENDIX_BVP)),)
    )
    rcb = continuous_reference(ub, s, t)
    rpb = prefix_reference(ub, np.array([0.0, u.length]), t)
    add(
        "uniform BVP: prefix vs continuous at the tip, max|r|/L",
        "uniform",
        np.abs(rcb.r[:, -1] - rpb.r[:, -1]).max() / u.length,
        1e-12,
    )
    add(
        "uniform BVP: prefix vs continuous theta(L)",
        "uniform",
        np.abs(rcb.theta[:, -1] - rpb.theta[:, -1]).max(),
        1e-11,
    )
    # 2. variable rods: continuous vs mpmath odefun; prefix vs mpmath eig + quad
    names = ["appendix", "taper", "sinusoidal"] + ([] if fast else ["antenna"])
    for name in names:
        sc = scenes.get(name)
        L = sc.length
        pts = np.array([0.0, L / 3, L])
        rc = continuous_reference(sc, np.linspace(0, L, 31), t_chk)
        rp = prefix_reference(sc, pts, t_chk)
        if name != "antenna":
            th_mp, r_mp = mp_continuous_point(sc, L, t_chk[:2])
            add(
                "continuous r(L) vs mpmath odefun+quad (2 frames)",
                name,
                np.abs(rc.r[:2, -1] - r_mp).max() / L,
                1e-11,
            )
            add(
                "continuous theta(L) vs mpmath odefun",
                name,
                np.abs(rc.theta[:2, -1] - th_mp).max(),
                1e-10,
            )
            # the self-reported estimate must bound the measured error (it is meant to be
            # conservative)
            meas = np.abs(rc.r[:2, -1] - r_mp).max()
            rows.append(
                (
                    "continuous err_est(L)/L >= measured error/L",
                    name,
                    rc.err_est[-1] / L,
                    meas / L,
                    "ok" if rc.err_est[-1] >= meas else "FAIL",
                )
            )
        for j in (1, 2):
            th_mp, r_mp = mp_prefix_point(sc, pts[j], t_chk)
            add(
                f"prefix r(s={pts[j]:.3g}) vs mpmath eig+quad",
                name,
                np.abs(rp.r[:, j] - r_mp).max() / L,
                1e-12,
            )
        add("continuous: err_est/L (self-reported, max)", name, rc.err_est.max() / L, 1e-9)
    print("| check | scene | value | bound | result |\n|---|---|---|---|---|")
    for what, scene, err, bound, res in rows:
        print(f"| {what} | {scene} | {err:.2e} | {bound:.0e} | {res} |")
    return all(r[-1] == "ok" for r in rows)


def describe():
    """Print Sp, max|theta| and max|kappa| of every benchmark scene."""
    print(
        "| scene | Sp range | max|theta| (eq. amp) | max|theta| (appendix amp) |"
        " max|kappa| (eq.) |\n|---|---|---|---|---|"
    )
    for name, mk in {**scenes.SCENES, **scenes.EXTRA_SCENES}.items():
        sc = mk().with_(points=120, frames=32)
        sp = scenes.sperm_number(sc)
        ths = []
        for amp in ("equation", "appendix"):
            ref = continuous_reference(sc, amplitude=amp, estimate=False)
            ths.append(f"{np.nanmax(np.abs(ref.theta)):.3g}" if ref.ok else ref.reason[:40])
            if amp == "equation":
                kap = np.nanmax(np.abs(np.diff(ref.theta, axis=1) / np.diff(ref.s)))
        print(f"| {name} | {sp.min():.3g}-{sp.max():.3g} | {ths[0]} | {ths[1]} | {kap:.3g} |")


def main(argv=None):
    ap = argparse.ArgumentParser(description="Cross-checks of the independent reference")
    ap.add_argument("--selfcheck", action="store_true")
    ap.add_argument("--fast", action="store_true", help="leave out the antenna rod")
    ap.add_argument("--describe", action="store_true", help="print Sp, |theta|, |kappa| per scene")
    args = ap.parse_args(argv)
    if not (args.describe or args.selfcheck):
        ap.error("nothing to do: pass --selfcheck and/or --describe")
    if args.describe:
        describe()
    if args.selfcheck:
        sys.exit(0 if selfcheck(fast=args.fast) else 1)
