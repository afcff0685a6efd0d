"""Test-session setup shared by tests/ and benchmarks/.

* Numba's on-disk cache is keyed by a hash of curling's kernel sources, so an edited kernel never
  loads a stale cached caller (STYLE: cached kernels calling kernels in other modules).
* Plain ``pytest`` runs every benchmark once with timing disabled (the fast tier);
  ``pytest benchmarks --benchmark-only`` times them.
"""
import hashlib
import os
import pathlib

import pytest

_here = pathlib.Path(__file__).parent
if "NUMBA_CACHE_DIR" not in os.environ:
    h = hashlib.sha1()
    # every module with Numba-compiled code (kernels and the compiled loops that call them)
    for p in sorted((_here / "curling").rglob("*.py")):
        text = p.read_bytes()
        if b"_jit import" in text or p.parent.name == "kernels":
            h.update(text)
    os.environ["NUMBA_CACHE_DIR"] = str(_here / ".numba_cache" / h.hexdigest()[:12])


@pytest.hookimpl(trylast=True)
def pytest_configure(config):
    bs = getattr(config, "_benchmarksession", None)
    if bs is None:
        return
    if not (config.getoption("benchmark_only") or config.getoption("benchmark_enable")):
        bs.disabled = True
