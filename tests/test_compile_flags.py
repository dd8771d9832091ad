"""`jaxrod.io.fast_cpu_compilation`: XLA's classic CPU emitters, set at the application edge.

The option is added to `XLA_FLAGS` only where this jaxlib's XLA accepts it (XLA stops a process
whose `XLA_FLAGS` holds an unknown flag) and the user has not chosen it. A process started with it
computes the same simulation as one without: the same float64 operations, compiled by another
code generator, so any difference is rounding, far inside 1e-13 L (the points' cumulative sums
carry about 600 eps)."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from jaxrod.io import _app

OPTION = _app.CPU_EMITTER_OPTION

_SCRIPT = r"""
import json, os, sys
from jaxrod.io import configure_application
configure_application(cache=False, compiler=sys.argv[1] == "on")
import numpy as np, jaxrod
sc = jaxrod.load_scene("appendix", points=60, frames=12)
r = {k: np.asarray(jaxrod.simulate(sc, k).r).tolist() for k in ("continuous", "prefix")}
print(json.dumps({"flags": os.environ.get("XLA_FLAGS", ""), "r": r}))
"""


def _run(mode):
    env = {k: v for k, v in os.environ.items() if k != "XLA_FLAGS"}
    out = subprocess.run(
        [sys.executable, "-c", _SCRIPT, mode], env=env, capture_output=True, text=True, check=True
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


@pytest.mark.skipif(
    not _app.xla_accepts_flag(_app.CPU_EMITTER_FLAG), reason=f"this jaxlib's XLA has no {OPTION}"
)
def test_the_application_compiles_with_the_option_and_computes_the_same():
    on, off = _run("on"), _run("off")
    assert _app.CPU_EMITTER_FLAG in on["flags"].split() and OPTION not in off["flags"]
    for k in ("continuous", "prefix"):
        np.testing.assert_allclose(on["r"][k], off["r"][k], rtol=0, atol=1e-13 * 2.0)


def test_a_users_own_choice_and_an_unaccepted_flag_are_left_alone(monkeypatch):
    monkeypatch.setenv("XLA_FLAGS", f"--{OPTION}=true")
    assert not _app.fast_cpu_compilation()
    assert os.environ["XLA_FLAGS"] == f"--{OPTION}=true"
    monkeypatch.setenv("XLA_FLAGS", "--xla_dump_to=/tmp/nowhere")
    monkeypatch.setattr(_app, "xla_accepts_flag", lambda flag: False)
    assert not _app.fast_cpu_compilation()
    assert os.environ["XLA_FLAGS"] == "--xla_dump_to=/tmp/nowhere"


def test_flags_are_tried_in_a_subprocess_once_and_remembered(tmp_path, monkeypatch):
    # a removed option whose name jaxlib still holds: XLA stops on it, and the probe says so
    monkeypatch.setenv(_app.CACHE_ENV, str(tmp_path))
    monkeypatch.setattr(_app, "_ACCEPTS", {})
    bad = "--xla_cpu_no_such_option_in_any_xla=true"
    assert not _app.xla_accepts_flag(bad)
    assert _app.xla_accepts_flag("--xla_cpu_enable_fast_math=false")  # an option of every XLA
    memo = json.loads((tmp_path / "xla-flags.json").read_text())
    assert sorted(memo.values()) == [False, True]
    # read back from the cache folder, not tried again
    monkeypatch.setattr(_app, "_ACCEPTS", {})
    monkeypatch.setattr("subprocess.run", None)
    assert not _app.xla_accepts_flag(bad)
