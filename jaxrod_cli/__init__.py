"""The `jaxrod` command line: the top layer, the only one that imports both `jaxrod` and `fitting`.

    jaxrod scenes                  the presets                        (`_scenes`)
    jaxrod show SCENE              a resolved scene as TOML           (`_scenes`)
    jaxrod simulate SCENE ...      simulate, report, write, render    (`_simulate`)
    jaxrod sweep SCENE --axis ...  a grid of parameter values, Zarr   (`_sweep`)
    jaxrod fit TARGET.npz ...      fit a rod to an observed path      (`fitting.cli`)

SCENE is a preset name (`jaxrod scenes`) or a path to a scene TOML file. Each command lives in its
own module with a `register(subparsers)` function; `main` builds the parser from `COMMANDS`.

Exit status: 0 success; 1 a fit failed (or a bug: the message says so); 2 bad input (unknown
scene, malformed file, bad option); 3 an invalid result; 4 a fit stopped early by `--max-steps`;
130 interrupted.
"""

from __future__ import annotations

import argparse
import sys

from . import _scenes, _simulate, _sweep
from ._common import EXIT_BAD_INPUT, fail

__all__ = ["main", "COMMANDS"]

# each module registers its subcommands (`register(sub)`) with `set_defaults(func=...)`
COMMANDS = (_scenes, _simulate, _sweep)


def parser() -> argparse.ArgumentParser:
    """The `jaxrod` argument parser (all commands but `fit`, which `fitting.cli` parses)."""
    p = argparse.ArgumentParser(
        prog="jaxrod",
        description="Simulate oscillating planar elastic rods of variable structure.",
    )
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for module in COMMANDS:
        module.register(sub)
    sub.add_parser("fit", help="fit a rod to data (see `jaxrod fit --help`)", add_help=False)
    return p


def main(argv=None) -> int:
    """Entry point of the `jaxrod` console script. Returns the exit status."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] == "fit":
        import importlib

        return importlib.import_module("fitting.cli").main(argv[1:])

    import jax

    jax.config.update("jax_enable_x64", True)  # the application edge: float64 throughout
    args = parser().parse_args(argv)
    from jaxrod.io import SceneError

    try:
        return args.func(args)
    except SceneError as err:
        return fail(str(err), EXIT_BAD_INPUT)
    except ValueError as err:
        return fail(str(err), EXIT_BAD_INPUT)
