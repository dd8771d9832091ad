"""`jaxrod scenes` (the presets) and `jaxrod show SCENE` (a resolved scene as TOML)."""

from __future__ import annotations

from ._common import load_spec, scene_inputs, solve_options


def register(sub) -> None:
    """Add the `scenes` and `show` commands to the subparsers `sub`."""
    scenes = sub.add_parser("scenes", help="list the preset scenes")
    scenes.set_defaults(func=cmd_scenes)
    show = sub.add_parser("show", help="print a scene's resolved parameters")
    show.add_argument("scene", help="preset name or scene TOML path")
    solve_options(show)
    scene_inputs(show, scene="the scene")
    show.set_defaults(func=cmd_show)


def cmd_scenes(args) -> int:
    from jaxrod.io import list_presets

    presets = list_presets()
    width = max(len(name) for name in presets)
    for name, description in presets.items():
        print(f"{name:<{width}}  {description}")
    return 0


def cmd_show(args) -> int:
    spec = load_spec(args)
    print(f"# {spec.source}")
    print(spec.to_toml())
    print("# derived")
    for line in spec.summary().splitlines():
        print(f"# {line}")
    comparison = spec.comparison()
    if comparison is not None:
        print(f"# comparison rod: {comparison.name}")
    return 0
