"""The documentation's benchmark and validation tables, generated from `benchmarks/results/`.

    python -m benchmarks.docs_tables           # rewrite the generated parts of the pages
    python -m benchmarks.docs_tables --check   # exit 1, naming them, if any is out of date

Each page (`docs/benchmarks.md`, `docs/validation.md`) is written by hand except between the
markers

    <!-- generated: NAME -->
    ...
    <!-- end generated: NAME -->

whose content is `TABLES[NAME]()` below: a table built from the results files (JSONL, one record
per measurement, as the benchmark scripts write them) with a line saying which run it is (date,
machine, command and versions, where the results record them). The narrative of how each number
came about stays in the commit messages of the results (`git log -- benchmarks/results/`).
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results"
PAGES = (ROOT / "docs" / "benchmarks.md", ROOT / "docs" / "validation.md")
MARK = re.compile(
    r"(<!-- generated: (?P<name>[\w-]+) -->\n)(?P<body>.*?)(<!-- end generated: (?P=name) -->)",
    re.DOTALL,
)


def records(stem: str) -> list[dict]:
    path = RESULTS / f"{stem}.jsonl"
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def num(x, digits: int = 3) -> str:
    """A number as the tables print it: `digits` significant digits, no trailing noise."""
    if x is None:
        return "-"
    if isinstance(x, bool):
        return "yes" if x else "no"
    x = float(x)
    if x != x:
        return "nan"
    if x in (float("inf"), float("-inf")):
        return "inf" if x > 0 else "-inf"
    if x == 0:
        return "0"
    if 1e-3 <= abs(x) < 1e6:
        v = float(f"{x:.{digits}g}")
        return f"{v:,.0f}" if abs(v) >= 1000 else f"{v:g}"
    mantissa, exponent = f"{x:.{digits - 1}e}".split("e")
    return f"{mantissa}e{int(exponent)}"


def times(x) -> str:
    return f"{num(x)}x"


def ms(seconds) -> str:
    return num(seconds * 1e3)


def table(header: list[str], rows: list[list]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
    return "\n".join(lines)


def verdict(value: float, target: str) -> str:
    """`met` / `missed` for a target written as `<= 2x`, `>= 10,000x`, `<= 1 s`."""
    match = re.fullmatch(r"\s*(<=|>=)\s*([\d,.]+)\s*(x|s)?.*", target)
    if not match:
        return "-"
    bound = float(match.group(2).replace(",", ""))
    ok = value <= bound if match.group(1) == "<=" else value >= bound
    return "met" if ok else "**missed**"


def machine_line(stem: str) -> str | None:
    """The `Machine: ...` line the script wrote to its Markdown results (the JSONL of some scripts
    does not record the machine)."""
    path = RESULTS / f"{stem}.md"
    if not path.exists():
        return None
    for line in path.read_text().splitlines():
        if line.startswith("Machine:") or re.match(r"^x86_64|^aarch64|^arm64", line):
            return line.removeprefix("Machine:").strip().rstrip(".")
    return None


def provenance(stem: str, command: str, recs: list[dict] | None = None) -> str:
    """Which run a table is from: date, machine, command and versions where recorded."""
    recs = records(stem) if recs is None else recs
    dates = [r["time"] for r in recs if r.get("time")]
    machines = [r["machine"] for r in recs if r.get("machine")]
    versions = [r["versions"] for r in recs if r.get("versions")]
    parts = [f"`{command}`"]
    parts.append(f"run: {dates[-1]}" if dates else "date: not recorded in the results")
    machine = machines[-1] if machines else machine_line(stem)
    parts.append(f"machine: {machine}" if machine else "machine: not recorded")
    if versions:
        v = versions[-1]
        parts.append(
            "versions: " + (", ".join(f"{k} {v[k]}" for k in v) if isinstance(v, dict) else str(v))
        )
    parts.append(f"source: `benchmarks/results/{stem}.jsonl` ({len(recs)} records)")
    return "*" + "; ".join(parts) + ".*"


# ---------------------------------------------------------------------------------------------
# benchmarks


def performance_targets() -> str:
    recs = records("performance")
    part = {}
    for r in recs:
        part.setdefault(r["part"], []).append(r)
    rows = []
    for r in part.get("paired", []):
        rows.append(
            [
                f"{r['scheme']} {r['target']} the cos/sin limit (paired rounds)",
                f"{times(r['median_ratio'])} (rounds {num(r['min_ratio'])}-{times(r['max_ratio'])};"
                f" {ms(r['median_s'])} ms against {ms(r['limit_median_s'])} ms)",
                verdict(r["median_ratio"], r["target"]),
            ]
        )
    for r in part.get("seed_paired", []):
        rows.append(
            [
                f"{r['scheme']} {r['target']} the seed's algorithm (paired rounds)",
                f"{times(r['median_speedup'])} (rounds {num(r['min_speedup'])}-"
                f"{times(r['max_speedup'])}; seed {num(r['seed_median_s'])} s)",
                verdict(r["median_speedup"], r["target"]),
            ]
        )
    for r in part.get("frames", []):
        rows.append(
            [
                f"{r['scheme']}: 10x the frames <= 4x the time ({r['allocator']} allocator)",
                f"{times(r['ratio'])} ({ms(r['t3680_s'])} ms against {ms(r['t368_s'])} ms)",
                verdict(r["ratio"], "<= 4x"),
            ]
        )
    for r in part.get("gradient", []):
        rows.append(
            [
                f"{r['scheme']}: gradient of a path loss <= 4x the forward pass",
                f"{times(r['ratio'])} (AD against central differences in E:"
                f" {num(r['fd_rel_diff'], 2)} relative)",
                verdict(r["ratio"], "<= 4x"),
            ]
        )
    for r in part.get("panels", []):
        secs = ", ".join(f"{k}: {num(v)} s" for k, v in r["seconds_by_panels"].items())
        rows.append(
            [
                f"prefix at many panels, {r['repetitions']} repetitions each, no hang",
                f"panels {secs}",
                "met" if r["completed"] else "**missed**",
            ]
        )
    startup = {}
    for r in part.get("startup", []):
        startup.setdefault(r["what"], []).append(r["wall_s"])
    bounds = {"import jaxrod": "<= 1 s", "jaxrod simulate appendix": "<= 2 s"}
    for what, walls in startup.items():
        label = f"`{what}`" + (f" {bounds[what]}" if what in bounds else "")
        if what == "jaxrod simulate appendix":
            label += " (warm persistent cache)"
        measured = ", ".join(f"{num(w)} s" for w in walls)
        rows.append([label, measured, verdict(max(walls), bounds[what]) if what in bounds else "-"])
    out = [provenance("performance", "python -m benchmarks.performance", recs), ""]
    out.append(table(["target", "measured", "verdict"], rows))
    return "\n".join(out)


def performance_scenes() -> str:
    recs = [r for r in records("performance") if r["part"] == "scenes"]
    rows = [
        [
            r["scene"],
            r["scheme"],
            r["setting"],
            r["time_evaluation"],
            ms(r["warm_s"]),
            num(r["x_limit"]),
            num(r["err"]),
            "valid" if r["ok"] else "FLAGGED",
        ]
        for r in recs
    ]
    header = ["scene", "scheme", "setting", "time evaluation", "warm ms", "x limit",
              "max abs(r - r_ref) / L", "verdict"]  # fmt: skip
    return "\n".join(
        [provenance("performance", "python -m benchmarks.performance"), "", table(header, rows)]
    )


def _defaults(recs: list[dict]) -> dict:
    """Per scene: the default setting of each scheme, and the seed's run (`"seed"`: the records
    marked `seed`, at the equation amplitude, as jaxrod's defaults are)."""
    out: dict = {}
    for r in recs:
        if r.get("seed"):
            if r.get("amplitude", "equation") == "equation":
                out.setdefault(r["scene"], {})["seed"] = r
        elif r["setting"].startswith("default"):
            out.setdefault(r["scene"], {})[r["scheme"]] = r
    return out


def _wp_cell(r: dict | None, timed: bool = True) -> list[str]:
    if r is None:
        return ["-", "-"] if timed else ["-"]
    if r.get("seed"):
        return [num(r["warm_s"]), num(r["err"], 2)] if timed else [num(r["err"], 2)]
    err = num(r["err"], 2) if r["ok"] else "flagged"
    return [ms(r["warm_s"]), err] if timed else [err]


def work_precision() -> str:
    recs = records("work_precision")
    rows = []
    for scene, by in _defaults(recs).items():
        rows.append(
            [scene, *_wp_cell(by.get("continuous")), *_wp_cell(by.get("prefix")),
             *_wp_cell(by.get("seed"))]  # fmt: skip
        )
    header = ["scene", "continuous ms", "err / L", "prefix ms", "err / L",
              "seed A.1 s (extrapolated)", "seed err / L"]  # fmt: skip
    return "\n".join(
        [
            provenance("work_precision", "python -m benchmarks.work_precision", recs),
            "",
            table(header, rows),
        ]
    )


def medium_precision() -> str:
    recs = records("medium_precision")
    rows = [
        [r["setting"], ms(r["warm_s"]), num(r["compile_s"]),
         num(r["err"], 2) if r["ok"] else "flagged", num(r["theta_err"], 2), r["ode_steps"]]
        for r in recs
    ]  # fmt: skip
    header = ["setting", "warm ms", "compile s", "max abs(r - r_ref) / L",
              "max abs(theta - theta_ref) / max abs(theta_ref)", "ODE steps"]  # fmt: skip
    r0 = recs[0]
    ref = (
        f"Reference: scipy DOP853 at rtol 1e-13 in the physical variables "
        f"(`benchmarks/reference/_medium.py`), {num(r0['ref_s'])} s; its own error against rtol "
        f"1e-11: {num(r0['ref_err'], 2)} L; BVP condition {num(r0['ref_cond'])}; "
        f"max abs(theta_ref) = {num(r0['max_theta_ref'])} rad; {r0['points']} points x "
        f"{r0['frames']} frames."
    )
    return "\n".join(
        [
            provenance("medium_precision", "python -m benchmarks.medium_precision", recs),
            "",
            ref,
            "",
            table(header, rows),
        ]
    )


def scale() -> str:
    recs = records("scale")
    newest: dict = {}
    for r in recs:  # the file is in the order of the runs; the last of each kind is the newest
        newest[r["what"]] = r
    rows = []
    if "sweep" in newest:
        r = newest["sweep"]
        measured = (
            f"`jaxrod sweep` {num(r['sweep_s'])} s against the loop's {num(r['loop_s'])} s:"
            f" {times(r['speedup'])}"
        )
        if "speedup_warm" in r:
            measured += (
                f"; warm caches {num(r['sweep_warm_s'])} s against {num(r['loop_warm_s'])} s:"
                f" {times(r['speedup_warm'])}"
            )
        if "speedup_same_panels" in r:
            measured += (
                f"; the loop at the sweep's {r['sweep_panels']} panel(s)"
                f" {num(r['loop_same_panels_s'])} s: {times(r['speedup_same_panels'])}"
            )
        target = r["target"].split(" at ")[0]  # ">= 3x at 1024 cells": the cells are named below
        rows.append([f"a {r['cells']:,}-cell sweep {target} faster than a Python loop",
                     measured, verdict(r["speedup"], r["target"]), r.get("time", "-"),
                     r.get("machine", "-")])  # fmt: skip
    if "fits" in newest:
        r = newest["fits"]
        rows.append([f"{r['targets']} fits as one batch {r['target']} one fit",
                     f"{num(r['batch_s'])} s against {num(r['one_fit_s'])} s: {times(r['ratio'])}",
                     verdict(r["ratio"], r["target"]), r.get("time", "-"),
                     r.get("machine", "-")])  # fmt: skip
    if "memory" in newest:
        r = newest["memory"]
        runs = ", ".join(
            f"{x['cells']:,} cells {num(x['peak_rss_mib'])} MiB ({num(x['wall_s'])} s)"
            for x in r["runs"]
        )
        small, big = r["runs"][0]["cells"], r["runs"][-1]["cells"]
        rows.append([f"peak RSS of a {big:,}-cell sweep {r['target']} a {small:,}-cell one",
                     f"{runs}: {times(r['ratio'])}", verdict(r["ratio"], r["target"]),
                     r.get("time", "-"), r.get("machine", "-")])  # fmt: skip
    head = (
        f"*`python -m benchmarks.scale`; the newest run of each kind, its date and machine per row;"
        f" source: `benchmarks/results/scale.jsonl` ({len(recs)} records, every run so far).*"
    )
    return "\n".join(
        [head, "", table(["target", "measured", "verdict", "run", "machine"], rows)]
    )


def startup() -> str:
    recs = records("startup")
    rows, ratios, used = [], [], []
    sections = (
        ("simulate", "first `jaxrod.simulate` of a new scene"),
        ("sweep16", "16-cell `run_sweep`"),
        ("loop16", "loop of 16 `jaxrod.simulate` over the same cells"),
        ("sweep1024", "1,024-cell `run_sweep`"),
        ("loop1024", "loop of 1,024 `jaxrod.simulate` over the same cells"),
        ("sweep1024_family", "1,024-cell `run_sweep`, a family radius (its rate swept)"),
        ("loop1024_family", "loop of 1,024 `jaxrod.simulate` over the same cells"),
        ("fit_lm", "`fitting.fit`, method lm, the default (warm: another target)"),
        ("fit_varpro", "`fitting.fit`, method varpro (warm: another target)"),
        ("cli_fit_lm", "`jaxrod fit` (fit + report), method lm (warm: another target)"),
        ("batch5", "`jaxrod fit` of 5 targets as one batch (method lm; warm: the same)"),
        ("singles5", "loop of 5 `jaxrod fit`s of the same 5 targets"),
    )

    def newest(key):  # each section from the newest run that measured it (`--kinds`)
        return next((r for r in reversed(recs) if f"{key}_cold_wall_s" in r), None)

    for key, what in sections:
        r = newest(key)
        if r is None:
            continue
        if r not in used:
            used.append(r)
        cells = [what]
        for kind in ("cold", "warm"):
            for part in ("wall", "work"):
                x = r[f"{key}_{kind}_{part}_s"]
                cells.append(f"{num(x['median'])} ({num(x['min'])}-{num(x['max'])})")
        rms = [r.get(f"{key}_{kind}_rms_over_L") for kind in ("cold", "warm")]
        cells.append("; ".join(f"{100 * q['median']:.4f} %" for q in rms) if all(rms) else "-")
        cells.append(f"{r['runs']}, run {used.index(r) + 1}")
        rows.append(cells)
    for n in ("16", "1024", "1024_family"):
        r = newest(f"sweep{n}")
        if r is None or f"loop{n}_cold_work_s" not in r:
            continue
        for kind in ("cold", "warm"):
            loop = r[f"loop{n}_{kind}_work_s"]["median"]
            sweep = r[f"sweep{n}_{kind}_work_s"]["median"]
            cells = n.replace("_family", " cells, family radius") if "_" in n else f"{n} cells"
            ratios.append(f"{cells}, {kind}: the loop's work / the sweep's = {num(loop / sweep)}")
    batch, one, loop = newest("batch5"), newest("cli_fit_lm"), newest("singles5")
    if batch and one:
        b, o = batch["batch5_cold_work_s"]["median"], one["cli_fit_lm_cold_work_s"]["median"]
        ratios.append(f"5-target batch, cold: its work / one `jaxrod fit`'s = {num(b / o)}")
    if batch and loop:
        b, lo = batch["batch5_cold_work_s"]["median"], loop["singles5_cold_work_s"]["median"]
        ratios.append(f"cold: the loop's work / the batch's = {num(lo / b)}")
        worst = max(
            abs(x / y - 1)
            for bl in batch["batch5_cold_losses"]
            for sl in loop["singles5_cold_losses"]
            for x, y in zip(bl, sl, strict=True)
        )
        ratios.append(f"each member's loss / its single fit's - 1: at most {worst:.1e}")
    runs = "; ".join(
        f"run {i + 1}: {r.get('time', '-')}, {r.get('machine', '-')}" for i, r in enumerate(used)
    )
    first = used[0]
    family = newest("sweep1024_family")
    target = next((r["target"] for r in used if "target" in r), None)
    head = (
        f"*`python -m benchmarks.startup`; median (min-max) in seconds over the runs; {runs}; "
        f"scene: `{first['scene']}`; sweep: `{first['sweep']}`"
        + (f"; family sweep: `{family['family_sweep']}`" if family else "")
        + (f"; fit target: {target}" if target else "")
        + f"; source: `benchmarks/results/startup.jsonl` ({len(recs)} records).*"
    )
    header = ["what", "cold process", "cold work", "warm process", "warm work",
              "RMS / L (cold; warm)", "runs"]  # fmt: skip
    return "\n".join([head, "", table(header, rows), "", "; ".join(ratios) + "."])


def scaling() -> str:
    recs = records("scaling")
    rows = [
        [r["axis"], r["scheme"], r["points"], r["frames"], r["modes"], ",".join(r["outputs"]),
         ms(r["warm_s"]), num(r["compile_s"]), r["ode_steps"], num(r["err"], 2)]  # fmt: skip
        for r in recs
        if r["table"] == "scaling"
    ]
    header = ["varied", "scheme", "points", "frames", "modes", "outputs", "warm ms", "compile s",
              "ODE steps", "err / L"]  # fmt: skip
    skips = [
        [r["check"], r["scheme"], r["case"], num(r["ms"]), r["evidence"]]
        for r in recs
        if r["table"] == "skips"
    ]
    return "\n".join(
        [
            provenance("scaling", "python -m benchmarks.scaling", recs),
            "",
            table(header, rows),
            "",
            table(["what is skipped", "scheme", "case", "ms", "evidence"], skips),
        ]
    )


def render_gif() -> str:
    r = json.loads((RESULTS / "render_gif.json").read_text())
    px = r["pixels_vs_redraw"]
    rows = [
        [name, num(r[key]["fps_wall"]), num(r[key]["fps_cpu"]), f"{r[key]['bytes'] / 1e6:.2f} MB"]
        for name, key in (("redraw every frame (before)", "before"),
                          ("blit + one palette (now)", "after"))  # fmt: skip
    ]
    load = r.get("load_average")
    head = (
        f"*`python benchmarks/render_gif.py`; scene {r['scene']}, {r['points']} points x"
        f" {r['frames']} frames, {r['pixels']} pixels"
        + (f"; load average {num(load[0], 2)} at the start" if load else "")
        + "; source: `benchmarks/results/render_gif.json`.*"
    )
    agree = (
        f"Pixels against the redrawn pictures ({px['frames_compared']} frames):"
        f" {100 * px['exact_fraction']:.2f} % exact, mean difference"
        f" {num(px['mean_abs_levels'], 2)} levels, largest {px['max_abs_levels']}."
    )
    header = ["renderer", "frames/s (wall)", "frames/s (CPU)", "GIF"]
    return "\n".join([head, "", table(header, rows), "", agree])


# ---------------------------------------------------------------------------------------------
# validation


def stability() -> str:
    recs = records("stability")
    cats: dict = {}
    for r in recs:
        key = (r["who"], r["scheme"], "BVP" if r["bvp"] else "IVP")
        cats.setdefault(key, {}).setdefault(r["cat"], 0)
        cats[key][r["cat"]] += 1
    jax_cols = ["valid", "valid_model", "flagged", "ref_failed", "unverified", "error", "WRONG"]
    names = {"valid": "valid (<= 1e-6 L)", "valid_model": "valid, abs kappa > 20 reported",
             "flagged": "flagged", "ref_failed": "reference fails too, flagged",
             "unverified": "unverifiable", "error": "error",
             "WRONG": "**valid but wrong**"}  # fmt: skip
    rows = []
    for (who, scheme, modes), c in cats.items():
        if who == "jaxrod":
            rows.append([f"{scheme} {modes}", sum(c.values()), *(c.get(k, 0) for k in jax_cols)])
    seed_rows = []
    for (who, scheme, modes), c in cats.items():
        if who == "seed":
            checkable = c.get("valid", 0) + c.get("WRONG", 0) + c.get("WRONG_warned", 0)
            seed_rows.append([f"seed A.1 ({scheme}) {modes}", sum(c.values()), c.get("valid", 0),
                              c.get("WRONG", 0), c.get("unverified", 0),
                              f"{c.get('WRONG', 0)} of {checkable}"])  # fmt: skip
    points = sorted({r["points"] for r in recs if r["who"] == "seed"})
    return "\n".join(
        [
            provenance("stability", "python -m benchmarks.stability", recs),
            "",
            table(["jaxrod", "cells", *(names[k] for k in jax_cols)], rows),
            "",
            f"The seed's algorithm on the same grid ({', '.join(map(str, points))} points):",
            "",
            table(["method", "cells", "right (<= 1e-6 L)", "wrong, nothing reported",
                   "unverifiable", "silently wrong / checkable"], seed_rows),  # fmt: skip
        ]
    )


def accuracy() -> str:
    recs = records("work_precision")
    rows = []
    for scene, by in _defaults(recs).items():
        rows.append(
            [scene, *_wp_cell(by.get("continuous"), False), *_wp_cell(by.get("prefix"), False),
             *_wp_cell(by.get("seed"), False)]  # fmt: skip
        )
    header = ["scene", "continuous err / L", "prefix err / L", "seed A.1 err / L (no report)"]
    return "\n".join(
        [
            provenance("work_precision", "python -m benchmarks.work_precision", recs),
            "",
            table(header, rows),
        ]
    )


def reference_selfcheck() -> str:
    text = (RESULTS / "reference_selfcheck.md").read_text().strip()
    head = (
        "*`python -m benchmarks.reference --selfcheck`; source:"
        " `benchmarks/results/reference_selfcheck.md`.*"
    )
    return head + "\n\n" + text


TABLES = {
    "startup": startup,
    "performance-targets": performance_targets,
    "performance-scenes": performance_scenes,
    "work-precision": work_precision,
    "medium-precision": medium_precision,
    "scale": scale,
    "scaling": scaling,
    "render-gif": render_gif,
    "stability": stability,
    "accuracy": accuracy,
    "reference-selfcheck": reference_selfcheck,
}


def render(text: str, page: Path) -> str:
    """The page with every generated part rebuilt; an unknown name is an error."""

    def fill(match: re.Match) -> str:
        name = match.group("name")
        if name not in TABLES:
            raise SystemExit(f"{page}: unknown generated table {name!r} (known: {list(TABLES)})")
        return f"{match.group(1)}\n{TABLES[name]()}\n\n{match.group(4)}"

    return MARK.sub(fill, text)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="fail if a page is out of date")
    args = parser.parse_args(argv)
    stale = []
    used = [m.group("name") for page in PAGES for m in MARK.finditer(page.read_text())]
    unused = [name for name in TABLES if name not in used]
    if unused:  # a generated part deleted by hand (or a new table not yet placed on a page)
        print(f"tables on no page: {unused} (markers `<!-- generated: NAME -->`)", file=sys.stderr)
        return 1
    for page in PAGES:
        text = page.read_text()
        new = render(text, page)
        if new != text:
            stale.append(page)
            if not args.check:
                page.write_text(new)
    rel = [str(p.relative_to(ROOT)) if p.is_relative_to(ROOT) else str(p) for p in stale]
    if args.check and stale:
        print(
            f"out of date with benchmarks/results/: {', '.join(rel)};"
            " run `python -m benchmarks.docs_tables`",
            file=sys.stderr,
        )
        return 1
    print(("rewrote " + ", ".join(rel)) if (stale and not args.check) else "up to date")
    return 0


if __name__ == "__main__":
    sys.exit(main())
