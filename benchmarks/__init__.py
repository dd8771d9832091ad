"""The jaxrod benchmarks and the independent reference (`benchmarks.reference`).

Importable from the repository root (`python -m benchmarks.work_precision`, `from benchmarks import
reference`); each script also runs as `python benchmarks/<script>.py`. See benchmarks/README.md.
"""
