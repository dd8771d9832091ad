"""Pair, execute and store the notebooks (`notebooks/*.py`, jupytext py:percent, as `.ipynb`).

    python notebooks/_execute.py [NAME ...]

Writes `notebooks/NAME.ipynb` from `NAME.py` (jupytext) and executes it (nbclient) at the size CI
runs (`JAXROD_FIGURES_SMALL=1`, `JAXROD_NOTEBOOK_FAST=1`; figures to a temporary folder), so the
stored outputs stay small; per-cell execution metadata (timestamps) is dropped so that re-running
changes only what changed. `tests/test_notebooks.py` checks that each pair is in sync.
"""

from __future__ import annotations

import os
import sys
import tempfile
from pathlib import Path

import jupytext
import nbformat
from nbclient import NotebookClient

HERE = Path(__file__).resolve().parent
ENV = {"JAXROD_FIGURES_SMALL": "1", "JAXROD_NOTEBOOK_FAST": "1"}


def notebooks() -> list[Path]:
    """The jupytext notebooks of this folder (py:percent files with a jupytext header)."""
    return sorted(p for p in HERE.glob("*.py") if p.read_text().startswith("# ---\n# jupyter:"))


def execute(py: Path, timeout: int = 1800) -> Path:
    nb = jupytext.read(py)
    with tempfile.TemporaryDirectory() as figures:
        env = {**ENV, "JAXROD_FIGURES_DIR": figures}
        saved = {k: os.environ.get(k) for k in (*env, "MPLBACKEND")}
        os.environ.update(env)
        os.environ.pop("MPLBACKEND", None)  # the kernel's inline backend shows the figures
        try:
            NotebookClient(
                nb, timeout=timeout, kernel_name="python3", resources={"metadata": {"path": HERE}}
            ).execute()
        finally:
            for k, v in saved.items():
                if v is None:
                    os.environ.pop(k, None)
                else:
                    os.environ[k] = v
    for i, cell in enumerate(nb.cells):
        cell.metadata.pop("execution", None)
        cell.id = f"cell-{i}"  # stable ids: re-running changes only what changed
    out = py.with_suffix(".ipynb")
    nbformat.write(nb, out)
    return out


if __name__ == "__main__":
    names = sys.argv[1:]
    for py in notebooks():
        if not names or py.stem in names:
            print(f"executing {py.name} ...", flush=True)
            print(f"wrote {execute(py)}", flush=True)
