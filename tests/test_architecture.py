"""The shape of the code: dependencies run one way, packages talk through public names, modules
stay readable.

- `jaxrod/` (the numerics, io, render, pipeline) never imports `fitting` or `jaxrod_cli`;
- `fitting/` imports only public `jaxrod` names (no `jaxrod._x`, no `from jaxrod._x import`, no
  `from jaxrod import _x`, no attribute `jaxrod._x`) and never `jaxrod_cli`;
- `jaxrod_cli/` (the top layer) may import both, through public names only;
- no module of `jaxrod/` is over 500 lines unless its docstring says why.
"""

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
MAX_LINES = 500


def _modules(package, root=ROOT):
    return sorted((root / package).rglob("*.py"))


def _imports(path):
    """(module, names, line) for every import, and (dotted attribute, line) for `x._y` uses."""
    tree = ast.parse(path.read_text(encoding="utf-8"), str(path))
    imports, attributes = [], []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                imports.append((alias.name, [], node.lineno))
        elif isinstance(node, ast.ImportFrom):
            if node.level:  # relative: within the same package
                continue
            imports.append((node.module or "", [a.name for a in node.names], node.lineno))
        elif isinstance(node, ast.Attribute):
            parts, cur = [node.attr], node.value
            while isinstance(cur, ast.Attribute):
                parts.append(cur.attr)
                cur = cur.value
            if isinstance(cur, ast.Name):
                attributes.append((".".join([cur.id, *reversed(parts)]), node.lineno))
    # `a._b.c` also walks through `a._b`: keep the outermost chain only
    attributes = [
        (d, n)
        for d, n in attributes
        if not any(n2 == n and d2.startswith(d + ".") for d2, n2 in attributes)
    ]
    return imports, attributes


def _private(dotted):
    return any(part.startswith("_") for part in dotted.split(".")[1:])


def _top(module):
    return module.split(".")[0]


def _violations(package, forbidden, public_only, root=ROOT):
    out = []
    for path in _modules(package, root):
        rel = path.relative_to(root)
        imports, attributes = _imports(path)
        for module, names, line in imports:
            if _top(module) in forbidden:
                out.append(f"{rel}:{line}: imports {module} (upward)")
            if _top(module) in public_only:
                if _private(module):
                    out.append(f"{rel}:{line}: imports private module {module}")
                out += [
                    f"{rel}:{line}: imports private name {module}.{n}"
                    for n in names
                    if n.startswith("_")
                ]
        for dotted, line in attributes:
            if _top(dotted) in public_only and _private(dotted):
                out.append(f"{rel}:{line}: uses private {dotted}")
    return out


def test_the_core_never_imports_fitting_or_the_command_line():
    assert _violations("jaxrod", {"fitting", "jaxrod_cli"}, set()) == []


def test_fitting_uses_only_public_jaxrod_names():
    assert _violations("fitting", {"jaxrod_cli"}, {"jaxrod"}) == []


def test_the_command_line_uses_only_public_names():
    assert _violations("jaxrod_cli", set(), {"jaxrod", "fitting"}) == []


def test_the_checker_sees_violations(tmp_path):
    """The checks above can fail: a private, an upward and an attribute use are all caught."""
    pkg = tmp_path / "fakepkg"
    pkg.mkdir()
    (pkg / "m.py").write_text(
        "import fitting\nfrom jaxrod._ode import x\nfrom jaxrod import _scene\n"
        "import jaxrod\ny = jaxrod._simulate.simulate\nfrom jaxrod.io import read_scene\n"
    )
    found = _violations("fakepkg", {"fitting"}, {"jaxrod"}, root=tmp_path)
    assert len(found) == 4, found
    assert not any("read_scene" in v for v in found)


@pytest.mark.parametrize("path", _modules("jaxrod"), ids=lambda p: str(p.relative_to(ROOT)))
def test_core_modules_are_short_or_say_why(path):
    lines = path.read_text(encoding="utf-8").count("\n")
    if lines <= MAX_LINES:
        return
    doc = ast.get_docstring(ast.parse(path.read_text(encoding="utf-8"))) or ""
    assert "Why this module is long:" in doc, f"{path.name}: {lines} lines and no reason given"
