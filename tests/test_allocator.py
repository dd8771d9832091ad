"""`jaxrod.io.keep_freed_memory`: large outputs reuse freed memory instead of new pages.

Each case runs in a process of its own (the setting is process-wide). The count that decides is
the kernel's: a new 64 MB block (above glibc's default mmap threshold, at most 32 MB), touched
once per page, takes a minor page fault per page each time it is allocated: at least 32 of them
even where the kernel hands out 2 MB pages (transparent huge pages), 16,384 with 4 kB pages; the
same block taken from memory the allocator kept takes none. XLA writes its outputs from threads
of its own, so the block is also allocated from a thread: there glibc's thresholds alone do not
keep it (a thread's arena unmaps a heap whenever it empties); the main arena alone does.
"""

import subprocess
import sys

import pytest

from jaxrod.io import _app

pytestmark = pytest.mark.skipif(
    not sys.platform.startswith("linux"), reason="glibc's allocator, Linux only"
)

_SCRIPT = r"""
import resource, sys, threading
import numpy as np
from jaxrod.io import _app, configure_application, keep_freed_memory
case, where = sys.argv[1:]
if case == "kept":
    assert keep_freed_memory()
elif case == "application":
    configure_application(cache=False)
elif case == "thresholds":  # the two thresholds without the arena setting
    mallopt = _app.glibc_mallopt()
    assert mallopt(_app._M_MMAP_THRESHOLD, _app.MMAP_THRESHOLD)
    assert mallopt(_app._M_TRIM_THRESHOLD, _app.TRIM_THRESHOLD)
n = 64 << 20
faults = []
def work():
    for _ in range(6):
        before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
        a = np.empty(n, np.uint8)
        a[::4096] = 1  # touch every page
        del a
        faults.append(resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before)
if where == "thread":
    worker = threading.Thread(target=work)
    worker.start()
    worker.join()
else:
    work()
print(*faults)
"""

FEWEST = (64 << 20) // (2 << 20)  # page faults of a new 64 MB block with 2 MB pages


def _faults(case, where="main"):
    out = subprocess.run(
        [sys.executable, "-c", _SCRIPT, case, where], capture_output=True, text=True, timeout=120
    )
    assert out.returncode == 0, out.stderr
    return [int(x) for x in out.stdout.split()]


@pytest.mark.skipif(_app.glibc_mallopt() is None, reason="needs glibc's mallopt")
def test_kept_memory_is_reused_without_page_faults():
    default = _faults("default")
    # glibc's default: a fresh mapping every time, each page faulted in again
    assert all(f >= FEWEST for f in default[1:]), default
    for case in ("kept", "application"):
        kept = _faults(case)
        assert kept[0] >= FEWEST, (case, kept)  # the first block is new memory either way
        # the later ones reuse it: no page is faulted in again (allowing a few for the interpreter)
        assert all(f < FEWEST // 4 for f in kept[1:]), (case, kept)


@pytest.mark.skipif(_app.glibc_mallopt() is None, reason="needs glibc's mallopt")
def test_kept_memory_is_reused_in_a_thread():
    # the thresholds alone: the thread's arena gives the emptied heap back every time
    thresholds = _faults("thresholds", "thread")
    assert all(f >= FEWEST for f in thresholds[1:]), thresholds
    kept = _faults("kept", "thread")
    assert kept[0] >= FEWEST, kept
    assert all(f < FEWEST // 4 for f in kept[1:]), kept


def test_without_glibc_nothing_is_set(monkeypatch):
    import ctypes

    def no_libc(*args, **kwargs):
        raise OSError("no C library here")

    monkeypatch.setattr(ctypes, "CDLL", no_libc)
    assert _app.keep_freed_memory() is False
