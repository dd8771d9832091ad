"""The `jaxrod` command line: list and show scenes, simulate them, render them, fit rods.

    jaxrod scenes
    jaxrod show SCENE
    jaxrod simulate SCENE [--scheme S] [--amplitude A] [--points N] [--frames T] [--t-end X]
                          [--out run.npz] [--gif PATH | --mp4 PATH] [--png PATH]
                          [--compare constant-radius|constant-density|OTHER_SCENE]
                          [--compare-value mean|base|tip|NUMBER] [--distance-until X]
                          [--allow-invalid] [--json]
    jaxrod fit ...        (delegates to `fitting.cli`)

SCENE is a preset name (`jaxrod scenes`) or a path to a scene TOML file.

Exit status: 0 success; 2 bad input (unknown scene, malformed file, bad option); 3 an invalid result
(non-finite, unresolved or ill-conditioned numerics) -- nothing is written unless `--allow-invalid`,
which writes the outputs marked invalid (`valid = False` in the npz, "INVALID" in the pictures) and
exits 0. Leaving the model's small-curvature limit, or a self-crossing centre-line, is reported but
is not an error.
"""

from __future__ import annotations

import argparse
import json
import sys

EXIT_BAD_INPUT = 2
EXIT_INVALID = 3


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="jaxrod",
        description="Simulate oscillating planar elastic rods of variable structure.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True

    sub.add_parser("scenes", help="list the preset scenes")

    show = sub.add_parser("show", help="print a scene's resolved parameters")
    show.add_argument("scene", help="preset name or scene TOML path")
    _solve_options(show)

    sim = sub.add_parser("simulate", help="simulate a scene; print validity and metrics")
    sim.add_argument("scene", help="preset name or scene TOML path")
    _solve_options(sim)
    sim.add_argument("--out", metavar="RUN.npz", help="write the arrays and the scene to an npz")
    movie = sim.add_mutually_exclusive_group()
    movie.add_argument("--gif", metavar="PATH", help="write an animated GIF")
    movie.add_argument("--mp4", metavar="PATH", help="write an MP4 video")
    sim.add_argument("--png", metavar="PATH", help="write a picture of overlaid snapshots")
    sim.add_argument(
        "--compare",
        metavar="ROD",
        help="comparison rod: constant-radius, constant-density, a preset or a TOML "
        "path ('none' to drop the scene's own [compare])",
    )
    sim.add_argument(
        "--compare-value",
        metavar="V",
        help="the comparison constant: mean (default), base, tip or a number",
    )
    sim.add_argument(
        "--distance-until", type=float, metavar="T", help="also report the tip distance over [0, T]"
    )
    sim.add_argument(
        "--kappa-limit",
        type=float,
        default=20.0,
        help="curvature limit of the small-curvature model (default 20)",
    )
    sim.add_argument(
        "--allow-invalid",
        action="store_true",
        help="write outputs even when the result is invalid (marked invalid)",
    )
    sim.add_argument("--fps", type=float, default=13.0, help="animation frame rate (default 13)")
    sim.add_argument("--stride", type=int, default=1, help="animate every STRIDE-th frame")
    sim.add_argument("--dpi", type=int, default=80, help="animation resolution (default 80)")
    sim.add_argument("--no-progress", action="store_true", help="no progress bar")
    sim.add_argument("--json", action="store_true", help="print the metrics as JSON at the end")

    sub.add_parser("fit", help="fit a rod to data (see `jaxrod fit --help`)", add_help=False)
    return parser


def _solve_options(p):
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="TABLE.KEY=VALUE",
        help="override any scene key, VALUE in TOML syntax (a bare word is a string), "
        "e.g. --set rod.b_prime=zero --set rod.youngs_modulus=1.2e4 "
        "--set 'rod.radius=\"10*exp(-s)\"'; repeatable",
    )
    p.add_argument("--scheme", choices=("continuous", "prefix"), help="spatial scheme")
    p.add_argument(
        "--amplitude",
        choices=("equation", "appendix"),
        help="theta prefactor: equation (4.9) or the appendix code's",
    )
    p.add_argument("--points", type=int, metavar="N", help="N+1 output points along the rod")
    p.add_argument("--frames", type=int, metavar="T", help="number of frames")
    p.add_argument("--t-end", type=float, metavar="X", help="last time")


def _load(args):
    from .io import read_scene

    spec = read_scene(args.scene)
    if args.set:
        spec = spec.replace_keys(args.set)
    return spec.replace_solve(**_overrides(args))


def _overrides(args) -> dict:
    return dict(
        scheme=args.scheme,
        amplitude=args.amplitude,
        points=args.points,
        frames=args.frames,
        t_end=args.t_end,
    )


def _compare_value(text):
    if text is None or text in ("mean", "base", "tip"):
        return text
    try:
        return float(text)
    except ValueError:
        raise ValueError(f"`--compare-value` must be mean, base, tip or a number, got {text!r}")


def _fail(message: str, code: int) -> int:
    print(f"jaxrod: error: {message}", file=sys.stderr)
    return code


def cmd_scenes(args) -> int:
    from .io import list_presets

    presets = list_presets()
    width = max(len(name) for name in presets)
    for name, description in presets.items():
        print(f"{name:<{width}}  {description}")
    return 0


def cmd_show(args) -> int:
    spec = _load(args)
    print(f"# {spec.source}")
    print(spec.to_toml())
    print("# derived")
    for line in spec.summary().splitlines():
        print(f"# {line}")
    comparison = spec.comparison()
    if comparison is not None:
        print(f"# comparison rod: {comparison.name}")
    return 0


def cmd_simulate(args) -> int:
    from .io import write_npz
    from .io._run import first_period_indices, format_metrics, frames_for_render, run_spec

    spec = _load(args)
    if args.stride < 1:
        raise ValueError(f"`--stride` must be >= 1, got {args.stride}")
    run = run_spec(
        spec,
        compare=args.compare,
        compare_value=_compare_value(args.compare_value),
        kappa_limit=args.kappa_limit,
        distance_until=args.distance_until,
    )
    res = run.result
    print(
        f"scene: {spec.name or spec.source} ({spec.source}); scheme = {res.scheme}, "
        f"amplitude = {res.amplitude}, {res.s.shape[0]} points x {res.t.shape[0]} frames, "
        f"t in [0, {float(res.t[-1]):.4g}]"
    )
    print(res.validity.report())
    if run.compare_result is not None:
        print(f"comparison rod: {run.compare_spec.name}")
        print("  " + run.compare_result.validity.report().replace("\n", "\n  "))
    print(format_metrics(run.metrics))
    if args.json:
        print(json.dumps(run.metrics))
    if not run.ok and not args.allow_invalid:
        return _fail(
            "the result is invalid (see the validity report); nothing written. "
            "Pass --allow-invalid to write it anyway, marked invalid.",
            EXIT_INVALID,
        )
    if not run.ok:
        print("jaxrod: warning: writing an INVALID result (marked invalid)", file=sys.stderr)
    if args.out:
        path = write_npz(
            args.out,
            res,
            spec.to_toml(),
            metrics=run.metrics,
            compare=run.compare_result,
            compare_toml=None if run.compare_spec is None else run.compare_spec.to_toml(),
        )
        print(f"wrote {path}")
    movie = args.gif or args.mp4
    if movie or args.png:
        from .render import render_animation, render_snapshots

        frames = frames_for_render(run)
        if movie:
            path = render_animation(
                movie,
                frames,
                fps=args.fps,
                stride=args.stride,
                dpi=args.dpi,
                progress=not args.no_progress,
                fmt="gif" if args.gif else "mp4",
            )
            print(f"wrote {path}")
        if args.png:
            path = render_snapshots(args.png, frames, first_period_indices(run))
            print(f"wrote {path}")
    return 0


def main(argv=None) -> int:
    """Entry point of the `jaxrod` console script. Returns the exit status."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] == "fit":
        import importlib

        try:
            fitting_cli = importlib.import_module("fitting.cli")
        except ImportError as err:
            return _fail(f"`jaxrod fit` needs the `fitting` package: {err}", EXIT_BAD_INPUT)
        return fitting_cli.main(argv[1:])

    import jax

    jax.config.update("jax_enable_x64", True)  # the application edge: float64 throughout
    parser = _parser()
    args = parser.parse_args(argv)
    from .io import SceneError

    try:
        if args.command == "scenes":
            return cmd_scenes(args)
        if args.command == "show":
            return cmd_show(args)
        return cmd_simulate(args)
    except SceneError as err:
        return _fail(str(err), EXIT_BAD_INPUT)
    except ValueError as err:
        return _fail(str(err), EXIT_BAD_INPUT)


if __name__ == "__main__":
    sys.exit(main())
