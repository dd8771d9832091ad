"""`jaxrod fit target.npz ...`: fit a rod to an observed path (also `python -m fitting.cli`).

    jaxrod fit TARGET.npz [--scene BASE] [--fit radius,gamma,delta,angle] [--knots K]
               [--radius-family logspline|constant|exponential|sinusoidal|gaussian]
               [--modes 1,2,3] [--scheme continuous|prefix] [--amplitude equation|appendix]
               [--on auto|centerline|tip] [--method lm|varpro|joint] [--starts N]
               [--adam-steps N] [--lbfgs-steps N] [--polish-steps N] [--lm-steps N] [--lr X]
               [--max-points N] [--seed N] [--out DIR] [--restart] [--force] [--max-steps N]
               [--no-plots] [--no-progress]

Several targets (`jaxrod fit A.npz B.npz ... --out DIR`, a folder, or a quoted glob) are fitted
as a batch (`fitting.fit_batch`): `DIR/<target stem>-<hash of its path>/` gets each target's
outputs (two targets never share a folder), `DIR/summary.csv` and `DIR/summary.zarr` one row per
target; exit 1 if any target failed. A batch's DIR is checked as a single fit's is, and one holding
a different batch (other targets, options or base scene; `DIR/batch.json` says which) is refused
unless `--force`. A rerun resumes each target by its content and the options, in any order.

Writes into DIR (default `<target folder>/<target stem>_fit/`, never over the target): `fit.toml`
(the fitted scene in the data's units; `jaxrod simulate DIR/fit.toml` runs it), `report.json` (loss,
RMS error, fitted values with standard errors, singular values, what the data cannot determine),
`loss.png`, `tip.png`, `centerlines.png`, `radius.png`, and `checkpoint.npz` (an interrupted fit
resumes from it, and says so; `--restart` ignores it). Before any work, DIR is checked: a file,
a folder that cannot be written, or one whose files would replace the target or the base scene is
refused; a DIR that holds a different fit (another target, other options or base scene) is refused
unless `--force` (which replaces it).

Methods: `lm` (the default; `--lm-steps`) or `varpro`/`joint` (`--adam-steps`, `--lbfgs-steps`,
`--polish-steps`, `--lr`); one method's step options with the other are refused, not ignored.

Exit status: 0 success; 1 the fit failed (or a bug: the message says so); 2 bad input (a malformed
target, a bad option, an unknown scene, a bad DIR); 4 stopped early by `--max-steps` (resume by
running again); 130 interrupted (progress saved).
"""

from __future__ import annotations

import argparse
import os
import sys

EXIT_FAILED = 1
EXIT_BAD_INPUT = 2
EXIT_INCOMPLETE = 4
EXIT_INTERRUPTED = 130
MAX_INT = 2**31 - 1  # step counts and sizes reach JAX as int32
MAX_KNOTS = 1000  # a K-knot spline solves a (K-2) x (K-2) system at every evaluation


#: The options of each method's phases (`FitConfig` field: option); the other method's refused.
_PHASE_OPTIONS = {
    "lm": {"lm_steps": "--lm-steps"},
    "optax": {
        "adam_steps": "--adam-steps",
        "adam_lr": "--lr",
        "lbfgs_steps": "--lbfgs-steps",
        "polish_steps": "--polish-steps",
    },
}


def _steps(args) -> dict:
    """The given phase options as `FitConfig` fields (the rest at its defaults). An option of the
    other method's phases is refused rather than silently unused: `--adam-steps` with `--method
    lm` (the default), `--lm-steps` with varpro or joint."""
    given = {
        "lm_steps": args.lm_steps,
        "adam_steps": args.adam_steps,
        "adam_lr": args.lr,
        "lbfgs_steps": args.lbfgs_steps,
        "polish_steps": args.polish_steps,
    }
    from ._problem import FitConfigError

    other = "optax" if args.method == "lm" else "lm"
    wrong = [opt for f, opt in _PHASE_OPTIONS[other].items() if given[f] is not None]
    if wrong:
        uses = "--method varpro or joint" if other == "optax" else "--method lm"
        default = " (the default)" if args.method == "lm" else ""
        raise FitConfigError(
            f"{', '.join(f'`{w}`' for w in wrong)}: for {uses}, not for --method "
            f"{args.method}{default}; add "
            f"{uses.split(' or ')[0]} to use {'them' if len(wrong) > 1 else 'it'}."
        )
    return {f: v for f, v in given.items() if v is not None}


def _csv(text: str) -> list[str]:
    return [x.strip() for x in text.split(",") if x.strip()]


def parser() -> argparse.ArgumentParser:
    from jaxrod.io import integer, number

    count = integer(minimum=0, maximum=MAX_INT)
    p = argparse.ArgumentParser(
        prog="jaxrod fit",
        description="Fit a rod's R(s), gamma/delta (and optionally P, base angle, base, E/rho "
        "scale) to an observed path in a target .npz (t, tip; optionally s, centerline, length, "
        "period, weights, base).",
    )
    p.add_argument(
        "target",
        nargs="+",
        help="target .npz; several, a folder or a glob fit a batch into --out DIR (one folder per "
        "target, summary.csv)",
    )
    p.add_argument(
        "--scene", metavar="BASE", help="base scene (preset or TOML): what is not fitted"
    )
    p.add_argument(
        "--fit",
        default="radius,gamma,delta,angle",
        help="what to fit, comma-separated from radius, gamma, delta, P, angle, base, "
        "stiffness, drag (a factor on the --scene's [medium]) (default radius,gamma,delta,angle)",
    )
    p.add_argument(
        "--knots",
        type=integer(minimum=2, maximum=MAX_KNOTS),
        default=5,
        help="log-spline knots K for R(s) (default 5)",
    )
    p.add_argument(
        "--radius-family",
        default="logspline",
        help="logspline (default) or a named family: constant, exponential, sinusoidal, gaussian",
    )
    p.add_argument(
        "--modes", help="frequency multipliers m, comma-separated (default: the base scene's, or 1)"
    )
    p.add_argument("--scheme", choices=("continuous", "prefix"), help="spatial scheme")
    p.add_argument("--amplitude", choices=("equation", "appendix"), help="amplitude reading")
    p.add_argument(
        "--on",
        choices=("auto", "centerline", "tip"),
        default="auto",
        help="loss on centre-lines (default when the target has them) or the tip path",
    )
    p.add_argument(
        "--method",
        choices=("varpro", "joint", "lm"),
        default="lm",
        help="lm (default): Levenberg-Marquardt on all parameters; or Adam, L-BFGS and a "
        "Gauss-Newton polish with gamma/delta by variable projection (varpro) or jointly",
    )
    p.add_argument(
        "--starts",
        type=integer(minimum=1, maximum=MAX_INT),
        default=2,
        help="number of starts (default 2)",
    )
    # (None: not given; the phases' options of one method are refused with the other, `_steps`)
    p.add_argument(
        "--adam-steps", type=count, help="Adam steps of --method varpro/joint (default 60)"
    )
    p.add_argument(
        "--lbfgs-steps", type=count, help="L-BFGS steps of --method varpro/joint (default 150)"
    )
    p.add_argument(
        "--polish-steps",
        type=count,
        help="final Levenberg-Marquardt steps on all parameters of --method varpro/joint "
        "(default 30)",
    )
    p.add_argument(
        "--lm-steps",
        type=count,
        help="at most N Levenberg-Marquardt steps of --method lm (default 100)",
    )
    p.add_argument(
        "--inner-steps",
        type=count,
        default=10,
        help="at most N Gauss-Newton steps of the variable projection per evaluation (default 10)",
    )
    p.add_argument(
        "--lr",
        type=number(positive=True),
        help="Adam learning rate of --method varpro/joint (default 0.03)",
    )
    p.add_argument(
        "--max-points",
        type=integer(minimum=2, maximum=MAX_INT),
        default=41,
        help="centre-line points used in the loss, evenly spread (default 41)",
    )
    p.add_argument("--seed", type=integer(minimum=0), default=0)
    p.add_argument("--out", metavar="DIR", help="output folder (default next to the target)")
    p.add_argument("--restart", action="store_true", help="ignore an existing checkpoint")
    p.add_argument(
        "--force",
        action="store_true",
        help="replace the result of a different fit in DIR (otherwise refused)",
    )
    p.add_argument(
        "--max-steps",
        type=integer(minimum=1, maximum=MAX_INT),
        help="stop after N steps (resume later)",
    )
    p.add_argument(
        "--batch-schedule",
        choices=("sequential", "vmap"),
        help="several targets: one after another through shared compiled programs "
        "(default on CPU) or vmapped in lockstep (default on accelerators)",
    )
    p.add_argument("--no-plots", action="store_true", help="skip the PNGs")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    return p


def main(argv=None) -> int:
    """Run `jaxrod fit` with `argv` (without the program name). Returns the exit status (argparse's
    `--help` and usage errors included); an exception no check caught is reported as a bug."""
    from jaxrod.io import guarded

    return guarded("jaxrod fit", _main, list(sys.argv[1:] if argv is None else argv))


def _main(argv: list[str]) -> int:
    from jaxrod.io import SceneError, argv_problem, configure_application, read_scene, scene_file

    configure_application()  # the application edge: float64, the compilation cache

    from . import _io, _report
    from ._fit import FitError, fingerprint, fit
    from ._problem import FitConfig, FitConfigError
    from ._target import TargetError, load_target

    def fail(msg: str, code: int) -> int:
        print(f"jaxrod fit: error: {msg}", file=sys.stderr)
        return code

    if argv_problem(argv):
        return fail(argv_problem(argv), EXIT_BAD_INPUT)
    args = parser().parse_args(argv)
    from ._batch import is_batch, main_batch

    batch = is_batch(args.target)
    if not batch:
        args.target = args.target[0]
    try:
        target = None
        if not batch:
            # the paths first, before any work: DIR must be a writable folder whose files are no
            # input
            out_dir = _io.check_out_dir(
                args.out or _io.default_out_dir(args.target),
                args.target,
                scene_file(args.scene) if args.scene else None,
            )
            target = load_target(args.target)
        modes = None
        if args.modes:
            try:
                modes = tuple(float(m) for m in _csv(args.modes))
            except ValueError as err:
                raise FitConfigError(f"`--modes` must be numbers, got {args.modes!r}.") from err
        steps = _steps(args)
        config = FitConfig(
            fit=tuple(_csv(args.fit)),
            radius_family=args.radius_family,
            knots=args.knots,
            modes=modes,
            scheme=args.scheme,
            amplitude=args.amplitude,
            on=args.on,
            method=args.method,
            starts=args.starts,
            **steps,
            inner_steps=args.inner_steps,
            max_points=args.max_points,
            seed=args.seed,
        )
        base_spec = read_scene(args.scene) if args.scene else None
        base_scene = base_spec.build() if base_spec is not None else None
        if batch:
            return main_batch(args, config, base_spec, base_scene)
        # an earlier result in DIR: the same fit resumes; a different one is refused (--force)
        earlier = _io.earlier_result(
            out_dir, fingerprint(target, config, base_scene=base_scene), force=args.force
        )
    except (TargetError, FitConfigError, SceneError, _io.OutputPathError, ValueError) as err:
        return fail(str(err), EXIT_BAD_INPUT)

    checkpoint = os.path.join(out_dir, "checkpoint.npz")
    if earlier.kind == "different":  # --force: the earlier, different result goes
        print(f"replacing the earlier result in {out_dir} (--force): {earlier.why}")
        _io.remove_outputs(out_dir)
    resume = earlier.kind == "same" and not args.restart
    if resume and earlier.checkpoint is not None:
        st = earlier.checkpoint["state"]
        print(
            f"resuming from checkpoint: start {min(st['start'] + 1, config.starts)}, "
            f"step {earlier.checkpoint['steps']} (of {config.starts} start(s); {checkpoint})"
        )
    os.makedirs(out_dir, exist_ok=True)
    try:
        res = fit(
            target,
            config,
            base_scene=base_scene,
            checkpoint=checkpoint,
            resume=resume,
            max_steps=args.max_steps,
            progress=False if args.no_progress else None,
        )
    except KeyboardInterrupt:
        print(
            f"jaxrod fit: interrupted; progress saved in {checkpoint} (run again to resume)",
            file=sys.stderr,
        )
        return EXIT_INTERRUPTED
    except FitError as err:
        return fail(str(err), EXIT_FAILED)
    except (FitConfigError, TargetError, ValueError) as err:
        return fail(str(err), EXIT_BAD_INPUT)
    if not res.complete:
        print(f"stopped after --max-steps {args.max_steps}; progress saved in {checkpoint}")
        return EXIT_INCOMPLETE
    report = _report.write_outputs(res, out_dir, base_spec=base_spec, pictures=not args.no_plots)
    L = res.problem.length
    print(
        f"fit: RMS error {res.rms:.4g} (data units) = {res.rms / L:.3%} of L, "
        f"{res.seconds:.1f} s, best of {len(res.starts)} start(s)"
    )
    for line in report["identifiability"]["statements"]:
        print(f"  - {line}")
    written = "fit.toml, report.json, report.html" + ("" if args.no_plots else ", PNGs")
    print(f"wrote {out_dir}/{written}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
