"""The on-disk kernel cache follows every source a kernel inlines (ipsdem.engine.kernel_cache)."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import ipsdem
from ipsdem.engine import forces, kernel_cache, timestep

# one sphere on a wall, 1e-3 into it: Fn = kn * 1e-3, from a kernel of engine/forces.py that
# inlines the normal law of engine/contact/normal.py; and whether it came from the cache
PROBE = """
import json, ipsdem
from ipsdem.engine import kernel_cache
from ipsdem.engine.forces import wall_force
before = kernel_cache.cached(wall_force)
out = wall_force(0.999, 0.0, 0.0, 1.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
                 0.0, 0.0, 0.0, 0.0, 1e6, 1e6, 0.5, 0, 0.0, 0.0, 1e-3, False, False,
                 False)
print(json.dumps({"file": ipsdem.__file__, "fn": out[0], "cached": before,
                  "hits": sum(wall_force.stats.cache_hits.values()),
                  "misses": sum(wall_force.stats.cache_misses.values())}))
"""


def _probe(root: Path) -> dict:
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    env["PYTHONPATH"] = str(root)
    out = subprocess.run([sys.executable, "-c", PROBE], env=env, cwd=root, check=True,
                         capture_output=True, text=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def test_an_edit_of_an_inlined_law_recompiles_the_kernel_that_inlines_it(tmp_path):
    """Numba alone keys ``wall_force``'s cache entry on ``engine/forces.py``: after an edit
    of ``engine/contact/normal.py`` it would load the old machine code and return the old
    force."""
    copy = tmp_path / "ipsdem"
    shutil.copytree(kernel_cache.PACKAGE, copy, ignore=shutil.ignore_patterns("__pycache__"))
    first = _probe(tmp_path)
    assert Path(first["file"]).resolve() == (copy / "__init__.py").resolve()
    assert first["misses"] == 1 and abs(first["fn"] - 1e3) < 1e-6
    again = _probe(tmp_path)
    assert again["hits"] == 1 and again["misses"] == 0 and again["fn"] == first["fn"]
    # kernel_cache.cached tells beforehand which of the two calls compiles
    assert first["cached"] is False and again["cached"] is True

    law = copy / "engine" / "contact" / "normal.py"
    text = law.read_text()
    assert "return kn * elastic" in text
    law.write_text(text.replace("return kn * elastic", "return 2.0 * kn * elastic"))
    edited = _probe(tmp_path)
    assert edited["misses"] == 1 and edited["hits"] == 0 and edited["cached"] is False
    assert edited["fn"] == 2.0 * first["fn"]


def test_the_digest_covers_the_kernel_sources_and_only_them(tmp_path):
    copy = tmp_path / "ipsdem"
    shutil.copytree(kernel_cache.PACKAGE, copy, ignore=shutil.ignore_patterns("__pycache__"))
    names = {p.relative_to(copy).as_posix() for p in kernel_cache.kernel_sources(copy)}
    assert {"engine/timestep.py", "engine/forces.py", "engine/params.py", "engine/space.py",
            "engine/neighbors.py", "engine/prefetch.py", "engine/contact/normal.py",
            "engine/contact/tangential.py", "engine/contact/area.py",
            "engine/contact/pressure_solution.py", "samples/packing.py"} <= names
    assert "cli.py" not in names and "experiments/report.py" not in names
    base = kernel_cache.source_digest(copy)
    assert base == kernel_cache.source_digest(copy)
    (copy / "cli.py").write_text((copy / "cli.py").read_text() + "\n# a comment\n")
    assert kernel_cache.source_digest(copy) == base  # not a kernel source
    params = copy / "engine" / "params.py"
    params.write_text(params.read_text() + "\n# a comment\n")
    assert kernel_cache.source_digest(copy) != base


def test_the_package_kernels_use_the_stamped_locator_and_others_do_not():
    """Installed by ``ipsdem.engine.jit`` before the first kernel (twice is once);
    functions outside the package keep numba's own locators."""
    from numba import njit

    assert kernel_cache.install() is True
    stamped = [c for c in kernel_cache._numba_class("CacheImpl")._locator_classes
               if issubclass(c, kernel_cache._PackageStamped)]
    assert len(stamped) == len(kernel_cache._BASES)
    for kernel in (timestep.advance_serial, timestep.advance_parallel, forces.pair_force):
        assert isinstance(kernel._cache._impl._locator, kernel_cache._PackageStamped)

    def outside(a):
        return a + 1

    outside_kernel = njit(cache=True)(outside)
    assert not isinstance(outside_kernel._cache._impl._locator, kernel_cache._PackageStamped)
    assert ipsdem.engine.kernel_cache is kernel_cache


def test_the_compile_clock_counts_compiling_and_cache_loads_of_its_thread_only():
    """Numba's compiler time while entered (a compile here), not the time around it, nor
    a compile in another thread."""
    import threading
    import time

    from numba import njit

    clock = kernel_cache.CompileClock()
    t0 = time.perf_counter()
    with clock:
        time.sleep(0.3)
        njit(lambda a: a + 1)(1)  # new function: compiled
    elapsed = time.perf_counter() - t0
    assert clock.compiled and 0.0 < clock.seconds <= elapsed - 0.3  # the sleep is not in it
    compiled = clock.seconds
    outside = njit(lambda a: a + 2)
    outside(1)  # not entered: not counted
    with clock:
        time.sleep(0.3)
        worker = threading.Thread(target=lambda: njit(lambda a: a + 3)(1))
        worker.start()
        worker.join()
    assert clock.seconds == compiled
    fresh = kernel_cache.CompileClock()
    with fresh:
        time.sleep(0.3)
    assert fresh.seconds == 0.0 and not fresh.compiled
