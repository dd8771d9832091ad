"""`python -m benchmarks.reference --selfcheck`, or `python benchmarks/reference --selfcheck`."""

import pathlib
import sys

if not __package__:  # run as `python benchmarks/reference`: import the package, not loose files
    sys.path[0] = str(pathlib.Path(__file__).resolve().parents[2])

from benchmarks.reference.selfcheck import main

main()
